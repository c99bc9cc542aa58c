"""ARMAX models of a recorded experiment, as the identifier's ``fit`` service writes them. No ROS.

:func:`fit_recording` loads a bag (:func:`pend_id.data.load_runs`), cuts it before the first
|theta| > ``angle_limit_pct`` (:func:`pend_id.data.select`, the thesis' 18.64 % of 180 deg) and fits,
like the thesis (SPEC §3), two ARMAX models in SI units: theta/u (rad per % PWM) and x/theta (m per rad).
Each gets its 1-step and free-run simulation fits (:func:`pend_id.identification.metrics.compare`).

``model.json`` (written next to the bag's files, inside the bag folder) extends the ``pend-id --json``
schema (:mod:`pend_id.cli`), so ``pend-id compare DATA --load model.json`` reads its theta/u model::

    {"command": "identifier fit", "data": str, "units": "si", "runs": [str],
     "selection": {"angle_limit_pct": float, "n_samples": int},
     "model": {...theta/u PolynomialModel.to_dict()...},
     "models": {"theta_u" | "x_theta": {"orders": [na, nb, nc, nk], "model": {...to_dict(): A, B, C,
                "tf": [{"num", "den", "zeros", "poles", "gain"}], ...},
                "compare": [{"horizon": 1 | null, "pooled_fit_pct", "mean_fit_pct", "runs"}]}}}
"""
from __future__ import annotations

import json
from pathlib import Path

from ..identification.armax import armax
from ..data import load_runs, select
from ..identification.metrics import compare

MODELS = (('theta_u', 'u', 'theta'), ('x_theta', 'theta', 'x'))
"""Key, input, output of the two models (the thesis' cascade: theta from PWM, x from theta)."""


def _orders(value, what):
    vals = [int(v) for v in value]
    if len(vals) != 4 or min(vals) < 0 or vals[0] < 1 or vals[1] < 1:
        raise ValueError(f'{what} must be [na >= 1, nb >= 1, nc >= 0, nk >= 0], got {list(value)}')
    return vals


def fit_recording(bag, orders_theta_u=(3, 3, 2, 1), orders_x_theta=(3, 3, 2, 0), angle_limit_pct=18.64,
                  progress=None):
    """Fit the two ARMAX models on the bag (folder) ``bag``; returns the ``model.json`` dict.

    ``progress``: optional ``callback(text)`` after each model.
    Raises :class:`pend_id.data.DataError` (unusable bag) or ``ValueError`` (no samples inside the
    angle limit, orders the data cannot support).
    """
    orders = {'theta_u': _orders(orders_theta_u, 'orders_theta_u'),
              'x_theta': _orders(orders_x_theta, 'orders_x_theta')}
    runs = load_runs(bag)
    sel = select(runs, angle_limit_pct)
    if not sel:
        raise ValueError(f'{bag}: no run keeps enough samples before |theta| exceeds '
                         f'{angle_limit_pct:g} % of 180 deg')
    out = {'command': 'identifier fit', 'data': str(bag), 'units': 'si', 'runs': [r.name for r in sel],
           'selection': {'angle_limit_pct': float(angle_limit_pct), 'n_samples': int(sum(len(r) for r in sel)),
                         'n_samples_recorded': int(sum(len(r) for r in runs))},
           'models': {}}
    for key, inp, outp in MODELS:
        na, nb, nc, nk = orders[key]
        # no per-iteration callback: armax runs its compiled loop only without one
        model = armax(sel, na, nb, nc, nk, input=inp, output=outp)
        if progress is not None:
            progress(f'{key} ARMAX [{na}, {nb}, {nc}, {nk}] fitted')
        out['models'][key] = {'orders': orders[key], 'input': inp, 'output': outp,
                              'model': model.to_dict(),
                              'compare': [compare(model, sel, h).to_dict() for h in (1, None)]}
    out['model'] = out['models']['theta_u']['model']
    return out


def write_model(result, bag):
    """Write ``result`` as ``<bag>/model.json``; returns the path."""
    path = Path(bag) / 'model.json'
    path.write_text(json.dumps(result, indent=1))
    return path


def _c(v):
    re, im = v
    return f'{re:.4f}' if abs(im) < 1e-12 else f'{re:.4f}{im:+.4f}j'


def _fit_text(value):
    # The free run of an open-loop unstable model (theta/u of the upright pendulum) drifts away on
    # any record longer than a second or two; its NRMSE then means nothing and is said so.
    return f'{value:.2f}' if value > -1000.0 else 'diverges (unstable model)'


def summary(result):
    """Flat ``{key: text}`` of the fits, poles and zeros (for /diagnostics and the log)."""
    out = {'samples': str(result['selection']['n_samples'])}
    for key, m in result['models'].items():
        fits = {c['horizon']: c['pooled_fit_pct'] for c in m['compare']}
        tf = m['model']['tf'][0]
        out[f'{key}.orders'] = ' '.join(str(v) for v in m['orders'])
        out[f'{key}.fit_1step_pct'] = _fit_text(fits[1])
        out[f'{key}.fit_sim_pct'] = _fit_text(fits[None])
        out[f'{key}.poles'] = ' '.join(_c(p) for p in tf['poles'])
        out[f'{key}.zeros'] = ' '.join(_c(z) for z in tf['zeros'])
        out[f'{key}.gain'] = f'{tf["gain"]:.6g}'
    return out


def fit_message(result, path):
    """``(text, values)`` for the log, the service reply and /diagnostics."""
    values = dict(summary(result), model=str(path))

    def pct(key):
        return values[key] + ('' if values[key].startswith('diverges') else ' %')
    text = (f'model written to {path}: theta/u fit {pct("theta_u.fit_1step_pct")} (1-step), '
            f'{pct("theta_u.fit_sim_pct")} (simulation); x/theta fit '
            f'{pct("x_theta.fit_1step_pct")} (1-step), {pct("x_theta.fit_sim_pct")} (simulation); '
            f'theta/u poles {values["theta_u.poles"]}')
    return text, values


def fit_job(bag, params, progress=None):
    """The identifier's ``fit`` service: :func:`fit_recording` with the node's ``fit.*`` parameters
    (``params``, a dict), ``model.json`` written into the bag; returns ``(text, {key: str})``."""
    result = fit_recording(bag, params['fit.orders_theta_u'], params['fit.orders_x_theta'],
                           params['fit.angle_limit_pct'], progress=progress)
    return fit_message(result, write_model(result, bag))
