"""Multiple-shooting prediction and estimation: windows, backlash, convergence, nuisance states.

"Measured" data: pend_id.diagnosis.synthetic (0.25 ms RK4, noise and encoder quantisation, LQR
designed on the nominal model plus a PRMLS excitation); the estimator integrates with 2.5 ms steps.
"""
import math
from functools import lru_cache

import numpy as np
import pytest

from pend_plant.effects import make_effect
from pend_plant.model import load_model

from pend_id.diagnosis import api, synthetic
from pend_id.diagnosis.estimate import Problem, solve
from pend_id.diagnosis.prediction import Predictor, backlash, make_windows
from pend_id.diagnosis.session import Session, split_runs

NOMINAL = load_model('utfpr2022')


@lru_cache(maxsize=None)
def nominal_runs():
    return tuple(synthetic.experiments(NOMINAL, 2, 15.0, seed=40))


def test_backlash_operator_matches_the_plant_sensor():
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(0, 1e-3, 300)) + 0.4
    eff = make_effect('belt_backlash', gap=2e-3)
    state = {'belt_backlash': x[0]}
    ref, _ = eff.measure(0.0, x, np.zeros_like(x), state)
    ours = backlash(x[None, :], 2e-3, np.array([x[0]]))[0]
    assert np.allclose(ours, ref)


def test_with_an_angle_offset_a_window_starts_in_the_encoders_frame():
    """A window's state is as read: with the encoder's zero 0.05 rad off, a reading of 0.05 rad at
    rest is the true upright, where the pole stays (no command); without the offset the same
    reading is a pole leaning 0.05 rad, which falls. The predicted angle is again as read."""
    runs = list(nominal_runs())[:1]
    W = make_windows(runs, 0.25)
    idx = np.array([0])
    s0 = np.array([[0.4, 0.0, 0.05, 0.0]])
    W.u[idx] = 0.0
    off = NOMINAL.with_effects(make_effect('pole_angle_offset', offset=0.05))
    y_off, X_off = Predictor(off).predict(W, s0, np.zeros((1, 0)), idx=idx)
    np.testing.assert_allclose(y_off[0, :, 1], 0.05, atol=1e-9)
    np.testing.assert_allclose(X_off[0, :, 2], 0.05, atol=1e-9)     # states in the same frame
    y, _ = Predictor(NOMINAL).predict(W, s0, np.zeros((1, 0)), idx=idx)
    assert y[0, -1, 1] > 0.1                                        # leaning: it falls
    # the offset as an estimated parameter (a column of values) acts as the model's own
    y_col, _ = Predictor(off, ('pole_angle_offset.offset',)).predict(W, s0, np.array([[0.05]]), idx=idx)
    np.testing.assert_allclose(y_col, y_off)


def test_the_angle_offsets_first_start_is_read_from_the_nearest_rest_and_kept_within_its_bounds():
    """A hanging pole (free swings, motor off) reads about pi: its offset's start is the reading
    from pi, not pi itself, which the catalog refuses (the free-swing campaign's diagnose raised);
    a mean reading beyond the catalog's bound starts at the bound."""
    from pend_id.data import Run
    from pend_id.diagnosis.candidates import data_scales, starts
    t = np.arange(500) * 0.01
    for mean, start in ((math.pi + 0.02, 0.02), (-math.pi - 0.03, -0.03), (0.6, 0.35)):
        theta = mean + 0.05 * np.sin(2 * np.pi * t)
        run = Run('r', t, np.zeros_like(t), np.full_like(t, 0.4), theta, np.full_like(t, 0.4), 0.01, 'test')
        s = data_scales(NOMINAL, [run])
        pts = starts('pole_angle_offset', s, 2.5e-3)
        assert pts[0]['offset'] == pytest.approx(start, abs=1e-6)
        for p in pts:
            make_effect('pole_angle_offset', **p)          # every start is one the catalog accepts


def test_a_window_of_a_moving_cart_starts_at_the_edge_of_the_play():
    """A cart moving toward +x drags the pulley from the play's +x edge: from a window origin read
    at the pulley, the reading follows at once (side +1), where a centred start (side 0) stalls it
    for half the gap; reversing, it stands still for the whole gap."""
    gap = 2e-3
    x = 0.4 + np.concatenate([np.linspace(0, 3e-3, 31), 3e-3 - np.linspace(0, 3e-3, 31)[1:]])[None, :]
    y0 = np.array([0.4])
    at_edge = backlash(x, gap, y0, side=np.array([1.0]))[0]
    centred = backlash(x, gap, y0)[0]
    np.testing.assert_allclose(at_edge[:31], x[0, :31], atol=1e-15)       # follows from the start
    assert np.all(centred[:10] == 0.4) and centred[30] == pytest.approx(x[0, 30] - gap / 2)
    assert np.all(at_edge[31:51] == at_edge[30])                           # the reversal: the whole gap
    assert at_edge[-1] == pytest.approx(x[0, -1] + gap)


