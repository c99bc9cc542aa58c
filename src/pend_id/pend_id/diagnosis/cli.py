"""``pend-id compare|diagnose|fit|ladder``: the physical model against the measurements.

Imported by :func:`pend_id.cli.build_parser` (listed in ``pend_id.cli.PLUGINS``); it registers its
subcommands there. ``compare`` keeps the polynomial comparison of :mod:`pend_id.cli` and adds the
physical one when ``--model`` names a physical model (a shipped name or a YAML file)::

    pend-id compare  DATA --model utfpr2022 [--horizon-s 0.25] [--plot DIR] [--json FILE]
    pend-id compare  DATA --model utfpr2022 --controller armax_rootlocus    # closed loop, Table 22
    pend-id diagnose DATA --model utfpr2022 [--include cart_coulomb ...] --json diag.json
    pend-id fit      DATA --model utfpr2022 --add cart_coulomb [--add ...] --out improved.yaml
    pend-id ladder   DATA --model utfpr2022 --report report.html [--max-steps 4]
    pend-id ladder   DATA --model utfpr2022 --exclude-inconsistent   # leave out runs the command does not explain

DATA is a thesis CSV file or folder or a rosbag2 bag; runs are cut before |theta| exceeds
``--angle-limit`` (% of 180 deg, default the thesis' 18.64 %, 0 = no cut). JSON schemas:
docs/diagnosis.md. Progress goes to stderr.
"""
import json
import sys
from pathlib import Path

from .. import cli as base


def _progress(msg):
    print(f'pend-id: {msg}', file=sys.stderr, flush=True)


def _common(p, model_required=True):
    p.add_argument('data', help='CSV file/folder, rosbag2 bag (dir, .mcap, .db3) or folder of bags')
    p.add_argument('--model', required=model_required, default=None,
                   help='physical model: shipped name (utfpr2022, ...) or YAML path')
    _options(p)


def _options(p, horizon=True):
    p.add_argument('--kind', choices=('csv', 'bag'), help='force the data format')
    p.add_argument('--split-jumps', action='store_true',
                   help='split a run at a jump of its sensor reading in one sample (a count reset, two '
                        'recordings joined; named in the loading note either way)')
    p.add_argument('--angle-limit', type=float, default=None, metavar='PCT',
                   help='cut runs before |theta| > PCT %% of 180 deg (default 18.64, 0 = no cut)')
    p.add_argument('--json', metavar='FILE', help='write the result as JSON')
    p.add_argument('--plot', metavar='DIR', help='write PNG figures into DIR')
    if horizon:
        p.add_argument('--horizon-s', type=float, default=None, metavar='S',
                       help='estimation window and main prediction horizon, s (default 0.25)')
    p.add_argument('--dt', type=float, default=2.5e-3, help="estimator's RK4 step, s (divides Ts)")
    _states_option(p)
    _exclude_option(p)


def _states_option(p):
    from .defaults import DEFAULT_STATES
    p.add_argument('--states', choices=('smoothed', 'refitted'), default=DEFAULT_STATES,
                   help="where prediction windows start: 'refitted' the smoothed measured state "
                        "refitted on the window's lookback; 'smoothed' that state corrected within "
                        f"its uncertainty, the previous release's (default {DEFAULT_STATES!r}; "
                        "docs/diagnosis.md)")


def _exclude_option(p):
    p.add_argument('--exclude-inconsistent', action='store_true',
                   help='leave out the runs whose motion the recorded command does not explain '
                        '(listed under "consistency" in the JSON)')


def _print_consistency(res):
    c = res.get('consistency') or {}
    from .consistency import CONVENTIONS_OFF
    conv = c.get('conventions') or {}
    if conv.get('verdict') in CONVENTIONS_OFF:
        print(f'conventions: {conv["verdict"]} - {conv["reason"]}')
    if not c.get('checked'):
        return
    bad = c.get('inconsistent') or []
    if not bad:
        print('consistency: the command explains the motion in every run')
        return
    left = ' (left out)' if c.get('excluded') else ' (kept: --exclude-inconsistent leaves them out)'
    print(f'consistency: {len(bad)} of {len(c["runs"])} runs the command does not explain{left}:')
    for r in c['runs']:
        if r['name'] in bad:
            print(f'  {r["name"]}: {r["verdict"]} - {"; ".join(r["reasons"])}')


