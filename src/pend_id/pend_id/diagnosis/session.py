"""One diagnosis session: the data split, the windows, the weights, and the model fits on them.

* **Split**: runs are divided into estimation and held-out (validation) data once, here, and every
  fit and every ranking uses the estimation part only; held-out fits are reported separately.
  With three runs or more, every third run (the 3rd, 6th, ...) is held out; with fewer, each run's
  last 30 % is held out (a later segment).
* **Estimation** (:meth:`Session.fit`): multiple shooting over consecutive ``horizon_s`` windows
  with the window initial states as nuisance unknowns (:mod:`.estimate`).
* **Prediction fits** (:meth:`Session.prediction`): the state at each window origin is fitted on
  the ``lookback_s`` seconds before it, then the model predicts ``horizon_s`` ahead; the fit in %
  ((1 - NRMSE) * 100, :func:`pend_id.identification.metrics.fit_pct`) is computed on these unseen samples.
* **Weights**: the x and theta residuals are divided by the RMS residual of the first model fitted
  in the session (so both signals weigh alike and costs of all candidates are comparable).
"""
from dataclasses import dataclass
import math

import numpy as np

from pend_plant.model import load_model

from ..identification.metrics import fit_pct
from .estimate import Problem, corrected_states, initial_states, solve, solve_states
from .defaults import DEFAULT_STATES, LOOKBACK_S, STATES
from .prediction import SIDE_SAMPLES, Predictor, make_windows

PREDICTION_ORIGIN_ITERS = 10
"""``states='refitted'``: Levenberg-Marquardt steps of each prediction window's origin, a free
unknown fitted on the window's lookback and started from the smoothed state (:meth:`Session.prediction`).

Why free there while the estimation windows keep the smoothed origins corrected within their prior:
a prediction is scored only after its lookback, so an origin fitted there cannot absorb the error
being scored, and the model in hand must be allowed its own best start. A model with dry friction
at the pivot is discontinuous in its start (the pole sticks at a reversal or slides through it),
and with angle noise beside the friction band the prior-bounded linear correction leaves it on the
wrong side: on the campaign's two pivot-Stribeck misses the true law then predicted the held-out
runs 21 % worse than the nominal model (hybrid seed 100010) and removed only 33 % of the error
(PyBullet 100005); with free origins 23 % and 53 % (on 100010 the model without friction scores
within 1 % of where it was). Started from the smoothed state, ten steps suffice (three do not:
100010's true law -31 %); the continuation of :func:`.estimate.initial_states` is not needed. The
default since its campaign met the criterion written before it (docs/diagnosis.md, "Prediction
origins refitted on the lookback"); it costs ``diagnose`` about a quarter more window simulations."""


def split_runs(runs, holdout=True):
    """(estimation runs, held-out runs). See the module docstring for the rule."""
    runs = list(runs)
    if not holdout:
        return runs, []
    if len(runs) >= 3:
        return ([r for i, r in enumerate(runs) if i % 3 != 2], [r for i, r in enumerate(runs) if i % 3 == 2])
    est, val = [], []
    for r in runs:
        n = len(r.t)
        k = int(round(0.7 * n))
        est.append(r.segment(0, k + 1))
        val.append(r.segment(k, n))
    return est, val


def fold_splits(runs):
    """The other hold-out groups besides :func:`split_runs`'s, for cross-validation: with three
    runs or more the runs are in three groups by position (i mod 3) and each group is held out in
    turn (split_runs holds out group 2); with two, each run is held out in turn; with one, none.
    Returns [(estimation runs, held-out runs)] for the folds other than split_runs'."""
    runs = list(runs)
    if len(runs) >= 3:
        return [([r for i, r in enumerate(runs) if i % 3 != g], [r for i, r in enumerate(runs) if i % 3 == g])
                for g in (0, 1)]
    if len(runs) == 2:
        return [([runs[1]], [runs[0]]), ([runs[0]], [runs[1]])]
    return []


@dataclass
class Fit:
    """A fitted model: ``model`` (with the estimates set), ``names`` estimated, ``params``,
    ``std`` (1 sigma, Jacobian), ``sse`` (weighted, estimation windows), ``n_residuals``,
    ``converged``, ``message``, ``iterations``, ``s0`` (window initial states)."""

    model: object
    names: tuple
    params: dict
    std: dict
    sse: float
    n_residuals: int
    converged: bool
    message: str
    iterations: int
    s0: np.ndarray

    def bic(self):
        n = self.n_residuals
        return n * math.log(max(self.sse, 1e-300) / n) + len(self.names) * math.log(n)


