"""k-step prediction and free-run simulation of polynomial models, with estimated initial conditions.

For ``A y = B u + C e`` (Ljung, sec. 3.2), write ``C = F_k A + q^-k G_k`` with ``deg F_k = k - 1``
(the first k terms of the power series C/A). The k-step-ahead predictor is

    y_hat(t | t-k) = (F_k B / C) u(t) + ((C - F_k A) / C) y(t)

(the y filter has k leading zero coefficients: it only uses y up to t-k). ``k = 1`` gives the one-step
predictor ``(B/C) u + (1 - A/C) y``; ``horizon=None`` (k = inf) gives the simulation ``(B/A) u``.

Initial conditions: the prediction is affine in the unknown states of its filters at the start of the
record, so they are estimated by linear least squares against the measured output over the whole record
(Matlab ``compare`` with ``InitialCondition='e'``). ``ic='zero'`` starts the filters at rest.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import lfilter


def predictor_filters(model, horizon=1):
    """``[(num, den, which)]``: filters whose outputs sum to the prediction; which = 'y' or input index."""
    A, C = model.A, model.C
    if horizon is None:
        return [(b, A, i) for i, b in enumerate(model.B)]
    k = int(horizon)
    if k < 1:
        raise ValueError(f'horizon must be >= 1 or None (simulation), got {horizon}')
    F = _series(C, A, k)
    ny = _sub(C, np.convolve(F, A))
    ny[:k] = 0.0  # exactly zero by construction; remove rounding
    filters = [(ny, C, 'y')] if np.any(ny) else []
    filters += [(np.convolve(F, b), C, i) for i, b in enumerate(model.B)]
    return filters


def _series(num, den, k):
    """First k coefficients of the power series num(q^-1)/den(q^-1)."""
    num = np.concatenate([num, np.zeros(max(k - len(num), 0))])
    out = np.zeros(k)
    for i in range(k):
        acc = num[i] - sum(den[j] * out[i - j] for j in range(1, min(i, len(den) - 1) + 1))
        out[i] = acc / den[0]
    return out


def _sub(a, b):
    n = max(len(a), len(b))
    return np.pad(a, (0, n - len(a))) - np.pad(b, (0, n - len(b)))


def predict(model, y, u, horizon=1, ic='estimate'):
    """Prediction of one experiment: ``horizon`` steps ahead (int >= 1) or simulation (None).

    ``y`` (N,) measured output, ``u`` (N,) or (N, nu) inputs, in the model's units. ``ic``: 'estimate'
    (least squares over the record) or 'zero'. Returns y_hat (N,).
    """
    y = np.asarray(y, dtype=float).ravel()
    u = np.asarray(u, dtype=float)
    u = u[:, None] if u.ndim == 1 else u
    N = len(y)
    yhat = np.zeros(N)
    basis = []
    for num, den, which in predictor_filters(model, horizon):
        s = y if which == 'y' else u[:, which]
        num, den = np.trim_zeros(num, 'b'), np.trim_zeros(den, 'b')
        if num.size == 0:
            continue
        yhat += lfilter(num, den, s)
        n_state = max(len(num), len(den)) - 1
        if ic == 'estimate' and n_state:
            zero = np.zeros(N)
            for j in range(n_state):
                zi = np.zeros(n_state)
                zi[j] = 1.0
                basis.append(lfilter(num, den, zero, zi=zi)[0])
    if ic == 'estimate' and basis:
        Phi = np.column_stack(basis)
        scale = np.linalg.norm(Phi, axis=0)
        scale[scale == 0] = 1.0
        x0, *_ = np.linalg.lstsq(Phi / scale, y - yhat, rcond=1e-10)
        yhat += (Phi / scale) @ x0
    elif ic not in ('estimate', 'zero'):
        raise ValueError(f"ic must be 'estimate' or 'zero', not {ic!r}")
    return yhat


def simulate(model, u, ic='zero', y=None):
    """Free-run simulation ``(B/A) u``; with ``ic='estimate'`` the initial state is fitted to ``y``."""
    u = np.asarray(u, dtype=float)
    if ic == 'estimate':
        return predict(model, y, u, None, 'estimate')
    return predict(model, np.zeros(len(u)), u, None, 'zero')