def _print_readings(res):
    # two fitted laws that one cause makes together (readings.py): say the cause and its check
    for r in res.get('readings') or ():
        print(f'reads as {r["cause"]}: {r["text"]}')


def _print_blackbox(bb):
    if not bb or 'error' in bb:
        if bb:
            print(f'black box: not fitted ({bb["error"]})')
        return
    p, b = bb['physical_fit_pct'], bb['blackbox_fit_pct']
    print(f'held-out {bb["horizon_s"]:g} s prediction, physical model vs black box (ARMAX): '
          f'x {p["x"]:.1f} vs {b["x"]:.1f} %, theta {p["theta"]:.1f} vs {b["theta"]:.1f} %')


def _runs(args):
    from ..data import THESIS_ANGLE_LIMIT_PCT, cut_notes, load_runs, loading_notes, select
    runs = load_runs(args.data, kind=args.kind, split_jumps=getattr(args, 'split_jumps', False))
    for note in loading_notes(runs):
        print(f'pend-id: loading {note}', file=sys.stderr)
    limit = THESIS_ANGLE_LIMIT_PCT if args.angle_limit is None else args.angle_limit
    if limit > 0:
        runs, given = select(runs, limit), runs
        for note in cut_notes(given, runs, limit):
            print(f'pend-id: {note}', file=sys.stderr)
    if not runs:
        raise SystemExit('pend-id: no run left after the angle cut')
    return runs


def _kw(args):
    from .defaults import HORIZON_S
    return {'horizon_s': args.horizon_s or HORIZON_S, 'dt': args.dt, 'states': args.states}


def _write_json(args, result):
    from .api import jsonable
    if args.json:
        Path(args.json).write_text(json.dumps(jsonable(result), indent=1))


def _arm(command, args):
    """The helicopter arm's branch (:mod:`.arm_cli`) when ``--model`` is an arm model, else None."""
    from .arm import is_arm
    if not (getattr(args, 'model', None) and is_arm(args.model)):
        return None
    from . import arm_cli
    return arm_cli.run(command, args, _runs(args))


def _is_physical(spec):
    from pend_plant.model import ModelError, load_model
    try:
        load_model(spec)
        return True
    except (ModelError, OSError, ValueError):
        return False


# ------------------------------------------------------------------------------------ compare
_poly_compare = base.SUBCOMMANDS.get('compare')


def _add_compare(p):
    if _poly_compare is not None:
        _poly_compare[0](p)           # the polynomial options (DATA, --model, --horizon, ...)
        p.add_argument('--horizon-s', type=float, default=None, metavar='S',
                       help='physical model: main prediction horizon, s (default 0.25)')
        p.add_argument('--dt', type=float, default=2.5e-3, help="estimator's RK4 step, s")
        _states_option(p)
        _exclude_option(p)
    else:
        _common(p, model_required=False)
    p.add_argument('--controller', metavar='PRESET',
                   help='closed-loop data: simulate the model with this controller (cascade preset '
                        'such as armax_rootlocus, or lqr/smc) from the recorded set-points')


def _print_compare(res):
    if res.get('mode') == 'closed_loop':
        print(f'closed loop with {res["controller"]}: fit x {res["fit_pct"]["x"]:.2f} %, '
              f'theta {res["fit_pct"]["theta"]:.2f} %')
        for r in res['runs']:
            print(f'  {r["run"]}: x {r["fit_x_pct"]:.2f} %  theta {r["fit_theta_pct"]:.2f} %')
        return
    from .defaults import LOOKBACK_S
    origin = {'smoothed': 'the smoothed measured state at each origin',
              'refitted': f'the state fitted on the {LOOKBACK_S:g} s before each origin'}.get(res.get('states'),
                                                                                             'each origin')
    print(f'{res["model"]}: k-step prediction fit (from {origin})')
    for h, v in res['fit_pct_by_horizon'].items():
        print(f'  {h:>5s} s ahead: x {v["x"]:7.2f} %   theta {v["theta"]:7.2f} %')
    print('residual by regime (ratio > 1: the model does worse there):')
    print(f'  {"regime":22s} {"share":>6s} {"rms x mm":>9s} {"rms th deg":>10s} {"ratio":>6s}')
    for r in res['regimes']:
        if r['n'] == 0:
            print(f'  {r["regime"]:22s}   0.0%   (no samples)')
            continue
        print(f'  {r["regime"]:22s} {100 * r["share"]:5.1f}% {1e3 * r["rms_x_m"]:9.2f} '
              f'{57.29578 * r["rms_theta_rad"]:10.3f} {r["ratio"]:6.2f}')
    print('worst windows:', ', '.join(f'{w["run"]} {w["t0_s"]:.2f}-{w["t1_s"]:.2f} s' for w in res['worst_windows']))


