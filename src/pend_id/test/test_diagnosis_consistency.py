"""Runs the command does not explain (pend_id.diagnosis.consistency), synthetic and real.

Synthetic runs: pend_id.diagnosis.synthetic's closed-loop experiment (LQR on the nominal model,
PRMLS excitation, noise, encoder quantisation), the plant's actuator gain 0.15 N/% (the nominal
model says 0.262). Bad runs are made from the plant's physics, not from the checker's: the
recorded command negated (wiring or sign convention), the recorded command moved in time against
the positions (two clocks), the motor disconnected (the controller's command recorded, no force:
the pole falls). Criteria fixed before the runs: every bad run flagged with its verdict, no good
run flagged, the actuator gain of the good runs within 20 % of the true one.
"""
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from pend_plant.model import load_model

from pend_id.data import cut_notes, load_runs, select
from pend_id.diagnosis import consistency, synthetic

NOMINAL = load_model('utfpr2022')
TRUE = NOMINAL.with_params({'actuator.gain': 0.15})
DATA = Path(__file__).resolve().parents[3] / 'data' / 'tcc_identification'


@lru_cache(maxsize=None)
def good_runs():
    return tuple(synthetic.experiment(TRUE, 8.0, nominal=NOMINAL, seed=70 + i, dt=1e-3, name=f'good{i}')
                 for i in range(4))


def flipped(run):
    return replace(run, name=run.name + '_flipped', u=-run.u)


def shifted(run, shift_s):
    """The recorded command ``shift_s`` late (> 0) or early (< 0) against the recorded motion."""
    s = int(round(abs(shift_s) / run.Ts))
    n = len(run.t) - s
    if shift_s > 0:      # u_rec[j] = u[j - s]: the command is written down s samples after it acted
        u, x, th = run.u[:n], run.x[s:], run.theta[s:]
    else:
        u, x, th = run.u[s:], run.x[:n], run.theta[:n]
    return replace(run, name=f'{run.name}_shift{shift_s:+.2f}', t=run.t[:n], u=u, x=x, theta=th,
                   setpoint=None)


@lru_cache(maxsize=None)
def disconnected():
    """The motor disconnected: the controller's commands recorded, no force on the cart."""
    dead = TRUE.with_params({'actuator.gain': 0.0})
    run = synthetic.experiment(dead, 3.0, nominal=NOMINAL, seed=90, dt=1e-3, name='disconnected')
    return select([run])[0]


def verdicts(report):
    return {r['name']: r['verdict'] for r in report['runs']}


def test_good_runs_are_consistent_and_give_the_actuator_gain():
    rep = consistency.check_runs(good_runs(), NOMINAL)
    assert consistency.inconsistent(rep) == []
    for r in rep['runs']:
        e = r['evidence']
        assert abs(e['best_lag_s']) <= 0.02
        assert e['rho_consensus_lag'] > 3 * e['sd']
        assert e['actuator_gain_N_per_pct'] == pytest.approx(0.15, rel=0.2)
    assert rep['consensus']['n_runs'] == 4


def test_sign_flipped_runs_are_found():
    g = good_runs()
    rep = consistency.check_runs([g[0], flipped(g[1]), g[2], g[3]])
    assert verdicts(rep) == {'good0': 'consistent', 'good1_flipped': 'sign_flipped', 'good2': 'consistent',
                             'good3': 'consistent'}
    bad = rep['runs'][1]
    assert bad['evidence']['rho_consensus_lag'] < 0 and 'against the recorded command' in bad['reasons'][0]


@pytest.mark.parametrize('shift_s', [0.1, -0.2, 0.3])
def test_runs_shifted_in_time_are_found(shift_s):
    g = good_runs()
    rep = consistency.check_runs([g[0], g[1], shifted(g[2], shift_s), g[3]])
    v = verdicts(rep)
    bad = f'good2_shift{shift_s:+.2f}'
    assert v.pop(bad) == 'shifted'
    assert set(v.values()) == {'consistent'}
    e = rep['runs'][2]['evidence']
    # the motion leads a command written down late: the best lag is minus the shift
    assert e['best_lag_s'] == pytest.approx(-shift_s, abs=0.02)


