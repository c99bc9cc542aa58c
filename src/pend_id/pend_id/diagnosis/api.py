"""The four steps of the workflow as plain functions: compare, diagnose, fit, ladder.

Every function takes ``runs`` (a list of :class:`pend_id.data.Run`: t s, u % PWM, x m, theta rad,
optional set-point m) and ``model`` (a :class:`pend_plant.model.Model`, a shipped model name or a
YAML path) and returns a JSON-ready dict (arrays for plots under keys starting with ``_``;
:func:`jsonable` drops them). Schemas: docs/diagnosis.md.
"""
import functools
import math
import time

import numpy as np

from pend_plant.effect_spec import parse_effect
from pend_plant.effects import CATALOG, make_effect
from pend_plant.model import load_model

from . import candidates as cand
from . import consistency, nominal, readings, smoothing
from .regimes import regime_table, worst_windows
from .defaults import DEFAULT_STATES, HORIZON_S, HORIZONS_S
from .session import Session


def screen_runs(runs, model, exclude_inconsistent=False):
    """The consistency report of ``runs`` (:func:`.consistency.check_runs`: runs whose motion the
    recorded command does not explain) and the runs kept: all of them, or with
    ``exclude_inconsistent`` those judged consistent. With fewer than 2 runs there is nothing to
    compare with: the report says so and every run is kept."""
    runs = list(runs)
    if len(runs) < 2:
        try:       # the signs and units need no second run
            conv = consistency.check_conventions(runs, model)
        except ValueError:
            conv = None
        return {'checked': False, 'reason': 'fewer than 2 runs: no consensus to compare with',
                'inconsistent': [], 'excluded': [], 'conventions': conv}, runs
    try:
        rep = consistency.check_runs(runs, model)
    except ValueError as e:
        return {'checked': False, 'reason': str(e), 'inconsistent': [], 'excluded': []}, runs
    bad = consistency.inconsistent(rep)
    rep = dict(rep, checked=True, inconsistent=bad, excluded=bad if exclude_inconsistent else [])
    if exclude_inconsistent and bad:
        kept = [r for r in runs if r.name not in bad]
        if not kept:
            from ..data import DataError
            raise DataError('every run is inconsistent with the command: nothing left to estimate from'
                            + (f' ({rep["conventions"]["reason"]})' if rep['conventions']['verdict'] != 'ok' else ''))
        return rep, kept
    return rep, runs


def _conventions_on_error(work):
    """``work(runs, model, ...)`` whose data error (too short, nothing left, ...) comes from data
    whose signs or units are not the model's says so: the likely cause, which the user would
    otherwise not see (the conventions are printed with a result, and there is none)."""
    @functools.wraps(work)
    def wrapped(runs, model, *args, **kw):
        from ..data import DataError
        runs = list(runs)
        _check_sample_time(runs, model)       # every command's, once; the conventions cannot be read then
        try:
            return work(runs, model, *args, **kw)
        except DataError as err:
            try:
                conv = consistency.check_conventions(runs, model)
            except Exception:         # the data cannot even be checked: the first error stands
                raise err from None
            if conv['verdict'] not in consistency.CONVENTIONS_OFF or conv['reason'] in str(err):
                raise
            raise DataError(f'{err} (the data\'s conventions may be why: {conv["verdict"]} - {conv["reason"]})') from err
    return wrapped


MIN_SAMPLE_TIME_S = 1e-4
"""The shortest sample time a run is taken at (10 kHz): shorter is a time unit slip (seconds in a
column read as milliseconds makes a 100 Hz log 10 us) or a log to be decimated."""