def test_windows_cover_the_runs_and_prediction_masks_hide_the_fitted_part():
    runs = list(nominal_runs())
    W = make_windows(runs, 0.25)
    assert W.n == 25
    # full windows, plus a last partial one when it holds at least half a window
    assert len(W) == sum(len([s for s in range(0, len(r.t) - 1, 25) if len(r.t) - 1 - s >= 13]) for r in runs)
    assert (W.fit_mask == W.eval_mask).all()
    last = [i for i in range(len(W)) if i == len(W) - 1 or W.run[i + 1] != W.run[i]]
    assert all(W.fit_mask[i].all() for i in range(len(W)) if i not in last)   # only last ones partial
    P = make_windows(runs, 0.5, lookback_s=0.2)
    assert P.n == 70
    assert not (P.fit_mask & P.eval_mask).any()      # scored samples were never fitted
    assert P.fit_mask[:, :21].all() and P.eval_mask[:, 21:].all()


def test_an_origin_fitted_on_the_lookback_alone_is_the_one_fitted_on_whole_windows():
    """Session.prediction fits each origin on ``Windows.head(lookback)``: the model is causal and
    the samples after the lookback are out of that fit, so cut windows must give the whole ones'
    first samples and the same fitted origins, to the last bit (a model with stick-slip, a delay
    and a play, where any look past the cut would show)."""
    from pend_id.diagnosis.estimate import corrected_states, solve_states
    model = NOMINAL.with_effects(make_effect('pole_coulomb', b_c=2e-3), make_effect('input_delay', delay=0.02),
                                 make_effect('belt_backlash', gap=1e-3))
    W = make_windows(list(nominal_runs()), 0.5, lookback_s=0.2, stride_s=0.5, smoothed=True)
    H = W.head(W.lookback)
    assert H.n == W.lookback == 20 and W.head(W.n) is W
    pred = Predictor(model, (), dt=2.5e-3)
    full, _ = pred.predict(W, W.s0, np.zeros((1, 0)))
    cut, _ = pred.predict(H, H.s0, np.zeros((1, 0)))
    np.testing.assert_array_equal(cut, full[:, :H.n + 1])
    w = np.array([1e3, 1e2])
    for nuisance in (False, True):
        a, b = (Problem(pred, V, w, np.zeros(0), nuisance=nuisance) for V in (W, H))
        if nuisance:
            np.testing.assert_array_equal(solve_states(a, np.zeros(0), W.s0, max_iter=4)[0],
                                          solve_states(b, np.zeros(0), W.s0, max_iter=4)[0])
        else:
            np.testing.assert_array_equal(corrected_states(a, np.zeros(0), W.s0),
                                          corrected_states(b, np.zeros(0), W.s0))


def test_split_holds_out_every_third_run_or_the_last_30_percent():
    runs = list(nominal_runs())
    est, val = split_runs(runs)
    assert len(est) == 2 and len(val) == 2
    assert len(val[0].t) == pytest.approx(0.3 * len(runs[0].t), abs=2)
    est3, val3 = split_runs(runs + runs[:1])
    assert [r.name for r in val3] == [runs[0].name]


def test_estimator_recovers_the_actuator_gain_from_a_wrong_start():
    runs = list(nominal_runs())
    s = Session(runs)
    wrong = NOMINAL.with_params({'actuator.gain': 0.18})
    f = s.fit(wrong)
    assert f.converged, f.message
    assert f.params['actuator.gain'] == pytest.approx(0.262, rel=0.03)
    assert 0 < f.std['actuator.gain'] < 0.01


def test_non_convergence_is_reported():
    runs = list(nominal_runs())
    s = Session(runs)
    s.set_weights_from(NOMINAL)
    pred = Predictor(NOMINAL, ('actuator.gain',), dt=s.dt)
    prob = Problem(pred, s.W, s.weights, [0.1], None, [0.1], [0.01], [2.0])
    res = solve(prob, max_iter=1, rounds=1)
    assert not res.converged
    assert 'maximum number of iterations' in res.message