def test_disconnected_motor_is_found():
    g = good_runs()
    rep = consistency.check_runs(list(g[:3]) + [disconnected()])
    assert verdicts(rep) == {'good0': 'consistent', 'good1': 'consistent', 'good2': 'consistent',
                             'disconnected': 'not_driven'}


def test_two_runs_are_decided_by_physics_not_by_each_other():
    g = good_runs()
    for bad, verdict in ((flipped(g[1]), 'sign_flipped'), (shifted(g[1], 0.2), 'shifted')):
        rep = consistency.check_runs([g[0], bad])
        assert [r['verdict'] for r in rep['runs']] == ['consistent', verdict]
        assert consistency.inconsistent(rep) == [bad.name]


def test_all_bad_kinds_mixed_into_good_ones():
    g = good_runs()
    runs = [g[0], flipped(g[1]), g[2], shifted(g[3], -0.15), disconnected()] + [
        replace(r, name=r.name + 'b') for r in g]
    rep = consistency.check_runs(runs)
    assert consistency.inconsistent(rep) == ['good1_flipped', 'good3_shift-0.15', 'disconnected']
    kept = consistency.consistent_runs(runs, rep)
    assert [r.name for r in kept] == ['good0', 'good2', 'good0b', 'good1b', 'good2b', 'good3b']


def test_runs_too_short_to_check_are_undetermined():
    """Open-loop falls as the thesis' runs 1-6 (PRMLS from near upright, cut at 33.6 deg:
    0.2-0.5 s): too few command switches for any correlation to be significant. They must not be
    called consistent, nor accused of a fault: undetermined, the flipped one included."""
    from pend_plant.effects import make_effect
    from pend_plant.simulate import forced_response
    from pend_id.data import Run
    from pend_id.identification.excitation import prmls
    plant = TRUE.with_effects(make_effect('encoder_quantization'))
    runs = []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        u = prmls(1.5, 0.01, 8, 0.11, 45.0, seed=seed)
        r = forced_response(plant, u, [0.43, 0.0, rng.normal(0, 0.02), 0.0], dt=1e-3,
                            noise=synthetic.NOISE, rng=rng)
        runs += select([Run(f'fall{seed}', r.t[:-1], u, r.x[:-1], r.theta[:-1], None, 0.01, 'sim')])
    runs[2] = flipped(runs[2])
    rep = consistency.check_runs(runs, NOMINAL)
    assert max(len(r.t) for r in runs) < 60
    assert set(verdicts(rep).values()) == {'undetermined'}
    assert consistency.inconsistent(rep, undetermined=False) == []
    assert len(consistency.consistent_runs(runs, rep, undetermined=True)) == 4


def test_too_few_runs_and_the_report_is_json():
    import json
    with pytest.raises(ValueError, match='at least 2 runs'):
        consistency.check_runs(good_runs()[:1])
    g = good_runs()
    still = replace(g[1], name='still', u=np.zeros_like(g[1].u))
    rep = consistency.check_runs([g[0], still], 'utfpr2022')
    json.dumps(rep)
    assert verdicts(rep) == {'good0': 'consistent', 'still': 'undetermined'}
    assert 'constant' in rep['runs'][1]['reasons'][0]
    assert rep['model']['gain'] > 0 and set(rep['criteria']) >= {'z', 'lag_tol_s', 'gain_factor'}


def mirrored(run):
    """The cart's position measured from the rail's other end (x -> L - x, +x reversed)."""
    L = NOMINAL.plant.rail_length
    return replace(run, x=L - run.x, setpoint=None if run.setpoint is None else L - run.setpoint)


