"""ARMAX identification by the prediction-error method: ``A(q) y = sum_i B_i(q) u_i + C(q) e``.

The one-step prediction error of a candidate model is ``e = (A y - sum B_i u_i) / C``; its gradient
is the regressor vector filtered by 1/C (Ljung, System Identification, 2nd ed., sec. 10.2):
``de/da_k = y(t-k)/C``, ``de/db_ik = -u_i(t-nk_i-k)/C``, ``de/dc_k = -e(t-k)/C``. The mean squared
error is minimised by Levenberg-Marquardt (damped Gauss-Newton), starting from a Hannan-Rissanen estimate
(long ARX for the innovations, then least squares with them as regressors). C is kept minimum phase
(roots inside the unit circle): a step that leaves it is refused.

Multi-experiment data: every experiment starts its error filter at rest at sample
``max(na, nk_i + nb_i - 1)`` (earlier samples serve only as regressors), so nothing spans two runs.
All experiments are filtered in one vectorised call (padded to the longest run).
"""
from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from .arx import from_theta, solve_ls, stacked_regressors
from .polynomial import (IdentificationError, check_data, experiments, first_sample, per_input,
                         regressors)


class _Stack:
    """Regressors and targets of all experiments, padded to a (runs, length) grid with a mask."""

    def __init__(self, exps, na, nb, nk):
        parts = [regressors(e, na, nb, nk) for e in exps]
        self.lengths = np.array([len(p[1]) for p in parts])
        R, L, P = len(parts), self.lengths.max(), parts[0][0].shape[1]
        self.phi = np.zeros((R, L, P))
        self.y = np.zeros((R, L))
        self.mask = np.zeros((R, L), dtype=bool)
        for r, (phi, y) in enumerate(parts):
            self.phi[r, :len(y)] = phi
            self.y[r, :len(y)] = y
            self.mask[r, :len(y)] = True
        self.n = int(self.mask.sum())


def _errors(stack, theta_ab, c):
    """One-step prediction errors (runs, length), zero in the padding."""
    v = stack.y - stack.phi @ theta_ab
    e = lfilter([1.0], np.concatenate([[1.0], c]), v * stack.mask, axis=1)
    return e * stack.mask


def _jacobian(stack, e, c, nc):
    """de/dtheta as a (n_valid, p) matrix, columns ``[a, b, c]``."""
    R, L, P = stack.phi.shape
    lags = np.zeros((R, L, nc))
    for k in range(1, nc + 1):
        lags[:, k:, k - 1] = e[:, :-k]
    g = np.concatenate([stack.phi, lags], axis=2) * stack.mask[..., None]
    J = -lfilter([1.0], np.concatenate([[1.0], c]), g, axis=1)
    return J[stack.mask]


def _stable(c, margin=1.0):
    return len(c) == 0 or np.max(np.abs(np.roots(np.concatenate([[1.0], c])))) < margin


def _reflect(c):
    """Mirror the roots of C outside the unit circle to make it minimum phase."""
    if len(c) == 0 or _stable(c):
        return c
    r = np.roots(np.concatenate([[1.0], c]))
    r = np.where(np.abs(r) >= 1, 0.99 / np.conj(r), r)
    return np.real(np.poly(r))[1:]


