"""Sign conventions of a recording made by another engine (``labsim``'s event-driven hybrid, which
shares no code with the estimator): the realisation the suite's slice diagnoses ("none", hybrid,
seed 8000; generated once and cached, ``LABSIM_CACHE``), rewritten as a lab with another convention
would log it. Criterion, written before the first run: each variant gets its verdict from
``pend_id.diagnosis.consistency.conventions``, and ``compare`` prints it."""
import csv
import json

import pytest

from pend_id.cli import main
from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
from pend_id.diagnosis import consistency

VARIANTS = {
    # column -> how a lab with that convention would have logged it (thesis CSV, percent)
    'as_recorded': {},
    'command_negated': {'pwm_pct': lambda v: -v},
    'angle_negated': {'theta_pct': lambda v: -v},
    'x_mirrored': {'x_pct': lambda v: 100.0 - v, 'x_setpoint_pct': lambda v: 100.0 - v},
    # the angle counted from the hanging position (0 % = down), the same way and the other way
    'angle_from_hanging': {'theta_pct': lambda v: v + 100.0},
    'angle_from_hanging_reversed': {'theta_pct': lambda v: 100.0 - v},
    # the cart's position from the rail's centre (as many simulators count it)
    'x_from_centre': {'x_pct': lambda v: v - 50.0, 'x_setpoint_pct': lambda v: v - 50.0},
}
VERDICT = {'as_recorded': 'ok', 'command_negated': 'command_sign', 'angle_negated': 'angle_sign',
           'x_mirrored': 'position_sign', 'angle_from_hanging': 'angle_origin',
           'angle_from_hanging_reversed': 'angle_origin', 'x_from_centre': 'position_origin'}


def _rewrite(src, dst, change, rename=None):
    """The realisation's files with each column's values changed (``change``: column -> function)
    and, with ``rename``, its header names replaced (column -> the name the lab would have given it)."""
    dst.mkdir()
    rename = rename or {}
    for f in sorted(src.glob('*.csv')):
        rows = list(csv.reader(f.open()))
        head = rows[0]
        fix = [change.get(h, lambda v: v) for h in head]
        with open(dst / f.name, 'w', newline='') as out:
            w = csv.writer(out)
            w.writerow([rename.get(h, h) for h in head])
            for r in rows[1:]:
                w.writerow([r[0]] + [repr(fn(float(v))) for fn, v in zip(fix[1:], r[1:])])
    return dst


RAIL = 0.866
UNIT_SLIPS = {
    # a lab's column holding another unit than the name it was given (the thesis % rewritten)
    'x_mm_as_m': ({'x_pct': lambda v: v * RAIL * 10, 'x_setpoint_pct': lambda v: v * RAIL * 10},
                  {'x_pct': 'x_m', 'x_setpoint_pct': 'x_setpoint_m'},
                  'the cart position holds millimetres in a column read as metres'),
    'x_cm_as_m': ({'x_pct': lambda v: v * RAIL, 'x_setpoint_pct': lambda v: v * RAIL},
                  {'x_pct': 'x_m', 'x_setpoint_pct': 'x_setpoint_m'},
                  'the cart position holds centimetres in a column read as metres'),
    'theta_pct_as_rad': ({}, {'theta_pct': 'theta_rad'},
                         'the angle holds % of 180 degrees in a column read as radians'),
    'theta_deg_as_rad': ({'theta_pct': lambda v: v * 1.8}, {'theta_pct': 'theta_rad'},
                         'the angle holds degrees in a column read as radians'),
    'theta_rad_as_deg': ({'theta_pct': lambda v: v * 3.141592653589793 / 100}, {'theta_pct': 'theta_deg'},
                         'the angle holds radians in a column read as degrees'),
}


DEG_CUT = pytest.mark.xfail(strict=True, reason=(
    'criterion written before the first run, which missed it: in degrees read as radians two of the '
    'three runs leave the angle cut at once and the third is cut to 13 samples, too short for one '
    '0.25 s window: diagnose refuses (exit 2) instead of calling a finding doubtful; its error names '
    'the units (next test)'))


@pytest.mark.parametrize('variant', [pytest.param(v, marks=DEG_CUT) if v == 'theta_deg_as_rad' else v
                                     for v in UNIT_SLIPS])