@pytest.mark.parametrize('variant, verdict', [
    ('as_recorded', 'ok'),
    ('command_negated', 'command_sign'),
    ('angle_negated', 'angle_sign'),
    ('x_mirrored', 'position_sign'),
    ('mirror_image', 'ok'),           # all three signs flipped: the same plant seen in a mirror
])
def test_a_data_set_whose_signs_differ_from_the_models_is_named(variant, verdict):
    """Every run of a data set recorded with another sign convention agrees with every other, so
    the per-run check alone called the negated-command set consistent (at a spurious lag of
    -220 ms). Criteria, written before the run: each variant of the four good runs gets its
    verdict; where the command's sign is off every run is flagged sign_flipped, where only the
    angle's is none is; with a model the pole coupling's expected sign and size are reported."""
    change = {'as_recorded': lambda r: r,
              'command_negated': lambda r: replace(r, u=-r.u),
              'angle_negated': lambda r: replace(r, theta=-r.theta),
              'x_mirrored': mirrored,
              'mirror_image': lambda r: replace(mirrored(r), u=-r.u, theta=-r.theta)}[variant]
    runs = [change(r) for r in good_runs()]
    rep = consistency.check_runs(runs, 'utfpr2022')
    conv = rep['conventions']
    assert conv['verdict'] == verdict, conv['reason']
    flagged = consistency.inconsistent(rep)
    if verdict in ('command_sign', 'position_sign'):
        assert set(verdicts(rep).values()) == {'sign_flipped'}
        assert 'the whole data set' in rep['runs'][0]['reasons'][0]
    else:
        assert flagged == []
    assert conv['pole_coef_model'] == pytest.approx(-3.27, abs=0.01)
    assert np.sign(conv['pole_coef']) == (1 if verdict in ('angle_sign', 'position_sign') else -1)


UNIT_SLIPS = {
    # a column holding another unit than its name says, as the loader would have read it (SI);
    # an angle read 30-57 times too large leaves the angle cut first (test below)
    'theta_rad_read_as_degrees': (lambda r: replace(r, theta=np.radians(r.theta)),
                                  'the angle holds radians in a column read as degrees'),
    'x_in_mm': (lambda r: replace(r, x=1000 * r.x, setpoint=None), 'millimetres in a column read as metres'),
    'x_in_rail_pct': (lambda r: replace(r, x=r.x * 100 / 0.866, setpoint=None), '% of the rail'),
    't_in_ms': (lambda r: replace(r, t=1000 * r.t, Ts=1000 * r.Ts),
                'the time holds milliseconds in a column read as seconds'),
}
T_IN_MS = pytest.mark.xfail(strict=True, reason=(
    'criterion written before the first run, which missed it: on a 10 s grid the smoothing window '
    '(0.09 s, at least 5 samples) is 5 samples, and the gravity term comes out insignificant in '
    'every run (1.6e-5 +- 1.2e-5 1/s^2): no verdict. What the user meets instead: every command '
    'refuses a sample time longer than the pole\'s fall time, naming this slip (the next test)'))


@pytest.mark.parametrize('variant', [pytest.param(v, marks=T_IN_MS) if v == 't_in_ms' else v for v in UNIT_SLIPS])
def test_a_data_set_whose_units_differ_from_its_columns_is_named(variant):
    """A column holding another unit than its name says passes every sign check and is then fitted
    into nonsense (x in millimetres read as metres: the held-out x fit -736 %). Criteria, written
    before the run: each slip gets the verdict ``units`` and the reason names that slip; the
    runs as recorded get ``ok`` with no unit note."""
    change, slip = UNIT_SLIPS[variant]
    conv = consistency.check_runs(select([change(r) for r in good_runs()]), 'utfpr2022')['conventions']
    assert conv['verdict'] == 'units', conv['reason']
    assert slip in conv['reason']
    plain = consistency.check_runs(list(good_runs()), 'utfpr2022')['conventions']
    assert plain['verdict'] == 'ok' and plain['units']['notes'] == []
    assert 1 / 3 < plain['units']['coupling_ratio'] < 3 and 1 / 10 < plain['units']['gravity_ratio'] < 10


@pytest.mark.parametrize('scale', [180 / np.pi, pytest.param(100 / np.pi, marks=pytest.mark.xfail(strict=True, reason=(
    'criterion written before the first run, which missed it: of four synthetic runs in the thesis\' % '
    'read as radians the cut drops two (notes at 411 and 286 deg; "more than a turn" only over 360 deg) '
    'and keeps two as short pieces; what names the slip is the units check on the runs kept (test below)')))])
def test_an_angle_read_in_a_unit_too_small_is_named_by_the_angle_cut(scale):
    """Degrees (or the thesis' %) in a column read as radians: a balancing run reads tens of
    radians, which the angle cut of every command drops; its note says why (criterion written
    before the run: every run dropped, each note asks for the angle's unit)."""
    runs = [replace(r, theta=scale * r.theta) for r in good_runs()]
    kept = select(runs)
    notes = cut_notes(runs, kept)
    assert len(notes) + len(kept) == len(runs) and len(notes) >= 3
    assert all('more than a turn, is the angle in the unit its column says?' in n for n in notes)


