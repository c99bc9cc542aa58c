"""The black box beside the physical model: ARMAX prediction of held-out runs at the same horizon.

``compare`` scores a physical model by its H-step prediction of held-out runs (windows of
``horizon_s`` from states read off the data, :mod:`.prediction`). Whether the physics is any good
is only clear next to a curve fit given the same data and the same task, so this module fits a
black box on the same estimation runs and scores it on the same samples with the same fit %.

Choice of black box (same inputs and outputs as the grey box: x and theta from the PWM u):

* one ARMAX per output, input u only, ``A(q) y = B(q) u + C(q) e``
  (:func:`pend_id.identification.armax.armax`, prediction-error fit, initial conditions estimated per run):
  theta/u with the thesis' ARMAX(3, 3, 2, 1) (SPEC section 3), x/u with ARMAX(4, 4, 2, 1), the
  order of the white-box x/u transfer function (4 poles, SPEC section 1). The thesis' x model
  takes theta as its input; here theta is an output to be predicted, so feeding the measured theta
  would hand the black box information the physical model does not get.
* the output's own past enters through the k-step predictor of :mod:`pend_id.identification.predict`
  (``y_hat(t | t - k)`` uses y up to ``t - k`` and u up to t, as the physical model's window uses
  the recorded command over the horizon and measurements up to the origin).

Scoring, the definition of the diagnosis (``session.Session.prediction`` and
``session.prediction_summary``): the held-out runs are cut into the physical model's prediction
windows (:func:`.prediction.make_windows`, stride ``horizon_s``; by default as ``Session`` cuts them
today: origins at smoothed measured states, no lookback, the origin itself not scored; or the
``windows`` given). A sample ``j`` steps after a window's origin is predicted by the j-step
predictor, so every window is predicted 1..H steps ahead from what was measured up to its origin;
fit % = (1 - NRMSE) * 100 (:func:`pend_id.identification.metrics.fit_pct`) pooled over the evaluated samples of
all windows, per signal. The predictors' initial filter states are fitted by least squares over
each held-out record (``ic='estimate'``, Matlab ``compare``): they only shape the first samples of
a record. (The physical model's smoothed origin states use a centred 0.11 s span, i.e. the 5
samples after the origin as well: a small advantage for the physical model, not for this one.)

Units: x m, theta rad, u % PWM, time s. Plain numpy, no ROS.
"""
from __future__ import annotations

import numpy as np

from ..identification.armax import armax
from ..identification.metrics import fit_pct
from ..identification.predict import predict
from .prediction import make_windows
from .session import LOOKBACK_S

ORDERS = {'x': (4, 4, 2, 1), 'theta': (3, 3, 2, 1)}
"""ARMAX orders (na, nb, nc, nk) per output, input u: theta the thesis', x the white-box order."""
WINDOWS = {'lookback_s': LOOKBACK_S, 'smoothed': True}
"""How ``Session`` cuts its prediction windows (states 'smoothed' and 'refitted'): the same."""


def fit_blackbox(est_runs, orders=None):
    """ARMAX models per output (dict 'x', 'theta' -> PolynomialModel) on the estimation runs."""
    orders = dict(ORDERS, **(orders or {}))
    out = {}
    for sig in ('x', 'theta'):
        na, nb, nc, nk = orders[sig]
        out[sig] = armax(list(est_runs), na, nb, nc, nk, input='u', output=sig)
    return out


def held_out_windows(runs, horizon_s):
    """The prediction windows of ``runs`` cut as the physical model's (:data:`WINDOWS`)."""
    return make_windows(list(runs), horizon_s, stride_s=horizon_s, **WINDOWS)


def window_predictions(models, runs, W):
    """The black box's predictions on windows ``W`` of ``runs``: yhat (N, n + 1, 2), NaN outside
    ``W.eval_mask``; a sample j steps after its window's origin by the j-step predictor."""
    L = W.lookback
    yhat = np.full(W.y.shape, np.nan)
    for ri, run in enumerate(runs):
        idx = np.flatnonzero(W.run == ri)
        if not idx.size:
            continue
        steps = sorted({max(1, col - L) for i in idx for col in np.flatnonzero(W.eval_mask[i])})
        for c, sig in enumerate(('x', 'theta')):
            y = run.signal(sig)
            # the j-step predictor over the whole run, for every step count a window needs
            pred = {j: predict(models[sig], y, run.u, j, 'estimate') for j in steps}
            for i in idx:
                s = W.start[i]
                for col in np.flatnonzero(W.eval_mask[i]):
                    yhat[i, col, c] = pred[max(1, col - L)][s + col]
    return yhat


