"""Model quality: NRMSE and fit (SPEC eqs. 77-84), ``compare`` and residual analysis ``resid``.

* ``nrmse(y, yhat) = ||y - yhat|| / ||y - mean(y)||``; ``fit_pct = (1 - NRMSE) * 100`` (the thesis'
  REQMN^c; Matlab's ``compare`` fit). Both are unit-free.
* ``compare(model, data, horizon)``: fit of the 1-step (horizon=1), k-step (horizon=k) or free-run
  simulation (horizon=None, Matlab ``compare``'s default) prediction, initial conditions estimated per
  experiment, per experiment and pooled (NRMSE over all samples of all experiments, mean over all).
* ``resid(model, data, maxlag)``: normalised autocorrelation of the one-step residuals and their
  cross-correlation ``r_eu(tau) ~ sum e(t) u(t - tau)`` with each input, 99 % confidence bounds
  ``2.576 / sqrt(N)``, and verdicts by the portmanteau test ``Q = N sum r(tau)^2 ~ chi2(m)`` at the 1 %
  level: ``white`` (autocorrelation, lags 1..maxlag), ``independent`` (cross-correlation, lags
  nk_i..maxlag: the residual is not explained by the inputs the model uses) and ``feedback``
  (significant correlation at lags below nk_i: the input depends on the current or past residuals, as
  with the thesis' conditioned PRMLS, whose sign follows theta, or any controller). Lag products are formed inside each experiment only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2, norm

from .polynomial import experiments
from .predict import predict

CONFIDENCE = 0.99


def nrmse(y, yhat):
    """Normalised root-mean-square error ``||y - yhat|| / ||y - mean(y)||`` (SPEC eq. 82)."""
    y, yhat = np.asarray(y, dtype=float).ravel(), np.asarray(yhat, dtype=float).ravel()
    den = np.linalg.norm(y - y.mean())
    return float(np.linalg.norm(y - yhat) / den) if den > 0 else float('inf')


def fit_pct(y, yhat):
    """Fit in %: ``(1 - NRMSE) * 100`` (SPEC eq. 84, REQMN^c); 100 is perfect, can be negative."""
    return (1.0 - nrmse(y, yhat)) * 100.0


@dataclass
class Comparison:
    """Result of :func:`compare`: per-experiment fits (%), pooled fit (%), the predictions."""

    horizon: int | None
    names: list
    fits: list
    pooled_fit: float
    mean_fit: float
    y: list
    yhat: list

    def to_dict(self):
        return {'horizon': self.horizon, 'pooled_fit_pct': self.pooled_fit, 'mean_fit_pct': self.mean_fit,
                'runs': [{'name': n, 'fit_pct': f, 'n_samples': len(y)}
                         for n, f, y in zip(self.names, self.fits, self.y)]}


def compare(model, data, horizon=1, *, input=None, output=None, ic='estimate'):
    """Fit of the model's ``horizon``-step prediction (None = free-run simulation) on each experiment.

    ``data`` as for :func:`pend_id.identification.arx.arx`; signal names default to the model's.
    """
    exps, _ = experiments(data, input=input or model.input_names or 'u', output=output or model.output_name
                          or 'theta')
    ys, yh, fits = [], [], []
    for e in exps:
        p = predict(model, e.y, e.u, horizon, ic)
        ys.append(e.y)
        yh.append(p)
        fits.append(fit_pct(e.y, p))
    pooled = fit_pct(np.concatenate(ys), np.concatenate(yh))
    return Comparison(horizon, [e.name for e in exps], fits, pooled, float(np.mean(fits)), ys, yh)


@dataclass
class Residuals:
    """Result of :func:`resid` (correlations normalised to 1 at lag 0 / by the standard deviations)."""

    lags: np.ndarray
    autocorr: np.ndarray
    cross_lags: np.ndarray
    crosscorr: np.ndarray
    bound: float
    n: int
    white: bool
    independent: bool
    feedback: bool
    q_auto: float
    p_auto: float
    q_cross: list
    p_cross: list
    p_feedback: list
    e: list

    def to_dict(self):
        return {'n_samples': self.n, 'bound': self.bound, 'confidence': CONFIDENCE,
                'white': self.white, 'independent': self.independent, 'feedback': self.feedback,
                'autocorr': {'lags': self.lags.tolist(), 'values': self.autocorr.tolist(),
                             'q': self.q_auto, 'p_value': self.p_auto,
                             'outside': int(np.sum(np.abs(self.autocorr[1:]) > self.bound))},
                'crosscorr': [{'lags': self.cross_lags.tolist(), 'values': c.tolist(), 'q': q, 'p_value': p,
                               'p_value_negative_lags': pf, 'outside': int(np.sum(np.abs(c) > self.bound))}
                              for c, q, p, pf in zip(self.crosscorr, self.q_cross, self.p_cross,
                                                     self.p_feedback)]}


def _xcorr(a_list, b_list, lags):
    """sum_t a(t) b(t - lag) inside each experiment, for each lag."""
    out = np.zeros(len(lags))
    for a, b in zip(a_list, b_list):
        N = len(a)
        for j, L in enumerate(lags):
            if abs(L) < N:
                out[j] += a[L:] @ b[:N - L] if L >= 0 else a[:N + L] @ b[-L:]
    return out


def resid(model, data, maxlag=25, *, input=None, output=None):
    """Residual tests of the one-step prediction errors (estimated initial conditions)."""
    exps, _ = experiments(data, input=input or model.input_names or 'u', output=output or model.output_name
                          or 'theta')
    es = [e.y - predict(model, e.y, e.u, 1) for e in exps]
    n = sum(len(e) for e in es)
    lags = np.arange(0, maxlag + 1)
    ree = _xcorr(es, es, lags)
    auto = ree / ree[0] if ree[0] > 0 else np.zeros_like(ree)
    z = norm.ppf(0.5 + CONFIDENCE / 2)
    bound = float(z / np.sqrt(n))
    q_auto = float(n * np.sum(auto[1:] ** 2))
    p_auto = float(chi2.sf(q_auto, maxlag))
    cl = np.arange(-maxlag, maxlag + 1)
    cross, qc, pc, pf = [], [], [], []
    for i in range(exps[0].u.shape[1]):
        us = [e.u[:, i] - np.concatenate([x.u[:, i] for x in exps]).mean() for e in exps]
        ruu0 = sum(x @ x for x in us)
        c = _xcorr(es, us, cl) / np.sqrt(max(ree[0] * ruu0, 1e-300))
        cross.append(c)
        nk = min(model.nk[i], maxlag) if i < len(model.nk) else 0
        q = float(n * np.sum(c[cl >= nk] ** 2))
        qc.append(q)
        pc.append(float(chi2.sf(q, maxlag + 1 - nk)))
        pf.append(float(chi2.sf(n * np.sum(c[cl < nk] ** 2), maxlag + nk)))
    alpha = 1 - CONFIDENCE
    return Residuals(lags, auto, cl, np.array(cross), bound, n, p_auto > alpha,
                     all(p > alpha for p in pc), any(p <= alpha for p in pf), q_auto, p_auto, qc, pc,
                     pf, es)