def test_another_engines_recording_logged_in_other_units_is_named(realisation, tmp_path, variant, capsys):
    """Criterion, written before the first run: ``compare`` prints ``conventions: units`` naming the
    slip (the nearest first), and ``diagnose`` calls its finding doubtful."""
    change, rename, slip = UNIT_SLIPS[variant]
    folder = _rewrite(realisation, tmp_path / variant, change, rename)
    assert main(['compare', str(folder), '--model', 'utfpr2022']) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith('conventions:'))
    assert line.startswith('conventions: units - ') and slip in line, line
    assert main(['diagnose', str(folder), '--model', 'utfpr2022', '--include', 'cart_viscous']) == 0
    assert "(doubtful: the data's units differ from the model's, conventions units above" in capsys.readouterr().out


def test_diagnose_refusing_data_too_short_names_the_units_that_made_it_so(realisation, tmp_path, capsys):
    change, rename, slip = UNIT_SLIPS['theta_deg_as_rad']
    folder = _rewrite(realisation, tmp_path / 'deg', change, rename)
    assert main(['diagnose', str(folder), '--model', 'utfpr2022', '--include', 'cart_viscous']) == 2
    err = capsys.readouterr().err
    assert 'more than a turn, is the angle in the unit its column says?' in err
    assert "runs are too short for 0.25 s windows" in err and "(the data's conventions may be why: units - " in err
    assert slip in err


def test_another_engines_recording_with_milliseconds_read_as_seconds_is_refused(realisation, tmp_path, capsys):
    folder = _rewrite(realisation, tmp_path / 'ms', {}, {'t_ms': 't_s'})
    assert main(['compare', str(folder), '--model', 'utfpr2022']) == 2
    err = capsys.readouterr().err
    assert 'the sample time 10 s is longer than the 0.18 s the pole of utfpr2022 takes to fall' in err
    assert 'milliseconds in a column read as seconds (t_s: name it t_ms)' in err


def test_another_engines_recording_with_seconds_read_as_milliseconds_is_refused(realisation, tmp_path, capsys):
    # the other slip of the time (criterion written before the run: every command refuses it naming
    # the slip, and not as another slip: the conventions check cannot smooth runs of 0.02 s, and
    # first read this one as the cart in % of the rail)
    folder = _rewrite(realisation, tmp_path / 's', {})
    for f in folder.glob('*.csv'):
        rows = [r.split(',') for r in f.read_text().splitlines()]
        f.write_text('\n'.join([','.join(rows[0])] + [','.join([repr(float(r[0]) / 1000)] + r[1:]) for r in rows[1:]]) + '\n')
    for command in ('compare', 'diagnose'):
        assert main([command, str(folder), '--model', 'utfpr2022']) == 2
        err = capsys.readouterr().err
        assert 'the sample time 10 us is shorter than any log of this plant needs' in err
        assert 'seconds in a column read as milliseconds (t_ms: name it t_s)' in err
        assert 'cart position' not in err


def test_two_recordings_in_one_file_are_refused_saying_so(realisation, tmp_path, capsys):
    folder = _rewrite(realisation, tmp_path / 'two', {})
    rows = (folder / 'run1.csv').read_text().splitlines()
    (folder / 'run1.csv').write_text('\n'.join(rows + rows[1:]) + '\n')      # the time restarts at 0
    assert main(['compare', str(folder), '--model', 'utfpr2022']) == 2
    err = capsys.readouterr().err
    assert 'non-uniform time: step -19.99 s between samples 1999 and 2000' in err
    assert 'the time starts again near its first value, two recordings in one file?' in err


@pytest.mark.parametrize('variant', VARIANTS)
def test_another_engines_recording_logged_with_other_signs_is_named(realisation, tmp_path, variant, capsys):
    folder = _rewrite(realisation, tmp_path / variant, VARIANTS[variant])
    rep = consistency.check_runs(select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT), 'utfpr2022')
    assert rep['conventions']['verdict'] == VERDICT[variant], rep['conventions']['reason']
    assert main(['compare', str(folder), '--model', 'utfpr2022']) == 0
    out = capsys.readouterr().out
    if VERDICT[variant] == 'ok':
        assert 'conventions:' not in out
    else:
        assert f'conventions: {VERDICT[variant]} - ' in out


