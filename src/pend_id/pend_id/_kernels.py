"""Compiled (numba) kernels of the ARMAX prediction error and its Jacobian.

Same arithmetic as the numpy reference in :mod:`pend_id.armax` (``_errors_np``, ``_jacobian_np``), with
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


@njit(cache=True)
def _valid(e, lengths):
    n = 0
    for r in range(lengths.shape[0]):
        n += lengths[r]
    out = np.empty(n)
    row = 0
    for r in range(lengths.shape[0]):
        for t in range(lengths[r]):
            out[row] = e[r, t]
            row += 1
    return out


@njit(cache=True)
def minimize(y, phi, lengths, theta, nc, ic, tol, max_iter):
    """The Levenberg-Marquardt loop of ``pend_id.armax._minimize``, compiled (no progress callback).

    Returns theta, cost, iterations, status (0 max_iter, 1 expected improvement below tol,
    2 no decrease), evaluations.
    """
    P = phi.shape[2]
    p = P + nc
    theta = theta.copy()
    e, eps, h, G = errors(y, phi, lengths, theta[:P].copy(), theta[P:].copy(), ic)
    ev = _valid(e, lengths)
    n = ev.shape[0]
    cost = (ev @ ev) / n
    lam, nu, it, status, evals = 1e-4, 2.0, 0, 0, 1
    while True:
        J = jacobian(phi, e, eps, h, G, lengths, theta[P:].copy(), ic)
        JT = np.ascontiguousarray(J.T)
        g = JT @ ev
        H = JT @ J
        dmax = 0.0
        for i in range(p):
            dmax = max(dmax, H[i, i])
        d = np.empty(p)
        for i in range(p):
            d[i] = max(H[i, i], 1e-10 * max(dmax, 1e-300))
        Hr = H.copy()
        for i in range(p):
            Hr[i, i] += 1e-12 * d[i]
        expected = (g @ np.linalg.solve(Hr, g)) / max(ev @ ev, 1e-300)
        if expected < tol:
            status = 1
            break
        if it >= max_iter:
            break
        it += 1
        improved = False
        while lam < 1e12:
            Hl = H.copy()
            for i in range(p):
                Hl[i, i] += lam * d[i]
            step = np.linalg.solve(Hl, -g)
            cand = theta + step
            if stable(cand[P:].copy()):
                e_c, eps_c, h_c, G_c = errors(y, phi, lengths, cand[:P].copy(), cand[P:].copy(), ic)
                evals += 1
                ev_c = _valid(e_c, lengths)
                cost_c = (ev_c @ ev_c) / n
                predicted = -(2.0 * (g @ step) + step @ (H @ step))
                rho = (cost - cost_c) * n / predicted if predicted > 0 else -1.0
                if cost_c <= cost and rho > 0:
                    improved = True
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    nu = 2.0
                    break
            lam *= nu
            nu *= 2.0
        if not improved:
            status = 2
            break
        theta, e, eps, h, G, ev, cost = cand, e_c, eps_c, h_c, G_c, ev_c, cost_c
        lam = max(lam, 1e-12)
    return theta, cost, it, status, evals