def _check_sample_time(runs, model):
    """A sample time longer than the model's pole takes to fall (``1 / sqrt`` of its gravity term,
    0.18 s for utfpr2022) cannot be this plant's recording: no prediction window could follow the
    pole; one under ``MIN_SAMPLE_TIME_S`` is a slip the other way. Said (DataError) before any
    fit, with the time's likely unit slip, instead of failing inside one (or being read by the
    conventions check, which cannot smooth a run that short, as another slip)."""
    terms, _ = consistency._model_terms(model)
    gravity = (terms or {}).get('pole_gravity') or 0.0
    if not runs or gravity <= 0:
        return
    fall_s = 1.0 / math.sqrt(gravity)
    Ts = float(runs[0].Ts)
    if Ts < MIN_SAMPLE_TIME_S:
        from ..data import DataError
        raise DataError(f'the sample time {Ts * 1e6:.3g} us is shorter than any log of this plant needs '
                        f'({MIN_SAMPLE_TIME_S * 1e3:g} ms, {1 / MIN_SAMPLE_TIME_S / 1e3:g} kHz; each run lasts '
                        f'{max(len(r) for r in runs) * Ts:.3g} s at most). Is the time in the unit its column says? '
                        f'If {consistency.UNIT_SLIPS["gravity"][1][1]}, a 100 Hz log\'s 0.01 s read as 10 us; '
                        f'otherwise, decimate a log this fast first')
    if Ts > fall_s:
        from ..data import DataError
        raise DataError(f'the sample time {Ts:g} s is longer than the {fall_s:.2f} s the pole of {getattr(model, "name", model)} '
                        f'takes to fall: no prediction can follow it. Is the time in the unit its column '
                        f'says? If {consistency.UNIT_SLIPS["gravity"][0][1]}, a 100 Hz log\'s 10 ms read as 10 s')


def blackbox_beside(session, model, horizon_s):
    """The black box (ARMAX k-step predictors, :mod:`.blackbox`) fitted on the session's estimation
    runs and scored on its held-out windows, beside the physical model's fit there."""
    from . import blackbox
    if not session.val_runs:
        return None
    W = session._windows('val', horizon_s)
    try:
        bb = blackbox.blackbox_prediction(session.est_runs, session.val_runs, horizon_s, windows=W)
    except Exception as e:      # too short, not exciting enough: said, not fatal for the comparison
        return {'error': str(e)}
    phys = session.prediction(model, horizon_s, 'val')
    return {'horizon_s': horizon_s, 'physical_fit_pct': phys['fit_pct'], 'blackbox_fit_pct': bb['fit_pct'],
            'physics_wins': {k: bool(phys['fit_pct'][k] >= bb['fit_pct'][k]) for k in ('x', 'theta')},
            'method': bb['method'], 'heldout': [r.name for r in session.val_runs]}


def _fits(session, model, horizons, which):
    out = {}
    for h in horizons:
        try:
            p = session.prediction(model, h, which)
        except ValueError:      # runs too short for this horizon: left out of the table
            continue
        if p is not None:
            out[f'{h:g}'] = p['fit_pct']
    return out


@_conventions_on_error
def compare(runs, model, *, horizon_s=HORIZON_S, horizons=HORIZONS_S, dt=2.5e-3, progress=None, session=None,
            exclude_inconsistent=False, blackbox=True, states=DEFAULT_STATES):
    """How far ``model`` is from the measurements, and where: H-step prediction fits of x and
    theta on all the data, for each horizon, the residual by regime, the worst windows; the runs
    the command does not explain (``consistency``; left out with ``exclude_inconsistent``); and
    the black box beside the physical model on held-out runs (``blackbox``). ``states``: where the
    windows start (:data:`.session.STATES`)."""
    t0 = time.perf_counter()
    model = load_model(model)
    check, runs = screen_runs(runs, model, exclude_inconsistent)
    s = session or Session(runs, horizon_s=horizon_s, dt=dt, holdout=False, progress=progress, states=states)
    if s.weights is None:
        s.set_weights_from(model)
    main = s.prediction(model, horizon_s, 'all')
    by_h = _fits(s, model, horizons, 'all')
    return {'command': 'compare', 'model': model.name, 'horizon_s': horizon_s, 'states': s.states,
            'fit_pct': main['fit_pct'], 'fit_pct_by_horizon': by_h,
            'regimes': regime_table(s.runs, main),
            'worst_windows': worst_windows(s.runs, main),
            'consistency': check,
            'blackbox': _blackbox_for_compare(runs, model, horizon_s, dt, s.weights, s.states) if blackbox else None,
            'n_samples': main['n_samples'], 'n_simulations': s.n_sim,
            'elapsed_s': time.perf_counter() - t0, '_prediction': main}


