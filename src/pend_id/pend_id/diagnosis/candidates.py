"""Candidate missing effects: their starting grids, fitting, ranking and the evidence shown.

For each effect of :data:`pend_plant.effects.CATALOG` the model does not have yet, the effect is
added and its parameters estimated together with the model's free ones (e.g. ``actuator.gain``)
on the estimation windows. Evidence per candidate:

* ``score``: fraction of the baseline residual (weighted SSE) it explains, 0..1;
* ``delta_bic``: change of the Bayesian information criterion n ln(SSE/n) + k ln n (negative =
  better; the nuisance initial states are common to all candidates and cancel);
* ``heldout_gain``: fraction of the held-out prediction error it removes (data it never saw);
* ``params``/``std``: estimates with 1-sigma uncertainty; ``converged`` and the LM message;
* ``explanation``: one physical sentence built from the estimates;
* ``alike``: other candidates the data can hardly tell apart from this one (declared aliases of
  the catalog whose score is close, or candidates whose correction of the residual is nearly the
  same, cosine > 0.9), with the experiment that tells them apart.

Ranking is by the held-out error across folds (``cv_gain``), ``delta_bic`` the tie-breaker. A
candidate is worth adding (``needed``) when it removes more than :data:`HELDOUT_MARGIN` (20 %) of
the held-out error across the folds (see :func:`worth`; without folds, the single split's held-out
gain and a BIC lowered by more than :data:`BIC_MARGIN`; without held-out data, more than
:data:`SCORE_MARGIN` of the residual).
The held-out margin is large on purpose: with dry friction the state fitted at each prediction
origin has local minima, and the held-out error of one model moves by about 10 % under tiny
parameter changes; an effect worth adding must stand out of that.

Starting grids are built from the plant's own scales, not from any particular simulator: the
drive force F = gain * rms(u), the cart mass M + m, the pole's inertia about the pivot I + m l^2,
its gravity torque m g l, the measured rms cart and pole speeds, and the sample time.

``encoder_quantization`` is not a candidate: quantisation is a property of the sensors, read from
the data (:func:`resolution`), not a dynamic effect the prediction can be improved by.
"""

import math

import numpy as np

from pend_plant.effects import CATALOG, make_effect

BIC_MARGIN = 10.0
HELDOUT_MARGIN = 0.2
HELDOUT_ALIKE = 0.15
"""Same-body candidates whose held-out gains differ by less than this look alike (the noise of
held-out errors under stick-slip is about 0.1)."""
SCORE_MARGIN = 0.05
NOT_CANDIDATES = ('encoder_quantization',)


def _rms(a):
    a = np.asarray(a, float)
    return float(np.sqrt(np.mean(a ** 2))) if a.size else 0.0


def data_scales(model, runs):
    """Physical scales of this plant and data: drive force N, masses, speeds."""
    p = model.plant
    u = np.concatenate([r.u for r in runs])
    v = np.concatenate([np.gradient(r.x, r.Ts) for r in runs])
    w = np.concatenate([np.gradient(r.theta, r.Ts) for r in runs])
    res = resolution(runs)
    Ts = runs[0].Ts
    th = float(np.median([np.mean(r.theta) for r in runs])) if runs else 0.0
    th -= math.pi * round(th / math.pi)      # from the nearest rest: upright (0) or hanging (+-pi)
    return {'F': max(model.actuator.gain * _rms(u), 1e-3), 'u_rms': max(_rms(u), 1e-3),
            'theta_mean': th,     # rad from the nearest rest (upright 0 or hanging +-pi)
            'x_mean': float(np.median([np.mean(r.x) for r in runs])) if runs else 0.0,     # m
            'dv': max(res['x'], 1e-6) / Ts, 'dw': max(res['theta'], 1e-6) / Ts,
            'M': p.cart_mass + p.pole_mass, 'J': p.pole_inertia + p.pole_mass * p.pole_com_distance ** 2,
            'mgl': p.pole_mass * p.gravity * p.pole_com_distance, 'v': max(_rms(v), 1e-3),
            'w': max(_rms(w), 1e-3), 'Ts': runs[0].Ts, **seen_timing(runs)}


def seen_timing(runs):
    """The drive's timing read off the data before any model (:func:`.smoothing.input_shape`, the
    median over the runs): {'seen_delay': s, 'seen_lag': s}; a start of the delay and lag fits."""
    from .smoothing import input_shape
    sh = [input_shape(r) for r in runs]      # a list: runs may share a name
    return {'seen_delay': float(np.median([h['delay'] for h in sh])),
            'seen_lag': float(np.median([h['tau'] for h in sh]))}


DELAY_PERIODS = 10
"""Input delays are searched up to this many sample periods (0.1 s at 100 Hz), on the grid of dt."""


