"""The project's one nonlinear least-squares engine: Levenberg-Marquardt with bounds.

Used by ARMAX (:mod:`pend_id.identification.armax`: one-step prediction errors, analytic Jacobian, C kept
minimum phase through ``feasible``) and by the grey-box fits of the diagnosis
(:mod:`pend_id.diagnosis.estimate`: k-step prediction errors of the physical model,
forward-difference Jacobian from one batched simulation).

Minimises ``S(x) = sum r(x)^2``. Each iteration builds the Gauss-Newton system from the Jacobian J
(``H = J^T J``, ``g = J^T r``), damps it with Marquardt's diagonal scaling (``H + lam diag(H)``) and
adapts ``lam`` by Nielsen's gain-ratio rule (Nielsen 1999; Madsen, Nielsen & Tingleff, *Methods for
non-linear least squares problems*, 2004, sec. 3.2). Steps are clipped to the box ``lower..upper``;
a step whose end point is not ``feasible`` is refused like one that does not lower the cost.

Stops (``reason``):

* ``'expected improvement below tol'``: the relative cost decrease an undamped Gauss-Newton step
  promises, ``g^T H^-1 g / S``, is below ``tol`` (Matlab's rule for ``armax``/``greyest``);
* ``'relative decrease below rtol'``: an accepted step lowered S by a fraction below ``rtol``
  (robust on piecewise-smooth costs, where the promise of the local model is unreliable);
* ``'no decrease along the damped Gauss-Newton direction'``: no damping up to 1e12 finds a
  lower, feasible point: a local minimum within the resolution of the cost (or a bound);
* ``'maximum number of iterations reached'``.

``fun(x) -> (r, aux)``: the residual vector and anything the Jacobian needs (``aux`` of the
accepted point is passed to ``jac(x, r, aux)``, which returns J with one row per residual).
"""
from dataclasses import dataclass

import numpy as np

REASONS = ('maximum number of iterations reached', 'expected improvement below tol',
           'no decrease along the damped Gauss-Newton direction', 'relative decrease below rtol')


@dataclass
class LSQResult:
    """x: the solution; cost: S(x) = sum r^2; r, aux: residuals (and fun's aux) there; H: J^T J at
    the last Jacobian (for covariances); iterations; evaluations of fun; converged; reason."""

    x: np.ndarray
    cost: float
    r: np.ndarray
    aux: object
    H: np.ndarray
    iterations: int
    evaluations: int
    converged: bool
    reason: str


@np.errstate(over='ignore')
def _sumsq(r):
    """sum(r^2); inf, silently, for a trial whose simulation diverged (the step is refused)."""
    return float(r @ r)


def levenberg_marquardt(fun, jac, x0, *, lower=None, upper=None, feasible=None, tol=1e-6,
                        rtol=0.0, max_iter=100, lam0=1e-4, progress=None):
    """Minimise sum(fun(x)[0]^2) from ``x0``; see the module docstring. Returns :class:`LSQResult`.

    ``lower``/``upper``: bounds (arrays or None); ``feasible(x) -> bool``: extra constraint;
    ``tol``/``rtol``: stopping tolerances; ``progress(it, cost, expected, lam)`` per iteration.
    """
    x = np.asarray(x0, float).copy()
    n = len(x)
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, float)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, float)
    x = np.clip(x, lo, hi)
    r, aux = fun(x)
    cost = _sumsq(r)
    evals, it, reason = 1, 0, 0
    lam, nu = lam0, 2.0
    H = np.zeros((n, n))
    if n == 0:
        return LSQResult(x, cost, r, aux, H, 0, evals, True, 'no free parameters')
    while True:
        J = jac(x, r, aux)
        with np.errstate(invalid='ignore'):
            bad = ~np.all(np.isfinite(J), axis=1) | (np.max(np.abs(J), axis=1, initial=0.0) > 1e100)
        if bad.any():   # residuals whose sensitivity overflowed (a diverging simulation): left out
            J = np.where(bad[:, None], 0.0, J)
        g = J.T @ r
        H = J.T @ J
        diag = np.diag_indices_from(H)
        d = np.maximum(H[diag], 1e-10 * max(float(np.max(H[diag])), 1e-300))
        Hr = H.copy()
        Hr[diag] += 1e-12 * d
        try:
            expected = float(g @ np.linalg.solve(Hr, g)) / max(cost, 1e-300)
        except np.linalg.LinAlgError:
            expected = np.inf
        if expected < tol:
            reason = 1
            break
        if it >= max_iter:
            break
        it += 1
        improved = False
        while lam < 1e12:
            Hl = H.copy()
            Hl[diag] += lam * d
            try:
                step = np.linalg.solve(Hl, -g)
            except np.linalg.LinAlgError:
                step = np.linalg.lstsq(Hl, -g, rcond=None)[0]
            cand = np.clip(x + step, lo, hi)
            step = cand - x
            if np.any(step != 0.0) and (feasible is None or feasible(cand)):
                r_c, aux_c = fun(cand)
                evals += 1
                cost_c = _sumsq(r_c)
                predicted = -(2.0 * g @ step + step @ H @ step)
                rho = (cost - cost_c) / predicted if predicted > 0 else -1.0
                if np.isfinite(cost_c) and cost_c <= cost and rho > 0:
                    improved = True
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    nu = 2.0
                    break
            elif not np.any(step != 0.0):
                break          # pinned at a bound in every direction the model wants to go
            lam *= nu
            nu *= 2.0
        if not improved:
            reason = 2
            break
        rel = (cost - cost_c) / max(cost, 1e-300)
        x, r, aux, cost = cand, r_c, aux_c, cost_c
        lam = max(lam, 1e-12)
        if progress is not None:
            progress(it, cost, expected, lam)
        if rtol and rel < rtol:
            reason = 3
            break
    return LSQResult(x, cost, r, aux, H, it, evals, reason != 0, REASONS[reason])


def covariance(result, n_residuals, n_params=None):
    """Parameter covariance sigma^2 (J^T J)^-1 with sigma^2 = S / (residuals - parameters)."""
    k = len(result.x) if n_params is None else n_params
    sigma2 = result.cost / max(n_residuals - k, 1)
    if not np.all(np.isfinite(result.H)):     # a Jacobian with non-finite entries: no covariance
        return np.full_like(result.H, np.nan)
    return sigma2 * np.linalg.pinv(result.H)
