"""Data with a hidden effect: diagnose ranks it first, fit recovers it, the held-out fit rises.

For every dynamic effect of the catalog (and belt backlash), "measured" data is generated from the
nominal utfpr2022 model plus that effect (pend_id.diagnosis.synthetic: closed loop, LQR designed on
the nominal model, PRMLS excitation, set-point steps, position noise, encoder quantisation, 0.25 ms
RK4; the estimator uses 2.5 ms steps and restarts from estimated states). diagnose starts from the
nominal model (actuator gain free). To keep the suite short each diagnosis ranks the hidden effect
against its declared aliases and the strongest generic competitors (cart and pole damping, cart dry
friction); bench/diagnose.py ranks the whole catalog.

Pass criteria (stated tolerances):
* the hidden effect is ranked first; or second behind an effect flagged as looking alike to it
  (a declared alias such as viscous friction and back-EMF, which are the same law to the data, or
  an effect on the same body removing the same share of the held-out error);
* ``needed`` is True; the held-out H-step error falls by more than HELDOUT_MIN;
* the estimated parameters are within REL_TOL of the truth (ABS_TOL for the delay), and the
  actuator gain within GAIN_TOL.
"""
from functools import lru_cache

import pytest

from pend_plant.effects import CATALOG, make_effect
from pend_plant.model import load_model

from pend_id.diagnosis import api, synthetic

NOMINAL = load_model('utfpr2022')
GAIN = NOMINAL.actuator.gain
HELDOUT_MIN = 0.2
GAIN_TOL = 0.06
# effect: (true parameters, relative tolerance per parameter)
HIDDEN = {
    'cart_viscous': ({'b_v': 3.0}, {'b_v': 0.1}),
    'motor_back_emf': ({'k_e': 3.0}, {'k_e': 0.1}),
    'cart_coulomb': ({'b_c': 0.8}, {'b_c': 0.15}),
    'cart_stribeck': ({'b_s': 0.8, 'eta_s': 0.08}, {'b_s': 0.4, 'eta_s': 0.6}),
    'pole_viscous': ({'b_v': 3e-3}, {'b_v': 0.2}),
    'pole_coulomb': ({'b_c': 3e-3}, {'b_c': 0.6}),
    'pole_stribeck': ({'b_s': 5e-3, 'eta_s': 0.5}, {'b_s': 0.5, 'eta_s': 0.8}),
    'pole_air_drag': ({'c_d': 2e-3}, {'c_d': 0.3}),
    'cart_bias_force': ({'f_b': 0.5}, {'f_b': 0.1}),
    'pwm_deadband': ({'width': 4.0}, {'width': 0.15}),
    'actuator_lag': ({'tau': 0.03}, {'tau': 0.2}),
    'input_delay': ({'delay': 0.02}, {'delay': 0.15}),
    'belt_backlash': ({'gap': 2e-3}, {'gap': 0.25}),
    'pole_angle_offset': ({'offset': -0.02}, {'offset': 0.1}),
    'actuator_asymmetry': ({'asym': 0.2}, {'asym': 0.15}),
    'cart_spring': ({'k': 3.0, 'x0': 0.35}, {'k': 0.15, 'x0': 0.15}),
    'rail_tilt': ({'alpha': 0.03}, {'alpha': 0.1}),
}
COMPETITORS = ('cart_viscous', 'pole_viscous', 'cart_coulomb')


@lru_cache(maxsize=None)
def hidden_runs(effect_id):
    params = HIDDEN[effect_id][0]
    true = NOMINAL.with_effects(make_effect(effect_id, **params))
    return tuple(synthetic.experiments(true, 2, 12.0, seed=10))


def _include(effect_id):
    inc = [effect_id] + [a for a in CATALOG[effect_id].aliases]
    inc += [c for c in COMPETITORS if c not in inc]
    return inc


def test_every_dynamic_effect_of_the_catalog_is_tested():
    dynamic = {e for e, cls in CATALOG.items() if cls.kind != 'output'}
    assert dynamic | {'belt_backlash', 'pole_angle_offset'} == set(HIDDEN)


KNOWN_FAILING = {}
"""Cases that fail with the smoothed-origin estimator (criteria unchanged; docs/diagnosis.md lists
them). Strict: a case that starts passing must be moved out of this list."""


@pytest.mark.parametrize('effect_id', [pytest.param(e, marks=pytest.mark.xfail(strict=True, reason=KNOWN_FAILING[e]))
                                       if e in KNOWN_FAILING else e for e in sorted(HIDDEN)])
def test_hidden_effect_is_found_and_recovered(effect_id):
    truth, tol = HIDDEN[effect_id]
    d = api.diagnose(list(hidden_runs(effect_id)), NOMINAL, include=_include(effect_id))
    cands = {c['effect']: c for c in d['candidates']}
    first = d['candidates'][0]
    summary = [(c['effect'], round(c['delta_bic']), round(c['heldout_gain'] or 0, 3), c['params'],
                [a['effect'] for a in c['alike']]) for c in d['candidates']]
    assert d['needed'], summary
    if first['effect'] != effect_id:
        # allowed only when the data cannot tell them apart, and then it must say so
        assert effect_id in [a['effect'] for a in first['alike']], summary
        assert d['candidates'][1]['effect'] == effect_id, summary
    mine = cands[effect_id]
    assert mine['heldout_gain'] > HELDOUT_MIN, summary
    for p, v in truth.items():
        assert mine['params'][f'{effect_id}.{p}'] == pytest.approx(v, rel=tol[p]), summary
    first = mine
    assert first['free_params']['actuator.gain'] == pytest.approx(GAIN, rel=GAIN_TOL), summary


def test_fit_reports_before_and_after_on_held_out_data_and_writes_a_loadable_model(tmp_path):
    runs = list(hidden_runs('cart_coulomb'))
    out = tmp_path / 'improved.yaml'
    res = api.fit(runs, NOMINAL, ['cart_coulomb'], out=str(out))
    assert res['after']['heldout'] and res['before']['heldout']
    assert res['after']['fit_pct']['theta'] > res['before']['fit_pct']['theta'] + 10
    assert res['after']['fit_pct']['x'] > res['before']['fit_pct']['x']
    m = load_model(str(out))
    assert m.has('cart_coulomb')
    assert m.get('cart_coulomb.b_c') == pytest.approx(0.8, rel=0.15)
    assert m.get('actuator.gain') == pytest.approx(GAIN, rel=GAIN_TOL)
    assert 'cart_coulomb.b_c' in m.free


def test_ladder_finds_two_hidden_effects():
    true = NOMINAL.with_effects(make_effect('cart_coulomb', b_c=0.8), make_effect('pole_viscous', b_v=3e-3))
    runs = synthetic.experiments(true, 2, 12.0, seed=20)
    lad = api.ladder(runs, NOMINAL, include=['cart_coulomb', 'pole_viscous', 'cart_viscous', 'actuator_lag'],
                     max_steps=3)
    assert set(lad['added'][:2]) == {'cart_coulomb', 'pole_viscous'}, lad['added']
    fits = [s['fit_pct']['theta'] for s in lad['steps']]
    assert fits[1] > fits[0] and fits[2] > fits[1]
    assert lad['final_params']['cart_coulomb.b_c'] == pytest.approx(0.8, rel=0.15)