def grid(effect_id, s, dt):
    """Starting values {param: [values]} of an effect, from the scales ``s`` (see data_scales)."""
    F, M, J, mgl, v, w, Ts = s['F'], s['M'], s['J'], s['mgl'], s['v'], s['w'], s['Ts']
    g = {
        'cart_viscous': {'b_v': [M * k for k in (0.5, 2.0, 8.0)]},
        'motor_back_emf': {'k_e': [M * k for k in (0.5, 2.0, 8.0)]},
        'cart_coulomb': {'b_c': [F * k for k in (0.03, 0.07, 0.15, 0.3, 0.6, 1.0)]},
        'cart_stribeck': {'b_s': [F * k for k in (0.05, 0.3)], 'eta_s': [v * k for k in (0.2, 1.0)]},
        'pole_viscous': {'b_v': [J * k for k in (0.1, 0.5, 2.0)]},
        'pole_coulomb': {'b_c': [mgl * k for k in (0.005, 0.012, 0.025, 0.05, 0.1, 0.2)]},
        'pole_stribeck': {'b_s': [mgl * k for k in (0.01, 0.03, 0.1)], 'eta_s': [w * k for k in (0.2, 1.0)]},
        'pole_air_drag': {'c_d': [J * k / max(w, 1e-3) for k in (0.1, 0.5, 2.0)]},
        'cart_bias_force': {'f_b': [F * k for k in (-0.05, 0.05)]},
        # a pull that swings the free cart at 1 or 3 rad/s, nil where the cart stays on average
        # (a balancing loop holds it near its set-points whatever pulls)
        'cart_spring': {'k': [M * w ** 2 for w in (1.0, 3.0)], 'x0': [s.get('x_mean', 0.0)]},
        'pwm_deadband': {'width': [s['u_rms'] * k for k in (0.03, 0.1, 0.3)]},
        # either way: the force is nearly linear in asym (gain (u + asym |u|)), so two starts do
        'actuator_asymmetry': {'asym': [-0.1, 0.1]},
        'actuator_lag': {'tau': [Ts * k for k in (0.5, 2.0, 6.0)]},
        # a play's cost has a valley per start region (an LM from 2 mm stopped at 1.8 mm for a
        # 3.6 mm play): starts about 1.6 x apart
        'belt_backlash': {'gap': [k * 1e-3 for k in (0.3, 0.5, 0.8, 1.3, 2.0, 3.2, 5.0)]},
        # a balancing pole's mean reading is the offset, to first order (the plant balances at the
        # true upright), and so is a hanging pole's from pi (theta_mean is taken from the nearest
        # rest); the other starts either side of nought, one degree apart from it
        'pole_angle_offset': {'offset': [_within(_away_from_nought(s.get('theta_mean', 0.0)), 'pole_angle_offset',
                                                 'offset'), -0.0175, 0.0175]},
        # a tilted rail's pole balances vertical, where it reads the tilt: the mean reading again
        'rail_tilt': {'alpha': [_within(_away_from_nought(s.get('theta_mean', 0.0)), 'rail_tilt', 'alpha'),
                                -0.0175, 0.0175]},
    }
    if s.get('seen_lag', 0.0) > 0.0:
        g['actuator_lag']['tau'].append(s['seen_lag'])
    if effect_id == 'input_delay':
        n = int(round(DELAY_PERIODS * Ts / dt))
        d = [k * dt for k in range(1, n + 1)]
        if 0.0 < s.get('seen_delay', 0.0) < DELAY_PERIODS * Ts:
            d.append(s['seen_delay'])
        return {'delay': d}
    if effect_id in g:
        return g[effect_id]
    # an effect this module has no specific scale for: its declared default, and 1/3, 3 times it
    cls = CATALOG[effect_id]
    return {p.name: [p.default * k for k in (1 / 3, 1.0, 3.0)] for p in cls.params}


def _within(v, effect_id, name):
    """``v`` clipped into the catalog's bounds of the parameter (a start outside them is refused)."""
    spec = CATALOG[effect_id].param(name)
    return min(max(v, spec.lower), spec.upper)


def _away_from_nought(v, least=1e-3):
    """``v``, or ``least`` with its sign where it is smaller: a first start of exactly nought
    would give the estimator no scale for the parameter (:func:`.session.param_scale`)."""
    return float(v) if abs(v) >= least else math.copysign(least, v if v else 1.0)


def bounds(effect_id, s):
    """Estimator bounds narrower than the catalog's, where a parameter beyond them cannot be seen
    in this data: a Stribeck speed far above the speeds reached is plain Coulomb friction, one
    far below the velocity resolution of the encoders (one count per sample period) leaves only
    the breakaway level, which the level itself already sets. Speeds down to a tenth of the
    resolution stay allowed: a narrow Stribeck band still shows as a pole or cart that sticks
    harder than it slides (a PyBullet recording with 0.06 rad/s at a 0.26 rad/s resolution)."""
    if effect_id == 'cart_stribeck':
        return {'cart_stribeck.eta_s': (0.1 * s['dv'], max(3.0 * s['v'], 2 * s['dv']))}
    if effect_id == 'pole_stribeck':
        return {'pole_stribeck.eta_s': (0.1 * s['dw'], max(3.0 * s['w'], 2 * s['dw']))}
    return {}


NONSMOOTH = ('cart_coulomb.b_c', 'cart_stribeck.b_s', 'pole_coulomb.b_c', 'pole_stribeck.b_s',
             'pwm_deadband.width')
