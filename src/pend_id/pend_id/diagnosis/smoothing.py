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
from scipy.signal import savgol_filter

SPAN_S = 0.11
"""Length of the local polynomial fit, s."""
ORDER = 2
"""Degree of the local polynomial (2: unbiased for constant accelerations)."""


def _window(n_samples, Ts, span_s):
    w = max(ORDER + 2, int(round(span_s / Ts)) | 1)
    if w > n_samples:
        w = n_samples if n_samples % 2 else n_samples - 1
    return w


def smoothed_states(run, span_s=SPAN_S):
    """(K, 4) smoothed (x m, xdot m/s, theta rad, thetadot rad/s) at every sample of ``run``."""
    x = np.asarray(run.x, float)
    th = np.asarray(run.theta, float)
    Ts = float(run.Ts)
    w = _window(len(x), Ts, span_s)
    if w <= ORDER:
        return np.column_stack([x, np.zeros_like(x), th, np.zeros_like(th)])
    out = np.empty((len(x), 4))
    for c, sig in ((0, x), (2, th)):
        out[:, c] = savgol_filter(sig, w, ORDER, mode='interp')
        rate = savgol_filter(sig, w, ORDER, deriv=1, delta=Ts, mode='interp')
        # a body standing still over the whole span has exactly zero rate (no round-off creep)
        pad = np.pad(sig, w // 2, mode='edge')
        win = np.lib.stride_tricks.sliding_window_view(pad, w)
        rate[np.ptp(win, axis=1) == 0.0] = 0.0
        out[:, c + 1] = rate
    return out