def hannan_rissanen(exps, na, nb, nc, nk):
    """Initial ARMAX estimate: innovations from a long ARX, then least squares with their lags."""
    n_long = max(3 * (na + max(nb) + nc), 10)
    n_long = min(n_long, max(min(len(e.y) for e in exps) // 3, na + nc))
    try:
        phi, y = stacked_regressors(exps, n_long, [n_long] * len(nb), nk)
        th, _ = solve_ls(phi, y, 'ARMAX initial (long ARX)')
    except IdentificationError:
        phi, y = stacked_regressors(exps, na, nb, nk)
        th, _ = solve_ls(phi, y, 'ARMAX initial (ARX)')
        n_long, nbl = na, nb
    else:
        nbl = [n_long] * len(nb)
    t0l = first_sample(n_long, nbl, nk)
    t0 = first_sample(na, nb, nk)
    rows, ys = [], []
    for e in exps:
        p_l, y_l = regressors(e, n_long, nbl, nk)
        eps = np.zeros(len(e.y))
        eps[t0l:] = y_l - p_l @ th
        p, yy = regressors(e, na, nb, nk)
        t = np.arange(t0, len(e.y))
        padded = np.concatenate([np.zeros(nc), eps])
        lag = np.column_stack([padded[nc + t - k] for k in range(1, nc + 1)]) if nc else \
            np.empty((len(t), 0))
        rows.append(np.hstack([p, lag]))
        ys.append(yy)
    theta, _ = solve_ls(np.vstack(rows), np.concatenate(ys), 'ARMAX initial (Hannan-Rissanen)')
    p_ab = na + sum(nb)
    return np.concatenate([theta[:p_ab], _reflect(theta[p_ab:])])


def armax(data, na, nb, nc, nk, *, input='u', output='theta', tol=1e-7, max_iter=100,
          progress=None, init=None):
    """Estimate an ARMAX(na, nb, nc, nk) model by the prediction-error method.

    Parameters
    ----------
    data : Run, list of Run, (y, u) pair or list of pairs; see :func:`polynomial.experiments`.
    na, nc : orders of A and C.
    nb, nk : int or one per input: number of B coefficients, input delay in samples.
    input, output : signal names when ``data`` holds Runs.
    tol : stop when the relative cost decrease or the relative step is below ``tol``.
    max_iter : most Levenberg-Marquardt iterations.
    progress : optional ``callback(iteration, cost, step, damping)`` called after every iteration.
    init : optional initial PolynomialModel (else Hannan-Rissanen).

    Returns a :class:`PolynomialModel` with ``info``: ``iterations``, ``converged``, ``cost`` (final mean
    squared one-step prediction error), ``initial_cost``, ``n_samples``, ``stop_reason``.
    """
    exps, Ts = experiments(data, input=input, output=output)
    nu = exps[0].u.shape[1]
    nb, nk = per_input(nb, nu, 'nb'), per_input(nk, nu, 'nk')
    na, nc = int(na), int(nc)
    if na < 0 or nc < 0:
        raise IdentificationError(f'na and nc must be >= 0, got na={na}, nc={nc}')
    check_data(exps, na, nb, nk, n_extra=nc, what=f'ARMAX({na},{nb},{nc},{nk})')
    stack = _Stack(exps, na, nb, nk)
    p_ab = na + sum(nb)
    if init is not None:
        theta = np.concatenate([init.A[1:]] + [b[k:] for b, k in zip(init.B, init.nk)] + [init.C[1:]])
    else:
        theta = hannan_rissanen(exps, na, nb, nc, nk)
    e = _errors(stack, theta[:p_ab], theta[p_ab:])
    cost = cost0 = float(np.sum(e ** 2) / stack.n)
    lam, it, converged, reason = 1e-3, 0, False, 'max_iter'
    while it < max_iter:
        it += 1
        J = _jacobian(stack, e, theta[p_ab:], nc)
        g = J.T @ e[stack.mask]
        H = J.T @ J
        d = np.diag(H).copy()
        d[d == 0] = 1.0
        improved = False
        while lam < 1e12:
            step = np.linalg.solve(H + lam * np.diag(d), -g)
            cand = theta + step
            if _stable(cand[p_ab:]):
                e_c = _errors(stack, cand[:p_ab], cand[p_ab:])
                cost_c = float(np.sum(e_c ** 2) / stack.n)
                if cost_c <= cost:
                    improved = True
                    break
            lam *= 10.0
        if not improved:
            converged, reason = True, 'no decrease along the damped Gauss-Newton direction'
            break
        rel_cost = (cost - cost_c) / max(cost, 1e-300)
        rel_step = np.linalg.norm(step) / max(np.linalg.norm(theta), 1e-12)
        theta, e, cost = cand, e_c, cost_c
        lam = max(lam / 10.0, 1e-12)
        if progress is not None:
            progress(it, cost, rel_step, lam)
        if rel_cost < tol or rel_step < tol:
            converged, reason = True, 'relative cost change' if rel_cost < tol else 'relative step'
            break
    model = from_theta(theta[:p_ab], na, nb, nk, np.concatenate([[1.0], theta[p_ab:]]))
    n_par = len(theta)
    model.Ts, model.method = Ts, 'armax'
    model.noise_variance = cost * stack.n / max(stack.n - n_par, 1)
    model.input_names = [input] if isinstance(input, str) else list(input)
    model.output_name = output
    model.info = {'iterations': it, 'converged': bool(converged), 'stop_reason': reason,
                  'cost': cost, 'initial_cost': cost0, 'n_samples': stack.n,
                  'n_experiments': len(exps)}
    return model