"""Levels of dry friction and dead band: the cost has stick-slip ridges along them, so a final fit
refines them by a profile search (:meth:`.session.Session.fit`, ``polish``)."""

DISCRETE = {'input_delay.delay'}
"""Parameters searched on a grid first (the cost of a delay has a valley per sample period), then
refined with the others (the kernel applies a delay continuously, not on its step)."""


LEVELS = {'cart_coulomb': 'b_c', 'cart_stribeck': 'b_s', 'pole_coulomb': 'b_c', 'pole_stribeck': 'b_s',
          'pwm_deadband': 'width', 'belt_backlash': 'gap'}
"""The level of each non-smooth effect: its grid also starts from nearly off (a tenth of the
smallest grid value), so a candidate's fit can never end worse than the model without it just
because every grid point sat in a worse stick-slip valley."""


def starts(effect_id, s, dt):
    """Grid points as (values of the effect's params) dicts."""
    g = dict(grid(effect_id, s, dt))
    if effect_id in LEVELS:
        k = LEVELS[effect_id]
        g[k] = [0.1 * min(g[k])] + list(g[k])
    names = list(g)
    pts = [{}]
    for n in names:
        pts = [dict(p, **{n: v}) for p in pts for v in g[n]]
    return pts


def explanation(effect_id, params, model):
    """One physical sentence for an effect and its estimates."""
    gain = model.actuator.gain
    q = {k.split('.', 1)[1]: v for k, v in params.items() if k.startswith(effect_id + '.')}
    pct = (lambda f: f / gain if gain > 0 else float('nan'))
    t = {
        'cart_coulomb': lambda: (f'the cart stays still below {q["b_c"]:.2g} N of drive ({pct(q["b_c"]):.1f} % PWM), '
                                 'then slides against it: Coulomb friction on the rails'),
        'cart_viscous': lambda: (f'the cart is braked by {q["b_v"]:.2g} N per m/s of speed: viscous friction '
                                 'in the rails and bearings (or back-EMF, see alike)'),
        'motor_back_emf': lambda: (f'the cart is braked by {q["k_e"]:.2g} N per m/s of speed: the motor\'s '
                                   'back-EMF (or viscous friction, see alike)'),
        'cart_stribeck': lambda: (f'breaking the cart loose takes {q["b_s"]:.2g} N more than keeping it '
                                  f'sliding, fading above {q["eta_s"]:.2g} m/s: Stribeck friction'),
        'pole_viscous': lambda: (f'the pivot resists the pole with {q["b_v"]:.2g} N m per rad/s: viscous '
                                 'bearing friction'),
        'pole_coulomb': lambda: (f'the pivot holds the pole with a constant {q["b_c"]:.2g} N m while it turns: '
                                 'dry bearing friction'),
        'pole_stribeck': lambda: (f'the pivot sticks {q["b_s"]:.2g} N m harder at rest than above '
                                  f'{q["eta_s"]:.2g} rad/s: Stribeck bearing friction'),
        'pole_air_drag': lambda: f'air drag on the pole, {q["c_d"]:.2g} N m per (rad/s)^2',
        'cart_spring': lambda: (f'the cart is pulled back toward x = {q["x0"]:.3g} m with {q["k"]:.2g} N per m '
                                'of distance: cables or a drag chain'),
        'cart_bias_force': lambda: (f'a constant {abs(q["f_b"]):.2g} N push toward {"+x" if q["f_b"] > 0 else "-x"}: '
                                    'a tilted rail or cable pull'),
        'pwm_deadband': lambda: (f'commands below {q["width"]:.2g} % PWM do nothing: a dead band in the '
                                 'motor drive'),
        'actuator_asymmetry': lambda: (f'the drive pushes {1 + q["asym"]:.2f} x the nominal gain toward +x and '
                                       f'{1 - q["asym"]:.2f} x toward -x: an asymmetric motor drive (H-bridge, '
                                       'brushes or belt)'),
        'actuator_lag': lambda: f'the force builds up with a {1e3 * q["tau"]:.0f} ms time constant: motor and belt lag',
        'input_delay': lambda: f'the command acts {1e3 * q["delay"]:.0f} ms late: a dead time in the loop',
        'belt_backlash': lambda: (f'the cart reading stands still for {1e3 * q["gap"]:.2g} mm after a reversal: '
                                  'backlash between belt and encoder'),
        'pole_angle_offset': lambda: (f'the pole balances where its angle reads {math.degrees(q["offset"]):+.2g} deg: '
                                      'the encoder\'s zero is off the true upright (or the pole\'s centre '
                                      'of mass off its line)'),
        'rail_tilt': lambda: (f'the rail rises {math.degrees(abs(q["alpha"])):.2g} deg toward '
                              f'{"+x" if q["alpha"] > 0 else "-x"}: gravity pulls the cart toward the lower '
                              'end and the pole balances vertical, off the rail\'s normal (level the stand)'),
    }
    try:
        return t[effect_id]()
    except (KeyError, ZeroDivisionError):
        return CATALOG[effect_id].story


