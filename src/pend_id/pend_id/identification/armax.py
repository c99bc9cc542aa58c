"""ARMAX identification by the prediction-error method: ``A(q) y = sum_i B_i(q) u_i + C(q) e``.

The one-step prediction error of a candidate model is ``e = (A y - sum B_i u_i) / C``; its gradient
is the regressor vector filtered by 1/C (Ljung, System Identification, 2nd ed., sec. 10.2):
``de/da_k = y(t-k)/C``, ``de/db_ik = -u_i(t-nk_i-k)/C``, ``de/dc_k = -e(t-k)/C``. The mean squared
error is minimised by Levenberg-Marquardt (:mod:`pend_id.identification.lsq`, the project's one least-squares
engine: Marquardt scaling, Nielsen's damping update) from a
Hannan-Rissanen estimate (long ARX for the innovations, then least squares with them as regressors),
until the expected relative improvement of a Gauss-Newton step is below ``tol`` (Matlab's stopping
rule). C is kept minimum phase: a step that leaves the unit circle is refused. When the optimum wants
a unit root of C (integrated disturbance, as on the real pendulum data), the fit stops on the boundary
and ``info['stop_reason']`` says so.

Multi-experiment data: every experiment starts at sample ``t0 = max(na, nk_i + nb_i - 1)`` with its
own regressors (nothing spans two runs). Initial conditions (``ic='estimate'``, default): the nc
pre-sample errors ``e(t0-1..t0-nc)`` of every run are estimated, by variable projection (solved by
least squares for each candidate, Kaufman's projected Jacobian) - the criterion is then the one-step
fit with estimated initial conditions that ``compare`` reports and that Matlab's ``armax`` minimises.
``ic='zero'`` starts each error filter at rest.

The error/Jacobian evaluations run in numba-compiled kernels (:mod:`pend_id.identification.armax_kernels`);
``USE_KERNELS = False`` selects the numpy reference implementation.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from . import armax_kernels
from .arx import from_theta, solve_ls, stacked_regressors
from .lsq import REASONS, levenberg_marquardt
from .polynomial import (IdentificationError, check_data, experiments, first_sample, per_input,
                         regressors)


USE_KERNELS = armax_kernels.ENABLED
"""Use the compiled kernels of :mod:`pend_id.identification.armax_kernels` (numba); False selects the numpy reference."""


class _Stack:
    """Regressors and targets of all experiments, padded to a (runs, length) grid with a mask."""

    def __init__(self, exps, na, nb, nk, nc, ic):
        parts = [regressors(e, na, nb, nk) for e in exps]
        self.lengths = np.array([len(p[1]) for p in parts], dtype=np.int64)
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
        self.eps = self.h = self.G = None


def _free_responses(C, nc, L):
    """(nc, L): effect on e(t0..) of a unit pre-sample error e(t0-j), j = 1..nc (homogeneous 1/C)."""
    w = np.zeros((nc, L))
    for j in range(1, nc + 1):
        w[j - 1, :nc - j + 1] = -C[j:]
    return lfilter([1.0], C, w, axis=1)


def _errors(stack, theta):
    """One-step prediction errors (runs, length), zero in the padding (compiled or numpy)."""
    if not USE_KERNELS:
        return _errors_np(stack, theta)
    P, nc = stack.p_ab, stack.nc
    e, eps, h, G = armax_kernels.errors(stack.y, stack.phi, stack.lengths, np.ascontiguousarray(theta[:P]),
                                   np.ascontiguousarray(theta[P:P + nc]), stack.ic)
    if stack.ic:
        stack.eps, stack.h, stack.G = eps, h, G
    return e


def _jacobian(stack, e, theta):
    """de/dtheta as a (n_valid, p) matrix, columns ``[a, b, c]`` (compiled or numpy)."""
    if not USE_KERNELS:
        return _jacobian_np(stack, e, theta)
    P, nc = stack.p_ab, stack.nc
    eps = stack.eps if stack.ic else np.zeros((len(stack.lengths), nc))
    h = stack.h if stack.ic else np.zeros((nc, e.shape[1]))
    G = stack.G if stack.ic else np.zeros((len(stack.lengths), nc, nc))
    return armax_kernels.jacobian(stack.phi, e, eps, h, G, stack.lengths,
                             np.ascontiguousarray(theta[P:P + nc]), stack.ic)


def _errors_np(stack, theta):
    """One-step prediction errors (runs, length), zero in the padding.

    With ``stack.ic`` the nc pre-sample errors of every run are set to their least-squares values for
    this theta (variable projection); they are kept in ``stack.eps`` (runs, nc).
    """
    P, nc = stack.p_ab, stack.nc
    C = np.concatenate([[1.0], theta[P:P + nc]])
    v = (stack.y - stack.phi @ theta[:P]) * stack.mask
    e = lfilter([1.0], C, v, axis=1) * stack.mask
    if stack.ic:
        h = _free_responses(C, nc, e.shape[1])
        G = _gram(stack, h)
        Fte = e @ h.T                                            # (R, nc)
        eps = -np.linalg.solve(G, Fte[..., None])[..., 0]
        e += (eps @ h) * stack.mask
        stack.eps, stack.h, stack.G = eps, h, G
    return e


def _gram(stack, h):
    """Per-run Gram matrices F_r^T F_r of the free responses, regularised: (R, nc, nc)."""
    prod = np.cumsum(h[:, None, :] * h[None, :, :], axis=2)     # (nc, nc, L)
    G = np.moveaxis(prod[:, :, stack.lengths - 1], 2, 0)
    tr = np.trace(G, axis1=1, axis2=2)[:, None, None]
    return G + (1e-12 * tr + 1e-300) * np.eye(h.shape[0])


def _jacobian_np(stack, e, theta):
    """de/dtheta as a (n_valid, p) matrix, columns ``[a, b, c]``.

    With estimated initial conditions the columns are projected on the complement of each run's free
    responses (Kaufman's variable-projection Jacobian).
    """
    R, L, P = stack.phi.shape
    nc = stack.nc
    if stack.work is None:                   # regressors, then room for the lagged errors
        stack.work = np.zeros((R, L, P + nc))
        stack.work[..., :P] = stack.phi * stack.mask[..., None]
    g = stack.work
    C = np.concatenate([[1.0], theta[P:P + nc]])
    for k in range(1, nc + 1):
        g[:, k:, P + k - 1] = e[:, :-k]
        if stack.ic:                         # e(t-k) before the start: the estimated pre-sample errors
            for t in range(k):
                g[:, t, P + k - 1] = stack.eps[:, k - t - 1]
    J = -lfilter([1.0], C, g, axis=1) * stack.mask[..., None]
    if stack.ic:
        FtJ = np.einsum('il,rlp->rip', stack.h, J)
        M = np.linalg.solve(stack.G, FtJ)
        J -= np.einsum('il,rip->rlp', stack.h, M) * stack.mask[..., None]
    return J[stack.mask]


def _stable(c):
    """Is ``1 + c1 q^-1 + ... + cn q^-n`` minimum phase? (Schur-Cohn step-down recursion)."""
    a = [1.0] + [float(v) for v in c]
    while len(a) > 1:
        k = a[-1] / a[0]
        if not abs(k) < 1.0:
            return False
        a = [(a[i] - k * a[-1 - i]) for i in range(len(a) - 1)]
    return True


def _reason(reason, theta, p_ab, nc):
    """Stop reason; a stop without decrease with C (nearly) on the unit circle says so."""
    if reason == REASONS[2] and nc:
        radius = np.max(np.abs(np.roots(np.concatenate([[1.0], theta[p_ab:p_ab + nc]]))))
        if radius > 0.999:
            return f'C on the stability boundary (root modulus {radius:.5f}): the noise model wants a unit root'
    return reason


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


def _saved(stack):
    return (stack.eps, stack.h, stack.G) if stack.ic else None


def _restore(stack, saved):
    if saved is not None:
        stack.eps, stack.h, stack.G = saved


def _minimize(stack, theta, tol, max_iter, progress=None):
    """Levenberg-Marquardt (:func:`pend_id.identification.lsq.levenberg_marquardt`, the project's one engine) on
    the squared one-step prediction errors; returns theta, mean squared error, iterations,
    converged, stop reason. C is kept minimum phase: a step that leaves the unit circle is refused.
    """
    p_ab, nc = stack.p_ab, stack.nc

    def fun(th):
        e = _errors(stack, th)
        return e[stack.mask], (e, _saved(stack))

    def jac(th, r, aux):
        e, saved = aux
        _restore(stack, saved)
        return _jacobian(stack, e, th)

    res = levenberg_marquardt(fun, jac, theta, tol=tol, max_iter=max_iter,
                              feasible=lambda th: _stable(th[p_ab:p_ab + nc]),
                              progress=None if progress is None else
                              (lambda it, cost, expected, lam: progress(it, cost / stack.n, expected, lam)))
    _restore(stack, res.aux[1])
    stack.evaluations = res.evaluations
    return res.x, res.cost / stack.n, res.iterations, res.converged, _reason(res.reason, res.x, p_ab, nc)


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
    p_ab = na + sum(nb)
    if init is not None:
        theta = np.concatenate([init.A[1:]] + [b[k:] for b, k in zip(init.B, init.nk)] + [init.C[1:]])
    else:
        theta = hannan_rissanen(exps, na, nb, nc, nk)
    stack = _Stack(exps, na, nb, nk, nc, ic == 'estimate')
    cost0 = float(np.sum(_errors(stack, theta) ** 2) / stack.n)
    theta, cost, it, converged, reason = _minimize(stack, theta, tol, max_iter, progress)
    model = from_theta(theta[:p_ab], na, nb, nk, np.concatenate([[1.0], theta[p_ab:p_ab + nc]]))
    n_par = p_ab + nc
    model.Ts, model.method = Ts, 'armax'
    model.noise_variance = cost * stack.n / max(stack.n - n_par, 1)
    model.input_names = [input] if isinstance(input, str) else list(input)
    model.output_name = output
    model.info = {'iterations': it, 'converged': bool(converged), 'stop_reason': reason, 'ic': ic,
                  'cost': cost, 'initial_cost': cost0, 'n_samples': stack.n,
                  'evaluations': stack.evaluations,
                  'n_experiments': len(exps)}
    return model
