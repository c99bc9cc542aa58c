"""Compiled (numba) kernels of the ARMAX prediction error and its Jacobian.

Same arithmetic as the numpy reference in :mod:`pend_id.identification.armax` (``_errors_np``, ``_jacobian_np``), with
the loops written out so one call costs microseconds instead of the numpy call overhead that dominates
the small problems of this project (runs of 25-400 samples, 9 parameters). Used when numba imports;
``ENABLED`` says whether it did.
"""
import numpy as np

try:
    from numba import njit
    ENABLED = True
except ImportError:  # pragma: no cover - numba is a listed dependency
    ENABLED = False

    def njit(*args, **kwargs):
        def wrap(f):
            return f
        return wrap


@njit(cache=True)
def errors(y, phi, lengths, ab, c, ic):
    """Prediction errors (R, L); with ``ic`` also the pre-sample errors, free responses and Gram."""
    R, L = y.shape
    P = phi.shape[2]
    nc = c.shape[0]
    e = np.zeros((R, L))
    for r in range(R):
        for t in range(lengths[r]):
            v = y[r, t]
            for k in range(P):
                v -= phi[r, t, k] * ab[k]
            for k in range(1, min(nc, t) + 1):
                v -= c[k - 1] * e[r, t - k]
            e[r, t] = v
    h = np.zeros((nc, L))
    eps = np.zeros((R, nc))
    G = np.zeros((R, nc, nc))
    if ic and nc > 0:
        for j in range(1, nc + 1):              # response to a unit e(t0 - j)
            for t in range(L):
                v = 0.0
                if t + j <= nc:
                    v = -c[t + j - 1]
                for k in range(1, min(nc, t) + 1):
                    v -= c[k - 1] * h[j - 1, t - k]
                h[j - 1, t] = v
        for r in range(R):
            n = lengths[r]
            b = np.zeros(nc)
            for i in range(nc):
                for t in range(n):
                    b[i] += h[i, t] * e[r, t]
                for j in range(nc):
                    s = 0.0
                    for t in range(n):
                        s += h[i, t] * h[j, t]
                    G[r, i, j] = s
            tr = 0.0
            for i in range(nc):
                tr += G[r, i, i]
            for i in range(nc):
                G[r, i, i] += 1e-12 * tr + 1e-300
            x = np.linalg.solve(G[r], b)
            for i in range(nc):
                eps[r, i] = -x[i]
            for t in range(n):
                for i in range(nc):
                    e[r, t] += eps[r, i] * h[i, t]
    return e, eps, h, G


@njit(cache=True)
def jacobian(phi, e, eps, h, G, lengths, c, ic):
    """de/dtheta (n_valid, P + nc), projected on the complement of the free responses with ``ic``."""
    R, L, P = phi.shape
    nc = c.shape[0]
    p = P + nc
    n_valid = 0
    for r in range(R):
        n_valid += lengths[r]
    J = np.zeros((n_valid, p))
    row = 0
    g = np.zeros((L, p))
    for r in range(R):
        n = lengths[r]
        for t in range(n):
            for k in range(P):
                g[t, k] = phi[r, t, k]
            for k in range(1, nc + 1):
                if t >= k:
                    g[t, P + k - 1] = e[r, t - k]
                elif ic:
                    g[t, P + k - 1] = eps[r, k - t - 1]
                else:
                    g[t, P + k - 1] = 0.0
        for t in range(n):                      # J = -(1/C) g, filter at rest
            for k in range(p):
                v = -g[t, k]
                for m in range(1, min(nc, t) + 1):
                    v -= c[m - 1] * J[row + t - m, k]
                J[row + t, k] = v
        if ic and nc > 0:
            FtJ = np.zeros((nc, p))
            for i in range(nc):
                for t in range(n):
                    for k in range(p):
                        FtJ[i, k] += h[i, t] * J[row + t, k]
            M = np.linalg.solve(G[r], FtJ)
            for t in range(n):
                for k in range(p):
                    s = 0.0
                    for i in range(nc):
                        s += h[i, t] * M[i, k]
                    J[row + t, k] -= s
        row += n
    return J


@njit(cache=True)
def stable(c):
    """Schur-Cohn step-down test: is 1 + c1 z^-1 + ... minimum phase?"""
    a = np.empty(c.shape[0] + 1)
    a[0] = 1.0
    a[1:] = c
    n = a.shape[0]
    while n > 1:
        k = a[n - 1] / a[0]
        if not abs(k) < 1.0:
            return False
        b = np.empty(n - 1)
        for i in range(n - 1):
            b[i] = a[i] - k * a[n - 1 - i]
        a[:n - 1] = b
        n -= 1
    return True
