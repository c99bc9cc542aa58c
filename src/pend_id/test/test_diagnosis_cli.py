"""``pend-id compare|diagnose|fit|ladder`` end to end on a thesis-format CSV folder."""
import base64
import csv
import json
from functools import lru_cache

import pytest

from pend_plant.effects import make_effect
from pend_plant.model import load_model

from pend_id.cli import main
from pend_id.data import load_runs
from pend_id.data.runs import write_csv
from pend_id.diagnosis import synthetic

NOMINAL = load_model('utfpr2022')


@lru_cache(maxsize=None)
def _runs():
    true = NOMINAL.with_effects(make_effect('cart_viscous', b_v=3.0))
    return tuple(synthetic.experiments(true, 2, 10.0, seed=30))


def write_csv_folder(folder, runs):
    folder.mkdir(exist_ok=True)
    for r in runs:
        write_csv(r, folder / f'{r.name}.csv')
    return folder


@pytest.fixture(scope='module')
def data_dir(tmp_path_factory):
    return write_csv_folder(tmp_path_factory.mktemp('diag') / 'runs', _runs())


def test_csv_round_trip_keeps_the_signals(data_dir):
    runs = load_runs(data_dir)
    assert len(runs) == 2 and runs[0].setpoint is not None
    assert abs(runs[0].x - _runs()[0].x).max() < 1e-6


def test_compare_writes_fits_regimes_and_plots(data_dir, tmp_path, capsys):
    js = tmp_path / 'c.json'
    assert main(['compare', str(data_dir), '--model', 'utfpr2022', '--angle-limit', '0',
                 '--json', str(js), '--plot', str(tmp_path / 'png')]) == 0
    d = json.loads(js.read_text())
    assert set(d['fit_pct']) == {'x', 'theta'} and d['horizon_s'] == 0.25
    names = {r['regime'] for r in d['regimes']}
    assert {'all', 'stuck', 'moving', 'reversal', 'high_speed', 'large_angle', 'saturated',
            'after_setpoint_step'} <= names
    assert set(d['fit_pct_by_horizon']) == {'0.05', '0.2', '0.5'}
    assert len(d['worst_windows']) == 5
    assert (tmp_path / 'png' / 'compare_prediction.png').stat().st_size > 10000
    out = capsys.readouterr().out
    assert 'residual by regime' in out
    # where the prediction windows start: the default (refitted on each lookback), said and recorded
    assert d['states'] == 'refitted' and 'from the state fitted on the 0.2 s before each origin' in out


def _messy_copy(data_dir, folder):
    """The CSV runs of ``data_dir`` as a logger on a rig writes them: integer-ms stamps jittering by
    up to 1.4 ms, two lost lines in each, a line written twice, six lines lost in a row in the second."""
    import numpy as np
    rng = np.random.default_rng(4)
    folder.mkdir()
    for k, f in enumerate(sorted(data_dir.glob('*.csv'))):
        rows = list(csv.reader(f.open()))
        body = [[str(int(round(float(r[0]) + rng.uniform(-1.4, 1.4))))] + r[1:] for r in rows[1:]]
        lost = {150, 420} | (set(range(600, 606)) if k == 1 else set())
        body = [r for j, r in enumerate(body) if j not in lost]
        body.insert(300, list(body[299]))
        with open(folder / f.name, 'w', newline='') as out:
            csv.writer(out).writerows([rows[0]] + body)
    return folder


def _compare_fit(folder, js):
    assert main(['compare', str(folder), '--model', 'utfpr2022', '--angle-limit', '0', '--json', str(js)]) == 0
    return json.loads(js.read_text())['fit_pct']


def test_compare_on_a_loggers_real_timing_says_what_it_repaired(data_dir, tmp_path, capsys):
    """compare takes the messy log (it was refused: 'non-uniform time') and prints each file's
    repair before its results."""
    messy = _messy_copy(data_dir, tmp_path / 'messy')
    _compare_fit(messy, tmp_path / 'm.json')
    err = capsys.readouterr().err
    for name in sorted(p.name for p in messy.glob('*.csv')):
        assert f'pend-id: loading {messy / name}: put on a uniform grid of Ts = ' in err
    assert '2 lost sample(s) filled, split at 1 gap(s)' in err and '1 duplicated row(s) dropped' in err


