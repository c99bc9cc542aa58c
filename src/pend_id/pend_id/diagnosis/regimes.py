"""Where the model fails: the prediction residual split by operating regime, the worst windows.

Each scored sample of the H-step prediction is labelled from the measurements:

* ``stuck``: cart speed below a threshold (3 % of its rms, at least 2 mm/s); ``moving``: the rest;
* ``reversal``: the cart speed changes sign within +-3 samples;
* ``high_speed``: cart speed in its top 20 %; ``large_angle``: |theta| in its top 20 %;
* ``saturated``: |u| at the actuator saturation, or at the run's largest |u| when that value is
  held for at least 5 % of the run (a firmware clamp);
* ``after_setpoint_step``: within 1 s after a set-point change (closed-loop data).

Speeds are Savitzky-Golay derivatives (7 samples, quadratic) of the measured positions. For each
regime: its share of the samples and the RMS residual of x (m) and theta (rad) there, and the ratio
of its weighted mean-square residual to the overall one (> 1: the model does worse there).
"""
import numpy as np
from scipy.signal import savgol_filter


def _speed(x, Ts):
    if len(x) >= 7:
        return savgol_filter(x, 7, 2, deriv=1, delta=Ts)
    return np.gradient(x, Ts)


def labels(run, saturation=100.0):
    """Boolean regime labels (dict name -> (K,) array) for every sample of ``run``."""
    v = _speed(np.asarray(run.x, float), run.Ts)
    av = np.abs(v)
    rms = np.sqrt(np.mean(v ** 2)) if len(v) else 0.0
    stuck = av < max(0.03 * rms, 2e-3)
    sgn = np.sign(np.where(stuck, 0.0, v))
    rev = np.zeros(len(v), bool)
    nz = np.flatnonzero(sgn != 0)
    if nz.size > 1:
        flips = nz[1:][sgn[nz[1:]] != sgn[nz[:-1]]]
        for k in flips:
            rev[max(0, k - 3):k + 4] = True
    u = np.abs(np.asarray(run.u, float))
    umax = u.max() if u.size else 0.0
    sat = u >= 0.995 * saturation
    if umax > 0 and np.mean(u >= umax - 1e-9) >= 0.05:
        sat |= u >= umax - 1e-9
    th = np.abs(np.asarray(run.theta, float))
    out = {'stuck': stuck, 'moving': ~stuck, 'reversal': rev,
           'high_speed': av >= np.quantile(av, 0.8) if av.size else av > 0,
           'large_angle': th >= np.quantile(th, 0.8) if th.size else th > 0,
           'saturated': sat}
    if run.setpoint is not None:
        sp = np.asarray(run.setpoint, float)
        steps = np.flatnonzero(np.abs(np.diff(sp)) > 1e-9) + 1
        after = np.zeros(len(run.t), bool)
        n1 = int(round(1.0 / run.Ts))
        for k in steps:
            after[k:k + n1] = True
        out['after_setpoint_step'] = after[:len(run.t)]
    return out


def _samples(runs, pred):
    """Per scored sample: run index, sample index, residual (x, theta), weighted squared residual."""
    W = pred['windows']
    m = W.eval_mask
    n = m.shape[1]
    ri = np.repeat(W.run[:, None], n, 1)[m]
    ki = (W.start[:, None] + np.arange(n)[None, :])[m]
    e = (pred['yhat'] - np.nan_to_num(W.y))[m]
    return ri, ki, e


def regime_table(runs, pred, saturation=100.0):
    """Rows {regime, share, n, rms_x_m, rms_theta_rad, ratio} for each regime present."""
    ri, ki, e = _samples(runs, pred)
    lab = {}
    for i, r in enumerate(runs):
        for name, arr in labels(r, saturation).items():
            lab.setdefault(name, {})[i] = arr
    rms_all = np.sqrt(np.mean(e ** 2, axis=0))
    w = 1.0 / np.maximum(rms_all, 1e-12)
    ms_all = np.mean(np.sum((e * w) ** 2, axis=1))
    rows = [{'regime': 'all', 'share': 1.0, 'n': int(len(e)), 'rms_x_m': float(rms_all[0]),
             'rms_theta_rad': float(rms_all[1]), 'ratio': 1.0}]
    for name, per_run in lab.items():
        sel = np.array([per_run[i][k] if i in per_run and k < len(per_run[i]) else False
                        for i, k in zip(ri, ki)], bool)
        if sel.sum() == 0:
            rows.append({'regime': name, 'share': 0.0, 'n': 0, 'rms_x_m': None, 'rms_theta_rad': None,
                         'ratio': None})
            continue
        es = e[sel]
        rms = np.sqrt(np.mean(es ** 2, axis=0))
        rows.append({'regime': name, 'share': float(sel.mean()), 'n': int(sel.sum()),
                     'rms_x_m': float(rms[0]), 'rms_theta_rad': float(rms[1]),
                     'ratio': float(np.mean(np.sum((es * w) ** 2, axis=1)) / ms_all) if ms_all > 0 else 1.0})
    return rows


def worst_windows(runs, pred, n=5):
    """The ``n`` prediction windows with the largest weighted squared error: run, t0, t1 (s)."""
    W = pred['windows']
    order = np.argsort(pred['window_sse'])[::-1][:n]
    Ts = W.Ts
    out = []
    for i in order:
        a = int(W.start[i] + W.lookback)
        b = int(W.start[i] + W.n)
        out.append({'run': runs[W.run[i]].name, 'run_index': int(W.run[i]), 't0_s': a * Ts, 't1_s': b * Ts,
                    'sse': float(pred['window_sse'][i])})
    return out
