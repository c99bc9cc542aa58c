"""Model against measurement for the helicopter arm (seed 002): compare, diagnose, fit, ladder.

The loop is the cart-pole's (docs/diagnosis.md): measure how far the model is, rank the catalog's
effects the model lacks by the share of the *held-out* error each removes, add the best one, refit,
repeat while the held-out error falls. What differs is the error measured, for a physical reason:

* the arm hanging from its pivot is stable with the voltage held (gravity pulls it back, the air
  damps it), so the model is run **from the recorded voltages over the whole run** - the
  simulation (output) error of system identification, Matlab's ``compare`` with an infinite
  horizon - where the unstable cart-pole needs k-step windows restarted from estimated states;
* one angle is measured (the potentiometer), the motor speed and current are not: each run starts
  from the measured angle with the motor at its steady state for the first voltage, and the first
  :data:`SETTLE_S` s (the electrical time constant L/R is 0.5 s in the document) are left out of
  every error, so a wrong guess of the unmeasured states never counts;
* the nuisance parameter is the propeller's thrust coefficient (:data:`NUISANCE`): the document
  derives it from its own linearisation (``models/cefetmg2024.yaml``), a real rig's differs, and
  every model compared is given its best thrust, so an effect is not credited for a wrong thrust.
  The thrust is first scanned over 0.5-2 x its value and fitted on all the runs
  (:func:`calibrate`): every later fit starts there.

Held-out error: runs in three groups by position (i mod 3), each group held out in turn and the
model fitted on the others; two runs: each in turn; one run: its last 30 %. ``cv_gain`` of a
candidate = 1 - (its held-out SSE summed over the folds) / (the model's without it, nuisance fitted
alike). A candidate is worth adding when ``cv_gain`` > :data:`pend_id.diagnosis.candidates.HELDOUT_MARGIN`
(20 %, the cart-pole's rule); among candidates worth adding, one with more parameters is preferred to
a simpler one only if it removes :data:`PARSIMONY` more of the held-out error (Stribeck contains
Coulomb friction: it must earn its second parameter).

Simulation: :func:`pend_plant.arm_kernel.run` (the arm's one implementation of its laws) with the
voltage held over each sample period, RK4 step :data:`STEP_S` or less (it divides Ts). The
predicted angle is clipped to the potentiometer's travel; the ADC's quantisation is not applied
(it would make the error a staircase in the parameters).

Everything is numpy in, dict out (JSON-ready; arrays for plots under keys starting with ``_``).
Units: SI (rad, V, s, N*m); degrees only in printed text.
"""
import functools
import itertools
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.optimize import least_squares

from pend_plant import arm_kernel
from pend_plant.arm import ARM_CATALOG, ArmModel, make_arm_effect
from pend_plant.effect_spec import parse_effect
from pend_plant.model import load_model

from ..identification.metrics import fit_pct
from .candidates import HELDOUT_MARGIN

SETTLE_S = 2.0
"""s at the start of each run left out of every error (the unmeasured motor states settle)."""
STEP_S = 2.5e-4
"""Largest RK4 step, s (the motor's mechanical pole near -7100 rad/s needs < 0.39 ms)."""
NUISANCE = ('plant.thrust_coefficient',)
"""Fitted with every model compared: the thrust per w|w| (N*s^2/rad^2)."""
NOT_CANDIDATES = ('adc_quantization',)
"""A property of the sensor read from the data, not a dynamic effect (as encoder_quantization)."""
PARSIMONY = 0.05
"""Held-out share a candidate with more parameters must remove beyond a simpler one it beats."""
ALIKE_GAP = 0.02
"""Candidates worth adding whose held-out gains differ by less than this look alike to the data:
the result names them beside the best (``alike_best``) with the experiment that tells them apart.
At Ts = 0.1 s an input delay of a fraction of a sample and a first-order lag of the same size
remove the same error (the motor's electrical pole and the arm's resonance filter out the
frequencies where e^(-s d) and 1/(1 + s tau) differ)."""
MIN_SCORED_S = 3.0
"""Shortest scored stretch of a run (after SETTLE_S), s."""
TELL_APART = {
    frozenset(('input_delay', 'actuator_lag')):
        'voltage steps or a sine sweep about the trim logged at 10 ms or faster: a lag attenuates the '
        'drive as 1/sqrt(1 + (2 pi f tau)^2) and rounds the start of a step, a delay only holds it off',
    frozenset(('pole_coulomb', 'pole_stribeck')):
        'slow constant-rate set-point ramps: the Stribeck excess fades above eta_s, Coulomb friction stays',
    frozenset(('pole_viscous', 'pole_air_drag')):
        'set-point steps of several sizes: viscous damping grows with the arm rate, air drag with its square',
    frozenset(('pole_viscous', 'pole_coulomb')):
        'small and large set-point steps: dry friction takes the same torque off at every rate and holds '
        'the arm where the drive is small, viscous damping grows with the rate',
}
"""The arm's experiments that separate pairs its data often cannot tell apart (the catalog's own
texts speak of the cart-pole's PWM and belt)."""