def window_fit(W, yhat):
    """Fit % per signal pooled over the evaluated samples of windows W (the diagnosis' definition)."""
    m = W.eval_mask
    return {sig: float(fit_pct(W.y[:, :, c][m], yhat[:, :, c][m])) for c, sig in enumerate(('x', 'theta'))}


def blackbox_prediction(est_runs, val_runs, horizon_s, *, windows=None, orders=None):
    """ARMAX fitted on ``est_runs``, its ``horizon_s`` prediction of ``val_runs`` scored as the
    physical model's is (module docstring). ``windows``: the Windows of ``val_runs`` to score on
    (default :func:`held_out_windows`), e.g. those of a session's prediction; ``orders``: ARMAX
    orders per output overriding :data:`ORDERS`. Returns a JSON-able dict: ``horizon_s``,
    ``lookback_s``, ``fit_pct`` {x, theta} (%), ``fit_pct_by_run`` {name: {x, theta}}, ``n_samples`` (evaluated, per signal),
    ``models`` {x, theta: {orders, input, A, B, C, converged, stop_reason}}, ``method`` (text);
    for plots (dropped by ``api.jsonable``): ``_windows`` (the Windows) and ``_yhat`` (predictions).
    """
    est_runs, val_runs = list(est_runs), list(val_runs)
    if not est_runs or not val_runs:
        raise ValueError('the black box needs estimation runs and held-out runs')
    used = dict(ORDERS, **(orders or {}))
    models = fit_blackbox(est_runs, used)
    W = held_out_windows(val_runs, horizon_s) if windows is None else windows
    yhat = window_predictions(models, val_runs, W)
    by_run = {}
    for ri, run in enumerate(val_runs):
        sel = np.flatnonzero(W.run == ri)
        if sel.size:
            by_run[run.name] = window_fit(W.subset(sel), yhat[sel])
    mdl = {sig: {'orders': list(m.orders), 'input': 'u',
                 'A': m.A.tolist(), 'B': [b.tolist() for b in m.B], 'C': m.C.tolist(),
                 'converged': bool(m.info.get('converged')), 'stop_reason': m.info.get('stop_reason')}
           for sig, m in models.items()}
    return {'horizon_s': horizon_s, 'lookback_s': W.lookback * W.Ts, 'fit_pct': window_fit(W, yhat),
            'fit_pct_by_run': by_run, 'n_samples': int(W.eval_mask.sum()), 'models': mdl,
            '_windows': W, '_yhat': yhat,
            'method': f'SISO ARMAX per output from u (x: ARMAX{tuple(used["x"])}, theta: '
                      f'ARMAX{tuple(used["theta"])}), j-step predictors, windows and fit % as the '
                      f'physical model'}


def main(argv=None):
    """``python -m pend_id.diagnosis.blackbox DATA [--horizon-s S] [--exclude-inconsistent]``:
    the black box's held-out fit with the diagnosis' split (every third run held out)."""
    import argparse

    from ..data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from .session import split_runs
    p = argparse.ArgumentParser(prog='python -m pend_id.diagnosis.blackbox',
                                description='ARMAX k-step prediction of held-out runs, scored as compare does.')
    p.add_argument('data', help='CSV file/folder or rosbag2 bag(s)')
    p.add_argument('--horizon-s', type=float, default=0.25, help='prediction horizon, s (default 0.25)')
    p.add_argument('--angle-limit', type=float, default=THESIS_ANGLE_LIMIT_PCT, metavar='PCT',
                   help='cut runs before |theta| > PCT %% of 180 deg (default 18.64, 0 = no cut)')
    p.add_argument('--exclude-inconsistent', action='store_true',
                   help='leave out the runs diagnosis.consistency flags')
    args = p.parse_args(argv)
    runs = load_runs(args.data)
    if args.angle_limit > 0:
        runs = select(runs, args.angle_limit)
    if args.exclude_inconsistent:
        from .consistency import check_runs, consistent_runs, inconsistent
        report = check_runs(runs)
        runs, bad = consistent_runs(runs, report), inconsistent(report)
        print(f'left out {len(bad)} inconsistent runs: {", ".join(bad) or "-"}')
    est, val = split_runs(runs)
    res = blackbox_prediction(est, val, args.horizon_s)
    print(f'{res["method"]}')
    print(f'{len(est)} estimation runs, {len(val)} held out, {res["n_samples"]} samples scored')
    print(f'held-out {args.horizon_s:g} s fit: x {res["fit_pct"]["x"]:.1f} %, theta {res["fit_pct"]["theta"]:.1f} %')
    return res


if __name__ == '__main__':
    main()
