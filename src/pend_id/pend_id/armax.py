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

    def __init__(self, exps, na, nb, nk, nc, ic):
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
        self.work = None
        self.p_ab, self.nc, self.ic = P, nc, bool(ic and nc)


def _split(stack, theta):
    """``theta`` -> (a and b parameters, c, pre-sample errors (runs, nc) or None)."""
    p_ab, nc = stack.p_ab, stack.nc
    eps = theta[p_ab + nc:].reshape(-1, nc) if stack.ic else None
    return theta[:p_ab], theta[p_ab:p_ab + nc], eps


def _errors(stack, theta):
    """One-step prediction errors (runs, length), zero in the padding.

    With estimated initial conditions the pre-sample errors e(t0-1..t0-nc) of each run are parameters:
    they enter the recursion ``e(t) = v(t) - sum c_k e(t-k)`` as the input ``-sum_j eps_j c_(t+j)``.
    """
    ab, c, eps = _split(stack, theta)
    v = (stack.y - stack.phi @ ab) * stack.mask
    if eps is not None:
        for t in range(stack.nc):
            v[:, t] -= sum(eps[:, j - 1] * c[t + j - 1] for j in range(1, stack.nc - t + 1))
    e = lfilter([1.0], np.concatenate([[1.0], c]), v, axis=1)
    return e * stack.mask


def _jacobian(stack, e, theta):
    """de/dtheta as a (n_valid, p) matrix, columns ``[a, b, c, pre-sample errors by run]``."""
    R, L, P = stack.phi.shape
    nc = stack.nc
    ab, c, eps = _split(stack, theta)
    if stack.work is None:                   # regressors, then room for the lagged errors
        stack.work = np.zeros((R, L, P + nc))
        stack.work[..., :P] = stack.phi * stack.mask[..., None]
    g = stack.work
    C = np.concatenate([[1.0], c])
    for k in range(1, nc + 1):
        g[:, k:, P + k - 1] = e[:, :-k]
        if eps is not None:                  # e(t-k) before the start is a parameter
            for t in range(k):
                g[:, t, P + k - 1] = eps[:, k - t - 1]
    J = -lfilter([1.0], C, g, axis=1)[stack.mask]
    if eps is None:
        return J
    # de/deps_j = (1/C) w_j, w_j(t) = -c_(t+j) for t + j <= nc: the same for every run
    w = np.zeros((nc, L))
    for j in range(1, nc + 1):
        w[j - 1, :nc - j + 1] = -c[j - 1:]
    h = lfilter([1.0], C, w, axis=1)
    Je = np.zeros((len(J), R * nc))
    row = 0
    for r, n in enumerate(stack.lengths):
        Je[row:row + n, r * nc:(r + 1) * nc] = h[:, :n].T
        row += n
    return np.hstack([J, Je])


def _stable(c):
    """Is ``1 + c1 q^-1 + ... + cn q^-n`` minimum phase? (Schur-Cohn step-down recursion)."""
    a = [1.0] + [float(v) for v in c]
    while len(a) > 1:
        k = a[-1] / a[0]
        if not abs(k) < 1.0:
            return False
        a = [(a[i] - k * a[-1 - i]) for i in range(len(a) - 1)]
    return True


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


def armax(data, na, nb, nc, nk, *, input='u', output='theta', ic='estimate', tol=1e-6, max_iter=100,
          progress=None, init=None):
    """Estimate an ARMAX(na, nb, nc, nk) model by the prediction-error method.

    Parameters
    ----------
    data : Run, list of Run, (y, u) pair or list of pairs; see :func:`polynomial.experiments`.
    na, nc : orders of A and C.
    nb, nk : int or one per input: number of B coefficients, input delay in samples.
    input, output : signal names when ``data`` holds Runs.
    ic : 'estimate' (default): the nc pre-sample errors of every run are estimated with the model, so
        the criterion is the one-step fit with estimated initial conditions that ``compare`` reports;
        'zero': every run's error filter starts at rest.
    tol : stop when the expected relative cost decrease of a Gauss-Newton step is below ``tol``
        (Matlab's ``Tolerance``, there 1e-4), or when no damped step decreases the cost.
    max_iter : most Levenberg-Marquardt iterations.
    progress : optional ``callback(iteration, cost, expected_improvement, damping)`` per iteration.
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
    if ic not in ('estimate', 'zero'):
        raise ValueError(f"ic must be 'estimate' or 'zero', not {ic!r}")
    stack = _Stack(exps, na, nb, nk, nc, ic == 'estimate')
    p_ab = na + sum(nb)
    if init is not None:
        theta = np.concatenate([init.A[1:]] + [b[k:] for b, k in zip(init.B, init.nk)] + [init.C[1:]])
    else:
        theta = hannan_rissanen(exps, na, nb, nc, nk)
    if stack.ic:
        theta = np.concatenate([theta, np.zeros(len(exps) * nc)])
    e = _errors(stack, theta)
    cost = cost0 = float(np.sum(e ** 2) / stack.n)
    lam, it, converged, reason = 1e-3, 0, False, 'max_iter'
    while True:
        J = _jacobian(stack, e, theta)
        ev = e[stack.mask]
        g = J.T @ ev
        H = J.T @ J
        d = np.diag(H).copy()
        d[d == 0] = 1.0
        # expected relative improvement of the undamped Gauss-Newton step (Matlab's criterion)
        expected = float(-g @ np.linalg.lstsq(H, -g, rcond=1e-13)[0]) / max(ev @ ev, 1e-300)
        if expected < tol:
            converged, reason = True, 'expected improvement below tol'
            break
        if it >= max_iter:
            break
        it += 1
        improved = False
        while lam < 1e12:
            step = np.linalg.solve(H + lam * np.diag(d), -g)
            cand = theta + step
            if _stable(cand[p_ab:p_ab + nc]):
                e_c = _errors(stack, cand)
                cost_c = float(np.sum(e_c ** 2) / stack.n)
                if cost_c <= cost:
                    improved = True
                    break
            lam *= 10.0
        if not improved:
            converged, reason = True, 'no decrease along the damped Gauss-Newton direction'
            break
        theta, e, cost = cand, e_c, cost_c
        lam = max(lam / 10.0, 1e-12)
        if progress is not None:
            progress(it, cost, expected, lam)
    model = from_theta(theta[:p_ab], na, nb, nk, np.concatenate([[1.0], theta[p_ab:p_ab + nc]]))
    n_par = p_ab + nc
    model.Ts, model.method = Ts, 'armax'
    model.noise_variance = cost * stack.n / max(stack.n - n_par, 1)
    model.input_names = [input] if isinstance(input, str) else list(input)
    model.output_name = output
    model.info = {'iterations': it, 'converged': bool(converged), 'stop_reason': reason, 'ic': ic,
                  'cost': cost, 'initial_cost': cost0, 'n_samples': stack.n,
                  'n_experiments': len(exps)}
    return model