def resolution(runs):
    """Smallest non-zero step of x (m) and theta (rad) in the data: the encoder resolution seen."""
    out = {}
    for key in ('x', 'theta'):
        d = np.abs(np.concatenate([np.diff(getattr(r, key)) for r in runs]))
        d = d[d > 1e-12]
        out[key] = float(np.min(d)) if d.size else 0.0
    return out


def candidate_ids(model, include=None, exclude=()):
    unknown = [e for e in list(include or ()) + list(exclude) if e not in CATALOG]
    if unknown:
        raise ValueError(f'unknown effect(s) {unknown}; known: {", ".join(CATALOG)}')
    ids = [e for e in (include or CATALOG) if e not in NOT_CANDIDATES and not model.has(e)
           and e not in exclude]
    unknown = [e for e in ids if e not in CATALOG]
    if unknown:
        raise ValueError(f'unknown effect(s) {unknown}; known: {", ".join(CATALOG)}')
    return ids


def fit_candidate(session, base_fit, effect_id, scales, max_iter=20):
    """Add ``effect_id`` to the baseline fit's model and estimate it with the free parameters."""
    model = base_fit.model
    pts = starts(effect_id, scales, session.dt)
    free = list(model.free)
    eff_names = [f'{effect_id}.{k}' for k in pts[0]]
    disc = [n for n in eff_names if n in DISCRETE]
    cont = [n for n in eff_names if n not in DISCRETE]
    best = None
    if disc:
        # grid over the discrete parameter, the others at their starting values; then LM on the rest
        costs = []
        for p in pts:
            m = model.with_effects(make_effect(effect_id, **{k: v for k, v in p.items()}))
            f = session.fit(m, names=(), s0=base_fit.s0)
            costs.append(f.sse)
        p = pts[int(np.argmin(costs))]
        m = model.with_effects(make_effect(effect_id, **p))
        best = session.fit(m, names=tuple(free + cont + disc), s0=base_fit.s0,
                           bounds={**bounds(effect_id, scales), **around(m, disc, session.dt)},
                           max_iter=max_iter)
    else:
        first = pts[0]
        m = model.with_effects(make_effect(effect_id, **first))
        fv = [model.get(n) for n in free]
        st = [np.array(fv + [p[k.split('.', 1)[1]] for k in cont]) for p in pts[1:]]
        best = session.fit(m, names=tuple(free + cont), starts=st, s0=base_fit.s0,
                           bounds=bounds(effect_id, scales), max_iter=max_iter, profile=tuple(free))
    return best


SCAN = {'belt_backlash.gap': tuple(float(k) for k in np.geomspace(1 / 3, 3.0, 11))}
"""Parameters whose cost on all estimation windows has a valley per start region, and the
multiples of the screening estimate (about 1.25 x apart) every refinement starts from, each scored
with the model's other parameters profiled (:meth:`.session.Session.fit`, ``starts``). Why: the
screening's every-k-th window can favour another valley than all windows do. A 3.6 mm belt play
(hybrid engine, seed 200006) screened at 6.3 mm, whose LM on all windows stopped at 4.95 mm (cost
0.51 of the baseline's), while the cost on all windows is lowest near 3.9 mm (0.44)."""


def scan_starts(model, names, eid):
    """Starting vectors (values of ``names``, as in ``model``) for the refinement of ``eid``: each
    of its :data:`SCAN` parameters at the multiples of its value, the others as they are."""
    base = np.array([model.get(n) for n in names], float)
    out = []
    for n, ks in SCAN.items():
        if n.split('.', 1)[0] != eid or n not in names:
            continue
        i = names.index(n)
        for k in ks:
            if k != 1.0:
                v = base.copy()
                v[i] *= k
                out.append(v)
    return out


def refine(session, f, eid, scales, s0, names=None, bounds_=None, polish=None):
    """Refit the screened (or grid) fit ``f`` of candidate ``eid`` on all of ``session``'s
    windows: LM from its estimates (and from the :data:`SCAN` starts around them, the other
    parameters profiled), then the profile polish of its dry-friction levels."""
    names = tuple(f.names if names is None else names)
    st = scan_starts(f.model, names, eid)
    own = {f'{eid}.{p.name}' for p in CATALOG[eid].params}
    profile = tuple(n for n in names if n not in own) if st else None
    return session.fit(f.model, names=names, bounds=bounds(eid, scales) if bounds_ is None else bounds_,
                       s0=s0, starts=st, profile=profile or None,
                       polish=[n for n in NONSMOOTH if n in names] if polish is None else polish)


def around(model, names, dt):
    """Bounds of a gridded parameter's refinement: one grid step either side of its value."""
    return {n: (max(model.get(n) - dt, 0.0), model.get(n) + dt) for n in names}


TOP_K = 3
"""Candidates refitted on all estimation windows after the screening (plus their aliases)."""
SCREEN_MIN_WINDOWS = 60
SCREEN_WINDOWS = 50
SCREEN_ITER = 6
"""Screening uses every k-th window, about this many."""