def _blackbox_for_compare(runs, model, horizon_s, dt, weights, states):
    """compare scores on all runs; the black box needs held-out ones: the diagnosis' split, the
    physical model with its free parameters refitted on the estimation runs like the ARMAX."""
    if len(runs) < 2 and len(runs[0].t) < 200:
        return None
    s = Session(runs, horizon_s=horizon_s, dt=dt, states=states)
    s.weights = weights
    fitted = s.fit(model).model
    return blackbox_beside(s, fitted, horizon_s)


def _base(session, model):
    """The baseline: ``model`` with its free parameters fitted, and its held-out prediction.

    The weights of x and theta (1 / rms residual) are taken from the *fitted* baseline, then the
    baseline is refitted with them. Taken from the nominal model, as before, an actuator gain that
    is off (the campaign draws 0.08-0.3 N/% against the file's 0.262) makes the cart residual
    large and the cart's weight small, and an effect seen in the cart's motion alone nearly
    vanishes from the ranking: a 0.21 mm belt play had a cross-validated held-out gain of 3 % with
    the nominal weights and 53 % with the fitted baseline's (hybrid engine, seed 100007)."""
    if session.weights is not None:
        base = session.fit(model)
        return base, session.prediction(base.model)
    session.set_weights_from(model)
    first = session.fit(model)
    session.set_weights_from(first.model)
    base = session.fit(first.model, s0=first.s0)
    return base, session.prediction(base.model)


@_conventions_on_error
def diagnose(runs, model, *, horizon_s=HORIZON_S, dt=2.5e-3, include=None, exclude=(), holdout=True,
             nuisance=None, progress=None, session=None, exclude_inconsistent=False, nominal_values=True,
             states=DEFAULT_STATES):
    """Rank the catalog's effects missing from ``model`` by the evidence of the data (best first).

    ``needed`` is True when the best candidate is worth adding (see :mod:`.candidates`).
    ``nominal_values``: also rank "this nominal value is wrong" candidates (:mod:`.nominal`).
    ``exclude_inconsistent``: leave out the runs the command does not explain (``consistency``).
    ``states``: where the windows start (:data:`.session.STATES`).
    """
    t0 = time.perf_counter()
    model = load_model(model)
    check, runs = screen_runs(runs, model, exclude_inconsistent)
    s = session or Session(runs, horizon_s=horizon_s, dt=dt, holdout=holdout, nuisance=nuisance,
                           progress=progress, states=states)
    base, base_val = _base(s, model)
    scales = cand.data_scales(base.model, s.est_runs)
    ranked = cand.rank(s, base, cand.candidate_ids(model, include, exclude), scales, base_val)
    needed = bool(ranked) and ranked[0]['worth_adding']
    nom = cand.rank_nominal(s, base, scales, base_val) if nominal_values else []
    best_gain = (ranked[0]['cv_gain'] if ranked and ranked[0]['cv_gain'] is not None
                 else (ranked[0]['heldout_gain'] if ranked else None))
    for c in nom:
        c['beats_best_effect'] = bool(best_gain is not None and c['heldout_gain'] is not None
                                      and c['heldout_gain'] > best_gain + cand.CV_TIE)
    return {'command': 'diagnose', 'model': model.name, 'horizon_s': horizon_s, 'states': s.states, 'needed': needed,
            'best': ranked[0]['effect'] if needed else None,
            'candidates': [cand.public(c) for c in ranked], 'below_margin': cand.below_margin(ranked),
            'nominal_candidates': [cand.public(c) for c in nom],
            'consistency': check,
            'baseline': {'params': base.params, 'std': base.std, 'converged': base.converged,
                         'heldout_fit_pct': None if base_val is None else base_val['fit_pct']},
            'resolution': cand.resolution(s.runs),
            'drive_timing': smoothing.drive_timing(s.runs),
            'split': {'estimation': [r.name for r in s.est_runs], 'heldout': [r.name for r in s.val_runs]},
            'n_simulations': s.n_sim, 'elapsed_s': time.perf_counter() - t0,
            '_ranked': ranked, '_session': s, '_base': base}


