"""The arm's diagnosis (issue 10) on recordings from a generator that shares no code with the
estimator (``labsim/arm.py``): hidden pivot dry friction, air drag, input delay, or none.

Criterion (docs/helicopter.md, "Pass criterion of the arm campaign", written before any run): where
the hidden effect is visible (its true law removes more than the 20 % margin of the held-out error)
it is named first, sized within 25 %, and the held-out fit rises; where it is not, no other effect
is named; from the nominal model nothing is worth adding.

The quick cases (in the suite) rank the hidden effect against its closest look-alikes only; the
cases with every candidate of the catalog are marked ``campaign`` (``make test-campaign``; the
whole campaign: ``bench/arm_diagnosis_campaign.py``).
"""
import ast
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from labsim import arm as generator
from pend_id.cli import main
from pend_id.data import load_runs
from pend_id.diagnosis import arm as armdiag
from pend_plant import arm as plant_arm

ROOT = Path(__file__).resolve().parents[1]
LOOK_ALIKES = {
    'none': ['pole_viscous', 'pole_coulomb', 'input_delay'],
    'pole_coulomb': ['pole_coulomb', 'pole_stribeck', 'pole_viscous'],
    'pole_air_drag': ['pole_air_drag', 'pole_viscous', 'pole_coulomb'],
    'input_delay': ['input_delay', 'actuator_lag', 'pole_viscous'],
}
DELAY_LAG_TIE = pytest.mark.xfail(strict=True, reason=(
    'measured: a 59 ms delay (0.6 Ts): actuator_lag removes 96.7 % of the held-out error, input_delay '
    '96.6 %; at Ts = 0.1 s the data cannot tell them apart (reported as alike, docs/helicopter.md)'))
QUICK = [pytest.param(e, 101, marks=DELAY_LAG_TIE) if e == 'input_delay' else (e, 101) for e in LOOK_ALIKES]
FULL = [pytest.param(e, s, marks=[pytest.mark.campaign] + ([DELAY_LAG_TIE] if (e, s) == ('input_delay', 101) else []))
        for e in LOOK_ALIKES for s in (101, 102, 103)]


def _check(effect, truth, d):
    if effect == 'none':
        assert not d['needed'], f'false alarm: {d["best"]}'
        return
    by = {c['effect']: c for c in d['candidates']}
    true = by[effect]
    if true['cv_gain'] <= armdiag.HELDOUT_MARGIN:      # invisible at this size: nothing else named
        assert not d['needed'] or d['best'] == effect, f'wrong finding {d["best"]} (truth invisible)'
        return
    assert d['best'] == effect, [(c['effect'], round(c['cv_gain'], 3)) for c in d['candidates']]
    (name, value), = truth['params'].items()
    assert true['params'][name] == pytest.approx(value, rel=0.25)
    assert true['heldout_fit_pct'] > d['baseline']['heldout_fit_pct']


@pytest.mark.parametrize('effect,seed', QUICK)
def test_the_hidden_effect_is_named_first_among_its_look_alikes(tmp_path, effect, seed):
    truth = generator.generate(tmp_path, effect, seed)
    d = armdiag.diagnose(load_runs(tmp_path), 'cefetmg2024', include=LOOK_ALIKES[effect])
    _check(effect, truth, d)


def test_a_delay_and_a_lag_the_data_cannot_tell_apart_are_reported_alike(tmp_path):
    # the realisation of the xfail above: whichever comes first, the other is named beside it with
    # the experiment that separates them
    truth = generator.generate(tmp_path, 'input_delay', 101)
    d = armdiag.diagnose(load_runs(tmp_path), 'cefetmg2024', include=['input_delay', 'actuator_lag'])
    assert d['needed'] and {d['best']} | set(d['alike_best']) == {'input_delay', 'actuator_lag'}
    assert 'logged at 10 ms or faster' in d['candidates'][0]['tell_apart']
    delay = {c['effect']: c for c in d['candidates']}['input_delay']['params']['input_delay.delay']
    assert delay == pytest.approx(truth['params']['input_delay.delay'], rel=0.25)


@pytest.mark.parametrize('effect,seed', FULL)
def test_the_hidden_effect_is_named_first_among_every_candidate(tmp_path, effect, seed):
    truth = generator.generate(tmp_path, effect, seed)
    _check(effect, truth, armdiag.diagnose(load_runs(tmp_path), 'cefetmg2024'))


def test_the_generator_shares_no_code_with_the_estimator():
    tree = ast.parse((ROOT / 'labsim' / 'arm.py').read_text())
    mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module or '' for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not {m for m in mods if m.split('.')[0] in ('pend_plant', 'pend_id', 'pend_control', 'labsim')}
    assert not any(isinstance(n, ast.ImportFrom) and n.level for n in ast.walk(tree))


def test_the_generator_and_the_model_agree_on_the_documents_trim():
    # two implementations of seed 002's equations: the 45 deg trim is the document's 6.53 V in both
    _, v = generator.Arm(generator.NOMINAL).rest(math.pi / 4)
    assert v == pytest.approx(plant_arm.trim('cefetmg2024').voltage, rel=1e-9)
    assert v == pytest.approx(6.53, abs=0.005)


def test_the_motor_starts_at_its_steady_state_for_the_first_voltage():
    m = armdiag.arm_model('cefetmg2024')
    op = plant_arm.trim(m)
    w, cur = armdiag.motor_steady_state(m, op.voltage)
    assert (w, cur) == pytest.approx((op.omega, op.current), rel=1e-9)


