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

**The drive's timing** (:func:`input_shape`). The local fit's drive regressor is the double
integral of the command as the motor applies it. A plant whose command acts late (a dead time) or
builds up (a motor or belt lag) bends its rates a few milliseconds after each command step; a
regressor that bends at the step itself biases every smoothed rate (on a PyBullet recording with a
7 ms delay: cart rates off by 0.012 m/s rms, 14 times more than with the right timing), so every
model is scored from wrong origins and a delay fits no better than a lag. The timing is read off
each run's data alone, before any model is fitted: the delay, or the lag, whose drive regressor
leaves the least cart-position residual in the local fits (a plant that applies the command at
once is recovered at 0: any other timing multiplies the residual several times). It is adopted only
where it at least halves that residual (``SHAPE_GAIN``); it is the same for every candidate model.
"""
import math

import numpy as np
from scipy.signal import lfilter

SPAN_S = 0.15
"""Length of the local polynomial fit, s."""
ORDER = 2
"""Degree of the local polynomial."""


def _window(n_samples, Ts, span_s):
    w = max(ORDER + 2, int(round(span_s / Ts))) | 1
    if w > n_samples:
        w = n_samples if n_samples % 2 else n_samples - 1
    return w


SHAPE_SUB = 20
"""Sub-intervals per sample period on which a delayed or lagged drive is integrated."""
SHAPE_DELAYS_S = tuple(1e-3 * k for k in range(0, 62, 2))
"""Delays tried for the drive's timing (then refined between the grid neighbours of the best), s."""
SHAPE_LAGS_S = tuple(1e-3 * k for k in (1, 2, 3, 4, 6, 8, 11, 16, 22, 32, 45, 64, 90))
"""First-order lags tried for the drive's timing (then refined likewise), s."""
SHAPE_GAIN = 0.5
"""A drive timing other than "at once" is adopted where its residual is below this fraction. On the
campaign's 150 recordings every hidden delay or lag read below 0.3; the only other timings read
were 1 ms "lags" at 0.67-0.90 on two belt-backlash recordings (a short hold of the reading after
each reversal), which this keeps out."""


def _drive_term(u, Ts, delay=0.0, tau=0.0):
    """Double and single integrals of the held command at every sample (the shape of the motion the
    command causes, up to a gain): a regressor that lets the local fit follow the kinks a
    stepping command puts into the rates, which a plain polynomial smooths into a bias.
    ``delay`` (s): the command acts that late; ``tau`` (s): through a first-order lag."""
    u = np.asarray(u, float)
    if delay <= 0.0 and tau <= 0.0:
        v = np.concatenate([[0.0], np.cumsum(u) * Ts])                 # integral at the samples
        d = np.concatenate([[0.0], np.cumsum(v[:-1] * Ts + 0.5 * u * Ts * Ts)])
        return d, v
    n = SHAPE_SUB
    h = Ts / n
    k = np.floor(((np.arange(len(u) * n) + 0.5) * h - delay) / Ts).astype(int)
    c = np.where(k >= 0, u[np.clip(k, 0, max(len(u) - 1, 0))], 0.0)   # command in force, per sub-interval
    if tau > 0.0:   # exact first-order response to a constant target over each sub-interval
        a = math.exp(-h / tau)
        f_end = lfilter([1.0 - a], [1.0, -a], c)
        f_start = np.concatenate([[0.0], f_end[:-1]])
        c = c + (f_start - c) * (tau / h) * (1.0 - a)                  # mean over the sub-interval
    vf = np.concatenate([[0.0], np.cumsum(c) * h])
    df = np.concatenate([[0.0], np.cumsum(vf[:-1] * h + 0.5 * c * h * h)])
    return df[::n], vf[::n]


def _local_design(K, Ts, w, D, V):
    h = w // 2
    idx = np.clip(np.arange(K)[:, None] + np.arange(-h, h + 1)[None, :], 0, K - 1)    # (K, w)
    tau = (idx - np.arange(K)[:, None]) * Ts
    cols = [tau ** j for j in range(ORDER + 1)]
    # the drive's own linear part is already in the polynomial: keep only its curvature
    cols.append(D[idx] - D[:, None] - V[:, None] * tau)
    return idx, np.stack(cols, axis=-1)                                                # (K, w, p)


def _gram(A):
    return np.einsum('kwi,kwj->kij', A, A) + 1e-18 * np.eye(A.shape[-1])


def _ridged(G):
    """The normal matrices ``G`` (K, p, p) with a ridge of 1e-10 of their own diagonal on those
    that are singular. A command that chatters between +-100 % every sample (a bang-bang loop on a
    coarse encoder) makes the drive column a straight line within a window, one with the
    polynomial's: the collinear column's share goes to the polynomial (the fit, and so the
    residual, is the same). Called only when solving ``G`` failed, so every other data set's
    figures stay as they were."""
    G = G.copy()
    ev = np.linalg.eigvalsh(G)
    bad = ev[:, 0] <= 1e-12 * ev[:, -1]
    G[bad] += 1e-10 * np.einsum('kii->ki', G[bad])[..., None] * np.eye(G.shape[-1])
    return G


def _local_fit(A, AtA, Y):
    """Every sample's local least squares of Y (K, w) on the design A (K, w, p): (coef, residuals)."""
    b = np.einsum('kwi,kw->ki', A, Y)[..., None]
    try:
        coef = np.linalg.solve(AtA, b)[..., 0]
    except np.linalg.LinAlgError:
        coef = np.linalg.solve(_ridged(AtA), b)[..., 0]
    return coef, Y - np.einsum('kwi,ki->kw', A, coef)