STORY = {
    'actuator_lag': 'the ESC and the motor take time to follow the command: a first-order lag between the '
                    'commanded and the applied voltage',
    'input_delay': 'the command reaches the motor late: conversion, computation and the ESC update add a '
                   'dead time',
}
"""The arm's story of catalog effects whose own story is the cart-pole's (PWM, belt)."""


def tell_apart(a, b):
    """The experiment that separates arm effects ``a`` and ``b``."""
    return TELL_APART.get(frozenset((a, b))) or ARM_CATALOG[a].tell_apart or \
        'an experiment exciting the two effects differently (other step sizes, rates or rests)'


def arm_model(model):
    """An :class:`pend_plant.arm.ArmModel` from a model, shipped name or YAML path."""
    m = load_model(model)
    if not isinstance(m, ArmModel):
        raise ValueError(f'{m.name} is a {m.kind} model, not a helicopter arm')
    return m


def is_arm(model):
    try:
        return isinstance(load_model(model), ArmModel)
    except Exception:
        return False


def check_runs(runs):
    """Refuse runs this estimator cannot use, saying why (cart-pole runs, too short, not uniform)."""
    runs = list(runs)
    if not runs:
        raise ValueError('no runs')
    for r in runs:
        if r.plant != 'arm':
            raise ValueError(f'{r.name}: a {r.plant} run, not a helicopter-arm run '
                             '(arm CSV columns: t_ms, voltage_v, theta_deg)')
        if not (np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.theta))):
            raise ValueError(f'{r.name}: non-finite voltage or angle samples')
        if (len(r) - 1) * r.Ts < SETTLE_S + MIN_SCORED_S:
            raise ValueError(f'{r.name}: {(len(r) - 1) * r.Ts:.1f} s is too short: the first {SETTLE_S:g} s '
                             f'are left out and at least {MIN_SCORED_S:g} s more are needed')
    return runs