def _run_compare(args):
    code = _arm('compare', args)
    if code is not None:
        return code
    if not (args.model and _is_physical(args.model)):
        if _poly_compare is None:
            raise SystemExit('pend-id: compare needs --model with a physical model')
        return _poly_compare[1](args)
    from . import api, report
    runs = _runs(args)
    if args.controller:
        res = api.compare_closed_loop(runs, args.model, args.controller)
    else:
        res = api.compare(runs, args.model, horizon_s=args.horizon_s or api.HORIZON_S, dt=args.dt,
                          progress=_progress, exclude_inconsistent=args.exclude_inconsistent,
                          states=args.states)
        if args.plot:
            report.write_pngs(args.plot, runs, compare=res)
    _print_compare(res)
    _print_consistency(res)
    _print_blackbox(res.get('blackbox'))
    _write_json(args, res)
    return 0


# ----------------------------------------------------------------------------------- diagnose
def _add_diagnose(p):
    _common(p)
    p.add_argument('--include', nargs='+', metavar='EFFECT', help='only these candidate effects')
    p.add_argument('--exclude', nargs='+', default=(), metavar='EFFECT', help='leave these out')


def _print_candidates(cands, n=8):
    print(f'  {"effect":16s} {"explained":>9s} {"dBIC":>9s} {"held-out":>8s}  estimates')
    for c in cands[:n]:
        ho = '' if c['heldout_gain'] is None else f'{100 * c["heldout_gain"]:7.1f}%'
        est = ', '.join(f'{k.split(".", 1)[1]} = {v:.3g} ± {(c["std"].get(k) or 0):.2g}' for k, v in c['params'].items())
        flag = '' if c['converged'] else '  (NOT converged: ' + c['message'] + ')'
        cv = '' if c.get('cv_gain') is None else f' cv {100 * c["cv_gain"]:5.1f}%'
        print(f'  {c["effect"]:16s} {100 * c["score"]:8.1f}% {c["delta_bic"]:9.0f} {ho:>8s}{cv}  {est}{flag}')
        for k, note in (c.get('estimate_notes') or {}).items():
            print(f'      {k}: {note}')
        print(f'      {c["explanation"]}')
        for a in c['alike']:
            print(f'      looks alike to the data: {a["effect"]} - tell apart by: {a["tell_apart"]}')


def _print_nominal_first(res, args):
    """When a nominal value explains more of the held-out error than the best effect, say so
    beside the headline, with the command that re-estimates it: an effect found on a plant whose
    masses or inertia the model has wrong may only stand in for them (docs/diagnosis.md,
    "Off-nominal plants")."""
    beat = [c for c in res.get('nominal_candidates') or () if c.get('beats_best_effect')]
    if not beat:
        return
    c = beat[0]
    print(f'  but a nominal value explains more than any effect: {c["candidate"]} ({c["param"]} = '
          f'{c["value"]:.4g} {c["unit"]} against {c["nominal"]:.4g}; held-out gain {100 * c["heldout_gain"]:.0f} %)'
          + (f'; it looks alike to {", ".join(c["alike"])}' if c.get('alike') else ''))
    print(f'  re-estimate it first: pend-id fit {args.data} --model {args.model} --free {c["candidate"]}'
          f'; then diagnose the model it writes (--out)')