def _check_nominal(free):
    bad = [n for n in free if n not in nominal.fittable()]
    if bad:
        raise ValueError(f'unknown nominal value(s) {", ".join(map(repr, bad))}; known: {", ".join(nominal.fittable())}')


def _freed_explanation(name, fitted, model):
    c = nominal.BY_NAME[name]
    v, v0 = fitted.get(c.param), model.get(c.param)
    return (f'nominal value {name} re-estimated within its prior: {c.param} = {v:.4g} {c.unit} against '
            f'{v0:.4g} ({100 * (v / v0 - 1):+.0f} %)')


def _free_nominal(s, current, name, predict=True):
    """``current`` with nominal value ``name`` freed and refitted (its prior stays on for the fits
    that follow: ``s.search_bounds``), and its held-out prediction (None unless ``predict``)."""
    m, f = cand.fit_nominal(s, current, name, scan=True)
    s.search_bounds.update(m.meta['bounds'])
    return f, (s.prediction(f.model) if predict else None)


def _continuous(eid):
    """Names of the effect's parameters ``fit`` and the ladder free for LM. The input delay is held
    at its value (diagnose finds it by a grid search and a refinement within one grid step: its
    cost has a valley per sample period, where LM from a default start would stay)."""
    return [f'{eid}.{p.name}' for p in CATALOG[eid].params if f'{eid}.{p.name}' not in cand.DISCRETE]


def _refit(s, model, s0, eid=None, scales=None, polish=(), scan=False):
    """Refit ``model`` (effect ``eid`` just added, if any, its continuous parameters free) with
    everything free, and every held input delay refined within one grid step. The added effect's search
    bounds stay on for the fits of later steps (``s.search_bounds``). Why both: a later step frees
    the parameters of the effects added before it, and without their bounds a Stribeck speed
    drifted to 10 m/s, the catalog's bound (ladder campaign: a rail Stribeck law named, with the
    band wider than every speed, for rail Coulomb friction behind an input delay); and a delay
    fixed while a first effect was still missing stayed off by a fraction of a step, which the
    next step took for a 0.6-1.8 ms actuator lag. ``scan``: LM also from the added effect's
    :data:`.candidates.SCAN` starts (``fit``, whose grid start was chosen on all windows but only
    among the grid's points; the ladder adds diagnose's refined estimate, scanned already)."""
    new = cand.bounds(eid, scales) if eid else {}
    s.search_bounds.update(new)
    held = [n for n in cand.DISCRETE if model.has(n.split('.', 1)[0])]
    names = tuple(model.free) + tuple(n for n in held if n not in model.free)
    st = cand.scan_starts(model, names, eid) if eid and scan else []
    own = {f'{eid}.{p.name}' for p in CATALOG[eid].params} if eid else set()
    return s.fit(model, names=names, s0=s0, bounds={**new, **cand.around(model, held, s.dt)}, polish=polish,
                 starts=st, profile=tuple(n for n in names if n not in own) if st else None)