def test_diagnose_on_a_recording_with_other_signs_says_its_finding_is_doubtful(realisation, tmp_path, capsys):
    folder = _rewrite(realisation, tmp_path / 'negated', VARIANTS['command_negated'])
    assert main(['diagnose', str(folder), '--model', 'utfpr2022', '--include', 'cart_viscous']) == 0
    out = capsys.readouterr().out
    assert "(doubtful: the data's signs differ from the model's, conventions command_sign above" in out
    assert main(['diagnose', str(folder), '--model', 'utfpr2022', '--include', 'cart_viscous',
                 '--exclude-inconsistent']) == 2
    assert 'every run is inconsistent with the command' in capsys.readouterr().err


def test_the_ladder_report_shows_the_data_checks(realisation, tmp_path):
    """The HTML report a user opens first says, above every fit, that the signs are off."""
    folder = _rewrite(realisation, tmp_path / 'flipped', VARIANTS['angle_negated'])
    report = tmp_path / 'ladder.html'
    assert main(['ladder', str(folder), '--model', 'utfpr2022', '--include', 'cart_viscous', '--max-steps', '1',
                 '--report', str(report)]) == 0
    text = report.read_text()
    checks = text.index('<h2>Data checks</h2>')
    assert checks < text.index('<h2>Comparison')
    assert 'style="color:#b00;font-weight:bold">Sign conventions: angle_sign - ' in text


def test_the_ladder_report_shows_a_unit_slip(realisation, tmp_path):
    change, rename, slip = UNIT_SLIPS['x_mm_as_m']
    folder = _rewrite(realisation, tmp_path / 'mm', change, rename)
    report = tmp_path / 'ladder.html'
    assert main(['ladder', str(folder), '--model', 'utfpr2022', '--include', 'cart_viscous', '--max-steps', '1',
                 '--report', str(report)]) == 0
    text = report.read_text()
    assert 'style="color:#b00;font-weight:bold">Units: units - ' in text and slip in text


def _retimed(src, dst, change):
    """The realisation's files with each time t (ms) replaced by ``change(t)``."""
    folder = _rewrite(src, dst, {})
    for f in folder.glob('*.csv'):
        rows = [r.split(',') for r in f.read_text().splitlines()]
        f.write_text('\n'.join([','.join(rows[0])] + [','.join([repr(change(float(r[0])))] + r[1:]) for r in rows[1:]]) + '\n')
    return folder


@pytest.mark.parametrize('wrap_ms, offset_ms', [(65536, 60000), (65.536, 0)])
def test_a_loggers_time_counter_that_wraps_is_unwrapped(realisation, tmp_path, capsys, wrap_ms, offset_ms):
    """An Arduino logging millis() (or micros()) in 16 bits: the time steps back by the counter's
    range every 65.5 s (65.5 ms). Criterion written before the run: the runs load as recorded (the
    same fit to the last digit) and the note says so. The reference is the same log with the
    counter's start ``offset_ms`` but no wrap (in the first run it was the log as recorded, whose
    times from 0 differ in their last bits from times counted from 60 s whatever the wrap)."""
    scale = 1000.0 if wrap_ms < 1000 else 1.0               # the microsecond counter wraps in us
    folder = _retimed(realisation, tmp_path / 'wrapped', lambda t: (t * scale + offset_ms * scale) % (wrap_ms * scale) / scale)
    plain = _retimed(realisation, tmp_path / 'plain', lambda t: (t * scale + offset_ms * scale) / scale)
    out, ref = tmp_path / 'w.json', tmp_path / 'r.json'
    assert main(['compare', str(folder), '--model', 'utfpr2022', '--json', str(out)]) == 0
    err = capsys.readouterr().err
    assert 'the time counter wrapped' in err and f'at {wrap_ms:g} ms' in err and 'unwrapped' in err
    assert main(['compare', str(plain), '--model', 'utfpr2022', '--json', str(ref)]) == 0
    assert json.loads(out.read_text())['fit_pct'] == json.loads(ref.read_text())['fit_pct']