DEGREES = 'the angle holds degrees in a column read as radians'
PCT = 'the angle holds % of 180 degrees in a column read as radians'


@pytest.mark.parametrize('scale, slip, cut', [
    (180 / np.pi, DEGREES, False), (100 / np.pi, PCT, False), (100 / np.pi, PCT, True),
    pytest.param(180 / np.pi, DEGREES, True, marks=pytest.mark.xfail(strict=True, reason=(
        'criterion written before the first run, which missed it: the cut leaves one run of 11 '
        'samples (0.11 s), too short to show the coupling or the gravity term significantly: the '
        'conventions are undetermined; the cut\'s notes give the dropped runs\' largest angles '
        '(286-411 deg)')))])
def test_an_angle_read_in_a_unit_too_small_is_named(scale, slip, cut):
    """The same slips, judged by the units check: on the runs as given, and on what the angle cut of
    every command leaves of them (criterion written before the run: verdict ``units``, the slip
    named; with the cut, each dropped run's note gives its largest angle)."""
    runs = [replace(r, theta=scale * r.theta) for r in good_runs()]
    kept = select(runs) if cut else runs
    conv = consistency.check_conventions(kept, 'utfpr2022')      # the cut may leave one run
    assert conv['verdict'] == 'units', conv['reason']
    assert slip in conv['reason']
    if cut:
        assert all('its largest |theta|' in n for n in cut_notes(runs, kept))


def test_a_sample_time_longer_than_the_poles_fall_is_refused_naming_the_slip():
    from pend_id.data import DataError
    from pend_id.diagnosis import api
    runs = [replace(r, t=1000 * r.t, Ts=1000 * r.Ts) for r in good_runs()]
    with pytest.raises(DataError, match=r'the sample time 10 s is longer than the 0.18 s the pole of '
                                        r'utfpr2022 takes to fall.*milliseconds in a column read as seconds'):
        api.compare(runs, 'utfpr2022')


@pytest.mark.parametrize('variant, fix', [('from_hanging', 'use theta - 180 deg'),
                                          ('from_hanging_reversed', 'use 180 deg - theta')])
def test_an_angle_counted_from_the_hanging_position_is_named(variant, fix):
    """Many simulators count the pole's angle from the hanging position. Before this check the
    gravity term's sign was read as a time unit ("the time is not in the unit its column says")
    and theta + pi as angle_sign ("flip theta": wrong advice). Criterion, written before the run:
    both variants ``angle_origin`` with their fix; the free swings of the hanging pole stay ``ok``
    (bench/conventions_scan.py)."""
    change = {'from_hanging': lambda th: th + np.pi, 'from_hanging_reversed': lambda th: np.pi - th}[variant]
    runs = select([replace(r, theta=change(r.theta), setpoint=None) for r in good_runs()])
    conv = consistency.check_conventions(runs, 'utfpr2022')
    assert conv['verdict'] == 'angle_origin', conv['reason']
    assert fix in conv['reason'] and 'measured from the hanging position' in conv['reason']


@pytest.mark.parametrize('shift, fix', [(-0.433, "x is measured from the rail's centre; add 0.433 m"),
                                        (1.0, "another origin than the rail's left end")])
def test_a_cart_counted_from_another_origin_is_named(shift, fix):
    """x from the rail's centre (many simulators) put the cart beyond the model's end stops, and
    the hybrid engine's recording compared at a held-out fit of 43 % for x and 20 % for theta
    (99.9 and 92.7 % as recorded), with nothing said. Criterion, written before the run: verdict
    ``position_origin`` and the fix; the runs as recorded ``ok``."""
    runs = [replace(r, x=r.x + shift, setpoint=None) for r in good_runs()]
    conv = consistency.check_conventions(runs, 'utfpr2022')
    assert conv['verdict'] == 'position_origin', conv['reason']
    assert fix in conv['reason']
    assert consistency.check_conventions(list(good_runs()), 'utfpr2022')['verdict'] == 'ok'


