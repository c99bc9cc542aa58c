"""The diagnosis ladder on a recorded experiment, as the identifier's ``diagnose`` service runs it. No ROS.

:func:`diagnose_recording` loads the bag (:func:`pend_id.data.load_runs`) and calls
:func:`pend_id.diagnosis.run_ladder` with the plant model to start from; the HTML report and its
files go to ``<bag>/diagnosis/``. Returns a one-line summary and flat key-values for /diagnostics.
"""
from __future__ import annotations

from pathlib import Path

from ..data import load_runs, select


def _fit(step):
    v = step.get('fit_pct') or {}
    return ', '.join(f'{k} {v[k]:.1f} %' for k in ('x', 'theta') if k in v) or 'n/a'


def diagnose_recording(bag, model='utfpr2022', progress=None, max_steps=4, include=None):
    """Run the ladder on ``bag`` from ``model`` (at most ``max_steps`` effects added, chosen among
    ``include``, effect ids; None: the whole catalog); returns ``(text, {key: str})``."""
    from ..diagnosis import run_ladder
    from ..diagnosis.api import step_label

    runs = select(load_runs(bag))
    out_dir = Path(bag) / 'diagnosis'
    out_dir.mkdir(exist_ok=True)
    include = [e for e in include or () if e.strip()] or None
    result = run_ladder(runs, model, out_dir, progress=progress, max_steps=max_steps, include=include)
    steps = result['steps']
    values = {'bag': str(bag), 'model': str(model), 'report': str(result['report']),
              'added_effects': ', '.join(result.get('added', [])) or 'none',
              'fit_start': _fit(steps[0]), 'fit_final': _fit(steps[-1])}
    for i, s in enumerate(steps[1:], 1):
        values[f'step {i}'] = f'{step_label(s)}: held-out fit {_fit(s)}'
    text = f'diagnosis of {bag} from {model}: {result["summary"]}; report {result["report"]}'
    return text, values


def diagnose_job(bag, params, progress=None):
    """The identifier's ``diagnose`` service: :func:`diagnose_recording` with the node's
    ``diagnose.*`` parameters (``params``, a dict)."""
    return diagnose_recording(bag, params['diagnose.model'], progress=progress,
                              max_steps=params['diagnose.max_steps'], include=params['diagnose.include'])
