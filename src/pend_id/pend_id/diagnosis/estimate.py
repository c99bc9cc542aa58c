"""Bounded Levenberg-Marquardt estimation of model parameters and window initial states.

Unknowns: the parameter vector p (a few named model parameters: free nominal ones such as
``actuator.gain`` and those of the effects being tested) and, for every window w, its initial
state s_w (4 values: the nuisance unknowns of multiple shooting). The weighted residual of window
w depends on p and s_w only, so the Gauss-Newton normal matrix is block-arrowhead: one 4x4 block
per window, coupled through p. Each iteration eliminates the window blocks (Schur complement,
i.e. variable projection of the initial states) and solves a small system in p, then
back-substitutes the state corrections: the cost is linear in the number of windows.

Jacobians are forward differences, all computed in ONE batched simulation per iteration (the
base run, 4 state perturbations and one perturbation per parameter, for every window). The
parameters are scaled by a typical magnitude, clipped to their bounds after each step.

Non-smooth effects (Coulomb, Stribeck, dead band, backlash) make the cost piecewise smooth: the
step acceptance test (the cost must fall) keeps LM monotone, and callers start it from the best
point of a coarse grid (:mod:`.candidates`). The result says whether LM converged (relative cost
decrease below ``tol``, or the step vanished) or why it stopped.

The parameter covariance is sigma^2 (J^T J)^-1 restricted to p (the inverse Schur complement),
sigma^2 = SSE / (residuals - unknowns). Residuals inside a window are correlated, so these
standard deviations are optimistic; they are reported as "+- 1 sigma (Jacobian)".
"""
from dataclasses import dataclass

import numpy as np

from .prediction import STATE_SCALE, measured_initial_states

STATE_STEP = 1e-3
"""Forward-difference step of the initial states, in units of STATE_SCALE."""
PARAM_STEP = 2e-2
"""Forward-difference step of the parameters, in units of their scale."""


@dataclass
class Result:
    """Outcome of :func:`solve`: parameters p (by name), initial states s0 (N, 4), cost
    0.5 * sum(weighted residual^2) over the fit masks, std (by name), convergence report."""

    params: dict
    p: np.ndarray
    s0: np.ndarray
    cost: float
    std: dict
    converged: bool
    iterations: int
    message: str
    n_residuals: int

    @property
    def sse(self):
        return 2.0 * self.cost


class Problem:
    """Weighted multiple-shooting residuals of windows ``W`` for predictor ``pred``.

    ``weights``: (2,) 1/sigma of x (1/m) and theta (1/rad); ``values``: values of all
    ``pred.names``; ``free``: indices of those estimated (the others stay at ``values``);
    ``scale``, ``lower``, ``upper``: per free parameter (model units). ``nuisance=False``
    freezes the initial states at the measured ones (the naive ablation); ``mask`` chooses the
    samples fitted: ``'fit'`` or ``'eval'``.
    """

    def __init__(self, pred, W, weights, values, free=None, scale=None, lower=None, upper=None, *,
                 nuisance=True, mask='fit'):
        self.pred = pred
        self.W = W
        self.w = np.asarray(weights, float)
        self.values = np.asarray(values, float)
        self.free = np.arange(len(self.values)) if free is None else np.asarray(free, int)
        nf = len(self.free)
        self.p0 = self.values[self.free]
        self.scale = np.ones(nf) if scale is None else np.asarray(scale, float)
        self.lower = np.full(nf, -np.inf) if lower is None else np.asarray(lower, float)
        self.upper = np.full(nf, np.inf) if upper is None else np.asarray(upper, float)
        self.nuisance = nuisance
        self.mask = (W.fit_mask if mask == 'fit' else W.eval_mask)
        self.y = np.nan_to_num(W.y)
        # smoothed origins are corrected within their uncertainty (see _project)
        self.project = (not nuisance) and W.smoothed and W.s0_std is not None
        self.project_samples = W.lookback if W.lookback > 0 else None
        """Samples the origin correction is fitted on: the lookback of prediction windows (the
        samples scored come after it), else the whole window (estimation)."""

    @property
    def free_names(self):
        return [self.pred.names[i] for i in self.free]

    def full(self, P):
        """Predictor value rows (M, len(names)) for free-parameter rows P (M, n_free)."""
        P = np.atleast_2d(P)
        out = np.repeat(self.values[None, :], P.shape[0], 0)
        out[:, self.free] = P
        return out

    def residual(self, yhat, idx=None):
        """Weighted, masked residuals (M, 2(n+1)) of predictions yhat (M, n+1, 2)."""
        idx = np.arange(len(self.W)) if idx is None else idx
        r = (yhat - self.y[idx]) * self.w
        r = np.where(self.mask[idx][:, :, None], r, 0.0)
        return np.nan_to_num(r, nan=0.0, posinf=1e6, neginf=-1e6).reshape(len(idx), -1)

    def evaluate(self, s0, p, idx=None):
        if self.project:
            return _jacobians(self, p, s0, with_params=False, sub=idx)[0]
        yhat, _ = self.pred.predict(self.W, s0, self.full(p[None, :]), idx=idx)
        return self.residual(yhat, idx)