def test_a_sign_and_a_unit_off_together_name_both():
    runs = [replace(r, theta=-r.theta, x=1000 * r.x, setpoint=None) for r in good_runs()]
    conv = consistency.check_runs(runs, 'utfpr2022')['conventions']
    assert conv['verdict'] == 'angle_sign'
    assert '; and the pole answers' in conv['reason'] and 'millimetres' in conv['reason']


def test_units_check_without_a_model_says_nothing():
    assert consistency.units_check(0.01, 1e-6, None) == {'coupling_ratio': None, 'gravity_ratio': None, 'notes': []}


def test_one_negated_run_among_good_ones_leaves_the_conventions_ok():
    g = good_runs()
    rep = consistency.check_runs([g[0], flipped(g[1]), g[2], g[3]], 'utfpr2022')
    assert rep['conventions']['verdict'] == 'ok'
    assert consistency.inconsistent(rep) == ['good1_flipped']


# ------------------------------------------------------------------------------------ real runs

REAL_VERDICTS = {
    # what the method finds on the thesis' 28 runs (cut at 18.64 % of 180 deg), pinned
    'exp02_Planilha2': 'undetermined', 'exp03_Planilha3': 'undetermined', 'exp04_Planilha4': 'not_driven',
    'exp05_Planilha5': 'not_driven', 'exp06_Planilha6': 'undetermined', 'exp14_Planilha14': 'not_driven',
    'exp16_Planilha16': 'gain_off', 'exp17_Planilha17': 'not_driven', 'exp18_Planilha18': 'sign_flipped',
}


@pytest.fixture(scope='module')
def real_report():
    return consistency.check_runs(select(load_runs(DATA)), 'utfpr2022')


def test_real_runs_the_command_does_not_explain(real_report):
    assert real_report['conventions']['verdict'] == 'ok'
    assert real_report['conventions']['units']['notes'] == []      # the thesis' units are its columns'
    v = verdicts(real_report)
    assert {k: x for k, x in v.items() if x != 'consistent'} == REAL_VERDICTS
    assert len(consistency.inconsistent(real_report, undetermined=False)) == 6
    c = real_report['consensus']
    assert c['lag_s'] == 0.0 and c['gain'] == pytest.approx(0.169, rel=0.05)
    good = [r['evidence'] for r in real_report['runs'] if r['verdict'] == 'consistent']
    assert len(good) == 19
    # the plain correlation at lag 0 the issue quotes (~+0.8) holds in every consistent run
    assert min(e['r_lag0'] for e in good) > 0.75
    gains = [e['actuator_gain_N_per_pct'] for e in good]
    # with the nominal masses; the regression also fits viscous resistance (xdot term)
    assert np.median(gains) == pytest.approx(0.113, abs=0.01)


def test_real_runs_reasons_name_the_evidence(real_report):
    by = {r['name']: r for r in real_report['runs']}
    assert 'too little data' in by['exp02_Planilha2']['reasons'][0]
    assert 'no significant part' in by['exp14_Planilha14']['reasons'][0]
    assert 'against the recorded command' in by['exp18_Planilha18']['reasons'][0]
    assert 'gain is' in by['exp16_Planilha16']['reasons'][0]
    for r in real_report['runs']:
        assert r['reasons'] and all(isinstance(t, str) for t in r['reasons'])


def test_cli_prints_the_table_and_writes_json(tmp_path, capsys):
    import json
    import shutil
    for name in ('exp07_Planilha7', 'exp13_Planilha13', 'exp18_Planilha18'):
        shutil.copy(DATA / f'{name}.csv', tmp_path)
    consistency.main([str(tmp_path), '--json', str(tmp_path / 'c.json')])
    out = capsys.readouterr().out
    assert 'consensus: lag' in out and '2 consistent, 1 not: exp18_Planilha18' in out
    saved = json.loads((tmp_path / 'c.json').read_text())
    assert consistency.inconsistent(saved) == ['exp18_Planilha18']


def test_real_runs_read_a_shorter_effective_pole_not_a_scaled_angle(real_report):
    """The thesis' runs: the pole's coupling and its gravity term both read about 1.47 times the
    model's (an angle read too large would move the coupling alone): pinned, 10 %."""
    u = real_report['conventions']['units']
    assert u['coupling_ratio'] == pytest.approx(1.45, rel=0.1)
    assert u['gravity_ratio'] == pytest.approx(1.49, rel=0.1)