def _evidence(session, base_fit, f, eid, base_val, refined):
    score = 1.0 - f.sse / base_fit.sse if base_fit.sse > 0 else 0.0
    val = session.prediction(f.model)
    gain = None
    if val is not None and base_val is not None and base_val['sse'] > 0:
        gain = 1.0 - val['sse'] / base_val['sse']
    eff_params = {f'{eid}.{p.name}': float(f.model.get(f'{eid}.{p.name}')) for p in CATALOG[eid].params}
    std = {k: f.std.get(k) for k in eff_params}
    converged, message = bool(f.converged), f.message
    if score < -0.01:   # adding an effect cannot make the best fit worse: the estimator failed
        converged = False
        message = ('the fit is worse than without the effect: the estimator did not reach this '
                   'effect\'s minimum (non-smooth cost); ' + message)
    return {'effect': eid, 'score': float(score), 'delta_bic': float(f.bic() - base_fit.bic()),
            'heldout_gain': gain, 'heldout_fit_pct': None if val is None else val['fit_pct'],
            'cv_gain': None, 'cv_fold_gains': [], '_val_sse': None if val is None else val['sse'],
            'params': eff_params, 'std': std,
            'free_params': {k: v for k, v in f.params.items() if k not in eff_params},
            'converged': converged, 'message': message, 'iterations': f.iterations,
            'refined': refined, 'explanation': explanation(eid, f.params, f.model),
            'story': CATALOG[eid].story, '_fit': f}


def rank(session, base_fit, effect_ids, scales, base_val=None):
    """Fit every candidate and return their evidence dicts, best first (see module docstring).

    Two stages: every candidate is screened (multi-start from its grid) on every other
    estimation window; the TOP_K best (and their declared aliases) are then refitted on all
    windows from their screening estimates. Unrefined candidates keep their screening numbers
    (``refined`` False) and rank after the refined ones.
    """
    step = max(2, int(np.ceil(len(session.W) / SCREEN_WINDOWS)))
    screen = session.subset(step) if len(session.W) >= SCREEN_MIN_WINDOWS else session
    base_s = screen.fit(base_fit.model, s0=base_fit.s0) if screen is not session else base_fit
    screened = []
    for eid in effect_ids:
        session.progress(f'screening {eid}')
        f = fit_candidate(screen, base_s, eid, scales, max_iter=SCREEN_ITER if screen is not session else 20)
        screened.append((f.bic() - base_s.bic(), eid, f))
    screened.sort(key=lambda t: t[0])
    top = [eid for _, eid, _ in screened[:TOP_K]]
    for eid in list(top[:1]):
        top += [a for a in CATALOG[eid].aliases if a in effect_ids and a not in top]
    if screen is not session:
        top += [eid for eid in _best_predicting(screen, base_s, screened) if eid not in top]
    out = []
    for dbic, eid, f in screened:
        if screen is not session and eid in top:
            session.progress(f'refining {eid}')
            f = refine(session, f, eid, scales, base_fit.s0)
            out.append(_evidence(session, base_fit, f, eid, base_val, True))
        else:
            c = _evidence(session, base_fit if screen is session else base_s, f, eid, base_val,
                          screen is session)
            out.append(c)
    if screen is not session:
        session.n_sim += screen.n_sim
    for c in out:
        c['_dr'] = _residual_vector(session if c['refined'] else screen, c['_fit'])
    r_base = {id(session): _residual_vector(session, base_fit), id(screen): _residual_vector(screen, base_s)}
    for c in out:
        c['_dr'] = r_base[id(session if c['refined'] else screen)] - c['_dr']
    folds = session.folds() if base_val is not None else []
    if folds:
        _cross_validate(session, base_fit, [c for c in out if c['refined']], base_val, folds, scales)
    out = _order(out)
    _flag_alike(out)
    for c in out:
        c['worth_adding'] = worth(c)
        c['estimate_notes'] = estimate_notes(c['effect'], c['params'], c['_fit'].model, scales, session.dt)
    return out


TOP_PRED = 2
"""Screened candidates that predict the estimation runs best, refined as well as the TOP_K."""


def _best_predicting(screen, base_s, screened):
    """The TOP_PRED screened candidates whose k-step prediction error on the estimation runs is
    lowest, where it is below the baseline's. Why beside the screening BIC: with dry friction
    the estimation cost and the prediction error can disagree after a few iterations (a pivot
    Stribeck fit still above the baseline's cost while it already predicts 70 % better), and
    the ranking is by prediction error (held-out runs, never looked at here)."""
    base = screen.prediction(base_s.model, which='est')
    if base is None or not base['sse'] > 0:
        return []
    sse = []
    for _, eid, f in screened:
        v = screen.prediction(f.model, which='est')
        if v is not None and np.isfinite(v['sse']) and v['sse'] < base['sse']:
            sse.append((v['sse'], eid))
    return [eid for _, eid in sorted(sse)[:TOP_PRED]]


CV_TIE = 0.02
"""Candidates whose cross-validated held-out gains differ by less than this are ordered by BIC,
except that a candidate with more parameters never goes ahead of a simpler one that predicts the
held-out runs at least as well (parsimony: its extra parameter buys nothing out of sample; e.g. a
Stribeck law whose Stribeck speed runs to the top of its search is Coulomb friction to the data)."""
CV_ITER = 8