@pytest.mark.xfail(strict=True, reason='criterion written before the first run, which missed it: theta fit '
                   '-104.1 vs -102.2 % on the clean files with the lost lines\' commands held; with the '
                   'windows that need them left out, -107.0 vs -102.2 % (x 77.54 vs 77.72 %). What moves it '
                   'is which windows are scored, not what the repair put in '
                   '(test_a_repaired_log_scores_as_the_clean_files_on_the_same_windows; bench/csv_timing.py). '
                   "Known failure, in docs/identification.md 'Real timing'")
def test_compare_on_a_loggers_real_timing_scores_as_the_clean_files(data_dir, tmp_path):
    """The model scored on the messy log within 1 point of the clean files, x and theta."""
    clean = _compare_fit(data_dir, tmp_path / 'c.json')
    repaired = _compare_fit(_messy_copy(data_dir, tmp_path / 'messy'), tmp_path / 'm.json')
    assert abs(clean['x'] - repaired['x']) < 1.0 and abs(clean['theta'] - repaired['theta']) < 1.0, (clean, repaired)


def test_a_repaired_log_scores_as_the_clean_files_on_the_same_windows(data_dir, tmp_path):
    """Two lost lines in each file (their commands lost with them): the windows that need those
    commands are left out, and nothing the repair put in is scored. Criterion written before the
    run: the clean files scored without the same windows give the repaired log's fit to 0.01 point."""
    import dataclasses

    from pend_id.diagnosis import api
    folder = tmp_path / 'lost'
    folder.mkdir()
    for f in sorted(data_dir.glob('*.csv')):
        lines = f.read_text().splitlines()
        folder.joinpath(f.name).write_text('\n'.join(ln for j, ln in enumerate(lines) if j - 1 not in (150, 420)) + '\n')
    repaired = load_runs(folder)
    assert all(r.u_lost is not None and r.u_lost.sum() == 2 and 'lost sample(s) filled' in r.loading for r in repaired)
    clean = [dataclasses.replace(c, u_lost=r.u_lost) for r, c in zip(repaired, load_runs(data_dir))]
    a = api.compare(repaired, 'utfpr2022', blackbox=False)['fit_pct']
    b = api.compare(clean, 'utfpr2022', blackbox=False)['fit_pct']
    assert abs(a['x'] - b['x']) < 0.01 and abs(a['theta'] - b['theta']) < 0.01, (a, b)
    full = api.compare(load_runs(data_dir), 'utfpr2022', blackbox=False)['fit_pct']
    assert full != b                   # the windows were left out: the score is over fewer of them


def test_compare_with_the_previous_releases_origins(data_dir, tmp_path, capsys):
    js = tmp_path / 'c.json'
    assert main(['compare', str(data_dir), '--model', 'utfpr2022', '--angle-limit', '0', '--states',
                 'smoothed', '--json', str(js)]) == 0
    assert json.loads(js.read_text())['states'] == 'smoothed'
    assert 'from the smoothed measured state at each origin' in capsys.readouterr().out


def test_compare_closed_loop_with_a_controller(data_dir, tmp_path):
    js = tmp_path / 'cl.json'
    assert main(['compare', str(data_dir), '--model', 'utfpr2022', '--angle-limit', '0',
                 '--controller', 'lqr', '--json', str(js)]) == 0
    d = json.loads(js.read_text())
    assert d['mode'] == 'closed_loop' and set(d['fit_pct']) == {'x', 'theta'}
    assert d['fit_pct']['x'] > 0   # the simulated loop follows the recorded set-point steps