def param_scale(model, name):
    """A typical magnitude of a model parameter, for scaling the estimator."""
    v = abs(model.get(name))
    if v > 0:
        return v
    lo, hi, _ = model.bounds(name)
    return max(abs(lo), abs(hi), 1.0) * 1e-3


class Session:
    """Data, windows and weights of one diagnosis of ``runs`` (list of Run) against models.

    ``horizon_s``: estimation window length (s); ``dt``: the estimator's RK4 step (s, divides Ts);
    ``holdout``: split off validation data; ``nuisance=False``: initial states fixed at the
    measured ones (ablation, not for use); ``progress``: callable(str) for long work; ``timing``:
    origins smoothed with the drive's timing read off the data (False: an ablation).
    """

    def __init__(self, runs, *, horizon_s=0.25, dt=2.5e-3, holdout=True, nuisance=None,
                 lookback_s=LOOKBACK_S, progress=None, states=DEFAULT_STATES, timing=True):
        if not runs:
            raise ValueError('no runs')
        if states not in STATES:
            raise ValueError(f"states must be one of {', '.join(STATES)}, not {states!r}")
        self.states = states
        self.smoothed = states in ('smoothed', 'refitted')
        self.refit_origins = states == 'refitted'
        self.timing = timing
        nuisance = (states == 'estimated') if nuisance is None else nuisance
        self.runs = list(runs)
        self.horizon_s = horizon_s
        self.dt = dt
        self.nuisance = nuisance
        self.lookback_s = lookback_s
        self.progress = progress or (lambda msg: None)
        self.est_runs, self.val_runs = split_runs(self.runs, holdout)
        self.W = make_windows(self.est_runs, horizon_s, smoothed=self.smoothed, timing=timing)
        self.weights = None
        self.search_bounds = {}
        """Bounds every fit applies to the parameters it frees (a call's own ``bounds`` win):
        where the search of an added effect's parameters stays once a later step frees them
        again (:func:`.candidates.bounds`: a Stribeck speed within the speeds the data reach)."""
        self.n_sim = 0
        self._val_windows = {}
        self._s0_cache = None
        self._idx = None

    def folds(self):
        """Sessions on the other cross-validation splits (:func:`fold_splits`), with this session's
        weights and settings; their simulation counts are added back by :meth:`absorb`."""
        import copy
        out = []
        for est, val in fold_splits(self.runs):
            f = copy.copy(self)
            f.est_runs, f.val_runs = est, val
            f.W = make_windows(est, self.horizon_s, smoothed=self.smoothed, timing=self.timing)
            f._val_windows = {}
            f._idx = None
            f.n_sim = 0
            out.append(f)
        return out

    def absorb(self, others):
        self.n_sim += sum(o.n_sim for o in others)
        for o in others:
            o.n_sim = 0

    def subset(self, step):
        """A view on every ``step``-th estimation window (same weights, held-out data, counters
        added back to this session by :meth:`merge_counts`)."""
        import copy
        sub = copy.copy(self)
        sub._idx = np.arange(0, len(self.W), step)
        sub.W = self.W.subset(sub._idx)
        sub.n_sim = 0
        sub._parent = self
        return sub

    # --------------------------------------------------------------------------------- weights
    def set_weights_from(self, model):
        """Weights from the RMS residual of ``model`` (its free parameters at their values)."""
        model = load_model(model)
        pred = Predictor(model, (), dt=self.dt)
        w0 = np.array([1.0 / 1e-3, 1.0 / 1e-2])
        prob = Problem(pred, self.W, w0, np.zeros(0), nuisance=self.nuisance)
        s0, _ = initial_states(prob, np.zeros(0), self.W.s0) if self.nuisance else solve_states(
            prob, np.zeros(0), _measured(self.W))
        yhat, _ = pred.predict(self.W, s0, np.zeros((1, 0)))
        self.n_sim += pred.n_sim
        e = np.where(self.W.fit_mask[:, :, None], yhat - np.nan_to_num(self.W.y), np.nan)
        rms = np.sqrt(np.nanmean(e ** 2, axis=(0, 1)))
        floor = np.array([1e-5, 1e-4])
        self.weights = 1.0 / np.maximum(rms, floor)
        self._s0_cache = s0
        return self.weights

    # ------------------------------------------------------------------------------------ fit
    def fit(self, model, names=None, *, starts=(), max_iter=20, s0=None, bounds=None, profile=None,
            polish=()):
        """Estimate ``names`` (default: the model's free parameters) of ``model``.

        ``starts``: extra starting vectors (values of ``names``): each is scored by its projected
        cost (initial states re-fitted, then a short LM) and LM starts from the best of them and
        the model's values. ``profile``: the names that short LM adjusts (default: all). Giving the
        smooth ones (e.g. ``actuator.gain``) makes the starts a grid over the others with the
        smooth parameters profiled out: a dry-friction level and the gain trade against each other
        (friction eats drive), so a friction level scored at the gain of a model without friction
        looks much worse than it is, and a short LM from there cannot walk out of the stick-slip
        valley it starts in. ``polish``: non-smooth parameters (dry friction levels) refined after
        LM by :func:`_polish` (LM stalls on their stick-slip ridge: see there).
        """
        model = load_model(model)
        names = tuple(model.free if names is None else names)
        if self.weights is None:
            self.set_weights_from(model)
        bounds = {**self.search_bounds, **(bounds or {})}
        pred = Predictor(model, names, dt=self.dt)
        values = np.array([model.get(n) for n in names], float)
        lo = np.array([model.bounds(n)[0] for n in names], float)
        hi = np.array([model.bounds(n)[1] for n in names], float)
        for i, n in enumerate(names):
            if bounds and n in bounds:
                lo[i] = max(lo[i], bounds[n][0])
                hi[i] = min(hi[i], bounds[n][1])
        scale = np.array([param_scale(model, n) for n in names], float)
        prob = Problem(pred, self.W, self.weights, values, None, scale, lo, hi, nuisance=self.nuisance)
        # Initial states start from the data (by continuation on the horizon) - states fitted for
        # another model are poor starts once dry friction makes the cart stick - and, given
        # ``s0`` (the states of a related fit), each window keeps the better of the two.
        tried = []   # (projected cost, parameters, states) of every start
        for start in [values] + [np.asarray(v, float) for v in starts]:
            start = np.clip(start, lo, hi)
            if self.nuisance:
                s, c = initial_states(prob, start, self.W.s0)
                warm = self._warm(s0)
                if warm is not None:   # per window, keep the better of fresh and warm states
                    sw, cw = solve_states(prob, start, warm, max_iter=8)
                    s = np.where((cw < c)[:, None], sw, s)
                    c = np.minimum(c, cw)
            else:
                s, c = solve_states(prob, start, _measured(self.W))
            p_s, c = start, float(np.sum(c))
            if starts and names:   # multi-start: a short LM from every start
                if profile is None:
                    r = solve(prob, start, s, max_iter=3, rounds=1)
                    p_s, s, c = r.p, r.s0, r.cost
                else:
                    idx = [names.index(n) for n in profile]
                    p_s, s, c = _profiled(prob, start, idx, s)
            tried.append((c, p_s, s))
        _, best_p, best_s = min(tried, key=lambda t: t[0])
        if names and len(tried) > 1:
            res = self._best_of_starts(model, names, prob, tried, max_iter)
        else:
            res = solve(prob, best_p, best_s, max_iter=max_iter, tol=1e-4) if names else None
        if res is not None and polish:
            res = _polish(prob, res, [names.index(n) for n in polish if n in names])
        if res is None:
            s, c = solve_states(prob, np.zeros(0), best_s, max_iter=15)
            params, std, sse, conv, msg, it, s_fin = {}, {}, 2 * float(np.sum(c)), True, 'no free parameters', 0, s
            n_res = int(self.W.fit_mask.sum()) * 2
        else:
            params, std, sse, conv, msg, it, s_fin = (res.params, res.std, res.sse, res.converged, res.message,
                                                      res.iterations, res.s0)
            n_res = res.n_residuals
        self.n_sim += pred.n_sim
        fitted = model.with_params(params) if params else model
        return Fit(fitted, names, params, std, sse, n_res, conv, msg, it, s_fin)

    def _best_of_starts(self, model, names, prob, tried, max_iter):
        """LM from two starts - the lowest projected cost, and the lowest k-step prediction error
        on the estimation runs (:meth:`prediction` ``'est'``) - and the result whose prediction
        error on the estimation runs is lower.

        Why two criteria: the estimation cost lets every window's origin move, and a wrong basin
        (a Stribeck band as wide as every speed, a friction level near zero) can buy a lower cost
        with origins that absorb the effect, while it predicts worse from the smoothed origins; the
        true basin then starts second or worse. The held-out runs are never looked at here: the
        prediction error is the ranking's criterion (:mod:`.candidates`) on the estimation runs."""
        def pred_sse(p):
            v = self.prediction(model.with_params(dict(zip(names, map(float, p)))), which='est')
            return v['sse'] if v is not None and np.isfinite(v['sse']) else np.inf
        by_cost = min(range(len(tried)), key=lambda i: tried[i][0])
        scores = [pred_sse(t[1]) for t in tried]
        by_pred = int(np.argmin(scores))
        picks = [by_cost] + ([by_pred] if by_pred != by_cost and np.isfinite(scores[by_pred]) else [])
        results = [solve(prob, tried[i][1], tried[i][2], max_iter=max_iter, tol=1e-4) for i in picks]
        if len(results) == 1:
            return results[0]
        return min(results, key=lambda r: pred_sse(r.p))

    def _warm(self, s0):
        """Warm-start states for this session's windows (s0 of the parent session is sliced)."""
        if s0 is None:
            return None
        if len(s0) == len(self.W):
            return s0
        if self._idx is not None and len(s0) > self._idx.max():
            return s0[self._idx]
        return None

    # ----------------------------------------------------------------------------- prediction
    def _windows(self, which, horizon_s):
        key = (which, horizon_s)
        if key not in self._val_windows:
            runs = {'val': self.val_runs, 'est': self.est_runs, 'all': self.runs}[which]
            lookback = self.lookback_s
            self._val_windows[key] = make_windows(runs, horizon_s, lookback_s=lookback, stride_s=horizon_s,
                                                  smoothed=self.smoothed, timing=self.timing) if runs else None
        return self._val_windows[key]

    def prediction(self, model, horizon_s=None, which='val'):
        """H-step-ahead prediction of ``model`` on the held-out (``'val'``), estimation (``'est'``)
        or all (``'all'``) runs: a dict with fit_pct {x, theta} (%), sse (weighted), and the arrays
        (windows, yhat) for plots and regimes. None when there is no such data."""
        model = load_model(model)
        horizon_s = self.horizon_s if horizon_s is None else horizon_s
        W = self._windows(which, horizon_s)
        if W is None:
            return None
        if self.weights is None:
            self.set_weights_from(model)
        pred = Predictor(model, (), dt=self.dt)
        # The origins are fitted on the lookback alone, so the horizon is not simulated there (the
        # free origins of 'estimated' keep whole windows: its continuation's stages follow their length).
        Wo = W.head(max(W.lookback, SIDE_SAMPLES)) if W.lookback > 0 and not self.nuisance else W
        prob = Problem(pred, Wo, self.weights, np.zeros(0), nuisance=self.nuisance or self.refit_origins)
        if self.nuisance:
            s0, _ = initial_states(prob, np.zeros(0), W.s0)
        elif self.refit_origins:   # free origins on the lookback, from the smoothed ones (PREDICTION_ORIGIN_ITERS)
            s0, _ = solve_states(prob, np.zeros(0), W.s0, max_iter=PREDICTION_ORIGIN_ITERS)
        else:
            s0 = corrected_states(prob, np.zeros(0), _measured(W))
        yhat, X = pred.predict(W, s0, np.zeros((1, 0)))
        self.n_sim += pred.n_sim
        return prediction_summary(W, yhat, X, self.weights, horizon_s)