def _print_nominal(noms, n=4):
    if not noms:
        return
    print('nominal values that may be wrong (each freed alone, held-out gain):')
    for c in noms[:n]:
        ho = '' if c['heldout_gain'] is None else f'{100 * c["heldout_gain"]:6.1f}%'
        flag = '  <- explains more than the best effect' if c.get('beats_best_effect') else ''
        bound = (' (at the bound of its prior range)' if c['at_bound'] else
                 ' (unmoved: the optimiser stopped where it started)' if c.get('unmoved') else '')
        print(f'  {c["candidate"]:18s} {ho:>7s}  {c["param"]} = {c["value"]:.4g} {c["unit"]} '
              f'(nominal {c["nominal"]:.4g}){bound}{flag}')


def _print_timing(timing):
    """One line on when the command acts, as the positions show it (before any model)."""
    late = {n: t for n, t in timing.items() if t['delay'] > 0 or t['tau'] > 0}
    if not timing:
        return
    if not late:
        print('drive timing seen in the data: the command acts at once (within the encoders\' resolution)')
        return
    kinds = ', '.join(f'{n}: ' + (f'{1e3 * t["delay"]:.1f} ms delay' if t['delay'] > 0 else f'{1e3 * t["tau"]:.1f} ms lag')
                      for n, t in late.items())
    print(f'drive timing seen in the data (the window origins use it): {kinds}'
          + ('' if len(late) == len(timing) else f'; the other {len(timing) - len(late)} run(s): at once'))


def _run_diagnose(args):
    code = _arm('diagnose', args)
    if code is not None:
        return code
    from . import api, report
    runs = _runs(args)
    res = api.diagnose(runs, args.model, include=args.include, exclude=args.exclude, progress=_progress,
                       exclude_inconsistent=args.exclude_inconsistent, **_kw(args))
    _print_consistency(res)
    _print_timing(res.get('drive_timing') or {})
    from .consistency import CONVENTIONS_OFF
    conv = ((res.get('consistency') or {}).get('conventions') or {}).get('verdict')
    what = 'units' if conv == 'units' else 'signs'
    doubt = (f' (doubtful: the data\'s {what} differ from the model\'s, conventions {conv} above: fix the '
             f'recording first)' if conv in CONVENTIONS_OFF else '')
    print(f'{res["model"]}: ' + (f'missing effect found: {res["best"]}' if res['needed']
                                 else 'no candidate effect is worth adding') + doubt)
    _print_nominal_first(res, args)
    hint = res.get('below_margin')
    if hint:
        print(f'  seen below the margin: {hint["effect"]} removes {100 * hint["gain"]:.0f} % of the held-out '
              f'error, under the {100 * hint["margin"]:.0f} % an effect must clear: a hint, not a finding; '
              f'to see it large: {hint["experiment"] or "an experiment that excites it"}')
    _print_candidates(res['candidates'])
    _print_nominal(res.get('nominal_candidates') or [])
    if args.plot:
        report.write_pngs(args.plot, runs, diagnose=res)
    _write_json(args, res)
    return 0


# ---------------------------------------------------------------------------------------- fit
def _add_controller(p):
    p.add_argument('--controller', metavar='PRESET',
                   help='closed-loop data: also compare the model before and after with this controller '
                        'in the loop from the recorded set-points (the estimation itself always uses the '
                        'recorded commands, so it works on closed-loop data as it is)')


def _closed_loop(args, runs, res, before, after):
    if not getattr(args, 'controller', None):
        return
    from . import api
    # the same controller (designed on the starting model) drives both models
    b = api.compare_closed_loop(runs, before, args.controller, design_model=before)['fit_pct']
    a = api.compare_closed_loop(runs, after, args.controller, design_model=before)['fit_pct']
    res['closed_loop'] = {'controller': args.controller, 'before': {'fit_pct': b}, 'after': {'fit_pct': a}}
    print(f'closed loop with {args.controller}: fit x {b["x"]:.2f} -> {a["x"]:.2f} %, '
          f'theta {b["theta"]:.2f} -> {a["theta"]:.2f} %')


def _add_fit(p):
    _common(p)
    _add_controller(p)
    p.add_argument('--add', action='append', default=[], metavar='EFFECT',
                   help='effect to add (repeatable); EFFECT or EFFECT:param=value,... to start there')
    _add_free(p)
    p.add_argument('--out', metavar='YAML', help='write the fitted model (plant_sim and tuning tools load it)')