def test_diagnose_fit_ladder_from_the_command_line(data_dir, tmp_path, capsys):
    inc = ['cart_viscous', 'motor_back_emf', 'cart_coulomb', 'pole_viscous']
    js = tmp_path / 'd.json'
    assert main(['diagnose', str(data_dir), '--model', 'utfpr2022', '--angle-limit', '0',
                 '--include', *inc, '--json', str(js)]) == 0
    d = json.loads(js.read_text())
    assert d['needed'] is True
    c = d['candidates']
    assert c[0]['effect'] in ('cart_viscous', 'motor_back_emf')
    assert {'effect', 'score', 'params', 'std', 'delta_bic', 'heldout_gain', 'explanation', 'alike'} <= set(c[0])
    assert c[0]['alike'] and c[0]['alike'][0]['tell_apart']
    assert 'looks alike to the data' in capsys.readouterr().out

    yaml_out = tmp_path / 'improved.yaml'
    js = tmp_path / 'f.json'
    assert main(['fit', str(data_dir), '--model', 'utfpr2022', '--angle-limit', '0', '--add', 'cart_viscous',
                 '--out', str(yaml_out), '--json', str(js), '--controller', 'lqr']) == 0
    f = json.loads(js.read_text())
    cl = f['closed_loop']     # the recorded set-points replayed with one controller on both models
    assert cl['controller'] == 'lqr' and set(cl['after']['fit_pct']) == {'x', 'theta'}
    assert f['after']['fit_pct']['x'] > f['before']['fit_pct']['x']
    assert f['params']['cart_viscous.b_v'] == pytest.approx(3.0, rel=0.15)
    assert load_model(str(yaml_out)).get('cart_viscous.b_v') == pytest.approx(f['params']['cart_viscous.b_v'])

    html = tmp_path / 'r.html'
    js = tmp_path / 'l.json'
    assert main(['ladder', str(data_dir), '--model', 'utfpr2022', '--angle-limit', '0', '--include', *inc,
                 '--report', str(html), '--json', str(js)]) == 0
    lad = json.loads(js.read_text())
    assert lad['steps'][0]['effect'] is None
    assert lad['steps'][1]['effect'] in ('cart_viscous', 'motor_back_emf')
    assert lad['steps'][1]['fit_pct']['theta'] > lad['steps'][0]['fit_pct']['theta']
    text = html.read_text()
    assert 'src="data:image/png;base64,' in text and 'src="http' not in text
    assert '<h2>Data checks</h2>' in text and 'Sign conventions: ok - ' in text
    assert 'The command explains the motion in every run.' in text
    b64 = text.split('src="data:image/png;base64,')[1].split('"')[0]
    assert base64.b64decode(b64)[:8] == b'\x89PNG\r\n\x1a\n'


def test_bad_model_and_bad_effect_give_clear_errors(data_dir, capsys):
    with pytest.raises(SystemExit):
        main(['diagnose', str(data_dir), '--model'])
    with pytest.raises(ValueError, match='unknown effect'):
        main(['fit', str(data_dir), '--model', 'utfpr2022', '--add', 'warp_drive'])


def test_closed_loop_comparison_prefers_the_true_model():
    """Table 22 protocol on simulated closed-loop runs: the recorded set-points replayed with the
    controller that ran (LQR designed on the nominal model) fit better with the true model."""
    from pend_id.diagnosis import api
    true = NOMINAL.with_effects(make_effect('cart_viscous', b_v=3.0))
    ctrl = synthetic.state_feedback(NOMINAL)
    nominal = api.compare_closed_loop(list(_runs()), NOMINAL, ctrl)['fit_pct']
    better = api.compare_closed_loop(list(_runs()), true, ctrl)['fit_pct']
    assert better['x'] > nominal['x'] + 1 and better['theta'] > nominal['theta'] + 1


def test_diagnose_prints_the_drive_timing_it_read(capsys):
    from pend_id.diagnosis.cli import _print_timing
    _print_timing({'run1': {'delay': 0.0, 'tau': 0.0, 'ratio': 1.0}})
    assert 'acts at once' in capsys.readouterr().out
    _print_timing({'run1': {'delay': 7.5e-3, 'tau': 0.0, 'ratio': 0.06},
                   'run2': {'delay': 0.0, 'tau': 8.0e-3, 'ratio': 0.2},
                   'run3': {'delay': 0.0, 'tau': 0.0, 'ratio': 1.0}})
    out = capsys.readouterr().out
    assert 'run1: 7.5 ms delay' in out and 'run2: 8.0 ms lag' in out and 'other 1 run(s): at once' in out