def _backward(s, current, val, added, min_gain):
    """Backward elimination after the forward steps: each added effect (the earliest first: it
    was chosen while the later ones were still missing) is taken out and the rest refitted; if
    the held-out error rises by no more than ``min_gain`` of it (the margin an effect must clear to
    be added), the effect is not worth keeping beside the others and stays out. Yields
    (effect, the refit without it, its held-out prediction, gain) for each one taken out, after
    removing it from ``added`` (the caller's list: its step's explanation names those kept).

    Why: the forward ladder never revisits a choice. Behind a 23-31 ms input delay a rail
    Stribeck law was added for rail Coulomb friction, and once Coulomb friction came in as well
    the Stribeck law removed nothing more (ladder campaign, docs/diagnosis.md)."""
    for eid in list(added):
        if len(added) < 2:
            return
        f = _refit(s, current.model.without(eid), current.s0)
        v = s.prediction(f.model)
        gain = 1.0 - val['sse'] / v['sse'] if v and v['sse'] > 0 else 1.0
        if gain <= min_gain:
            added.remove(eid)
            current, val = f, v
            yield eid, f, v, gain


def _with_added(model, effect_specs):
    """``model`` plus effects given as ids or 'id:param=value,...' strings (pend_plant's one
    parser of effect specs), their continuous params free."""
    for spec in effect_specs:
        eid = spec.partition(':')[0].strip()
        if eid not in CATALOG:
            raise ValueError(f'unknown effect {eid!r}; known: {", ".join(CATALOG)}')
        model = model.with_effects(parse_effect(spec, make_effect)).with_free(*_continuous(eid))
    return model


@_conventions_on_error
def fit(runs, model, add=(), *, free=(), horizon_s=HORIZON_S, dt=2.5e-3, progress=None, session=None, out=None,
        exclude_inconsistent=False, states=DEFAULT_STATES):
    """Re-estimate the free parameters of ``model`` plus the effects ``add`` (ids); report the
    held-out H-step fit before (model as given, its free parameters refitted) and after.

    ``free``: nominal values to re-estimate too, by the names of diagnose's nominal candidates
    (:mod:`.nominal`: ``cart_mass``, ``pole_inertia``, ...), each within its prior range; they are
    freed first, in the order given, before the effects are added.

    Each added effect starts from the best point of its grid (found on the estimation data).
    ``out``: path of a model YAML to write (loadable by plant_sim and the tuning tools).
    ``exclude_inconsistent``: leave out the runs the command does not explain. ``states``: where
    the windows start (:data:`.session.STATES`).
    """
    t0 = time.perf_counter()
    model = load_model(model)
    _check_nominal(free)
    check, runs = screen_runs(runs, model, exclude_inconsistent) if session is None else ({'checked': False}, runs)
    s = session or Session(runs, horizon_s=horizon_s, dt=dt, progress=progress, states=states)
    before, before_val = _base(s, model)
    current = before
    for name in free:
        s.progress(f'fit: nominal value {name} free')
        current, _ = _free_nominal(s, current, name, predict=False)
    scales = cand.data_scales(current.model, s.est_runs)
    for spec in add:
        eid = spec.partition(':')[0]
        if eid not in CATALOG:
            raise ValueError(f'unknown effect {eid!r}; known: {", ".join(CATALOG)}')
        if ':' in spec:
            m = _with_added(current.model, [spec])
            current = s.fit(m, s0=current.s0)
        else:
            f = cand.fit_candidate(s, current, eid, scales)
            current = _refit(s, f.model.with_free(*_continuous(eid)), f.s0, eid, scales, polish=cand.NONSMOOTH,
                             scan=True)
    after_val = s.prediction(current.model)
    res = {'command': 'fit', 'model': model.name, 'added': list(add), 'freed': list(free), 'horizon_s': horizon_s,
           'states': s.states,
           'before': _summary(s, before, before_val), 'after': _summary(s, current, after_val),
           'params': current.params, 'std': current.std, 'converged': current.converged,
           'message': current.message, 'consistency': check,
           'readings': readings.readings(current.model, current.std),
           # a freed value the optimiser left where it started says nothing about the data
           'unmoved': [p for p in (nominal.BY_NAME[n].param for n in free)
                       if p and np.isclose(current.model.get(p), model.get(p), rtol=1e-9, atol=0)],
           'split': {'estimation': [r.name for r in s.est_runs], 'heldout': [r.name for r in s.val_runs]},
           'n_simulations': s.n_sim, 'elapsed_s': time.perf_counter() - t0, '_model': current.model}
    if out:
        save_model(current.model, out, res)
    return res