def _cross_validate(session, base_fit, cands, base_val, folds, scales):
    """Held-out error across folds: the baseline and every candidate refitted on each fold's
    estimation runs (from the estimates of the main split) and scored on its held-out runs.
    ``cv_gain`` = 1 - (sum of the candidate's held-out SSEs) / (the baseline's); the main split
    counts as the first fold. The weights are the main session's, so the SSEs add up."""
    base_sse = [base_val['sse']]
    for f in folds:
        b = f.fit(base_fit.model, max_iter=CV_ITER)
        v = f.prediction(b.model)
        base_sse.append(v['sse'] if v is not None else 0.0)      # a NaN here: see cv_score
    for c in cands:
        fit = c['_fit']
        sse = [c['_val_sse'] if c['_val_sse'] is not None else base_sse[0]]
        for f in folds:
            session.progress(f'cross-validating {c["effect"]}')
            cf = f.fit(fit.model, names=fit.names, bounds=bounds(c['effect'], scales), max_iter=CV_ITER)
            v = f.prediction(cf.model)
            # a fold whose prediction diverged (non-finite) is the worst possible, not a NaN gain:
            # a NaN sorted first (50 Hz campaign, PyBullet input delay 100004: pole_viscous ranked
            # first on a NaN, the delay's 99.999 % behind it, "nothing needed")
            sse.append(np.inf if v is not None and not np.isfinite(v['sse']) else (v['sse'] if v is not None else 0.0))
        c['cv_gain'], c['cv_fold_gains'] = cv_score(base_sse, sse)
    session.absorb(folds)


def cv_score(base_sse, cand_sse):
    """(cv_gain, gain per fold) of a candidate from its held-out SSEs and the baseline's, fold by
    fold. A fold where the *baseline's* prediction diverged (non-finite SSE) has no reference to
    measure a gain against: it is left out of both sums and its gain is None (counted in it, a
    NaN would sort anywhere and an infinite reference would make any candidate look perfect).
    A candidate that diverges where the baseline did not keeps its infinite SSE: the worst gain."""
    ok = [bool(np.isfinite(b)) for b in base_sse]
    total = sum(b for b, k in zip(base_sse, ok) if k)
    mine = sum(a for a, k in zip(cand_sse, ok) if k)
    gain = float(1.0 - mine / total) if total > 0 else 0.0
    folds = [None if not k else (float(1.0 - a / b) if b > 0 else 0.0)
             for a, b, k in zip(cand_sse, base_sse, ok)]
    return gain, folds


def _order(cands, parsimony=True):
    """Refined candidates first, by cross-validated held-out gain (else the main split's held-out
    gain, else BIC); neighbours within CV_TIE of each other are ordered by BIC (see CV_TIE;
    ``parsimony`` False: by BIC alone, the rule before it, for bench/ranking_rules.py)."""
    def gain(c):
        g = c['cv_gain'] if c['cv_gain'] is not None else c['heldout_gain']
        g = -c['delta_bic'] * 1e-9 if g is None else g
        return g if np.isfinite(g) else -np.inf     # a diverged candidate ranks last, never first
    refined = sorted([c for c in cands if c['refined']], key=lambda c: -gain(c))
    for _ in range(len(refined)):
        swapped = False
        for i in range(len(refined) - 1):
            a, b = refined[i], refined[i + 1]
            simpler_and_better = parsimony and len(a['params']) < len(b['params']) and gain(a) >= gain(b)
            if gain(a) - gain(b) < CV_TIE and b['delta_bic'] < a['delta_bic'] and not simpler_and_better:
                refined[i], refined[i + 1] = b, a
                swapped = True
        if not swapped:
            break
    rest = sorted([c for c in cands if not c['refined']], key=lambda c: c['delta_bic'])
    return refined + rest


NOMINAL_SCAN = (0.8, 0.9, 1.1, 1.2)
"""Starts of an explicitly freed nominal value (``fit --free``, the ladder's), times the model's,
beside the documents' alternatives. Why: from the model's value alone LM stopped at once on the
thesis' runs ("no decrease along the damped Gauss-Newton direction": the origin correction makes
the cost piecewise smooth), and ``--free pole_inertia`` reported the documented 1.80e-3 unmoved,
where 1.5e-3 fits the estimation windows 0.4 % better (gain profiled)."""


def fit_nominal(session, base_fit, name, max_iter=20, scan=False):
    """Free the parameter of nominal candidate ``name`` (:mod:`.nominal`) beside the model's free
    ones and fit it within its prior range, from the model's value and the documents'
    alternatives (the others profiled out at each); with ``scan`` also from :data:`NOMINAL_SCAN`
    times the model's value (within the range). Returns (the model with it free and its prior in
    ``meta``, the Fit)."""
    from . import nominal
    c = nominal.BY_NAME[name]
    free = [n for n in base_fit.model.free if n != c.param]
    m = nominal.nominal_candidate(base_fit.model, name)
    fv = [base_fit.model.get(n) for n in free]
    values = list(m.meta['starts'].get(c.param, []))
    if scan:
        lo, hi = m.meta['bounds'][c.param]
        here = float(base_fit.model.get(c.param))
        values += [here * k for k in NOMINAL_SCAN if lo <= here * k <= hi]
    st = [np.array(fv + [v]) for v in values]
    f = session.fit(m, names=tuple(free + [c.param]), starts=st, s0=base_fit.s0, bounds=m.meta['bounds'],
                    max_iter=max_iter, profile=tuple(free) if st else None)
    return m, f