def _add_free(p):
    from .nominal import fittable
    p.add_argument('--free', action='append', default=[], metavar='VALUE', choices=fittable(),
                   help="a nominal value to re-estimate within its documented prior (repeatable): a name "
                        f"of diagnose's nominal candidates ({', '.join(fittable())}); freed before the "
                        "effects are added")


def _run_fit(args):
    code = _arm('fit', args)
    if code is not None:
        return code
    from . import api
    runs = _runs(args)
    res = api.fit(runs, args.model, args.add, free=args.free, out=args.out, progress=_progress,
                  exclude_inconsistent=args.exclude_inconsistent, **_kw(args))
    _print_consistency(res)
    b, a = res['before']['fit_pct'], res['after']['fit_pct']
    where = 'held-out' if res['after']['heldout'] else 'estimation'
    print(f'{where} {res["horizon_s"]:g} s prediction fit: x {b["x"]:.2f} -> {a["x"]:.2f} %, '
          f'theta {b["theta"]:.2f} -> {a["theta"]:.2f} %')
    for k, v in res['params'].items():
        still = ' (unmoved from the model\'s value: the optimiser stopped where it started)' if k in res['unmoved'] else ''
        print(f'  {k} = {v:.5g} ± {(res["std"].get(k) or 0):.2g}{still}')
    _print_readings(res)
    if not res['converged']:
        print(f'pend-id: warning: the estimator did not converge ({res["message"]})', file=sys.stderr)
    _closed_loop(args, runs, res, args.model, res['_model'])
    if args.out:
        print(f'wrote {args.out}')
    _write_json(args, res)
    return 0


# ------------------------------------------------------------------------------------- ladder
def _add_ladder(p):
    _common(p)
    _add_controller(p)
    _add_free(p)
    p.add_argument('--max-steps', type=int, default=4)
    p.add_argument('--report', metavar='HTML', help='write the self-contained HTML report')
    p.add_argument('--out', metavar='YAML', help='write the final model')
    p.add_argument('--include', nargs='+', metavar='EFFECT', help='only these candidate effects')


def _run_ladder(args):
    code = _arm('ladder', args)
    if code is not None:
        return code
    from . import api, report
    runs = _runs(args)
    res = api.ladder(runs, args.model, free=args.free, max_steps=args.max_steps, include=args.include,
                     progress=_progress, exclude_inconsistent=args.exclude_inconsistent, **_kw(args))
    _print_consistency(res)
    print(f'{"step":22s} {"fit x %":>8s} {"fit theta %":>11s}   (held-out, {res["horizon_s"]:g} s ahead)')
    for s in res['steps']:
        print(f'{api.step_label(s, res["model"]):22s} '
              f'{s["fit_pct"]["x"]:8.2f} {s["fit_pct"]["theta"]:11.2f}   {s.get("explanation", "")}')
    _print_readings(res)
    _print_blackbox(res.get('blackbox'))
    _closed_loop(args, runs, res, args.model, res['_model'])
    if args.report:
        cmp = api.compare(runs, args.model, horizon_s=res['horizon_s'], dt=args.dt, states=args.states)
        report.html_report(args.report, ladder=res, compare=cmp, runs=runs)
        print(f'wrote {args.report}')
    if args.plot:
        report.write_pngs(args.plot, runs, ladder=res)
    if args.out:
        api.save_model(res['_model'], args.out, res)
        print(f'wrote {args.out}')
    _write_json(args, res)
    return 0


def register_subcommands(register):
    """Register the subcommands with ``register(name, add_arguments, run, help)``."""
    register('compare', _add_compare, _run_compare,
             'fit of a model: polynomial (k-step, simulation) or physical (--model NAME|YAML)')
    register('diagnose', _add_diagnose, _run_diagnose, 'rank the effects missing from a physical model')
    register('fit', _add_fit, _run_fit, 're-estimate a physical model with added effects')
    register('ladder', _add_ladder, _run_ladder, 'add effects one by one while the held-out error falls')


register_subcommands(base.register)