def _summary(s, f, val):
    fp = val['fit_pct'] if val is not None else s.prediction(f.model, which='est')['fit_pct']
    return {'fit_pct': fp, 'heldout': val is not None, 'params': f.params,
            'fit_pct_by_horizon': _fits(s, f.model, HORIZONS_S, 'val' if val is not None else 'est'),
            'sse': f.sse, 'bic': f.bic()}


def save_model(model, path, result):
    """Write the fitted model as YAML: named after its origin and added effects, with a ``fit``
    section recording how it was obtained (command, horizon, held-out fits, 1-sigma)."""
    from dataclasses import replace
    meta = dict(model.meta)
    added = result.get('added') or []
    if result['command'] == 'ladder':
        fits = {'heldout_fit_pct_before': result['steps'][0]['fit_pct'],
                'heldout_fit_pct_after': result['steps'][-1]['fit_pct']}
        std = result['steps'][-1].get('std') or {}
    else:
        fits = {'heldout_fit_pct_before': result['before']['fit_pct'],
                'heldout_fit_pct_after': result['after']['fit_pct']}
        std = result.get('std', {})
    meta['fit'] = {'by': 'pend-id ' + result['command'], 'from_model': result['model'],
                   'added': [str(a) for a in added], 'freed': list(result.get('freed') or []),
                   'horizon_s': result['horizon_s'], **fits,
                   'std': {k: float(v) for k, v in std.items() if v is not None}}
    name = result['model'] + ''.join(f'+{str(a).partition(":")[0]}' for a in added)
    replace(model, name=name, meta=meta).save(path)
    return path