def test_the_nominal_model_reproduces_its_own_simulation(tmp_path):
    # the output-error machinery against the arm's simulator: zero error from the model's own data
    # when the run starts at rest at the trim (then the initial-state guess is exact)
    m = armdiag.arm_model('cefetmg2024').without('adc_quantization')
    op = plant_arm.trim(m)
    u = op.voltage + 0.4 * np.sign(np.sin(np.arange(120) * 0.9)) * (np.arange(120) >= 10)
    resp = plant_arm.forced_response(m, u, x0=op.state, dt=armdiag.STEP_S)
    run = load_runs(_csv(tmp_path / 'own.csv', resp.t[:-1], u, resp.theta[:-1]))[0]
    sim = armdiag.simulate(m, run)
    assert np.max(np.abs(sim - resp.theta[:-1])) < math.radians(1e-3)


def _csv(path, t, u, theta):
    rows = ['t_ms,voltage_v,theta_deg'] + [f'{1e3 * a:.3f},{b:.9f},{math.degrees(c):.9f}' for a, b, c in zip(t, u, theta)]
    path.write_text('\n'.join(rows) + '\n')
    return path


@pytest.fixture(scope='module')
def delay_data(tmp_path_factory):
    folder = tmp_path_factory.mktemp('arm_delay')     # 3 runs of 12 s: the commands, not the method
    return folder, generator.generate(folder, 'input_delay', 7, runs=3, duration=12.0)


def test_runs_simulated_side_by_side_are_the_runs_simulated_alone(delay_data):
    folder, _ = delay_data
    runs = load_runs(folder)
    m = armdiag.arm_model('cefetmg2024').with_effects(plant_arm.make_arm_effect('pole_coulomb'))
    together = armdiag.simulate_runs(m, runs)
    assert len(together) == len(runs) == 3
    for r, sim in zip(runs, together):
        assert np.array_equal(sim, armdiag.simulate(m, r))


def test_compare_diagnose_fit_ladder_on_the_command_line(delay_data, tmp_path, capsys):
    folder, truth = delay_data
    delay = truth['params']['input_delay.delay']
    assert main(['compare', str(folder), '--model', 'cefetmg2024', '--json', str(tmp_path / 'c.json'),
                 '--plot', str(tmp_path / 'plots')]) == 0
    c = json.loads((tmp_path / 'c.json').read_text())
    assert c['plant'] == 'arm' and len(c['runs']) == 3 and c['fit_pct'] < 95
    assert (tmp_path / 'plots' / 'compare_simulation.png').stat().st_size > 10000
    assert 'simulation from the recorded voltages' in capsys.readouterr().out

    assert main(['diagnose', str(folder), '--model', 'cefetmg2024', '--include', 'input_delay', 'actuator_lag',
                 '--json', str(tmp_path / 'd.json')]) == 0
    d = json.loads((tmp_path / 'd.json').read_text())
    assert d['best'] == 'input_delay'
    assert 'missing effect found: input_delay' in capsys.readouterr().out

    out = tmp_path / 'fitted.yaml'
    assert main(['fit', str(folder), '--model', 'cefetmg2024', '--add', 'input_delay', '--out', str(out)]) == 0
    fitted = yaml.safe_load(out.read_text())
    assert fitted['kind'] == 'arm' and fitted['name'] == 'cefetmg2024+input_delay'
    est = {e['id']: e for e in fitted['effects']}['input_delay']['delay']
    assert est == pytest.approx(delay, rel=0.1)
    assert fitted['fit']['heldout_fit_pct_after'] > fitted['fit']['heldout_fit_pct_before']

    report = tmp_path / 'ladder.html'
    assert main(['ladder', str(folder), '--model', 'cefetmg2024', '--include', 'input_delay', 'pole_viscous',
                 '--report', str(report), '--json', str(tmp_path / 'l.json')]) == 0
    lad = json.loads((tmp_path / 'l.json').read_text())
    assert lad['added'] == ['input_delay']
    fits = [s['heldout_fit_pct'] for s in lad['steps']]
    assert fits[1] > fits[0]
    text = report.read_text()
    assert 'input_delay' in text and 'data:image/png;base64' in text


def test_cart_pole_options_and_runs_are_refused_with_the_reason(delay_data, capsys):
    folder, _ = delay_data
    assert main(['diagnose', str(folder), '--model', 'cefetmg2024', '--horizon-s', '0.5']) == 2
    assert '--horizon-s: cart-pole options' in capsys.readouterr().err
    assert main(['fit', str(folder), '--model', 'cefetmg2024', '--free', 'pole_inertia']) == 2
    assert '--free: cart-pole options' in capsys.readouterr().err
    # effect specs through pend_plant's one parser, with the arm's own catalog
    assert main(['fit', str(folder), '--model', 'cefetmg2024', '--add', 'cart_coulomb']) == 2
    assert "'cart_coulomb' does not apply to the arm" in capsys.readouterr().err
    assert main(['fit', str(folder), '--model', 'cefetmg2024', '--add', 'pole_coulomb:b_c=lots']) == 2
    assert "b_c = 'lots' is not a number" in capsys.readouterr().err
    cart = ROOT / 'data' / 'tcc_identification'
    assert main(['compare', str(cart), '--model', 'cefetmg2024']) == 2
    assert 'not a helicopter-arm run' in capsys.readouterr().err
