"""ARX identification by linear least squares: ``A(q) y(t) = sum_i B_i(q) u_i(t) + e(t)``.

Multi-experiment data: each experiment contributes the rows whose regressors lie inside it (its first
``max(na, nk_i + nb_i - 1)`` samples only serve as initial conditions), as Matlab's ``arx`` on a merged
``iddata``. Units: whatever the data carry (see :mod:`pend_id.identification.polynomial`).
"""
from __future__ import annotations

import numpy as np

from .polynomial import (IdentificationError, PolynomialModel, check_data, experiments, per_input,
                         regressors)


def stacked_regressors(exps, na, nb, nk):
    """Regressor matrix and target of all experiments, stacked (see :func:`polynomial.regressors`)."""
    parts = [regressors(e, na, nb, nk) for e in exps]
    return np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def solve_ls(phi, y, what='ARX'):
    """Least-squares solution of ``phi theta = y`` with a rank check; returns theta and residuals.

    Normal equations on the column-scaled regressors, Cholesky, one step of iterative refinement
    (a tall QR costs 100x more with some BLAS builds, for no gain at these condition numbers).
    Rank-deficient when the scaled Gram matrix has eigenvalue ratio below 1e-20 (cond(phi) > 1e10).
    """
    scale = np.linalg.norm(phi, axis=0)
    if np.any(scale == 0):
        raise IdentificationError(f'{what}: regressor column(s) {np.flatnonzero(scale == 0).tolist()} '
                                  'are identically zero')
    ps = phi / scale
    G = ps.T @ ps
    ev = np.linalg.eigvalsh(G)
    if ev[0] <= 1e-20 * ev[-1]:
        raise IdentificationError(f'{what}: the regressor matrix is rank-deficient (condition '
                                  f'{np.sqrt(ev[-1] / max(ev[0], 1e-300)):.3g}); the data cannot separate '
                                  'the parameters: lower the orders or excite the system more')
    L = np.linalg.cholesky(G)
    def _solve(rhs):
        return np.linalg.solve(L.T, np.linalg.solve(L, rhs))
    th = _solve(ps.T @ y)
    th += _solve(ps.T @ (y - ps @ th))
    theta = th / scale
    return theta, y - phi @ theta


def arx(data, na, nb, nk, *, input='u', output='theta') -> PolynomialModel:
    """Estimate an ARX(na, nb, nk) model by least squares.

    Parameters
    ----------
    data : Run, list of Run, (y, u) pair or list of pairs; see :func:`polynomial.experiments`.
    na : int, order of A (number of poles).
    nb, nk : int or one per input: number of B coefficients and input delay in samples.
    input, output : signal names when ``data`` holds Runs (``u`` %, ``x`` m, ``theta`` rad).

    Returns a :class:`PolynomialModel` (C = 1) with ``info``: ``n_samples`` (rows used), ``cost``
    (mean squared one-step prediction error) and ``parameter_std`` (standard errors of theta).
    Raises :class:`IdentificationError` if the data cannot support the orders.
    """
    exps, Ts = experiments(data, input=input, output=output)
    nu = exps[0].u.shape[1]
    nb, nk = per_input(nb, nu, 'nb'), per_input(nk, nu, 'nk')
    na = int(na)
    if na < 0:
        raise IdentificationError(f'na must be >= 0, got {na}')
    check_data(exps, na, nb, nk, what=f'ARX({na},{nb},{nk})')
    phi, y = stacked_regressors(exps, na, nb, nk)
    theta, res = solve_ls(phi, y)
    n, p = phi.shape
    lam = float(res @ res / max(n - p, 1))
    cov = lam * np.linalg.pinv(phi.T @ phi)
    model = from_theta(theta, na, nb, nk, [1.0])
    model.Ts, model.noise_variance, model.method = Ts, lam, 'arx'
    model.input_names = [input] if isinstance(input, str) else list(input)
    model.output_name = output
    model.info = {'n_samples': int(n), 'n_experiments': len(exps), 'cost': float(res @ res / n),
                  'parameter_std': np.sqrt(np.diag(cov)).tolist()}
    return model


def from_theta(theta, na, nb, nk, C):
    """Build the model from the stacked parameter vector ``[a1..a_na, b_1..., b_nu...]``."""
    A = np.concatenate([[1.0], theta[:na]])
    B, k = [], na
    for b, d in zip(nb, nk):
        B.append(np.concatenate([np.zeros(d), theta[k:k + b]]))
        k += b
    return PolynomialModel(A, B, C, nk)