# --- simulation ----------------------------------------------------------------------------------
def motor_steady_state(model, volts):
    """(omega rad/s, current A) of the motor held at ``volts`` (after dead band and saturation):
    K_t i = b w + k_d w^2 and v = R i + K_v w."""
    p, a = model.plant, model.actuator
    db = model.effect('voltage_deadband')
    v = float(volts)
    if db is not None:
        w_db = db['width']
        v = 0.0 if abs(v) <= w_db else v - math.copysign(w_db, v)
    v = min(max(v, a.v_min), a.v_max)
    if v <= 0.0:
        return 0.0, v / p.resistance
    qa = p.propeller_drag
    qb = p.motor_damping + p.torque_constant * p.back_emf_constant / p.resistance
    qc = -p.torque_constant * v / p.resistance
    w = -qc / qb if qa == 0.0 else (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
    return w, (v - p.back_emf_constant * w) / p.resistance


def initial_state(model, run):
    """(theta, thetadot, omega, i) at the run's first sample: the measured angle, its rate over the
    first three samples, the motor at its steady state for the first voltage."""
    th = run.theta
    rate = (th[2] - th[0]) / (2.0 * run.Ts) if len(th) > 2 else 0.0
    w, cur = motor_steady_state(model, run.u[0])
    return np.array([th[0], rate, w, cur])


def simulate(model, run, *, step_s=STEP_S):
    """The angle (rad, one per sample) the model predicts from the run's voltages alone, clipped to
    the potentiometer's travel."""
    Ts = run.Ts
    n_sub = max(1, int(math.ceil(Ts / step_s - 1e-9)))
    delay = model.effect('input_delay')
    k0 = int(math.ceil((delay['delay'] if delay else 0.0) / Ts)) + 2
    u = np.asarray(run.u, float)
    u_all = np.concatenate((np.full(k0, u[0]), u[:-1]))
    n = len(u)
    X = np.empty((n, 4))
    V = np.empty(n - 1)
    codes, P = model.effect_arrays()
    arm_kernel.run(model.plant_vector(), codes, P, initial_state(model, run), float(u[0]), u_all, k0,
                   Ts, Ts / n_sub, X, V)
    lim = model.plant.sensor_range
    return np.clip(X[:, 0], -lim, lim)


@functools.lru_cache(maxsize=None)
def _pool():
    return ThreadPoolExecutor(max_workers=os.cpu_count(), thread_name_prefix='arm-sim')


def simulate_runs(model, runs, *, step_s=STEP_S):
    """:func:`simulate` of each run, side by side on the machine's cores (the kernel runs without
    the GIL; each run's simulation is the same computation as alone, so the results are too)."""
    runs = list(runs)
    workers = min(len(runs), os.cpu_count() or 1)
    if workers < 2:
        return [simulate(model, r, step_s=step_s) for r in runs]
    return list(_pool().map(lambda r: simulate(model, r, step_s=step_s), runs))


def scored(run):
    """Mask of the samples that count in the error (after :data:`SETTLE_S`)."""
    return run.t - run.t[0] >= SETTLE_S - 1e-9


def _residuals(model, runs, step_s=STEP_S):
    sims = simulate_runs(model, runs, step_s=step_s)
    return np.concatenate([sim[scored(r)] - r.theta[scored(r)] for r, sim in zip(runs, sims)])


def simulation_fit(model, runs, step_s=STEP_S):
    """{'fit_pct': pooled, 'rmse_deg', 'runs': [...per run...], '_sim': [arrays]} of the model run
    from the recorded voltages (scored after SETTLE_S)."""
    rows, sims, ys, yh = [], simulate_runs(model, runs, step_s=step_s), [], []
    for r, sim in zip(runs, sims):
        m = scored(r)
        ys.append(r.theta[m])
        yh.append(sim[m])
        rows.append({'run': r.name, 'fit_pct': fit_pct(r.theta[m], sim[m]),
                     'rmse_deg': float(np.degrees(np.sqrt(np.mean((sim[m] - r.theta[m]) ** 2))))})
    y, h = np.concatenate(ys), np.concatenate(yh)
    return {'fit_pct': fit_pct(y, h), 'rmse_deg': float(np.degrees(np.sqrt(np.mean((h - y) ** 2)))),
            'runs': rows, '_sim': sims}


# --- parameters ----------------------------------------------------------------------------------
def _bounds(model, name):
    group, _, key = name.partition('.')
    if group == 'plant':
        lo, hi = model.PLANT_KEYS[key][1:3]
    else:
        p = {q.name: q for q in ARM_CATALOG[group].params}[key]
        lo, hi = p.lower, p.upper
    return max(lo, 1e-9), hi


def data_scales(model, runs):
    """The plant's own scales: gravity torque m g r_p (N*m), rms arm rate (rad/s), rms voltage (V),
    sample time (s)."""
    p = model.plant
    w = np.concatenate([np.gradient(r.theta, r.Ts) for r in runs])
    u = np.concatenate([r.u for r in runs])
    return {'torque': p.arm_mass * p.gravity * p.arm_length,
            'rate': max(float(np.sqrt(np.mean(w ** 2))), 1e-2),
            'volts': max(float(np.sqrt(np.mean(u ** 2))), 1e-2), 'Ts': runs[0].Ts}


def start_grid(effect_id, sc):
    """Starting values of a candidate's parameters from the data's scales (not any simulator's)."""
    T, w, v, Ts = sc['torque'], sc['rate'], sc['volts'], sc['Ts']
    return {
        'pole_viscous': {'b_v': [T / w * k for k in (0.02, 0.1)]},
        'pole_coulomb': {'b_c': [T * k for k in (0.005, 0.02, 0.06)]},
        'pole_stribeck': {'b_s': [T * k for k in (0.01, 0.04)], 'eta_s': [w * k for k in (0.05, 0.3)]},
        'pole_air_drag': {'c_d': [T / w ** 2 * k for k in (0.02, 0.1)]},
        'input_delay': {'delay': [Ts * k for k in (0.4, 1.0, 2.0)]},
        'actuator_lag': {'tau': [Ts * k for k in (0.4, 1.0, 3.0)]},
        'voltage_deadband': {'width': [v * k for k in (0.02, 0.1)]},
    }[effect_id]


def fit_params(model, runs, names, starts=(), *, step_s=STEP_S, max_nfev=60):
    """Least squares of the simulation error over ``names`` (parameters > 0, fitted in log scale)
    from the best of ``starts`` (dicts of values; the model's own values are always tried).

    Returns {'model', 'params', 'std' (1 sigma, Jacobian), 'sse', 'n', 'converged', 'message'}."""
    names = tuple(names)
    base = {n: model.get(n) for n in names}
    if not names:
        r = _residuals(model, runs, step_s)
        return {'model': model, 'params': {}, 'std': {}, 'sse': float(r @ r), 'n': len(r),
                'converged': True, 'message': 'nothing to fit'}
    lo = np.log([_bounds(model, n)[0] for n in names])
    hi = np.log([_bounds(model, n)[1] for n in names])

    def at(z):
        return model.with_params(dict(zip(names, np.exp(z))))

    def res(z):
        return _residuals(at(z), runs, step_s)

    best = None
    for s in [base] + [dict(base, **s) for s in starts]:
        z = np.clip(np.log([max(s[n], 1e-9) for n in names]), lo + 1e-9, hi - 1e-9)
        r = res(z)
        cost = float(r @ r) if np.all(np.isfinite(r)) else math.inf
        if best is None or cost < best[0]:
            best = (cost, z)
    sol = least_squares(res, best[1], bounds=(lo, hi), method='trf', diff_step=1e-3, max_nfev=max_nfev,
                        x_scale=1.0)
    r = sol.fun
    sse = float(r @ r)
    dof = max(len(r) - len(names), 1)
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * sse / dof
        std_log = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std_log = np.full(len(names), np.nan)
    vals = np.exp(sol.x)
    return {'model': at(sol.x), 'params': dict(zip(names, map(float, vals))),
            'std': {n: float(v * s) for n, v, s in zip(names, vals, std_log)}, 'sse': sse, 'n': len(r),
            'converged': bool(sol.success), 'message': str(sol.message)}


NUISANCE_SCAN = np.geomspace(0.5, 2.0, 25)
"""Factors of the nominal thrust scanned before any fit (6 % apart): the simulation error is sharp
in the thrust (a run near the end stop turns a 1 % error into a large one) and least squares
started 9 % off stopped in a kink of it (none realisation 101 of test/test_arm_diagnosis.py)."""


def calibrate(model, runs, step_s=STEP_S):
    """The model with its nuisance parameters scanned over :data:`NUISANCE_SCAN` and then fitted on
    all the runs: the start every later fit begins from."""
    names = tuple(NUISANCE)
    best = None
    for k in NUISANCE_SCAN:
        m = model.with_params({n: model.get(n) * k for n in names})
        r = _residuals(m, runs, step_s)
        cost = float(r @ r) if np.all(np.isfinite(r)) else math.inf
        if best is None or cost < best[0]:
            best = (cost, m)
    return fit_params(best[1], runs, names, step_s=step_s)['model']


# --- held-out error -------------------------------------------------------------------------------
def folds(runs):
    """[(estimation runs, held-out runs)]: three groups by position held out in turn (3 runs or
    more), each run in turn (2), the last 30 % of the run (1)."""
    runs = list(runs)
    if len(runs) >= 3:
        return [([r for i, r in enumerate(runs) if i % 3 != g], [r for i, r in enumerate(runs) if i % 3 == g])
                for g in range(3)]
    if len(runs) == 2:
        return [([runs[1]], [runs[0]]), ([runs[0]], [runs[1]])]
    r = runs[0]
    k = int(round(0.7 * len(r)))
    return [([r.segment(0, k + 1)], [r.segment(k, len(r))])]


def cross_validate(model, runs, names, starts=(), step_s=STEP_S):
    """Fit ``names`` on each fold's estimation runs and score the held-out runs: {'sse': summed
    held-out SSE, 'fold_sse', 'fit_pct': pooled held-out fit, 'fold_params'}."""
    sse, fold_sse, fold_params, ys, hs = 0.0, [], [], [], []
    for est, val in folds(runs):
        f = fit_params(model, est, names, starts, step_s=step_s)
        e = 0.0
        for r, sim in zip(val, simulate_runs(f['model'], val, step_s=step_s)):
            m = scored(r)
            h = sim[m]
            ys.append(r.theta[m])
            hs.append(h)
            e += float(((h - r.theta[m]) ** 2).sum())
        fold_sse.append(e)
        fold_params.append(f['params'])
        sse += e
    return {'sse': sse, 'fold_sse': fold_sse, 'fold_params': fold_params,
            'fit_pct': fit_pct(np.concatenate(ys), np.concatenate(hs))}


# --- the four commands ----------------------------------------------------------------------------
def _say(progress, msg):
    if progress:
        progress(msg)


def _free(model, extra=()):
    return tuple(dict.fromkeys(NUISANCE + tuple(model.free) + tuple(extra)))


def regimes(model, runs, step_s=STEP_S, sims=None):
    """Residual rms (deg) where the measured arm is at rest (|rate| < 2 ADC-sized steps per sample)
    and where it moves, with their share of the scored samples: dry friction shows at rest, drag
    and timing where it moves."""
    rest, move = [], []
    sims = sims or simulate_runs(model, runs, step_s=step_s)
    for r, sim in zip(runs, sims):
        m = scored(r)
        e = (sim - r.theta)[m]
        d = np.abs(np.gradient(r.theta, r.Ts))[m]
        still = d < 2.0 * math.radians(0.18) / r.Ts
        rest.append(e[still])
        move.append(e[~still])
    rest, move = np.concatenate(rest), np.concatenate(move)
    n = len(rest) + len(move)

    def rms(a):
        return float(np.degrees(np.sqrt(np.mean(a ** 2)))) if len(a) else None
    return [{'regime': 'at rest', 'share': len(rest) / n, 'rms_deg': rms(rest)},
            {'regime': 'moving', 'share': len(move) / n, 'rms_deg': rms(move)}]


def compare(runs, model, *, step_s=STEP_S, progress=None):
    """How far the arm model is from the measurements, as it is (nothing fitted): the simulation fit
    of the angle per run and pooled (after SETTLE_S), the residual at rest and moving."""
    runs, model = check_runs(runs), arm_model(model)
    _say(progress, f'compare: simulating {len(runs)} run(s) from their voltages')
    res = simulation_fit(model, runs, step_s)
    return {'command': 'compare', 'plant': 'arm', 'model': model.name, 'settle_s': SETTLE_S, **res,
            'regimes': regimes(model, runs, step_s, res['_sim'])}


def _explain(effect_id, params):
    cls = ARM_CATALOG[effect_id]
    units = {p.name: p.unit for p in cls.params}
    est = ', '.join(f'{k.split(".", 1)[1]} = {v:.3g} {units[k.split(".", 1)[1]]}' for k, v in params.items()
                    if k.startswith(effect_id + '.'))
    return f'{STORY.get(effect_id, cls.story)} ({est})'


def candidate_ids(model, include=None, exclude=()):
    have = {e.id for e in model.effects}
    ids = [k for k in ARM_CATALOG if k not in have and k not in NOT_CANDIDATES and k not in exclude]
    if include:
        unknown = [k for k in include if k not in ARM_CATALOG]
        if unknown:
            raise ValueError(f'effect(s) {", ".join(unknown)} do not apply to the arm; it takes: '
                             f'{", ".join(ARM_CATALOG)}')
        ids = [k for k in ids if k in include]
    return ids


def rank(cands):
    """Candidates by held-out gain, best first; a candidate worth adding with more parameters than
    another worth adding is moved below it unless it removes PARSIMONY more of the error."""
    out = sorted(cands, key=lambda c: -c['cv_gain'])
    changed = True
    while changed:
        changed = False
        for i in range(len(out) - 1):
            a, b = out[i], out[i + 1]
            if (a['needed'] and b['needed'] and a['n_params'] > b['n_params']
                    and a['cv_gain'] - b['cv_gain'] < PARSIMONY):
                out[i], out[i + 1] = b, a
                changed = True
    return out


def diagnose(runs, model, *, include=None, exclude=(), step_s=STEP_S, progress=None, _baseline=None):
    """Rank the catalog's arm effects the model lacks by the held-out error each removes.

    Returns {'best', 'needed', 'alike_best', 'baseline': {'heldout_fit_pct', 'heldout_sse'} (the
    model as it is, thrust fitted), 'candidates': ranked [{effect, params, std, cv_gain, fold_gains,
    needed, n_params, heldout_fit_pct, explanation, alike, alike_in_data, tell_apart}], 'margin',
    'parsimony', 'nuisance', 'elapsed_s'}."""
    t0 = time.monotonic()
    runs, model = check_runs(runs), arm_model(model)
    if _baseline is None:
        _say(progress, f'diagnose: scanning {", ".join(NUISANCE)}')
        model = calibrate(model, runs, step_s)
    sc = data_scales(model, runs)
    names0 = _free(model)
    _say(progress, f'diagnose: {len(folds(runs))} fold(s), fitting {", ".join(names0)} for the model as it is')
    base = _baseline or cross_validate(model, runs, names0, step_s=step_s)
    cands = []
    ids = candidate_ids(model, include, exclude)
    for i, eid in enumerate(ids):
        _say(progress, f'diagnose: candidate {i + 1}/{len(ids)} {eid}')
        cls = ARM_CATALOG[eid]
        m = model.with_effects(cls())
        grid = start_grid(eid, sc)
        pnames = [f'{eid}.{k}' for k in grid]
        starts = [dict(zip(pnames, combo)) for combo in itertools.product(*grid.values())]
        cv = cross_validate(m, runs, names0 + tuple(pnames), starts, step_s)
        gain = 1.0 - cv['sse'] / base['sse'] if base['sse'] > 0 else 0.0
        fold_gains = [1.0 - a / b if b > 0 else 0.0 for a, b in zip(cv['fold_sse'], base['fold_sse'])]
        cands.append({'effect': eid, 'n_params': len(pnames), 'cv_gain': float(gain),
                      'fold_gains': [float(g) for g in fold_gains], 'needed': bool(gain > HELDOUT_MARGIN),
                      'heldout_fit_pct': cv['fit_pct'], '_starts': starts, '_pnames': pnames,
                      'fold_params': cv['fold_params'],
                      'alike': [a for a in cls.aliases if a in ARM_CATALOG], 'tell_apart': cls.tell_apart or ''})
    ranked = rank(cands)
    for c in ranked:
        if c['needed'] or c is ranked[0]:   # sizes on all the runs for the ones reported
            m = model.with_effects(ARM_CATALOG[c['effect']]())
            f = fit_params(m, runs, names0 + tuple(c['_pnames']), c['_starts'], step_s=step_s)
            c.update(params=f['params'], std=f['std'], converged=f['converged'], message=f['message'],
                     explanation=_explain(c['effect'], f['params']), _model=f['model'])
        else:   # the median of the folds' estimates
            keys = c['fold_params'][0].keys()
            c.update(params={k: float(np.median([p[k] for p in c['fold_params']])) for k in keys}, std={},
                     converged=None, message='not refitted on all runs (not worth adding)')
            c['explanation'] = _explain(c['effect'], c['params'])
    best = ranked[0] if ranked and ranked[0]['needed'] else None
    for c in ranked:     # look-alikes seen in the data, beside the catalog's declared ones
        seen = [o['effect'] for o in ranked if o is not c and o['needed'] and c['needed']
                and abs(o['cv_gain'] - c['cv_gain']) < ALIKE_GAP]
        c['alike'] = list(dict.fromkeys(seen + c['alike']))
        c['alike_in_data'] = seen
        if c['alike']:
            c['tell_apart'] = tell_apart(c['effect'], c['alike'][0])
    return {'command': 'diagnose', 'plant': 'arm', 'model': model.name, 'nuisance': list(names0),
            'settle_s': SETTLE_S, 'margin': HELDOUT_MARGIN, 'parsimony': PARSIMONY,
            'baseline': {'heldout_fit_pct': base['fit_pct'], 'heldout_sse': base['sse']},
            'candidates': ranked, 'best': best['effect'] if best else None, 'needed': best is not None,
            'alike_best': best['alike_in_data'] if best else [],
            'elapsed_s': time.monotonic() - t0, '_baseline': base}


def fit(runs, model, add=(), *, step_s=STEP_S, progress=None):
    """Add effects (ids, or ``id:param=value,...`` to start there), fit their parameters with the
    model's free ones and the thrust on all the runs; held-out fit before and after."""
    runs, model = check_runs(runs), arm_model(model)
    effects = [parse_effect(a, make=make_arm_effect) for a in add]   # the one parser of effect specs
    _say(progress, f'fit: scanning {", ".join(NUISANCE)}')
    model = calibrate(model, runs, step_s)
    new = model.with_effects(*effects)
    sc = data_scales(model, runs)
    pnames, starts = [], [{}]
    for e in effects:
        grid = start_grid(e.id, sc)
        names = [f'{e.id}.{k}' for k in grid]
        pnames += names
        starts = [dict(s, **dict(zip(names, combo))) for s in starts for combo in itertools.product(*grid.values())]
    _say(progress, 'fit: held-out error of the model as it is')
    before = cross_validate(model, runs, _free(model), step_s=step_s)
    _say(progress, f'fit: held-out error with {", ".join(e.id for e in effects) or "nothing added"}')
    names = _free(new, pnames)
    after = cross_validate(new, runs, names, starts, step_s)
    _say(progress, 'fit: estimates on all the runs')
    f = fit_params(new, runs, names, starts, step_s=step_s)
    return {'command': 'fit', 'plant': 'arm', 'model': model.name, 'added': [str(a) for a in add],
            'before': {'heldout_fit_pct': before['fit_pct']}, 'after': {'heldout_fit_pct': after['fit_pct']},
            'params': f['params'], 'std': f['std'], 'converged': f['converged'], 'message': f['message'],
            '_model': f['model']}


def ladder(runs, model, *, max_steps=4, include=None, step_s=STEP_S, progress=None):
    """Add the best effect worth adding, refit everything free, repeat while one is worth adding.

    Steps: [{'added', 'heldout_fit_pct', 'params', 'cv_gain', 'explanation'}]; the final model
    under ``_model`` with every added parameter free (for the next step and ``--out``)."""
    runs, model = check_runs(runs), arm_model(model)
    _say(progress, f'ladder: scanning {", ".join(NUISANCE)}')
    cur = calibrate(model, runs, step_s)
    base = cross_validate(cur, runs, _free(cur), step_s=step_s)
    steps = [{'added': None, 'heldout_fit_pct': base['fit_pct'], 'params': {}}]
    diagnoses = []
    for k in range(max_steps):
        _say(progress, f'ladder: step {k + 1}')
        d = diagnose(runs, cur, include=include, step_s=step_s, progress=progress, _baseline=base)
        diagnoses.append(d)
        if not d['needed']:
            break
        c = d['candidates'][0]
        added = [n for n in c['_pnames']]
        cur = c['_model'].with_free(*added)
        base = cross_validate(cur, runs, _free(cur), step_s=step_s)
        steps.append({'added': c['effect'], 'heldout_fit_pct': base['fit_pct'], 'cv_gain': c['cv_gain'],
                      'params': c['params'], 'std': c['std'], 'explanation': c['explanation']})
    return {'command': 'ladder', 'plant': 'arm', 'model': model.name, 'settle_s': SETTLE_S,
            'added': [s['added'] for s in steps[1:]], 'steps': steps,
            'diagnoses': [{k: v for k, v in d.items() if not k.startswith('_')} for d in diagnoses],
            '_model': cur}


__all__ = ['NUISANCE', 'PARSIMONY', 'SETTLE_S', 'STEP_S', 'arm_model', 'check_runs', 'compare',
           'cross_validate', 'diagnose', 'fit', 'fit_params', 'fit_pct', 'folds', 'initial_state',
           'is_arm', 'ladder', 'motor_steady_state', 'rank', 'regimes', 'simulate', 'simulation_fit']
