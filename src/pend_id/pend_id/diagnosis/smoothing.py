"""Smoothed measured states: the window origins of the prediction-error fit.

The encoders give quantised positions only. The state a prediction starts from (x, xdot, theta,
thetadot) is read off the data by a local least-squares polynomial (Savitzky-Golay) over
``SPAN_S`` seconds centred on each sample: its value and slope give position and rate.

Why smoothing rather than estimating each window's initial state with the parameters (multiple
shooting with nuisance states): the estimated states absorb part of what a missing effect does
(a window state fitted under a model without dry friction bends to reproduce a stop), so the
evidence for the effect shrinks and the gain-friction trade-off gets a long flat valley; and every
trial parameter vector needs its states re-solved, which makes each cost evaluation dozens of
simulations. Smoothed states are fixed by the data alone: every model is scored from the same
origins, a cost evaluation is one batched simulation, and a body at rest in the data (positions
constant over the span) starts at exactly zero rate, so the stick-slip integrator starts it stuck.

The span is short beside the pole's unstable time constant (about 0.2 s on the UTFPR plant), long
beside one encoder count: with 0.15 deg counts and Ts = 10 ms the rate noise is about 0.01 rad/s.
"""
import numpy as np

SPAN_S = 0.15
"""Length of the local polynomial fit, s."""
ORDER = 2
"""Degree of the local polynomial."""


def _window(n_samples, Ts, span_s):
    w = max(ORDER + 2, int(round(span_s / Ts))) | 1
    if w > n_samples:
        w = n_samples if n_samples % 2 else n_samples - 1
    return w


def _drive_term(u, Ts):
    """Double and single integrals of the held command at every sample (the shape of the motion the
    command causes, up to a gain): a regressor that lets the local fit follow the kinks a
    stepping command puts into the rates, which a plain polynomial smooths into a bias."""
    u = np.asarray(u, float)
    v = np.concatenate([[0.0], np.cumsum(u) * Ts])                 # integral at the samples
    d = np.concatenate([[0.0], np.cumsum(v[:-1] * Ts + 0.5 * u * Ts * Ts)])
    return d, v


def smoothed_states(run, span_s=None, with_std=False):
    """(K, 4) smoothed (x m, xdot m/s, theta rad, thetadot rad/s) at every sample of ``run``.

    Local least squares over ``span_s`` centred on each sample with regressors 1, t, t^2 (``ORDER``)
    and the double integral of the recorded command (:func:`_drive_term`). ``with_std``: also the
    (K, 4) standard deviations of these estimates from the local fits' residuals (floored at one
    encoder count's uniform noise, where the data stand still)."""
    x = np.asarray(run.x, float)
    th = np.asarray(run.theta, float)
    Ts = float(run.Ts)
    K = len(x)
    w = _window(K, Ts, SPAN_S if span_s is None else span_s)
    if w <= ORDER + 1:
        st = np.column_stack([x, np.zeros_like(x), th, np.zeros_like(th)])
        return (st, np.full_like(st, np.inf)) if with_std else st
    h = w // 2
    u = np.asarray(run.u, float)[:K - 1] if len(run.u) >= K - 1 else np.pad(run.u, (0, K - 1 - len(run.u)))
    D, V = _drive_term(u, Ts)
    D, V = D[:K], V[:K]
    idx = np.clip(np.arange(K)[:, None] + np.arange(-h, h + 1)[None, :], 0, K - 1)    # (K, w)
    tau = (idx - np.arange(K)[:, None]) * Ts
    cols = [tau ** j for j in range(ORDER + 1)]
    Dk = D[idx] - D[:, None]
    # the drive's own linear part is already in the polynomial: keep only its curvature
    cols.append(Dk - V[:, None] * tau)
    A = np.stack(cols, axis=-1)                                     # (K, w, p)
    AtA = np.einsum('kwi,kwj->kij', A, A) + 1e-18 * np.eye(A.shape[-1])
    out = np.empty((K, 4))
    std = np.empty((K, 4))
    inv = np.linalg.inv(AtA)
    dof = max(w - A.shape[-1], 1)
    for c, sig in ((0, x), (2, th)):
        Y = sig[idx]
        coef = np.linalg.solve(AtA, np.einsum('kwi,kw->ki', A, Y)[..., None])[..., 0]
        out[:, c] = coef[:, 0]
        res = Y - np.einsum('kwi,ki->kw', A, coef)
        d = np.abs(np.diff(sig))
        q = float(np.min(d[d > 0])) if np.any(d > 0) else 1e-9
        var = np.maximum(np.sum(res ** 2, axis=1) / dof, q * q / 12.0)
        std[:, c] = np.sqrt(var * inv[:, 0, 0])
        std[:, c + 1] = np.sqrt(var * inv[:, 1, 1])
        rate = coef[:, 1].copy()
        # a body standing still over the whole span has exactly zero rate (no round-off creep)
        rate[np.ptp(Y, axis=1) == 0.0] = 0.0
        out[:, c + 1] = rate
    return (out, std) if with_std else out
