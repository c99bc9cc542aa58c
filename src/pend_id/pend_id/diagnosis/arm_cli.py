"""``pend-id compare|diagnose|fit|ladder DATA --model cefetmg2024``: the helicopter arm's branch.

:mod:`pend_id.diagnosis.cli` hands an arm model (``kind: arm``) here; the options are the same,
those that only mean something for the cart-pole's k-step windows (``--horizon-s``, ``--states``,
``--controller``, ``--exclude-inconsistent``) or its nominal values (``--free``) are refused with
the reason. Printing, plots
(PNG), the HTML report and the fitted model file; the work is :mod:`pend_id.diagnosis.arm`.
"""
import html
import os
import sys
from pathlib import Path

import numpy as np

from . import arm as core
from .cli import _progress, _write_json
from .report import _img, _plt, _save, _table

CARTPOLE_ONLY = {'horizon_s': '--horizon-s', 'states': '--states', 'controller': '--controller',
                 'exclude_inconsistent': '--exclude-inconsistent', 'free': '--free'}


def cartpole_options(args):
    """The reason the cart-pole-only options given for an arm model are refused, or None."""
    from .defaults import DEFAULT_STATES
    given = []
    for key, flag in CARTPOLE_ONLY.items():
        v = getattr(args, key, None)
        if key == 'states':
            if v not in (None, DEFAULT_STATES):
                given.append(flag)
        elif v:
            given.append(flag)
    if given:
        return (f'{", ".join(given)}: cart-pole options; the arm is compared by simulation over each '
                'whole run, and its nominal values are not candidates yet (docs/helicopter.md)')
    return None


def plot_runs(runs, models, path, max_runs=3):
    """Measured angle against each model's simulation from the recorded voltages (first runs)."""
    plt = _plt()
    runs = list(runs)[:max_runs]
    fig, axes = plt.subplots(len(runs), 1, figsize=(10, 2.6 * len(runs)), squeeze=False)
    for ax, r in zip(axes[:, 0], runs):
        ax.plot(r.t, np.degrees(r.theta), 'k', lw=1.2, label='measured')
        for label, m in models.items():
            ax.plot(r.t, np.degrees(core.simulate(m, r)), lw=1.0, label=label)
        ax.axvspan(r.t[0], r.t[0] + core.SETTLE_S, color='0.9', lw=0)
        ax.set_ylabel('theta (deg)')
        ax.set_title(r.name, fontsize=9)
        ax.legend(fontsize=8, loc='best')
    axes[-1, 0].set_xlabel('t (s); shaded: settling, not scored')
    return _save(fig, path)


def plot_candidates(res, path):
    plt = _plt()
    c = res['candidates']
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.barh([x['effect'] for x in c][::-1], [100 * x['cv_gain'] for x in c][::-1],
            color=['tab:green' if x['needed'] else 'tab:gray' for x in c][::-1])
    ax.axvline(100 * res['margin'], color='k', ls='--', lw=1)
    ax.set_xlabel('held-out error removed (%), across folds; dashed: the margin')
    return _save(fig, path)


def html_report(path, runs, res, before, after):
    out_dir = os.path.dirname(os.path.abspath(path))
    parts = ['<html><head><meta charset="utf-8"><title>Arm: model against measurement</title></head>'
             '<body style="font-family:sans-serif;max-width:1100px">'
             f'<h1>Ladder from {html.escape(res["model"])} (helicopter arm)</h1>'
             f'<p>Held-out simulation fit of the angle from the recorded voltages (each group of runs held '
             f'out in turn; the first {core.SETTLE_S:g} s of each run not scored).</p>']
    parts.append(_table([[s['added'] or res['model'], f'{s["heldout_fit_pct"]:.2f}',
                          ', '.join(f'{k} = {v:.4g}' for k, v in s['params'].items()),
                          s.get('explanation', '')] for s in res['steps']],
                        ['step', 'held-out fit (%)', 'parameters', 'why']))
    tmp = []
    for name, fn in (('.arm_runs.png', lambda p: plot_runs(runs, {'before': before, 'after': after}, p)),):
        p = os.path.join(out_dir, name)
        tmp.append(fn(p))
        parts.append(_img(p))
    for i, d in enumerate(res['diagnoses']):
        parts.append(f'<h3>Candidates at step {i + 1}</h3>')
        parts.append(_table([[c['effect'], f'{100 * c["cv_gain"]:.1f}', 'yes' if c['needed'] else 'no',
                              ', '.join(f'{k} = {v:.3g}' for k, v in c['params'].items()),
                              '; '.join(c['alike']) + (f' (tell apart by: {c["tell_apart"]})' if c['alike'] else ''),
                              c['explanation']] for c in d['candidates']],
                            ['effect', 'held-out removed (%)', 'worth adding', 'estimates', 'alike', 'explanation']))
    parts.append('</body></html>')
    Path(path).write_text('\n'.join(parts))
    for p in tmp:
        os.remove(p)
    return path


