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
PARAM_STEP = 3e-3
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

    def evaluate(self, s0, p):
        yhat, _ = self.pred.predict(self.W, s0, self.full(p[None, :]))
        return self.residual(yhat)


def _initial_s0(W, nuisance):
    return W.s0.copy() if nuisance else measured_initial_states(W)


def solve(prob, p_init=None, s0_init=None, *, max_iter=30, tol=1e-5, lam=1e-3, progress=None):
    """Minimise the cost over parameters and (if ``prob.nuisance``) window initial states."""
    W = prob.W
    N = len(W)
    npar = len(prob.p0)
    p = np.clip(np.asarray(prob.p0 if p_init is None else p_init, float), prob.lower, prob.upper)
    s0 = _initial_s0(W, prob.nuisance) if s0_init is None else np.array(s0_init, float)
    idx_all = np.arange(N)
    hs = STATE_STEP * STATE_SCALE
    nst = 4 if prob.nuisance else 0
    converged = False
    message = 'maximum number of iterations reached'
    it = 0
    r0 = prob.evaluate(s0, p)
    cost = 0.5 * float(np.sum(r0 ** 2))
    S = None
    for it in range(1, max_iter + 1):
        # ---- one batched simulation: base, state perturbations, parameter perturbations
        hp = PARAM_STEP * prob.scale
        hp = np.where(p + hp > prob.upper, -hp, hp)
        blocks_s = [s0]
        blocks_p = [np.repeat(p[None, :], N, 0)]
        for i in range(nst):
            s = s0.copy()
            s[:, i] += hs[i]
            blocks_s.append(s)
            blocks_p.append(blocks_p[0])
        for j in range(npar):
            q = p.copy()
            q[j] += hp[j]
            blocks_s.append(s0)
            blocks_p.append(np.repeat(q[None, :], N, 0))
        yhat, _ = prob.pred.predict(W, np.concatenate(blocks_s), prob.full(np.concatenate(blocks_p)),
                                    idx=np.tile(idx_all, len(blocks_s)))
        R = prob.residual(yhat, np.tile(idx_all, len(blocks_s))).reshape(len(blocks_s), N, -1)
        r0 = R[0]
        cost = 0.5 * float(np.sum(r0 ** 2))
        # Jacobians in scaled units (state / STATE_SCALE, parameter / scale)
        A = np.stack([(R[1 + i] - r0) / STATE_STEP for i in range(nst)], axis=-1) if nst else None
        B = (np.stack([(R[1 + nst + j] - r0) / (hp[j] / prob.scale[j]) for j in range(npar)], axis=-1)
             if npar else None)
        U = np.einsum('nmi,nmj->nij', A, A) if nst else None
        gs = np.einsum('nmi,nm->ni', A, r0) if nst else None
        V = np.einsum('nmi,nmj->ij', B, B) if npar else None
        gp = np.einsum('nmi,nm->i', B, r0) if npar else None
        Wm = np.einsum('nmi,nmj->nij', A, B) if (nst and npar) else None
        accepted = False
        for _ in range(12):
            if nst:
                Ud = U + lam * (np.einsum('nii->ni', U)[:, :, None] * np.eye(4) + 1e-9 * np.eye(4))
                Uinv = np.linalg.inv(Ud)
            if npar:
                Vd = V + lam * (np.diag(np.diag(V)) + 1e-9 * np.eye(npar))
                if nst:
                    Sd = Vd - np.einsum('nia,nij,njb->ab', Wm, Uinv, Wm)
                    rhs = -gp + np.einsum('nia,nij,nj->a', Wm, Uinv, gs)
                else:
                    Sd, rhs = Vd, -gp
                try:
                    dz = np.linalg.solve(Sd, rhs)
                except np.linalg.LinAlgError:
                    dz = np.linalg.lstsq(Sd, rhs, rcond=None)[0]
                dp = dz * prob.scale
            else:
                dz = np.zeros(0)
                dp = np.zeros(0)
            if nst:
                rhs_s = -gs - (np.einsum('nij,j->ni', Wm, dz) if npar else 0.0)
                ds = np.einsum('nij,nj->ni', Uinv, rhs_s) * STATE_SCALE
            else:
                ds = 0.0
            p_new = np.clip(p + dp, prob.lower, prob.upper)
            s_new = s0 + ds
            r_new = prob.evaluate(s_new, p_new)
            c_new = 0.5 * float(np.sum(r_new ** 2))
            if np.isfinite(c_new) and c_new < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            converged = True
            message = 'no step lowers the cost (local minimum within the step tolerance)'
            break
        rel = (cost - c_new) / max(cost, 1e-300)
        step = float(np.max(np.abs(dz))) if npar else 0.0
        p, s0, cost = p_new, s_new, c_new
        lam = max(lam / 5.0, 1e-7)
        if progress is not None:
            progress(it, cost, step, lam)
        if rel < tol:
            converged = True
            message = f'relative cost decrease {rel:.2e} < {tol:.0e}'
            break
    # covariance of p from the Schur complement at the last linearisation
    n_res = int(prob.mask.sum()) * 2
    dof = max(n_res - npar - nst * N, 1)
    sigma2 = 2.0 * cost / dof
    std = {}
    if npar:
        try:
            S = V - (np.einsum('nia,nij,njb->ab', Wm, np.linalg.pinv(U), Wm) if nst else 0.0)
            cov = sigma2 * np.linalg.pinv(S)
            sd = np.sqrt(np.clip(np.diag(cov), 0, None)) * prob.scale
        except np.linalg.LinAlgError:
            sd = np.full(npar, np.nan)
        std = {n: float(v) for n, v in zip(prob.free_names, sd)}
    return Result({n: float(v) for n, v in zip(prob.free_names, p)}, p, s0, cost, std, converged,
                  it, message, n_res)


def fit_states(pred, W, weights, values, *, nuisance=True, mask='fit', max_iter=15):
    """Initial states of every window for fixed parameter values (of ``pred.names``)."""
    if not nuisance:
        return measured_initial_states(W)
    prob = Problem(pred, W, weights, values, free=[], nuisance=True, mask=mask)
    return solve(prob, max_iter=max_iter).s0