def test_correct_model_needs_nothing_but_measured_initial_states_invent_damping():
    """The trap: start every window from measured positions and differentiated velocities, and
    damping effects 'explain' the initial-state error; with smoothed origins corrected within
    their uncertainty (the method), the correct model needs nothing."""
    runs = list(nominal_runs())
    include = ['cart_viscous', 'pole_viscous', 'pole_air_drag', 'cart_coulomb']
    good = api.diagnose(runs, NOMINAL, include=include, nominal_values=False)
    assert good['needed'] is False, [(c['effect'], c['delta_bic'], c['heldout_gain']) for c in good['candidates']]
    naive = api.diagnose(runs, NOMINAL, include=include, states='measured', nominal_values=False)
    assert naive['needed'] is True
    assert naive['best'] in ('cart_viscous', 'pole_viscous', 'pole_air_drag')


def test_model_that_already_has_the_true_effect_needs_nothing():
    true = NOMINAL.with_effects(make_effect('cart_coulomb', b_c=0.8))
    runs = synthetic.experiments(true, 2, 15.0, seed=60)
    d = api.diagnose(runs, true.with_free('cart_coulomb.b_c'),
                     include=['cart_viscous', 'cart_stribeck', 'pole_viscous', 'pwm_deadband'])
    assert d['needed'] is False, [(c['effect'], c['delta_bic'], c['heldout_gain']) for c in d['candidates']]


def test_the_experiment_that_tells_two_candidates_apart_is_about_that_pair():
    from pend_id.diagnosis.candidates import _tell_apart
    from pend_plant.effects import CATALOG
    assert 'sine sweep' in _tell_apart('actuator_lag', 'input_delay')
    assert _tell_apart('input_delay', 'actuator_lag') == _tell_apart('actuator_lag', 'input_delay')
    assert _tell_apart('cart_viscous', 'motor_back_emf') == CATALOG['cart_viscous'].tell_apart
    assert 'dry friction' in _tell_apart('pole_coulomb', 'actuator_lag')
    # not the catalog text of one effect's own aliases
    assert _tell_apart('cart_viscous', 'actuator_lag') != CATALOG['cart_viscous'].tell_apart


def _lagged_windows(model, seed=4):
    """Windows cut from one long simulation of ``model`` under stepped commands of both signs,
    with its true states as origins: (W, the largest cart error of the Predictor's prediction,
    ``raw_error(f)``: the largest cart error of the same windows started with lag forces ``f``)."""
    from pend_id.diagnosis.prediction import KPRE, Windows
    from pend_plant.simulate import simulate_batch
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-12.0, -6.0, -2.0, 2.0, 6.0, 12.0], 20), rng.integers(4, 9, 20))[:80]
    X, _ = simulate_batch(model, [0.43, 0.0, 0.0, 0.0], u[None, :], dt=2.5e-3)
    n, starts = 20, np.arange(KPRE, 60, 4)
    W = Windows(u=np.array([u[k - KPRE:k + n] for k in starts]),
                y=np.array([X[0, k:k + n + 1][:, [0, 2]] for k in starts]),
                fit_mask=np.ones((len(starts), n + 1), bool), eval_mask=np.ones((len(starts), n + 1), bool),
                s0=X[0, starts], run=np.zeros(len(starts), int), start=starts, Ts=0.01)
    pred = Predictor(model, (), dt=2.5e-3)
    yhat, _ = pred.predict(W, W.s0, np.zeros((len(starts), 0)))
    err = np.abs(yhat[:, :, 0] - W.y[:, :, 0]).max()

    def raw_error(f):
        Xo, _ = simulate_batch(model, W.s0, W.u, dt=2.5e-3, k0=KPRE, fa0=f)
        return np.abs(Xo[:, :, 0] - W.y[:, :, 0]).max()
    return W, err, raw_error


def _raw_lag_force(W, gain, sat, tau):
    """The lag force of the raw commands (what a window start took before)."""
    from pend_id.diagnosis.prediction import KPRE
    a = np.exp(-0.01 / tau)
    f = np.zeros(W.u.shape[0])
    for k in range(KPRE):
        f = a * f + (1 - a) * gain * np.clip(W.u[:, k], -sat, sat)
    return f