def _profiled(prob, p, idx, s0, max_iter=3):
    """Short LM over the parameters ``idx`` only (the others held at ``p``), then every window's
    state re-fitted from the data at the new values (they were fitted before the parameters moved,
    often far), the better kept per window. Returns (p, s0, cost)."""
    idx = np.asarray(idx, int)
    sub = Problem(prob.pred, prob.W, prob.w, prob.full(p)[0], prob.free[idx], prob.scale[idx],
                  prob.lower[idx], prob.upper[idx], nuisance=prob.nuisance)
    r = solve(sub, p[idx], s0, max_iter=max_iter, rounds=1)
    q = np.array(p, float)
    q[idx] = r.p
    if not prob.nuisance:
        return q, r.s0, r.cost
    fresh, cf = initial_states(prob, q, prob.W.s0)
    _, cw = solve_states(prob, q, r.s0, max_iter=0)
    return q, np.where((cf < cw)[:, None], fresh, r.s0), float(np.minimum(cf, cw).sum())


POLISH_STEP = 0.08
"""Relative step of the profile polish of a dry-friction level."""


def _polish(prob, res, cols, rounds=2):
    """Refine non-smooth parameters ``cols`` (indices into the free ones) of an LM result by a
    profile search: each is stepped by +-POLISH_STEP (relative) with the other parameters
    re-fitted (:func:`_profiled`), a parabola through the three profiled costs gives the next
    point, and the best point seen is kept. LM alone stalls short of the minimum of a friction
    level: its forward differences straddle stick-slip events and the window states, fitted at the
    current value, hold the cost on a ridge where the level and the actuator gain trade against
    each other. The states of every trial are re-fitted from the data, so the search sees the
    cost the final model has, not the one of states tuned to another value."""
    p, s, cost = res.p.copy(), res.s0, res.cost
    others = [i for i in range(len(p)) if i not in cols]
    moved = False
    for j in cols:
        for _ in range(rounds):
            if p[j] <= 0:
                break
            pts = [(0.0, p, s, cost)]
            for d in (POLISH_STEP, -POLISH_STEP):
                q = p.copy()
                q[j] = np.clip(p[j] * math.exp(d), prob.lower[j], prob.upper[j])
                pts.append((math.log(q[j] / p[j]),) + _profiled(prob, q, others, s) if others else
                           (math.log(q[j] / p[j]), q) + tuple(_states_cost(prob, q, s)))
            x = np.array([t[0] for t in pts])
            c = np.array([t[3] for t in pts])
            A = np.vstack([x ** 2, x, np.ones(3)]).T
            a, b, _ = np.linalg.lstsq(A, c, rcond=None)[0]
            if a > 0:
                v = float(np.clip(-b / (2 * a), -3 * POLISH_STEP, 3 * POLISH_STEP))
                if min(abs(v - xi) for xi in x) > 0.2 * POLISH_STEP:
                    q = p.copy()
                    q[j] = np.clip(p[j] * math.exp(v), prob.lower[j], prob.upper[j])
                    pts.append((v,) + _profiled(prob, q, others, s) if others else
                               (v, q) + tuple(_states_cost(prob, q, s)))
            k = int(np.argmin([t[3] for t in pts]))
            if k == 0:
                break
            _, p, s, cost = pts[k]
            moved = True
    if not moved:
        return res
    # tidy up with a short LM on everything (and its covariance), kept if no worse
    r = solve(prob, p, s, max_iter=3, rounds=1)
    if r.cost > cost:
        r.p, r.s0, r.cost = p, s, cost
        r.params = {n: float(v) for n, v in zip(prob.free_names, p)}
    r.iterations += res.iterations
    r.message = f'{r.message}; dry-friction level refined by a profile search'
    return r


def _states_cost(prob, q, s0):
    fresh, cf = initial_states(prob, q, prob.W.s0)
    _, cw = solve_states(prob, q, s0, max_iter=0)
    return np.where((cf < cw)[:, None], fresh, s0), float(np.minimum(cf, cw).sum())


def _measured(W):
    from .prediction import measured_initial_states
    return measured_initial_states(W)


def prediction_summary(W, yhat, X, weights, horizon_s):
    m = W.eval_mask
    y = W.y
    out = {'horizon_s': horizon_s, 'fit_pct': {}, 'n_samples': int(m.sum()), 'windows': W,
           'yhat': yhat, 'states': X}
    for c, key in enumerate(('x', 'theta')):
        out['fit_pct'][key] = float(fit_pct(y[:, :, c][m], yhat[:, :, c][m]))
    e = np.where(m[:, :, None], (yhat - np.nan_to_num(y)) * weights, 0.0)
    out['sse'] = float(np.sum(e ** 2))
    out['window_sse'] = np.sum(e ** 2, axis=(1, 2))
    return out
