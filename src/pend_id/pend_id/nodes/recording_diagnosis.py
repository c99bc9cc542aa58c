"""The diagnosis ladder on a recorded experiment, as the identifier's ``diagnose`` service runs it. No ROS.

:func:`diagnose_recording` loads the bag (:func:`pend_id.data.load_runs`) and calls
:func:`pend_id.diagnosis.run_ladder` with the plant model to start from; the HTML report and its
files go to ``<bag>/diagnosis/``. Returns a one-line summary and flat key-values for /diagnostics.
"""
from __future__ import annotations

from pathlib import Path

from ..data import load_runs


def _fit(step):
    v = step.get('fit_pct')
    return 'n/a' if v is None else f'{v:.2f}'


def diagnose_recording(bag, model='utfpr2022', progress=None):
    """Run the ladder on ``bag`` from ``model``; returns ``(text, {key: str})``."""
    from ..diagnosis import run_ladder

    runs = load_runs(bag)
    out_dir = Path(bag) / 'diagnosis'
    out_dir.mkdir(exist_ok=True)
    result = run_ladder(runs, model, out_dir, progress=progress)
    steps = result.get('steps', [])
    added = [s['effect'] for s in steps[1:]]
    reports = sorted(out_dir.glob('*.html'))
    report = str(result.get('report') or (reports[0] if reports else out_dir))
    values = {'bag': str(bag), 'model': str(model), 'report': report,
              'added_effects': ', '.join(added) or 'none',
              'fit_start_pct': _fit(steps[0]) if steps else 'n/a',
              'fit_final_pct': _fit(steps[-1]) if steps else 'n/a'}
    for i, s in enumerate(steps[1:], 1):
        values[f'step {i}'] = f'{s["effect"]}: held-out fit {_fit(s)} %'
    text = (f'diagnosis of {bag} from {model}: added {values["added_effects"]}; held-out fit '
            f'{values["fit_start_pct"]} % -> {values["fit_final_pct"]} %; report {report}')
    return text, values