PRIOR_INFLATION = 10.0
"""Factor on the smoother's standard deviations in the prior of the origin correction: the local
fits' residuals understate the error of a rate read off quantised, correlated samples, and a
prior that is too tight leaves the errors-in-variables bias (damping looks needed)."""


def _stuck_free(S, s0):
    """No correction of a rate that starts at exactly zero (the data stood still over the
    smoothing span: the body starts stuck): a perturbed rate would break it loose, a discontinuous
    sensitivity that no linear step can use."""
    S = S.copy()
    for c in (1, 3):
        S[s0[:, c] == 0.0, :, c] = 0.0
    return S


SECANT = 1.0
"""The sensitivity to the smoothed origin is a secant over SECANT times the smoother's standard
deviation (not a tangent): under stick-slip the trajectory's dependence on the initial rate has
kinks (a pole that sticks at once or a step later), a tangent at the origin sees one side of a
kink only and the correction then overshoots; the secant sees the average slope over the
origin's uncertainty, which is what the correction moves across."""


def _state_steps(prob, sub):
    """Forward-difference steps of the window states (len(sub), 4), physical units."""
    h = np.broadcast_to(STATE_STEP * STATE_SCALE, (len(sub), 4))
    if prob.project:
        h = np.maximum(h, SECANT * prob.W.s0_std[sub])
    return np.array(h)


def _fit_samples(prob, n1):
    k = prob.project_samples
    return (np.arange(n1) <= (n1 if k is None else k)).repeat(2)