def save_model(model, path, res, before_pct, after_pct, std):
    from dataclasses import replace
    meta = dict(model.meta)
    meta['fit'] = {'by': 'pend-id ' + res['command'], 'from_model': res['model'],
                   'added': [str(a) for a in res['added'] if a], 'heldout_fit_pct_before': before_pct,
                   'heldout_fit_pct_after': after_pct,
                   'std': {k: float(v) for k, v in std.items() if v is not None and np.isfinite(v)}}
    name = res['model'] + ''.join(f'+{str(a).partition(":")[0]}' for a in res['added'] if a)
    replace(model, name=name, meta=meta).save(path)
    return path


def _print_candidates(res, n=8):
    print(f'  {"effect":18s} {"held-out":>9s}  folds               estimates')
    for c in res['candidates'][:n]:
        folds = ' '.join(f'{100 * g:5.1f}' for g in c['fold_gains'])
        est = ', '.join(f'{k} = {v:.4g}' + (f' ± {c["std"][k]:.2g}' if c['std'].get(k) else '')
                        for k, v in c['params'].items())
        print(f'  {c["effect"]:18s} {100 * c["cv_gain"]:8.1f}%  {folds:18s}  {est}')
        print(f'      {c["explanation"]}')
        if c['alike']:
            print(f'      looks alike: {", ".join(c["alike"])} - tell apart by: {c["tell_apart"]}')


def run(command, args, runs):
    """Run ``command`` on arm ``runs`` with the parsed ``args``; returns the exit code (2 with the
    reason on stderr for runs the estimator cannot use)."""
    try:
        why = cartpole_options(args)
        if why:
            raise ValueError(why)
        return _run(command, args, runs)
    except ValueError as err:
        print(f'pend-id: error: {err}', file=sys.stderr)
        return 2


def _run(command, args, runs):
    model = core.arm_model(args.model)
    if command == 'compare':
        res = core.compare(runs, model, progress=_progress)
        print(f'{res["model"]}: simulation from the recorded voltages (first {core.SETTLE_S:g} s not scored): '
              f'fit {res["fit_pct"]:.2f} %, rms error {res["rmse_deg"]:.3f} deg')
        for r in res['runs']:
            print(f'  {r["run"]}: fit {r["fit_pct"]:.2f} %, rms {r["rmse_deg"]:.3f} deg')
        parts = [f'{g["regime"]} {100 * g["share"]:.0f} % of samples, rms '
                 + ('-' if g['rms_deg'] is None else f'{g["rms_deg"]:.3f}') + ' deg' for g in res['regimes']]
        print('residual by regime: ' + '; '.join(parts))
        if args.plot:
            os.makedirs(args.plot, exist_ok=True)
            plot_runs(runs, {model.name: model}, os.path.join(args.plot, 'compare_simulation.png'))
    elif command == 'diagnose':
        res = core.diagnose(runs, model, include=args.include, exclude=args.exclude or (), progress=_progress)
        print(f'{res["model"]}: ' + (f'missing effect found: {res["best"]}' if res['needed']
                                     else 'no candidate effect is worth adding')
              + f' (held-out fit of the model as it is, thrust fitted: {res["baseline"]["heldout_fit_pct"]:.2f} %)')
        if res['alike_best']:
            b = res['candidates'][0]
            print(f'  the data can hardly tell {res["best"]} from {", ".join(res["alike_best"])} (held-out gains '
                  f'within {100 * core.ALIKE_GAP:.0f} %); tell apart by: {b["tell_apart"] or "an experiment that excites the difference"}')
        _print_candidates(res)
        if args.plot:
            os.makedirs(args.plot, exist_ok=True)
            plot_candidates(res, os.path.join(args.plot, 'diagnose_candidates.png'))
    elif command == 'fit':
        res = core.fit(runs, model, args.add, progress=_progress)
        b, a = res['before']['heldout_fit_pct'], res['after']['heldout_fit_pct']
        print(f'held-out simulation fit: {b:.2f} -> {a:.2f} %')
        for k, v in res['params'].items():
            print(f'  {k} = {v:.5g} ± {(res["std"].get(k) or 0):.2g}')
        if not res['converged']:
            print(f'pend-id: warning: the estimator did not converge ({res["message"]})', file=sys.stderr)
        if args.out:
            save_model(res['_model'], args.out, res, b, a, res['std'])
            print(f'wrote {args.out}')
    else:
        res = core.ladder(runs, model, max_steps=args.max_steps, include=args.include, progress=_progress)
        print(f'{"step":22s} {"held-out fit %":>14s}')
        for s in res['steps']:
            print(f'{(s["added"] and "+ " + s["added"]) or res["model"]:22s} {s["heldout_fit_pct"]:14.2f}   '
                  f'{s.get("explanation", "")}')
        if args.report:
            html_report(args.report, runs, res, model, res['_model'])
            print(f'wrote {args.report}')
        if args.plot:
            os.makedirs(args.plot, exist_ok=True)
            plot_runs(runs, {'before': model, 'after': res['_model']}, os.path.join(args.plot, 'ladder.png'))
        if args.out:
            last = res['steps'][-1]
            save_model(res['_model'], args.out, res, res['steps'][0]['heldout_fit_pct'],
                       last['heldout_fit_pct'], last.get('std') or {})
            print(f'wrote {args.out}')
    _write_json(args, res)
    return 0
