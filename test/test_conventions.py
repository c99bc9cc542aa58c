"""Sign conventions of a recording made by another engine (``labsim``'s event-driven hybrid, which
shares no code with the estimator): the realisation the suite's slice diagnoses ("none", hybrid,
seed 8000; generated once and cached, ``LABSIM_CACHE``), rewritten as a lab with another convention
would log it. Criterion, written before the first run: each variant gets its verdict from
``pend_id.diagnosis.consistency.conventions``, and ``compare`` prints it."""
import csv
import os

import pytest

from labsim import campaign, realise
from pend_id.cli import main
from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
from pend_id.diagnosis import consistency

VARIANTS = {
    # column -> how a lab with that convention would have logged it (thesis CSV, percent)
    'as_recorded': {},
    'command_negated': {'pwm_pct': lambda v: -v},
    'angle_negated': {'theta_pct': lambda v: -v},
    'x_mirrored': {'x_pct': lambda v: 100.0 - v, 'x_setpoint_pct': lambda v: 100.0 - v},
}
VERDICT = {'as_recorded': 'ok', 'command_negated': 'command_sign', 'angle_negated': 'angle_sign',
           'x_mirrored': 'position_sign'}


@pytest.fixture(scope='module')
def realisation():
    cache = os.environ.get('LABSIM_CACHE', str(campaign.DEFAULT_CACHE))
    folder = campaign.folder_of(cache, 'none', 8000, 'hybrid')
    realise.realise('none', 8000, folder, 'hybrid')
    return folder


def _rewrite(src, dst, change):
    dst.mkdir()
    for f in sorted(src.glob('*.csv')):
        rows = list(csv.reader(f.open()))
        head = rows[0]
        fix = [change.get(h, lambda v: v) for h in head]
        with open(dst / f.name, 'w', newline='') as out:
            w = csv.writer(out)
            w.writerow(head)
            for r in rows[1:]:
                w.writerow([r[0]] + [repr(fn(float(v))) for fn, v in zip(fix[1:], r[1:])])
    return dst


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