def rank_nominal(session, base_fit, scales, base_val=None):
    """The "this nominal value is wrong" candidates (:mod:`.nominal`) beside the effects: each
    frees one documented parameter (with the model's free ones), starts from the documents'
    alternatives, is fitted on the estimation windows and scored on the held-out ones like an
    effect. Returns their evidence dicts, best held-out gain first."""
    from . import nominal
    out = []
    free = list(base_fit.model.free)
    for name in nominal.fittable():
        c = nominal.BY_NAME[name]
        if c.param in free:
            continue
        session.progress(f'nominal value: {name}')
        m, f = fit_nominal(session, base_fit, name, max_iter=SCREEN_ITER)
        val = session.prediction(f.model)
        gain = (1.0 - val['sse'] / base_val['sse']) if val is not None and base_val and base_val['sse'] > 0 else None
        value = float(f.model.get(c.param))
        lo, hi = m.meta['bounds'][c.param]
        out.append({'candidate': name, 'param': c.param, 'unit': c.unit, 'value': value,
                    'std': f.std.get(c.param), 'nominal': float(base_fit.model.get(c.param)),
                    'document_value': c.document_value, 'document_sigma': c.document_sigma,
                    'source': c.source, 'delta_bic': float(f.bic() - base_fit.bic()), 'heldout_gain': gain,
                    'free_params': {k: v for k, v in f.params.items() if k != c.param},
                    'at_bound': bool(np.isclose(value, lo, rtol=1e-3) or np.isclose(value, hi, rtol=1e-3)),
                    'unmoved': bool(np.isclose(value, float(base_fit.model.get(c.param)), rtol=1e-9, atol=0)),
                    'story': c.story, 'alike': list(c.look_alikes), 'tell_apart': c.tell_apart,
                    'converged': bool(f.converged)})
    out.sort(key=lambda c: -(c['heldout_gain'] if c['heldout_gain'] is not None else -c['delta_bic'] * 1e-9))
    return out


def estimate_notes(eid, params, model, scales, dt):
    """Where each estimate of effect ``eid`` sits: on a bound of the search, or still on a point of
    its starting grid (the optimiser did not move it): {param: note}."""
    notes = {}
    g = grid(eid, scales, dt)
    b = bounds(eid, scales)
    for k, v in params.items():
        name = k.split('.', 1)[1]
        lo, hi, _ = model.bounds(k) if k in model.param_names() else (-np.inf, np.inf, None)
        if k in b:
            lo, hi = max(lo, b[k][0]), min(hi, b[k][1])
        if np.isclose(v, lo, rtol=1e-3, atol=0) or np.isclose(v, hi, rtol=1e-3, atol=0):
            notes[k] = f'at the bound of its search ({lo:.3g}..{hi:.3g}): the data push it there'
        elif any(np.isclose(v, gv, rtol=1e-6, atol=0) for gv in g.get(name, ())):
            notes[k] = 'on a point of its starting grid: the optimiser did not move it'
    return notes


HINT_GAIN = 0.05
"""A best candidate that is not worth adding but removes more than this share of the held-out error
is reported as seen below the margin (:func:`below_margin`)."""


def below_margin(ranked):
    """The best candidate when it is not worth adding yet removes more than :data:`HINT_GAIN` of
    the held-out error: {effect, gain, margin, experiment}, else None. A hint, not a finding: the
    margin was fixed before the campaign (with dry friction one model's held-out error moves by
    about 10 % under tiny parameter changes), and between 5 and 20 % the campaign's best candidate
    is the wrong effect about as often as the right one (docs/diagnosis.md); the experiment that
    makes the effect large settles it."""
    if not ranked or ranked[0]['worth_adding']:
        return None
    c = ranked[0]
    g = c['cv_gain'] if c['cv_gain'] is not None else c['heldout_gain']
    if g is None or g <= HINT_GAIN:
        return None
    eff = CATALOG[c['effect']]
    return {'effect': c['effect'], 'gain': float(g), 'margin': HELDOUT_MARGIN,
            'experiment': eff.tell_apart or ''}