@_conventions_on_error
def ladder(runs, model, *, free=(), horizon_s=HORIZON_S, dt=2.5e-3, max_steps=4, include=None, progress=None,
           min_gain=cand.HELDOUT_MARGIN, exclude_inconsistent=False, states=DEFAULT_STATES):
    """Add the best effect, refit everything free, repeat while the held-out error falls.

    Returns steps [{effect (None for the start and for a freed value), fit_pct (held-out,
    H-step), params, ...}], the final model under ``_model``. ``free``: nominal values to
    re-estimate first (as :func:`fit`'s), each a step of its own (``freed``: its name).
    ``states``: where the windows start (:data:`.session.STATES`).
    """
    t0 = time.perf_counter()
    model = load_model(model)
    _check_nominal(free)
    check, runs = screen_runs(runs, model, exclude_inconsistent)
    s = Session(runs, horizon_s=horizon_s, dt=dt, progress=progress, states=states)
    current, val = _base(s, model)
    steps = [{'effect': None, 'fit_pct': val['fit_pct'] if val else None,
              'fit_pct_by_horizon': _fits(s, current.model, HORIZONS_S, 'val'),
              'heldout_sse': val['sse'] if val else None, 'params': current.params,
              'explanation': f'{model.name} with its free parameters refitted'}]
    for name in free:
        s.progress(f'ladder: nominal value {name} free')
        current, new_val = _free_nominal(s, current, name)
        gain = 1.0 - new_val['sse'] / val['sse'] if val and new_val and val['sse'] > 0 else None
        val = new_val
        steps.append({'effect': None, 'freed': name, 'fit_pct': val['fit_pct'] if val else None,
                      'fit_pct_by_horizon': _fits(s, current.model, HORIZONS_S, 'val'),
                      'heldout_sse': val['sse'] if val else None, 'heldout_gain': gain, 'params': current.params,
                      'std': current.std, 'converged': current.converged,
                      'explanation': _freed_explanation(name, current.model, model)})
    diagnoses = []
    for _ in range(max_steps):
        s.progress(f'ladder step {len(steps)}: ranking candidates')
        scales = cand.data_scales(current.model, s.est_runs)
        ranked = cand.rank(s, current, cand.candidate_ids(current.model, include), scales, val)
        diagnoses.append([cand.public(c) for c in ranked])
        if not ranked or not ranked[0]['worth_adding']:
            break
        best = ranked[0]
        eid = best['effect']
        new = _refit(s, best['_fit'].model.with_free(*_continuous(eid)), best['_fit'].s0, eid, scales)
        new_val = s.prediction(new.model)
        gain = 1.0 - new_val['sse'] / val['sse'] if val and val['sse'] > 0 else 0.0
        if gain <= min_gain:
            break
        current, val = new, new_val
        steps.append({'effect': eid, 'fit_pct': val['fit_pct'],
                      'fit_pct_by_horizon': _fits(s, current.model, HORIZONS_S, 'val'),
                      'heldout_sse': val['sse'], 'heldout_gain': gain, 'params': current.params,
                      'std': current.std, 'converged': current.converged,
                      'explanation': cand.explanation(eid, current.params, current.model),
                      'alike': best['alike']})
    added = [st['effect'] for st in steps[1:] if st['effect'] is not None]
    if val is not None:
        for eid, f, v, gain in _backward(s, current, val, added, min_gain):
            s.progress(f'ladder: {eid} removes only {100 * gain:.0f} % of the held-out error beside the others: taken out')
            current, val = f, v
            steps.append({'effect': eid, 'removed': True, 'fit_pct': val['fit_pct'],
                          'fit_pct_by_horizon': _fits(s, current.model, HORIZONS_S, 'val'),
                          'heldout_sse': val['sse'], 'heldout_gain': -gain, 'params': current.params,
                          'std': current.std, 'converged': current.converged,
                          'explanation': (f'taken out: beside {", ".join(added)} it removes only '
                                          f'{100 * gain:.0f} % of the held-out error (an effect must '
                                          f'remove {100 * min_gain:.0f} % to be added)')})
    return {'command': 'ladder', 'model': model.name, 'horizon_s': horizon_s, 'states': s.states, 'steps': steps,
            'added': added, 'freed': list(free), 'removed': [st['effect'] for st in steps if st.get('removed')],
            'final_params': current.params,
            'final_std': current.std, 'diagnoses': diagnoses, 'consistency': check,
            'readings': readings.readings(current.model, current.std),
            'blackbox': blackbox_beside(s, current.model, horizon_s),
            'split': {'estimation': [r.name for r in s.est_runs], 'heldout': [r.name for r in s.val_runs]},
            'n_simulations': s.n_sim, 'elapsed_s': time.perf_counter() - t0, '_model': current.model,
            '_session': s}


def step_label(step, model_name=None):
    """How a ladder step reads in tables: ``start (model)``, ``+effect``, ``-effect`` for one
    taken out by the backward elimination, or ``~value`` for a nominal value re-estimated."""
    if step.get('freed'):
        return '~' + step['freed']
    if step['effect'] is None:
        return f'start ({model_name})' if model_name else 'start'
    return ('-' if step.get('removed') else '+') + step['effect']