def test_diagnose_points_at_a_nominal_value_that_beats_the_best_effect(capsys):
    """Beside the headline, a nominal value that explains more than the best effect is named with
    the fit command that re-estimates it (and that command's option exists); nothing when none does."""
    from argparse import Namespace
    from pend_id.diagnosis.cli import _print_nominal_first
    args = Namespace(data='runs/', model='utfpr2022')
    nom = {'candidate': 'pole_inertia', 'param': 'plant.pole_inertia', 'unit': 'kg m^2', 'value': 2.4e-3,
           'nominal': 1.8e-3, 'heldout_gain': 0.93, 'alike': ['pole_mass', 'pole_com_distance'],
           'beats_best_effect': True}
    _print_nominal_first({'nominal_candidates': [dict(nom, beats_best_effect=False)]}, args)
    assert capsys.readouterr().out == ''
    _print_nominal_first({'nominal_candidates': [nom]}, args)
    out = capsys.readouterr().out
    assert 'a nominal value explains more than any effect: pole_inertia' in out and '93 %' in out
    cmd = out.split('re-estimate it first: ')[1].split(';')[0].split()
    assert cmd == ['pend-id', 'fit', 'runs/', '--model', 'utfpr2022', '--free', 'pole_inertia']
    with pytest.raises(SystemExit) as e:      # the option exists and refuses what is not a candidate
        main(['fit', 'runs/', '--model', 'utfpr2022', '--free', 'pole_colour'])
    assert e.value.code == 2 and "invalid choice: 'pole_colour'" in capsys.readouterr().err


def test_data_too_short_for_one_window_is_an_error_not_a_traceback(data_dir, tmp_path, capsys):
    """A run of 0.14 s cannot hold one 0.25 s prediction window: diagnose says so and exits 2 (it
    ended in a ValueError's traceback)."""
    short = tmp_path / 'short'
    short.mkdir()
    f = sorted(data_dir.glob('*.csv'))[0]
    short.joinpath('a.csv').write_text('\n'.join(f.read_text().splitlines()[:16]) + '\n')
    assert main(['diagnose', str(short), '--model', 'utfpr2022', '--angle-limit', '0']) == 2
    assert 'pend-id: error: runs are too short for 0.25 s windows (longest: ' in capsys.readouterr().err


def test_a_tilted_rail_is_fitted_as_one_law_and_its_two_look_alikes_read_as_it(tmp_path, capsys):
    """A 1 deg tilt (the kernel's rail_tilt; the engines' own tilted stands are bench/tilt_probe.py's):
    the ladder adds rail_tilt and sizes it; a fit with its two look-alikes by hand (a bias in the
    ratio a tilt makes with the offset) is named as that one cause, with its check, in the
    printout and the JSON."""
    import math
    tilt = math.radians(1.0)
    true = NOMINAL.with_effects(make_effect('rail_tilt', alpha=tilt))
    folder = write_csv_folder(tmp_path / 'tilted', synthetic.experiments(true, 2, 10.0, seed=31))
    js = tmp_path / 'l.json'
    assert main(['ladder', str(folder), '--model', 'utfpr2022', '--angle-limit', '0', '--include',
                 'cart_bias_force', 'pole_angle_offset', 'rail_tilt', '--json', str(js)]) == 0
    lad = json.loads(js.read_text())
    assert lad['added'] == ['rail_tilt'] and lad['readings'] == []
    assert lad['final_params']['rail_tilt.alpha'] == pytest.approx(tilt, rel=0.1)
    capsys.readouterr()
    js = tmp_path / 'f.json'
    assert main(['fit', str(folder), '--model', 'utfpr2022', '--angle-limit', '0', '--add', 'cart_bias_force',
                 '--add', 'pole_angle_offset', '--json', str(js)]) == 0
    (r,) = json.loads(js.read_text())['readings']
    assert r['cause'] == 'rail_tilt' and r['consistent'] and r['tilt_deg'] == pytest.approx(1.0, rel=0.1)
    out = capsys.readouterr().out
    assert 'reads as rail_tilt: ' in out and 'spirit level' in out and '--add rail_tilt' in out


def test_a_ladder_that_adds_a_tilts_bias_beside_a_known_offset_reports_the_tilt(tmp_path):
    """A model that already holds the angle offset (an encoder zero measured, say) and a ladder
    that adds the bias beside it: the final model holds a tilt's pair, and the report says so."""
    import math
    from pend_id.diagnosis import api, report
    tilt = math.radians(1.0)
    runs = list(synthetic.experiments(NOMINAL.with_effects(make_effect('rail_tilt', alpha=tilt)), 2, 10.0,
                                      seed=31))
    start = NOMINAL.with_effects(make_effect('pole_angle_offset', offset=tilt))
    lad = api.ladder(runs, start, include=['cart_bias_force'])
    assert lad['added'] == ['cart_bias_force']
    (r,) = lad['readings']
    assert r['consistent'] and r['tilt_deg'] == pytest.approx(1.0, rel=1e-6)
    path = report.html_report(str(tmp_path / 'r.html'), ladder=lad, runs=runs)
    assert '<b>Reads as rail_tilt:</b>' in open(path).read()