def _project(prob, r0, S, idx, others=(), e=None):
    """Correct each window's smoothed initial state within its uncertainty: the state step d that
    minimises |r_fit + S_fit d|^2 + |(e + d) / std|^2 on the window's fitted samples (all of an
    estimation window, the lookback of a prediction window) (a Gauss-Newton step of a MAP
    estimate with the smoother's Gaussian prior; ``e`` is how far the current origin already is
    from the smoothed one, zero at the first step), applied to the whole window. Returns the
    corrected residuals with the prior's terms appended, for r0 and for each residual block in
    ``others`` (parameter perturbations: the same correction operator, the variable-projection
    Jacobian), the step, sqrt of the prior's precision and the fitted samples.

    Why: the smoothed rates carry noise (encoder counts, sensor noise); a prediction started from
    them grows that error, and a model with extra damping grows it less: without the correction
    damping looks needed where there is none (errors in variables)."""
    M, m = r0.shape
    fit = _fit_samples(prob, m // 2)
    std = np.maximum(PRIOR_INFLATION * prob.W.s0_std[idx], 1e-12)
    P = 1.0 / std ** 2
    e = np.zeros((M, 4)) if e is None else e
    Sf = S[:, fit, :]
    A = np.einsum('nmi,nmj->nij', Sf, Sf) + P[:, :, None] * np.eye(4)
    try:
        Ainv = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        # a window whose sensitivities overflowed (a prediction that left every bound): no step there
        bad = ~np.all(np.isfinite(A), axis=(1, 2))
        A[bad] = np.eye(4)
        Ainv = np.linalg.pinv(A)
        Ainv[bad] = 0.0

    def step(r):
        return -np.einsum('nij,nj->ni', Ainv, np.einsum('nmi,nm->ni', Sf, r[:, fit]) + P * e)

    def apply(r):
        d = step(r)
        return np.concatenate([r + np.einsum('nmi,ni->nm', S, d), (e + d) * np.sqrt(P)], axis=1)
    return apply(r0), [apply(r) for r in others], step(r0), np.sqrt(P), fit


STEP_FRACTIONS = (0.5, 0.25, 0.1)
"""Shorter corrections tried, in turn, in a window where the full linear step does not lower the
cost (see :func:`_checked`)."""
ORIGIN_ITERS = 8
"""Gauss-Newton steps of the origin correction at most; windows where the first step behaves as
its linearisation predicts stop after it (all windows of a smooth model, in practice)."""
LINEAR_RHO = 0.95
"""A step is taken as linear when the simulated cost falls by at least this share of the fall
its linearisation predicts."""


@np.errstate(over='ignore')   # a diverged trial costs inf, and is refused as such
def _checked(prob, p, s, sub, r0, r_lin, d, sqP, fit, e=None):
    """The correction is a linear step: where the model is strongly nonlinear over it (a pole
    that sticks or falls within the window) it can make the prediction worse. Each window keeps
    the full step if the simulated cost at the corrected state (with the prior's terms) is lower
    than without it, else the first of the shorter steps :data:`STEP_FRACTIONS` that is, else
    none: under stick-slip the full step often overshoots where a part of it still removes most
    of the origin's error (a window falling back to its plain smoothed origin costs many times
    more, and most with the model that sticks, so dry friction would look worse than it is).
    Returns (residuals with the prior's terms, step fraction per window: 1 full, 0 none, whether
    the full step was as good as its linearisation said)."""
    e = np.zeros_like(d) if e is None else e
    c_old = np.sum(r0[:, fit] ** 2, axis=1) + np.sum((e * sqP) ** 2, axis=1)
    out = np.concatenate([r0, e * sqP], axis=1)
    frac = np.zeros(len(sub))
    linear = np.zeros(len(sub), bool)
    todo = np.arange(len(sub))
    for a in (1.0,) + STEP_FRACTIONS:
        da = a * d[todo]
        yhat, _ = prob.pred.predict(prob.W, s[todo] + da,
                                    prob.full(np.repeat(p[None, :], len(todo), 0)), idx=sub[todo])
        rc = prob.residual(yhat, sub[todo])
        pen = (e[todo] + da) * sqP[todo]
        c_new = np.sum(rc[:, fit] ** 2, axis=1) + np.sum(pen ** 2, axis=1)
        ok = np.isfinite(c_new) & (c_new < c_old[todo])
        if a == 1.0 and r_lin is not None:
            c_lin = np.sum(r_lin[:, np.r_[fit, np.ones(4, bool)]] ** 2, axis=1)
            linear = ok & (c_old - c_new >= LINEAR_RHO * (c_old - c_lin))
        out[todo[ok]] = np.concatenate([rc[ok], pen[ok]], axis=1)
        frac[todo[ok]] = a
        todo = todo[~ok]
        if not len(todo):
            break
    return out, frac, linear


def _initial_s0(W, nuisance):
    return W.s0.copy() if nuisance else measured_initial_states(W)


def _simulate_blocks(prob, p, s0, sub, nst, npar):
    """Residuals of one batched simulation: the base, ``nst`` state and ``npar`` parameter
    perturbations of every window in ``sub``; with the steps used."""
    N = len(sub)
    hs = _state_steps(prob, sub)
    hp = PARAM_STEP * prob.scale
    hp = np.where(p + hp > prob.upper, -hp, hp)
    blocks_s = [s0]
    base_p = np.repeat(p[None, :], N, 0)
    blocks_p = [base_p]
    for i in range(nst):
        s = s0.copy()
        s[:, i] += hs[:, i]
        blocks_s.append(s)
        blocks_p.append(base_p)
    for j in range(npar):
        q = p.copy()
        q[j] += hp[j]
        blocks_s.append(s0)
        blocks_p.append(np.repeat(q[None, :], N, 0))
    idx = np.tile(sub, len(blocks_s))
    yhat, _ = prob.pred.predict(prob.W, np.concatenate(blocks_s), prob.full(np.concatenate(blocks_p)), idx=idx)
    return prob.residual(yhat, idx).reshape(len(blocks_s), N, -1), hs, hp


def _projected(prob, p, s_prior, s, sub, npar):
    """One corrected evaluation at origins ``s`` (the smoothed ones ``s_prior`` carry the prior):
    (residuals with the prior's terms, parameter Jacobian or None, corrected origins, linear)."""
    N = len(sub)
    R, hs, hp = _simulate_blocks(prob, p, s, sub, 4, npar)
    r0 = R[0]
    S = _stuck_free(np.stack([(R[1 + i] - r0) / hs[:, i, None] for i in range(4)], axis=-1), s_prior)
    Rj = [R[5 + j] for j in range(npar)]
    e = s - s_prior
    r_lin, Rp, d, sqP, fit = _project(prob, r0, S, sub, Rj, e)
    r_fin, frac, linear = _checked(prob, p, s, sub, r0, r_lin, d, sqP, fit, e)
    ok = frac == 1.0     # the variable-projection Jacobian holds for the full step only
    zeros = np.zeros((N, 4))
    B = (np.stack([np.where(ok[:, None], Rp[j] - r_lin,
                            np.concatenate([Rj[j] - r0, zeros], axis=1)) / (hp[j] / prob.scale[j])
                   for j in range(npar)], axis=-1) if npar else None)
    # (not s + frac * d: a window without a step may have a non-finite d, and 0 * inf is nan)
    return r_fin, B, np.where(frac[:, None] > 0, s + frac[:, None] * d, s), linear


def _corrected(prob, p, s0, sub, npar):
    """The origin correction, iterated (:data:`ORIGIN_ITERS`) on the windows where one
    Gauss-Newton step is not enough: (residuals, parameter Jacobian, origins)."""
    r, B, s, linear = _projected(prob, p, s0, s0, sub, npar)
    todo = np.flatnonzero(~linear)
    for _ in range(ORIGIN_ITERS - 1):
        if not len(todo):
            break
        r2, B2, s2, lin2 = _projected(prob, p, s0[todo], s[todo], sub[todo], npar)
        with np.errstate(over='ignore', invalid='ignore'):
            better = np.sum(r2 ** 2, axis=1) < np.sum(r[todo] ** 2, axis=1)
        upd = todo[better]
        r[upd] = r2[better]
        s[upd] = s2[better]
        if B is not None:
            B[upd] = B2[better]
        todo = todo[better & ~lin2]
    return r, B, s


def _jacobians(prob, p, s0, with_params=True, sub=None):
    """One batched simulation: residuals r0 (N, m), state Jacobian A (N, m, 4) in STATE_SCALE
    units, parameter Jacobian B (N, m, n_free) in scale units (None without parameters). With
    smoothed origins (``prob.project``) the residuals are those of the corrected origins and B
    the variable-projection Jacobian (A is None)."""
    W = prob.W
    sub = np.arange(len(W)) if sub is None else np.asarray(sub)
    npar = len(p) if with_params else 0
    if prob.project:
        r, B, _ = _corrected(prob, p, s0, sub, npar)
        return r, None, B
    nst = 4 if prob.nuisance else 0
    R, hs, hp = _simulate_blocks(prob, p, s0, sub, nst, npar)
    r0 = R[0]
    A = np.stack([(R[1 + i] - r0) / (hs[:, i, None] / STATE_SCALE[i]) for i in range(nst)], axis=-1) if nst else None
    B = (np.stack([(R[1 + nst + j] - r0) / (hp[j] / prob.scale[j]) for j in range(npar)], axis=-1)
         if npar else None)
    return r0, A, B


def corrected_states(prob, p, s0):
    """The window origins ``s0`` with the correction of :func:`_project` applied (for predictions
    scored sample by sample, e.g. held-out fits)."""
    if not prob.project:
        return s0
    return _corrected(prob, p, np.array(s0, float), np.arange(len(prob.W)), 0)[2]


@np.errstate(over='ignore')   # a diverged window costs inf
def _window_costs(r):
    return 0.5 * np.sum(r ** 2, axis=1)


def solve_states(prob, p, s0, *, max_iter=20, tol=1e-4):
    """Initial states for fixed free parameters ``p``: an independent LM per window (own damping,
    own step acceptance), all windows simulated together. Returns (s0, per-window costs)."""
    s0 = np.array(s0, float)
    if not prob.nuisance:
        return s0, _window_costs(prob.evaluate(s0, p))
    N = len(prob.W)
    lam = np.full(N, 1e-3)
    active = np.ones(N, bool)
    c = _window_costs(prob.evaluate(s0, p))
    for _ in range(max_iter):
        a = np.flatnonzero(active)
        r0, A, _ = _jacobians(prob, p, s0[a], with_params=False, sub=a)
        U = np.einsum('nmi,nmj->nij', A, A)
        g = np.einsum('nmi,nm->ni', A, r0)
        D = np.einsum('nii->ni', U)[:, :, None] * np.eye(4) + 1e-9 * np.eye(4)
        ds = -np.linalg.solve(U + lam[a, None, None] * D, g[:, :, None])[:, :, 0] * STATE_SCALE
        s_try = s0[a] + ds
        c_try = _window_costs(prob.evaluate(s_try, p, idx=a))
        ok = np.isfinite(c_try) & (c_try < c[a])
        rel = np.where(ok, (c[a] - c_try) / np.maximum(c[a], 1e-300), 0.0)
        s0[a[ok]] = s_try[ok]
        c[a[ok]] = c_try[ok]
        lam[a] = np.where(ok, np.maximum(lam[a] / 5.0, 1e-7), lam[a] * 10.0)
        active[a] = ~((ok & (rel < tol)) | (lam[a] > 1e8))
        if not active.any():
            break
    return s0, c


def initial_states(prob, p, s0, *, max_iter=18, stages=(10, 25)):
    """:func:`solve_states` by continuation on the horizon: fit each window's first ``stages``
    samples, then the whole window (an unstable prediction from a poor guess has local minima)."""
    full = prob.mask
    try:
        for n in stages:
            if 2 * n < full.shape[1] - 1:
                prob.mask = full & (np.arange(full.shape[1]) <= n)
                s0, _ = solve_states(prob, p, s0, max_iter=max_iter // 2)
    finally:
        prob.mask = full
    s0, c = solve_states(prob, p, s0, max_iter=max_iter)
    return _restart_from_neighbours(prob, p, s0, c, max_iter)


def _restart_from_neighbours(prob, p, s0, c, max_iter):
    """Windows stuck in a poor local minimum (cost above 3x the median) restart from the end state
    predicted by the preceding window of the same run, when it ends where this one starts."""
    W = prob.W
    prev = np.full(len(W), -1)
    for i in range(1, len(W)):
        if W.run[i] == W.run[i - 1] and W.start[i - 1] + W.n == W.start[i]:
            prev[i] = i - 1
    bad = np.flatnonzero((c > 3.0 * np.median(c)) & (prev >= 0))
    if bad.size == 0:
        return s0, c
    _, X = prob.pred.predict(W, s0, prob.full(p[None, :]))
    cand = s0.copy()
    cand[bad] = X[prev[bad], -1, :]
    s1, c1 = solve_states(prob, p, cand, max_iter=max_iter)
    better = c1 < c
    return np.where(better[:, None], s1, s0), np.where(better, c1, c)


def solve(prob, p_init=None, s0_init=None, *, max_iter=20, tol=1e-3, lam=1e-3, progress=None,
          inner_iter=4, rounds=2):
    """Minimise the cost over the free parameters and (if ``prob.nuisance``) the window initial
    states: variable projection, the states re-solved for every trial parameter vector.

    Windows whose states fell into a poor basin while the parameters moved are caught by up to
    ``rounds`` restarts: at the LM solution every window's state is re-fitted from the data by
    continuation, kept where better, and LM continues while that lowers the cost by > 1 %."""
    per_round = min(max_iter, max(4, max_iter // rounds)) if prob.nuisance else max_iter
    res = _solve(prob, p_init, s0_init, max_iter=per_round, tol=tol, lam=lam, progress=progress,
                 inner_iter=inner_iter)
    total_it = res.iterations
    for _ in range(rounds - 1):
        if not prob.nuisance or len(res.p) == 0 or total_it >= max_iter:
            break
        fresh, cf = initial_states(prob, res.p, _initial_s0(prob.W, True))
        _, cw = solve_states(prob, res.p, res.s0, max_iter=0)
        s_mix = np.where((cf < cw)[:, None], fresh, res.s0)
        c_mix = float(np.minimum(cf, cw).sum())
        if c_mix > 0.99 * res.cost and res.converged:
            break
        res2 = _solve(prob, res.p, s_mix, max_iter=min(per_round, max_iter - total_it), tol=tol,
                      lam=lam, progress=progress, inner_iter=inner_iter)
        total_it += res2.iterations
        if res2.cost > res.cost:
            break
        res = res2
    res.iterations = total_it
    return res


def _solve_fixed_origins(prob, p_init, s0_init, *, max_iter, tol, progress):
    """Window origins fixed (smoothed and corrected by :func:`_project`, or measured): a plain
    least-squares problem in the parameters, solved by the project's one engine
    (:func:`pend_id.identification.lsq.levenberg_marquardt`) in scaled units."""
    from ..identification.lsq import covariance, levenberg_marquardt
    W = prob.W
    s0 = _initial_s0(W, False) if s0_init is None else np.array(s0_init, float)
    p = np.clip(np.asarray(prob.p0 if p_init is None else p_init, float), prob.lower, prob.upper)
    sc = prob.scale

    def fun(z):
        return prob.evaluate(s0, z * sc).ravel(), None

    def jac(z, r, aux):
        _, _, B = _jacobians(prob, z * sc, s0)
        return B.reshape(-1, B.shape[-1])

    res = levenberg_marquardt(fun, jac, p / sc, lower=prob.lower / sc, upper=prob.upper / sc,
                              tol=1e-10, rtol=tol, max_iter=max_iter, lam0=1e-3,
                              progress=None if progress is None else
                              (lambda it, c, e, lam: progress(it, 0.5 * c, 0.0, lam)))
    # back from scaled units inside the box: (lower / sc) * sc can round below the lower bound
    # (a lag's tau at its 1e-4 s bound came back as 9.999999999999999e-05 and the model refused it)
    p = np.clip(res.x * sc, prob.lower, prob.upper)
    n_res = int(prob.mask.sum()) * 2
    std = {}
    if len(p) and res.H.size:
        sd = np.sqrt(np.clip(np.diag(covariance(res, n_res)), 0, None)) * sc
        std = {n: float(v) for n, v in zip(prob.free_names, sd)}
    return Result({n: float(v) for n, v in zip(prob.free_names, p)}, p, s0, 0.5 * res.cost, std,
                  res.converged, res.iterations, res.reason, n_res)


def _solve(prob, p_init=None, s0_init=None, *, max_iter=30, tol=1e-5, lam=1e-3, progress=None,
           inner_iter=6):
    if not prob.nuisance:
        return _solve_fixed_origins(prob, p_init, s0_init, max_iter=max_iter, tol=tol, progress=progress)
    W = prob.W
    N = len(W)
    npar = len(prob.p0)
    nst = 4 if prob.nuisance else 0
    p = np.clip(np.asarray(prob.p0 if p_init is None else p_init, float), prob.lower, prob.upper)
    if s0_init is None:
        s0, c = initial_states(prob, p, _initial_s0(W, prob.nuisance), max_iter=3 * inner_iter)
    else:
        s0, c = solve_states(prob, p, np.array(s0_init, float), max_iter=2 * inner_iter)
    cost = float(c.sum())
    c_new = cost
    converged = npar == 0
    message = 'initial states only' if npar == 0 else 'maximum number of iterations reached'
    it = 0
    U = Wm = V = None
    for it in range(1, max_iter + 1 if npar else 1):
        r0, A, B = _jacobians(prob, p, s0)
        cost = float(_window_costs(r0).sum())
        V = np.einsum('nmi,nmj->ij', B, B)
        gp = np.einsum('nmi,nm->i', B, r0)
        if nst:
            U = np.einsum('nmi,nmj->nij', A, A)
            gs = np.einsum('nmi,nm->ni', A, r0)
            Wm = np.einsum('nmi,nmj->nij', A, B)
            Uinv = np.linalg.pinv(U + 1e-9 * np.eye(4))
            S = V - np.einsum('nia,nij,njb->ab', Wm, Uinv, Wm)
            rhs = -gp + np.einsum('nia,nij,nj->a', Wm, Uinv, gs)
        else:
            S, rhs = V, -gp
        accepted = False
        for _ in range(10):
            Sd = S + lam * (np.diag(np.clip(np.diag(S), 1e-12, None)))
            try:
                dz = np.linalg.solve(Sd, rhs)
            except np.linalg.LinAlgError:
                dz = np.linalg.lstsq(Sd, rhs, rcond=None)[0]
            p_new = np.clip(p + dz * prob.scale, prob.lower, prob.upper)
            dz = (p_new - p) / prob.scale
            if nst:
                ds = np.einsum('nij,nj->ni', Uinv, -gs - np.einsum('nij,j->ni', Wm, dz)) * STATE_SCALE
            else:
                ds = 0.0
            # per window, start the state re-fit from the better of the Gauss-Newton prediction
            # s0 + ds and the current s0 (the GN state step is unreliable for stuck windows)
            s_gn = s0 + ds
            better = _window_costs(prob.evaluate(s_gn, p_new)) < _window_costs(prob.evaluate(s0, p_new))
            s_new, c_new = solve_states(prob, p_new, np.where(better[:, None], s_gn, s0),
                                        max_iter=inner_iter)
            c_new = float(c_new.sum())
            if np.isfinite(c_new) and c_new < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            converged = True
            message = 'no parameter step lowers the cost (local minimum within tolerance)'
            break
        rel = (cost - c_new) / max(cost, 1e-300)
        step = float(np.max(np.abs(dz)))
        p, s0, cost = p_new, s_new, c_new
        lam = max(lam / 5.0, 1e-7)
        if progress is not None:
            progress(it, cost, step, lam)
        if rel < tol or step < 1e-6:
            converged = True
            message = f'relative cost decrease {rel:.2e}, step {step:.1e}'
            break
    n_res = int(prob.mask.sum()) * 2
    dof = max(n_res - npar - nst * N, 1)
    sigma2 = 2.0 * cost / dof
    std = {}
    if npar and V is not None:
        S = V - (np.einsum('nia,nij,njb->ab', Wm, np.linalg.pinv(U), Wm) if nst else 0.0)
        sd = np.sqrt(np.clip(np.diag(sigma2 * np.linalg.pinv(S)), 0, None)) * prob.scale
        std = {n: float(v) for n, v in zip(prob.free_names, sd)}
    return Result({n: float(v) for n, v in zip(prob.free_names, p)}, p, s0, cost, std, converged,
                  it, message, n_res)


def fit_states(pred, W, weights, values, *, nuisance=True, mask='fit', max_iter=15):
    """Initial states of every window for fixed parameter values (of ``pred.names``)."""
    if not nuisance:
        return measured_initial_states(W)
    prob = Problem(pred, W, weights, values, free=[], nuisance=True, mask=mask)
    return initial_states(prob, np.zeros(0), W.s0, max_iter=max_iter)[0]