def worth(c):
    """Worth adding: removes more than HELDOUT_MARGIN of the held-out error across the folds.
    Where the runs were not cross-validated, the single split's held-out gain must clear the
    margin and the BIC must fall by BIC_MARGIN as well; without held-out data, the BIC and the
    score. Why the cross-validated gain alone, with the BIC only as the ranking's tie-breaker:
    the estimation cost lets every window's origin move, and after a first effect is added a
    second one's true law can cost more on the estimation windows than the model without it
    while it predicts every held-out fold far better (ladder campaign, cart_bias_force +
    pole_stribeck: cv_gain 66 %, the size right, BIC +815). On the 312 stored single-effect
    diagnoses of the campaigns the BIC condition never refused a candidate whose cv_gain cleared
    the margin, so nothing there changes."""
    g = c['cv_gain']
    if g is not None:
        return g > HELDOUT_MARGIN
    if c['delta_bic'] > -BIC_MARGIN:
        return False
    g = c['heldout_gain']
    if g is None:
        return c['score'] > SCORE_MARGIN
    return g > HELDOUT_MARGIN


def _residual_vector(session, fit):
    from .prediction import Predictor
    pred = Predictor(fit.model, (), dt=session.dt)
    yhat, _ = pred.predict(session.W, fit.s0, np.zeros((1, 0)))
    session.n_sim += pred.n_sim
    e = np.where(session.W.fit_mask[:, :, None], (yhat - np.nan_to_num(session.W.y)) * session.weights, 0.0)
    return e.ravel()


DRY = ('coulomb', 'stribeck', 'deadband')


PAIRS = {
    frozenset(('actuator_asymmetry', 'cart_bias_force')): CATALOG['actuator_asymmetry'].tell_apart,
    frozenset(('cart_spring', 'cart_bias_force')): CATALOG['cart_spring'].tell_apart,
    frozenset(('pole_angle_offset', 'cart_bias_force')):
        ('both keep a balanced cart off its set-point; with the motor off let the pole hang at rest '
         'and read its angle: it reads pi (180 deg) plus an offset of the encoder zero, and exactly pi '
         'under a bias force (which instead pulls a free cart one way along the rail)'),
    frozenset(('rail_tilt', 'pole_angle_offset')): CATALOG['rail_tilt'].tell_apart,
    frozenset(('rail_tilt', 'cart_bias_force')): CATALOG['rail_tilt'].tell_apart,
    frozenset(('actuator_lag', 'input_delay')):
        ('the drive timing diagnose reads off the positions (drive_timing: a delay or a lag, whichever '
         'bends the motion where it bends) tells them apart where each command step moves the cart by '
         'several encoder counts; where it reads nothing, a PWM sine sweep up to a few tens of Hz with '
         'the cart held near the middle (a lag attenuates the drive as 1/sqrt(1 + (2 pi f tau)^2), a '
         'delay only shifts its phase), or a PWM step logged at 1 kHz or faster (a lag builds the force '
         'up, a delay holds it off and then applies it all)'),
}
"""Experiments that separate pairs the catalog does not declare as aliases but the data often
cannot tell apart."""


def _tell_apart(a, b):
    """The experiment that separates effects a and b: the catalog's, else one from their laws."""
    if frozenset((a, b)) in PAIRS:
        return PAIRS[frozenset((a, b))]
    t = CATALOG[a].tell_apart or CATALOG[b].tell_apart
    if t and (b in CATALOG[a].aliases or a in CATALOG[b].aliases):
        return t
    dry = [any(k in e for k in DRY) for e in (a, b)]
    if dry[0] != dry[1]:
        return ('runs at clearly different speeds (slow and fast pushes or swings, and rests): viscous '
                'resistance grows with speed, dry friction does not and holds the body at rest')
    # (an effect's own tell_apart is about its declared aliases, not about this pair)
    return 'an experiment exciting the two effects differently (other amplitudes, speeds or rest phases)'


def _flag_alike(cands):
    """Mark pairs the data can hardly tell apart: a declared alias or a nearly identical
    correction of the residual (cosine > 0.9) with a close score, or - for effects acting on the
    same body - the same share of the held-out error removed (within HELDOUT_ALIKE)."""
    for c in cands:
        c['alike'] = []
    for i, a in enumerate(cands):
        for b in cands[i + 1:]:
            if a['refined'] != b['refined']:
                continue
            na, nb = np.linalg.norm(a['_dr']), np.linalg.norm(b['_dr'])
            cos = float(a['_dr'] @ b['_dr'] / (na * nb)) if na > 0 and nb > 0 else 0.0
            close = a['score'] > 0 and b['score'] >= 0.7 * a['score']
            declared = b['effect'] in CATALOG[a['effect']].aliases or a['effect'] in CATALOG[b['effect']].aliases
            ha, hb = a['heldout_gain'], b['heldout_gain']
            same_body = CATALOG[a['effect']].kind == CATALOG[b['effect']].kind
            held = (same_body and ha is not None and hb is not None and ha > HELDOUT_MARGIN
                    and hb > HELDOUT_MARGIN and abs(ha - hb) <= HELDOUT_ALIKE)
            if (close and (declared or cos > 0.9)) or held:
                tell = _tell_apart(a['effect'], b['effect'])
                for x, y in ((a, b), (b, a)):
                    x['alike'].append({'effect': y['effect'], 'similarity': cos, 'declared_alias': bool(declared),
                                       'same_heldout_gain': bool(held), 'tell_apart': tell})


def public(c):
    """A candidate dict without the private arrays (JSON-ready)."""
    return {k: v for k, v in c.items() if not k.startswith('_')}