def _commands(run, K):
    u = np.asarray(run.u, float)
    return u[:K - 1] if len(u) >= K - 1 else np.pad(u, (0, K - 1 - len(u)))


def _x_residual(run, delay, tau, span_s=SPAN_S):
    x = np.asarray(run.x, float)
    K = len(x)
    D, V = _drive_term(_commands(run, K), float(run.Ts), delay, tau)
    idx, A = _local_design(K, float(run.Ts), _window(K, float(run.Ts), span_s), D[:K], V[:K])
    _, res = _local_fit(A, _gram(A), x[idx])
    return float(np.sum(res ** 2))


_SHAPES = {}


def input_shape(run):
    """The drive's timing read off one run: {'delay': s, 'tau': s, 'ratio': residual at that timing
    over the residual with the command acting at once} (see the module's docstring). Both zero
    where no timing lowers the residual by ``SHAPE_GAIN``, where the best sits at the longest delay
    or lag searched, or where the run is too short to tell (under four smoothing spans)."""
    if getattr(run, 'x', None) is None:          # a plant without a cart (the arm): no drive to time
        return {'delay': 0.0, 'tau': 0.0, 'ratio': 1.0}
    x = np.asarray(run.x, float)
    key = (getattr(run, 'name', ''), len(x), float(run.Ts), hash(x.tobytes()),
           hash(np.asarray(run.u, float).tobytes()))
    if key in _SHAPES:
        return dict(_SHAPES[key])
    out = {'delay': 0.0, 'tau': 0.0, 'ratio': 1.0}
    if len(x) >= 4 * _window(len(x), float(run.Ts), SPAN_S) and np.ptp(x) > 0:
        r0 = _x_residual(run, 0.0, 0.0)
        if r0 > 0:
            def ratio(g, which):     # which: 0 a delay of g s, 1 a lag of g s
                return _x_residual(run, *((g, 0.0) if which == 0 else (0.0, g))) / r0
            best = (1.0, 0.0, 0)
            for grid, which in ((SHAPE_DELAYS_S, 0), (SHAPE_LAGS_S, 1)):
                i = int(np.argmin([ratio(g, which) for g in grid]))
                lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
                for g in np.linspace(lo, hi, 9):      # refine between the neighbours
                    c = ratio(g, which)
                    if c < best[0]:
                        best = (c, g, which)
            longest = (SHAPE_DELAYS_S, SHAPE_LAGS_S)[best[2]][-1]
            # at the end of the search the data ask for more than a timing: something else
            if best[0] < SHAPE_GAIN and 0.0 < best[1] < longest:
                out = {'delay': float(best[1]) if best[2] == 0 else 0.0,
                       'tau': float(best[1]) if best[2] == 1 else 0.0, 'ratio': float(best[0])}
    _SHAPES[key] = out
    return dict(out)


def drive_timing(runs):
    """{run name: :func:`input_shape`} for ``runs`` (diagnose reports it; the fits start from it)."""
    return {r.name: input_shape(r) for r in runs}


def smoothed_states(run, span_s=None, with_std=False, shape='auto'):
    """(K, 4) smoothed (x m, xdot m/s, theta rad, thetadot rad/s) at every sample of ``run``.

    Local least squares over ``span_s`` centred on each sample with regressors 1, t, t^2 (``ORDER``)
    and the double integral of the recorded command as the motor applies it (:func:`_drive_term`,
    with the timing of :func:`input_shape`; ``shape``: 'auto', None for "at once", or a dict with
    ``delay`` and ``tau`` in s). ``with_std``: also the (K, 4) standard deviations of these
    estimates from the local fits' residuals (floored at one encoder count's uniform noise, where
    the data stand still)."""
    x = np.asarray(run.x, float)
    th = np.asarray(run.theta, float)
    Ts = float(run.Ts)
    K = len(x)
    w = _window(K, Ts, SPAN_S if span_s is None else span_s)
    if w <= ORDER + 1:
        st = np.column_stack([x, np.zeros_like(x), th, np.zeros_like(th)])
        return (st, np.full_like(st, np.inf)) if with_std else st
    if shape == 'auto':
        shape = input_shape(run)
    shape = shape or {}
    D, V = _drive_term(_commands(run, K), Ts, shape.get('delay', 0.0), shape.get('tau', 0.0))
    idx, A = _local_design(K, Ts, w, D[:K], V[:K])
    AtA = _gram(A)
    out = np.empty((K, 4))
    std = np.empty((K, 4))
    try:
        inv = np.linalg.inv(AtA)
    except np.linalg.LinAlgError:
        AtA = _ridged(AtA)
        inv = np.linalg.inv(AtA)
    dof = max(w - A.shape[-1], 1)
    for c, sig in ((0, x), (2, th)):
        Y = sig[idx]
        coef, res = _local_fit(A, AtA, Y)
        out[:, c] = coef[:, 0]
        d = np.abs(np.diff(sig))
        q = float(np.min(d[d > 0])) if np.any(d > 0) else 1e-9
        var = np.maximum(np.sum(res ** 2, axis=1) / dof, q * q / 12.0)
        # a window left ill-conditioned by a chattering command (see _ridged) may give a diagonal
        # of its inverse below nought: its uncertainty is not known
        for j in (0, 1):
            std[:, c + j] = np.sqrt(np.where(inv[:, j, j] > 0, var * inv[:, j, j], np.inf))
        rate = coef[:, 1].copy()
        # a body standing still over the whole span has exactly zero rate (no round-off creep)
        rate[np.ptp(Y, axis=1) == 0.0] = 0.0
        out[:, c + 1] = rate
    return (out, std) if with_std else out