def test_a_window_starts_with_the_lag_force_of_its_delayed_dead_banded_commands():
    """Actuator lag (30 ms) behind an input delay (30 ms) and a dead band (3 %): windows cut from one
    long simulation and predicted from its true states must follow it. Criteria (before the run):
    the largest cart error over the windows is under 50 um, and under a tenth of what the same
    windows give when their starting lag force ignores the delay and the dead band."""
    model = load_model('utfpr2022').with_effects(make_effect('actuator_lag', tau=0.03),
                                                 make_effect('input_delay', delay=0.03),
                                                 make_effect('pwm_deadband', width=3.0))
    W, err, raw_error = _lagged_windows(model)
    err_raw = raw_error(_raw_lag_force(W, model.actuator.gain, model.actuator.saturation, 0.03))
    assert err < 50e-6 and err < 0.1 * err_raw, (err, err_raw)


def test_a_window_starts_with_the_lag_force_of_its_asymmetric_drive():
    """Actuator lag (30 ms) behind a drive 30 % stronger toward +x (actuator_asymmetry 0.3).
    Criteria (before the run), as for the dead band: the largest cart error under 50 um, and under
    a tenth of the error with a starting lag force that ignores the asymmetry."""
    model = load_model('utfpr2022').with_effects(make_effect('actuator_lag', tau=0.03),
                                                 make_effect('actuator_asymmetry', asym=0.3))
    W, err, raw_error = _lagged_windows(model)
    err_raw = raw_error(_raw_lag_force(W, model.actuator.gain, model.actuator.saturation, 0.03))
    assert err < 50e-6 and err < 0.1 * err_raw, (err, err_raw)


def test_runs_whose_sample_time_a_step_does_not_divide_are_compared():
    """A bag recorded through the bridge on the host clock has Ts = 9.9989 ms (the firmware's
    10 ms on a host clock that runs 110 ppm apart): compare must take it (it raised 'dt = 0.0025 s
    must divide the sample time'), with the same fit as at 10 ms to within 1 point."""
    import dataclasses
    runs = list(nominal_runs())
    Ts = 0.0099989
    odd = [dataclasses.replace(r, Ts=Ts, t=np.arange(len(r.t)) * Ts) for r in runs]
    a = api.compare(runs, 'utfpr2022', blackbox=False)['fit_pct']
    b = api.compare(odd, 'utfpr2022', blackbox=False)['fit_pct']
    assert abs(a['x'] - b['x']) < 1.0 and abs(a['theta'] - b['theta']) < 1.0, (a, b)


def test_live_recordings_whose_fitted_sample_times_differ_by_ppm_are_analysed_together():
    """Each bag's (or jittering CSV log's) Ts is fitted to its own stamps, a few ppm apart from one
    recording to the next: compare refused two such runs ('runs have different sample times', an
    uncaught ValueError in the CLI). Runs 20 ppm apart give the fit of runs at one Ts to within
    0.1 point; runs 5 % apart are a DataError naming both, and so are they for ARX."""
    import dataclasses
    from pend_id.data import DataError
    from pend_id.identification.arx import arx
    from pend_id.identification.polynomial import IdentificationError
    runs = list(nominal_runs())
    a = api.compare(runs, 'utfpr2022', blackbox=False)['fit_pct']
    drift = [dataclasses.replace(r, Ts=0.01 * (1 + 20e-6 * k), t=np.arange(len(r.t)) * 0.01 * (1 + 20e-6 * k))
             for k, r in enumerate(runs)]
    b = api.compare(drift, 'utfpr2022', blackbox=False)['fit_pct']
    assert abs(a['x'] - b['x']) < 0.1 and abs(a['theta'] - b['theta']) < 0.1, (a, b)
    apart = [runs[0], dataclasses.replace(runs[1], Ts=0.0105, name='slow')]
    with pytest.raises(DataError, match=f'{runs[0].name} 0.01 s, slow 0.0105 s'):
        api.compare(apart, 'utfpr2022', blackbox=False)
    assert arx(drift, 2, 2, 1, output='x').Ts == pytest.approx(0.01)
    with pytest.raises(IdentificationError, match='different sample times'):
        arx(apart, 2, 2, 1, output='x')