def jsonable(obj):
    """``obj`` with private keys (leading ``_``) dropped and numpy scalars converted."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items() if not str(k).startswith('_')}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def make_controller_spec(spec, model):
    """A controller from ``spec``: a cascade PI-DF preset name (e.g. ``armax_rootlocus``) or a
    controller kind of :func:`pend_control.make_controller` (``lqr``, ``smc``)."""
    try:
        from pend_control import KINDS, make_controller
        from pend_control.presets import PRESETS
    except ImportError as err:
        raise ValueError(f'--controller needs the pend_control package: {err}') from None
    if spec in PRESETS:
        return make_controller('cascade_pidf', model, preset=spec)
    if spec in KINDS:
        return make_controller(spec, model)
    raise ValueError(f'unknown controller {spec!r}: presets {", ".join(PRESETS)} or kinds {", ".join(KINDS)}')


def compare_closed_loop(runs, model, controller, *, dt=1e-3, design_model=None):
    """Simulate ``model`` with ``controller`` in the loop from each run's recorded set-points and
    initial position, and compare x and theta over the whole run (the protocol of the thesis'
    Table 22: the same controller and set-points on the model and on the plant).

    ``controller``: a controller object, or a name for :func:`make_controller_spec`, designed
    (LQR, sliding mode) on ``design_model`` (default ``model``): to compare two models against the
    same recording, give both the same design model, the one the controller was designed on."""
    from pend_plant.simulate import closed_loop
    from ..identification.metrics import fit_pct
    model = load_model(model)
    design = model if design_model is None else load_model(design_model)
    ys = {'x': ([], []), 'theta': ([], [])}
    per_run = []
    for r in runs:
        if r.setpoint is None:
            raise ValueError(f'{r.name}: no set-point column: closed-loop comparison needs one')
        m = model.with_params({'plant.sample_time': r.Ts}) if abs(model.plant.sample_time - r.Ts) > 1e-9 else model
        ctrl = make_controller_spec(controller, design) if isinstance(controller, str) else controller
        K = len(r.t) - 1
        x0 = [r.x[0], 0.0, r.theta[0], 0.0]
        resp = closed_loop(m, ctrl, K * r.Ts, x0, setpoint=np.asarray(r.setpoint[:K], float), dt=dt)
        n = min(len(resp.t), len(r.t))
        row = {'run': r.name, 'n_samples': int(n)}
        for key, c in (('x', 0), ('theta', 2)):
            y, yh = np.asarray(getattr(r, key)[:n]), resp.states[:n, c]
            ys[key][0].append(y)
            ys[key][1].append(yh)
            row[f'fit_{key}_pct'] = float(fit_pct(y, yh))
        per_run.append(row)
    fp = {k: float(fit_pct(np.concatenate(a), np.concatenate(b))) for k, (a, b) in ys.items()}
    return {'command': 'compare', 'mode': 'closed_loop', 'model': model.name,
            'controller': controller if isinstance(controller, str) else type(controller).__name__,
            'fit_pct': fp, 'horizon_s': None, 'runs': per_run, 'regimes': []}


def run_ladder(runs, model, out_dir, *, horizon_s=HORIZON_S, max_steps=4, progress=None, **kw):
    """The whole loop for a caller such as the identifier node: ladder, comparison of the start
    model, JSON, PNGs and the HTML report written into ``out_dir``. Returns the ladder result
    (JSON-ready, plus ``report``: the HTML path, ``summary``: one line for /diagnostics)."""
    import json
    import os
    from . import report
    os.makedirs(out_dir, exist_ok=True)
    lad = ladder(runs, model, horizon_s=horizon_s, max_steps=max_steps, progress=progress, **kw)
    cmp = compare(runs, model, horizon_s=horizon_s)
    html_path = report.html_report(os.path.join(out_dir, 'ladder_report.html'), ladder=lad, compare=cmp,
                                   runs=runs)
    report.write_pngs(out_dir, runs, compare=cmp, ladder=lad)
    save_model(lad['_model'], os.path.join(out_dir, 'improved.yaml'), lad)
    out = jsonable(lad)
    out['report'] = html_path
    first, last = lad['steps'][0]['fit_pct'], lad['steps'][-1]['fit_pct']
    out['summary'] = (f'added {", ".join(lad["added"]) or "nothing"}; held-out {horizon_s:g} s fit '
                      f'x {first["x"]:.1f} -> {last["x"]:.1f} %, theta {first["theta"]:.1f} -> {last["theta"]:.1f} %')
    with open(os.path.join(out_dir, 'ladder.json'), 'w') as f:
        json.dump(out, f, indent=1)
    return out
