"""The model drawn over the live plant: the k-step prediction of ``pend-id compare`` on the last
seconds of the measurements (no ROS).

This is :func:`pend_id.diagnosis.api.compare` itself (same horizon, multiple shooting with each
window's initial state fitted on the lookback before it, same fit measure); the small wrapper
here only (a) turns the live samples into a :class:`pend_id.data.Run`, (b) keeps the residual
weights of the first call so later calls skip re-deriving them (the weights only balance x
against theta), and (c) lays the predicted samples out on the time axis of the plots.
"""
import math

import numpy as np

from pend_id.data import Run
from pend_id.diagnosis.api import compare
from pend_id.diagnosis.defaults import HORIZON_S
from pend_id.diagnosis.session import Session
from pend_plant.model import load_model


def live_prediction(t, u, x, theta, model, *, t0=0.0, horizon_s=HORIZON_S, weights=None):
    """k-step prediction of ``model`` over one stretch of live samples.

    ``t`` (s from the stretch start, uniform at the model's Ts), ``u`` (% PWM, the command over
    each step), ``x`` (m), ``theta`` (rad); ``t0``: time of the first sample on the plots' axis.
    Returns {'model', 'horizon_s', 'fit_pct': {'x', 'theta'} (%), 't', 'x', 'th' (predicted
    samples, windows separated by None), 'weights'} (pass ``weights`` back in the next call).
    """
    model = load_model(model)
    t = np.asarray(t, float)
    Ts = float(np.median(np.diff(t))) if len(t) > 1 else model.plant.sample_time
    # stamps carried as float seconds since 1970 keep ~0.2 us: snap to the microsecond so the
    # estimator's step divides the period
    Ts = round(Ts, 6)
    run = Run('live', t, np.asarray(u, float), np.asarray(x, float), np.asarray(theta, float),
              None, Ts, 'console')
    session = Session([run], horizon_s=horizon_s, holdout=False)
    if weights is not None:
        session.weights = np.asarray(weights, float)
    res = compare([run], model, horizon_s=horizon_s, horizons=(), session=session)
    pred = res['_prediction']
    W, yhat = pred['windows'], pred['yhat']
    ts, xs, ths = [], [], []
    for w in range(len(W)):
        idx = np.nonzero(W.eval_mask[w])[0]
        for i in idx:
            ts.append(round(t0 + float(t[W.start[w] + i]), 6))
            xs.append(float(yhat[w, i, 0]))
            ths.append(float(yhat[w, i, 1]))
        ts.append(None)         # a break between windows: each starts from its own fitted state
        xs.append(None)
        ths.append(None)
    fit = {k: (float(v) if math.isfinite(v) else None) for k, v in res['fit_pct'].items()}
    return {'model': model.name, 'horizon_s': horizon_s, 'fit_pct': fit, 't': ts, 'x': xs,
            'th': ths, 'weights': [float(w) for w in session.weights]}


__all__ = ['live_prediction']