def test_runs_within_a_nanosecond_of_the_models_sample_time_are_compared():
    """A lockstep bag's Ts is 10.0000000003 ms: the model keeps its own 10 ms (within 1e-9 s), and
    the step must divide that one (CI failed: 'dt = 0.0025000000008 s must divide Ts = 0.01 s')."""
    import dataclasses
    runs = list(nominal_runs())
    Ts = 0.01 + 3.2e-12
    odd = [dataclasses.replace(r, Ts=Ts, t=np.arange(len(r.t)) * Ts) for r in runs]
    a = api.compare(runs, 'utfpr2022', blackbox=False)['fit_pct']
    b = api.compare(odd, 'utfpr2022', blackbox=False)['fit_pct']
    assert abs(a['x'] - b['x']) < 1e-6 and abs(a['theta'] - b['theta']) < 1e-6, (a, b)


def test_a_best_candidate_under_the_margin_is_reported_with_the_experiment_that_shows_it():
    """Not worth adding at 11 % (margin 20 %): diagnose names it and the catalog's experiment; at
    3 %, or when it is worth adding, there is nothing to say beside the ranking."""
    from pend_id.diagnosis import candidates as cand
    from pend_plant.effects import CATALOG
    c = {'effect': 'pole_viscous', 'worth_adding': False, 'cv_gain': 0.11, 'heldout_gain': 0.2}
    hint = cand.below_margin([c])
    assert hint == {'effect': 'pole_viscous', 'gain': 0.11, 'margin': cand.HELDOUT_MARGIN,
                    'experiment': CATALOG['pole_viscous'].tell_apart}
    assert 'free swings' in hint['experiment']
    assert cand.below_margin([dict(c, cv_gain=0.03)]) is None
    assert cand.below_margin([dict(c, worth_adding=True)]) is None
    assert cand.below_margin([dict(c, cv_gain=None, heldout_gain=0.07)])['gain'] == 0.07
    assert cand.below_margin([]) is None


def _cand(effect, cv_gain, delta_bic, n_params):
    return {'effect': effect, 'refined': True, 'cv_gain': cv_gain, 'heldout_gain': cv_gain,
            'delta_bic': delta_bic, 'params': {f'{effect}.p{i}': 1.0 for i in range(n_params)}}


def test_ranking_prefers_the_simpler_law_unless_the_extra_parameter_predicts_better():
    from pend_id.diagnosis.candidates import _order
    # the numbers of a PyBullet recording with pivot Coulomb friction (slice case bullet 8001):
    # Stribeck fits the estimation runs better (BIC), Coulomb predicts the held-out runs better
    coulomb, stribeck = _cand('pole_coulomb', 0.991, -8835, 1), _cand('pole_stribeck', 0.983, -9015, 2)
    assert [c['effect'] for c in _order([stribeck, coulomb])] == ['pole_coulomb', 'pole_stribeck']
    # the extra parameter predicts better: the BIC breaks the tie as before
    coulomb, stribeck = _cand('pole_coulomb', 0.983, -8835, 1), _cand('pole_stribeck', 0.991, -9015, 2)
    assert [c['effect'] for c in _order([coulomb, stribeck])] == ['pole_stribeck', 'pole_coulomb']
    # same number of parameters: within the tie the BIC decides
    coulomb, viscous = _cand('pole_coulomb', 0.991, -8835, 1), _cand('pole_viscous', 0.989, -9100, 1)
    assert [c['effect'] for c in _order([coulomb, viscous])] == ['pole_viscous', 'pole_coulomb']
    # beyond the tie the held-out gain decides
    assert _order([_cand('a', 0.95, -9000, 1), _cand('b', 0.99, -100, 2)])[0]['effect'] == 'b'


def test_a_candidate_whose_prediction_diverged_ranks_last():
    """A NaN held-out gain (a fold's prediction diverged) must not sort first: on 50 Hz PyBullet
    data with a 35 ms input delay (campaign --ts 0.02, seed 100004) pole_viscous came first on a
    NaN and the delay, 99.999 % across folds, behind it."""
    from pend_id.diagnosis.candidates import _order
    nan, delay = _cand('pole_viscous', float('nan'), -5, 1), _cand('input_delay', 0.99999, -90000, 1)
    other = _cand('pole_air_drag', 0.02, -50, 1)
    for cands in ([nan, delay, other], [delay, nan, other], [other, nan, delay]):
        assert [c['effect'] for c in _order(cands)] == ['input_delay', 'pole_air_drag', 'pole_viscous']


def test_a_fold_where_the_baseline_diverged_is_left_out_of_the_held_out_gain():
    """The baseline's own prediction diverging on a fold (a NaN SSE) made every candidate's
    cross-validated gain NaN. Criteria (before the run): that fold is left out of both sums and
    reported as None; the other folds give the gain; a candidate diverging where the baseline did
    not still scores -inf; with every fold's baseline finite nothing changes."""
    from pend_id.diagnosis.candidates import cv_score
    gain, folds = cv_score([10.0, float('nan'), 30.0], [5.0, 1.0, 15.0])
    assert gain == 0.5 and folds == [0.5, None, 0.5]
    gain, folds = cv_score([10.0, float('inf'), 30.0], [5.0, float('inf'), 15.0])
    assert gain == 0.5 and folds[1] is None
    gain, _ = cv_score([10.0, 30.0], [5.0, float('inf')])
    assert gain == -np.inf
    assert cv_score([10.0, 30.0], [5.0, 15.0]) == (0.5, [0.5, 0.5])
    assert cv_score([float('nan')], [1.0]) == (0.0, [None])


def test_the_backward_step_takes_out_an_effect_the_others_made_redundant():
    """The ladder's backward elimination (api._backward): a model that carries viscous rail
    friction beside the rail Coulomb friction the data have (as a forward ladder that took the
    viscous law first would). Criteria (before the run): the viscous law is taken out, removing
    under the 20 % margin of the held-out error, and Coulomb friction stays."""
    from pend_id.diagnosis.session import Session
    true = NOMINAL.with_effects(make_effect('cart_coulomb', b_c=0.8))
    runs = synthetic.experiments(true, 2, 15.0, seed=62)
    s = Session(runs)
    m = NOMINAL.with_effects(make_effect('cart_viscous', b_v=0.5), make_effect('cart_coulomb', b_c=0.6))
    current = s.fit(m.with_free('cart_viscous.b_v', 'cart_coulomb.b_c'))
    val = s.prediction(current.model)
    added = ['cart_viscous', 'cart_coulomb']
    out = list(api._backward(s, current, val, added, 0.2))
    assert [e for e, *_ in out] == ['cart_viscous'] and added == ['cart_coulomb']
    assert out[0][3] < 0.2
    assert out[0][1].model.get('cart_coulomb.b_c') == pytest.approx(0.8, rel=0.1)


def test_fit_reads_effect_specs_with_pend_plants_parser_and_refuses_bad_ones_with_the_reason():
    m = api._with_added(load_model('utfpr2022'), ['cart_coulomb:b_c=0.3', 'input_delay:delay=0.02'])
    assert m.get('cart_coulomb.b_c') == 0.3 and m.get('input_delay.delay') == 0.02
    assert 'cart_coulomb.b_c' in m.free and 'input_delay.delay' not in m.free   # the delay is held
    for spec, why in (('cart_coulomb:b_c=abc', "b_c = 'abc' is not a number"),
                      ('cart_coulomb:b_c', "expected name=value, got 'b_c'"),
                      ('cart_friction', "unknown effect 'cart_friction'")):
        with pytest.raises(ValueError, match=why):
            api._with_added(load_model('utfpr2022'), [spec])


def test_a_play_refined_from_a_screening_estimate_in_the_wrong_valley_reaches_the_true_one():
    # the cost of a belt play has a valley per start region: LM from a screened 1.8 mm stays there
    # for a 3.5 mm play; the refinement also starts from 1/3..3 x the estimate (candidates.SCAN)
    from pend_id.diagnosis import candidates as cand
    from pend_id.diagnosis.session import Fit
    true = NOMINAL.with_effects(make_effect('belt_backlash', gap=3.5e-3))
    s = Session(synthetic.experiments(true, 3, 20.0, seed=41))
    base, _ = api._base(s, NOMINAL)
    names = ('actuator.gain', 'belt_backlash.gap')
    wrong = base.model.with_effects(make_effect('belt_backlash', gap=1.8e-3))
    lm = s.fit(wrong, names=names, s0=base.s0)
    assert abs(lm.params['belt_backlash.gap'] - 1.8e-3) < 0.2e-3     # the trap this is about
    start = Fit(wrong, names, lm.params, {}, lm.sse, lm.n_residuals, True, '', 0, base.s0)
    f = cand.refine(s, start, 'belt_backlash', cand.data_scales(base.model, s.est_runs), base.s0)
    assert abs(f.params['belt_backlash.gap'] / 3.5e-3 - 1) < 0.25, f.params
    assert [round(v[1] / 1.8e-3, 3) for v in cand.scan_starts(wrong, names, 'belt_backlash')] == \
        [round(k, 3) for k in cand.SCAN['belt_backlash.gap'] if k != 1.0]
