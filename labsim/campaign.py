"""The randomised diagnosis campaign: hidden effects from other engines, judged by the estimator.

For every catalog effect and for "none", ``n`` realisations (:func:`labsim.realise.draw`: size,
gain, controller weights, excitation amplitude, noise seed; the generator alternates between
``hybrid`` and ``bullet``) are generated (cached by seed: re-runs only re-diagnose) and given to
``pend_id.diagnosis.api.diagnose`` with the model ``utfpr2022`` exactly as a user would (the thesis
CSV files loaded and cut by ``pend_id.data``); when the named effect is the hidden one (or its
one-law twin) ``api.fit`` with it gives the sizes. Scored per realisation:

* ``top1``: diagnose says an effect is needed and names the hidden one first, or its one-law twin
  (only ``cart_viscous`` <-> ``motor_back_emf`` are one law to the data). For
  ``encoder_quantization``, which is not a candidate (diagnose reads the resolution from the data),
  a hit is "not needed" and both resolutions read within 25 % of the hidden ones;
* ``size_err``: |estimate - truth| / |truth| of the effect's size parameter (the first of the
  catalog's: b_v, b_c, b_s, c_d, f_b, k_e, width, tau, delay, gap, counts), from ``fit`` when named,
  else from the hidden effect's candidate in ``diagnose``;
* ``gain_err``: relative error of the fitted actuator gain;
* ``heldout_gain``: fraction of the held-out prediction error (weighted SSE of the H-step
  predictions on the runs diagnose holds out) the hidden effect's candidate removes;
* on "none": a false alarm is diagnose saying ``needed``;
* ``oracle_gain`` (:func:`visibility`): how visible the hidden effect is in this realisation, whatever
  the estimator does: the fraction of the held-out prediction error that the *true* effect at its
  true size removes from ``utfpr2022`` at the true actuator gain (same windows, weights and
  origins as diagnose). A realisation is ``visible`` when that exceeds the diagnosis' own margin
  (20 %); the summary gives top-1 over all realisations (the criterion) and over the visible
  ones (for reading the misses: a hidden effect below the margin is one that even its exact law
  would not be worth adding for).
"""
import argparse
import hashlib
import json
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import realise

CASES = ('none',) + realise.EFFECTS
TWINS = {'cart_viscous': ('motor_back_emf',), 'motor_back_emf': ('cart_viscous',)}
MODEL = 'utfpr2022'
CACHE_VERSION = {'hybrid': 1, 'bullet': 2, 'mujoco': 2, 'mujoco_hard': 2}
"""Per generator, bumped whenever it changes what it produces (invalidates its cached data).
bullet 2: the PyBullet step 1 ms -> 0.1 ms (see labsim.bullet); mujoco 2 likewise
(labsim.mujoco_engine)."""
DEFAULT_CACHE = Path(__file__).resolve().parent.parent / '.labsim_cache'


def size_param(effect):
    return f'{effect}.{next(iter(realise.RANGES[effect]))}'


def plan(effects, n, seed, generators=realise.GENERATORS):
    """The realisations: [(effect, realisation seed, generator)], round-robin over the effects so
    a partial campaign covers every effect; generators alternate (the first by the seed)."""
    out = []
    for i in range(n):
        for j, eff in enumerate(effects):
            gen = generators[(seed + i + j) % len(generators)]
            out.append((eff, seed * 100003 + i, gen))
    return out


def folder_of(cache, effect, rseed, generator):
    return Path(cache) / f'v{CACHE_VERSION[generator]}' / f'{effect}_{generator}_{rseed}'


def data_digest(folder):
    """SHA-256 of the realisation's recordings (its ``run*.csv`` files, in name order): kept in every
    record, so a re-run can tell "the estimator changed" from "the data regenerated differently"
    (stored PyBullet records were once not reproduced byte for byte from their seeds)."""
    h = hashlib.sha256()
    for f in sorted(Path(folder).glob('run*.csv')):
        h.update(f.name.encode() + b'\0' + f.read_bytes())
    return h.hexdigest()


def _rel(est, true):
    return abs(est - true) / abs(true) if true else float('nan')


VISIBLE = 0.2
"""The diagnosis' own held-out margin (``pend_id.diagnosis.candidates.HELDOUT_MARGIN``)."""


def visibility(runs, truth, horizon_s=None, states=None):
    """Fraction of the held-out H-step prediction error of ``utfpr2022`` at the true actuator gain
    that adding the hidden effect at its true parameters removes (None for "none" and the encoder,
    which is not a dynamic effect). Uses diagnose's session settings (``horizon_s``: its
    ``--horizon-s``, default the session's; ``states``: where its windows start, see
    :data:`pend_id.diagnosis.session.STATES`, default diagnose's own)."""
    from pend_plant.effects import make_effect
    from pend_plant.model import load_model
    from pend_id.diagnosis.defaults import DEFAULT_STATES, HORIZON_S
    from pend_id.diagnosis.session import Session
    states = states or DEFAULT_STATES
    eff = truth['effect']
    if eff in ('none', 'encoder_quantization'):
        return None
    base = load_model(MODEL).with_params({'actuator.gain': truth['gain']})
    true = base.with_effects(make_effect(eff, **{k.split('.', 1)[1]: v for k, v in truth['params'].items()}))
    s = Session(runs, horizon_s=horizon_s or HORIZON_S, states=states)
    s.set_weights_from(base)
    a, b = s.prediction(base), s.prediction(true)
    return None if a is None or a['sse'] <= 0 else float(1.0 - b['sse'] / a['sse'])


def evaluate(folder, truth, *, do_fit=True, progress=None, horizon_s=None, states=None):
    """Diagnose the realisation in ``folder`` (and fit the named effect); the record of scores.
    ``horizon_s``: diagnose's ``--horizon-s`` (default its own); ``states``: where the prediction
    windows start from (:data:`pend_id.diagnosis.session.STATES`, default diagnose's own)."""
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from pend_id.diagnosis import api
    from pend_id.diagnosis.defaults import DEFAULT_STATES, HORIZON_S

    horizon_s = horizon_s or HORIZON_S
    states = states or DEFAULT_STATES
    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    t0 = time.perf_counter()
    res = api.diagnose(runs, MODEL, progress=progress, horizon_s=horizon_s, states=states)
    hidden = truth['effect']
    cands = res['candidates']
    order = [c['effect'] for c in cands]
    ok = {hidden, *TWINS.get(hidden, ())}
    rec = {'effect': hidden, 'generator': truth['generator'], 'seed': truth['seed'], 'folder': str(folder),
           'needed': res['needed'], 'best': res['best'], 'first': order[0] if order else None,
           'ranking': order[:5], 'first_cv_gain': cands[0].get('cv_gain') if cands else None,
           'true_params': truth['params'], 'true_gain': truth['gain'],
           'redraws': truth['redraws'], 'diagnose_s': res['elapsed_s'], 'data_sha256': data_digest(folder),
           'nominal_beating_best': [c.get('param') for c in res.get('nominal_candidates', ())
                                    if c.get('beats_best_effect')]}
    base_gain = res['baseline']['params'].get('actuator.gain')
    if hidden == 'none':
        rec['false_alarm'] = bool(res['needed'])
        rec['top1'] = None
        rec['gain_est'] = base_gain
    elif hidden == 'encoder_quantization':
        r = res['resolution']
        tp = truth['params']
        est = {'encoder_quantization.cart_counts_per_m': 1.0 / r['x'] if r['x'] else float('inf'),
               'encoder_quantization.pole_counts_per_rev': 2 * math.pi / r['theta'] if r['theta'] else float('inf')}
        errs = [_rel(est[k], tp[k]) for k in tp]
        rec['est_params'] = est
        rec['size_err'] = errs[0]
        rec['top1'] = bool(not res['needed'] and max(errs) <= 0.25)
        rec['gain_est'] = base_gain
    else:
        rec['top1'] = bool(res['needed'] and res['best'] in ok)
        rec['ranked_first'] = bool(order and order[0] in ok)
        rec['rank'] = next((i + 1 for i, e in enumerate(order) if e in ok), None)
        mine = next((c for c in cands if c['effect'] == hidden), None)
        rec['heldout_gain'] = None if mine is None else mine['heldout_gain']
        rec['cv_gain'] = None if mine is None else mine.get('cv_gain')
        est = dict(mine['params']) if mine else {}
        gain = (mine or {}).get('free_params', {}).get('actuator.gain', base_gain)
        rec['size_from'] = 'diagnose'
        if do_fit and rec['top1']:
            named = res['best']
            f = api.fit(runs, MODEL, [named], progress=progress, session=res['_session'], horizon_s=horizon_s)
            fe = {k: v for k, v in f['params'].items() if k.startswith(named + '.')}
            if named != hidden:     # the one-law twin: its coefficient is the hidden one's
                fe = {size_param(hidden): next(iter(fe.values()))}
            est.update(fe)
            gain = f['params'].get('actuator.gain', gain)
            rec['size_from'] = 'fit'
            rec['fit_heldout_fit_pct'] = {'before': f['before']['fit_pct'], 'after': f['after']['fit_pct']}
        rec['est_params'] = est
        sp = size_param(hidden)
        rec['size_err'] = _rel(est[sp], truth['params'][sp]) if sp in est else None
        rec['gain_est'] = gain
    rec['gain_err'] = None if rec['gain_est'] is None else _rel(rec['gain_est'], truth['gain'])
    # scored from the prediction origins diagnose used; an 'estimated' run keeps the smoothed ones,
    # as its stored results (diagnosis_campaign_states_estimated*.json) were scored
    rec['oracle_gain'] = visibility(runs, truth, horizon_s, states if states == 'refitted' else 'smoothed')
    rec['evaluate_s'] = time.perf_counter() - t0
    return rec


def _task(args):
    effect, rseed, gen, cache, do_fit, horizon_s, states = args
    t0 = time.perf_counter()
    folder = folder_of(cache, effect, rseed, gen)
    try:
        truth = realise.realise(effect, rseed, folder, gen)
        gen_s = time.perf_counter() - t0
        rec = evaluate(folder, truth, do_fit=do_fit, horizon_s=horizon_s, states=states)
        rec['generate_s'] = gen_s
    except Exception as e:  # a failed case is a result, not a crash of the campaign
        rec = {'effect': effect, 'generator': gen, 'seed': rseed, 'folder': str(folder),
               'error': f'{type(e).__name__}: {e}'}
    return rec


def _q(a, p):
    a = [x for x in a if x is not None and math.isfinite(x)]
    return float(np.percentile(a, p)) if a else None


def summarise(records):
    """Per effect: n, top-1 rate, size error median/p90, gain error median/p90, held-out gain
    median, share of sizes within 25 %, re-draws; on none: false-alarm rate."""
    out = {}
    for eff in CASES:
        rs = [r for r in records if r['effect'] == eff and 'error' not in r]
        errs = [r for r in records if r['effect'] == eff and 'error' in r]
        if not rs and not errs:
            continue
        s = {'n': len(rs), 'errors': len(errs), 'redraws': sum(r['redraws'] for r in rs),
             'gain_err_median': _q([r['gain_err'] for r in rs], 50),
             'gain_err_p90': _q([r['gain_err'] for r in rs], 90)}
        if eff == 'none':
            s['false_alarm_rate'] = (sum(r['false_alarm'] for r in rs) / len(rs)) if rs else None
            s['named'] = sorted({r['best'] for r in rs if r['needed']})
            # the noise floor the held-out margin must clear: what the best candidate "explains"
            # on data with nothing hidden (recorded from this field on)
            g = [r['first_cv_gain'] for r in rs if r.get('first_cv_gain') is not None]
            s['first_cv_gain_median'], s['first_cv_gain_max'] = (_q(g, 50), max(g)) if g else (None, None)
        else:
            hits = [r for r in rs if r['top1']]
            s['top1_rate'] = len(hits) / len(rs) if rs else None
            s['size_err_median'] = _q([r['size_err'] for r in rs], 50)
            s['size_err_p90'] = _q([r['size_err'] for r in rs], 90)
            s['size_within_25_of_hits'] = (sum(1 for r in hits if r['size_err'] is not None and r['size_err'] <= 0.25)
                                           / len(hits)) if hits else None
            s['heldout_gain_median'] = _q([r.get('heldout_gain') for r in rs], 50)
            s['named_instead'] = sorted({r['best'] or 'nothing' for r in rs if not r['top1']})
            vis = [r for r in rs if r.get('oracle_gain') is not None and r['oracle_gain'] > VISIBLE]
            s['visible_n'] = len(vis) if any('oracle_gain' in r for r in rs) else None
            s['top1_rate_visible'] = (sum(1 for r in vis if r['top1']) / len(vis)) if vis else None
            s['oracle_gain_median'] = _q([r.get('oracle_gain') for r in rs], 50)
        out[eff] = s
    return out


def table(summary):
    """The summary as a Markdown table (what README / docs/diagnosis.md show)."""
    def f(v, pct=True):
        return '-' if v is None else (f'{round(100 * v)} %' if pct else f'{v}')
    lines = ['| hidden effect | n | top-1 | size err median / p90 | sizes within 25 % (of hits) | '
             'gain err median | held-out gain median | true effect\'s held-out gain median | '
             'top-1 where visible (n) | named instead / false alarms |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for eff, s in summary.items():
        if eff == 'none':
            cv = ('-' if s.get('first_cv_gain_median') is None else
                  f'best candidate {f(s["first_cv_gain_median"])} (max {f(s["first_cv_gain_max"])})')
            lines.append(f'| none | {s["n"]} | - | - | - | {f(s["gain_err_median"])} | {cv} | - | - | '
                         f'false alarms {f(s["false_alarm_rate"])} {", ".join(s["named"])} |')
        else:
            lines.append(f'| {eff} | {s["n"]} | {f(s["top1_rate"])} | {f(s["size_err_median"])} / '
                         f'{f(s["size_err_p90"])} | {f(s["size_within_25_of_hits"])} | '
                         f'{f(s["gain_err_median"])} | {f(s["heldout_gain_median"])} | '
                         f'{f(s.get("oracle_gain_median"))} | {f(s.get("top1_rate_visible"))} '
                         f'({"-" if s.get("visible_n") is None else s["visible_n"]}) | '
                         f'{", ".join(s["named_instead"])} |')
    return '\n'.join(lines)


def run_pool(task, tasks, jobs, out, config, summarise, line, done=(), elapsed_s=0.0):
    """Run ``task`` over ``tasks`` on ``jobs`` worker processes, writing the results JSON (config,
    summary, records) to ``out`` after every record and printing one progress ``line(rec)`` per
    record (a record with ``error`` prints the error). ``done``: records of an earlier run kept as
    they are (their ``elapsed_s`` added to this run's). Returns the final results dict."""
    if jobs > 1:     # one core per worker: numba's own threads would only fight over the 2 cores
        os.environ.setdefault('NUMBA_NUM_THREADS', '1')
    t0 = time.perf_counter()
    records = list(done)
    planned = len(tasks) + len(records)

    def save():
        res = {'config': config, 'elapsed_s': elapsed_s + time.perf_counter() - t0, 'done': len(records),
               'planned': planned, 'summary': summarise(records), 'records': records}
        tmp = Path(out + '.tmp')
        tmp.write_text(json.dumps(res, indent=1, default=float))
        os.replace(tmp, out)
        return res

    if jobs > 1:
        pool = mp.get_context('fork').Pool(jobs, maxtasksperchild=4)
        it = pool.imap_unordered(task, tasks)
    else:
        pool, it = None, map(task, tasks)
    try:
        for rec in it:
            records.append(rec)
            save()
            what = ('ERROR ' + rec['error']) if 'error' in rec else line(rec)
            print(f'[{len(records)}/{planned} {time.perf_counter() - t0:7.0f} s] {rec["effect"]:20s} '
                  f'{rec["generator"]:6s} seed {rec["seed"]}: {what}', flush=True)
    finally:
        if pool is not None:
            pool.terminate()
    return save()


def compare_baseline(cache, effect, rseed, generator):
    """Seconds of one ``compare`` of the nominal model on realisation (effect, rseed, generator),
    generated if missing: the baseline the campaign benchmarks give their times as ratios to."""
    from pend_id.data import load_runs, select
    from pend_id.diagnosis import api
    folder = folder_of(cache, effect, rseed, generator)
    realise.realise(effect, rseed, folder, generator)
    runs = select(load_runs(folder))
    api.compare(runs, MODEL)       # warm-up (numba compilation)
    t0 = time.perf_counter()
    api.compare(runs, MODEL)
    return time.perf_counter() - t0


def bench(main, parser, first_case, argv, amended=lambda a: False):
    """A campaign as a benchmark: run ``main(argv)``, then print its time per realisation as a
    ratio to :func:`compare_baseline` on ``first_case(args, results)`` (effect, seed, generator),
    measured in the same process; ``amended(args)``: a results file amended, not a run (no
    ratio). Returns main's exit code."""
    t0 = time.perf_counter()
    rc = main(argv)
    wall = time.perf_counter() - t0
    a = parser().parse_args(argv)
    if amended(a):
        return rc
    res = json.loads(Path(a.out).read_text())
    base = compare_baseline(res['config']['cache'], *first_case(a, res))
    per = wall / max(res['done'], 1)
    print(f'baseline (compare, nominal model, one realisation): {base:.2f} s; campaign {per:.1f} s per '
          f'realisation = {per / base:.0f} x baseline (wall {wall:.0f} s, {res["config"]["jobs"]} jobs)')
    return rc


def common_args(p, out):
    """The options every campaign takes: --jobs, --seed, --out (default ``out``), --cache."""
    p.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    p.add_argument('--seed', type=int, default=1, help='campaign seed (default 1)')
    p.add_argument('--out', default=out, help='result JSON (written as it goes)')
    p.add_argument('--cache', default=os.environ.get('LABSIM_CACHE', str(DEFAULT_CACHE)),
                   help='generated data, one folder per realisation (default .labsim_cache)')


def parser():
    from pend_id.diagnosis.session import DEFAULT_STATES, STATES
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--n', type=int, default=10, help='realisations per effect (default 10)')
    p.add_argument('--effects', nargs='+', default=list(CASES), metavar='EFFECT',
                   help='effects to hide, "none" for none (default: none and every catalog effect)')
    p.add_argument('--only', nargs='+', metavar='EFFECT',
                   help="run only these cases' realisations of the plan of --effects: the very draws "
                        "(sizes, seeds, engines) the whole campaign makes of them, to compare with its record")
    common_args(p, 'diagnosis_campaign.json')
    p.add_argument('--no-fit', action='store_true', help='sizes from diagnose only (faster)')
    p.add_argument('--horizon-s', type=float, metavar='S',
                   help="diagnose's --horizon-s (estimation window and prediction horizon; default its 0.25 s)")
    p.add_argument('--states', choices=STATES, default=DEFAULT_STATES,
                   help=f"where diagnose's windows start from (default {DEFAULT_STATES!r}, its own; 'smoothed': "
                        "smoothed measured states corrected within their uncertainty; 'refitted': each "
                        "prediction window's origin refitted on its lookback; 'estimated': each window's "
                        "origin a free unknown, the first release's, as an ablation)")
    p.add_argument('--ts', type=float, metavar='S',
                   help='the lab samples, commands and logs at this period instead of 0.01 s (its own '
                        'cache folder); the diagnosis reads the rate off the recordings, as a user\'s would')
    p.add_argument('--beyond', type=float, metavar='F',
                   help='draw every hidden size past its range, from the upper end to F times it '
                        '(labsim.realise.ranges; its own cache folder): sizes larger than the campaign\'s')
    p.add_argument('--generators', nargs='+', choices=realise.ENGINES, default=list(realise.GENERATORS),
                   metavar='ENGINE', help='the engines the realisations alternate over (default: hybrid bullet; '
                                          '"--generators mujoco": every realisation in MuJoCo)')
    p.add_argument('--resume', metavar='RESULTS',
                   help='keep the records of an interrupted run (its results JSON, same --n, --effects, '
                        '--seed, --states, --horizon-s, --generators and --no-fit) and run only the '
                        'realisations it lacks')
    p.add_argument('--add-visibility', metavar='RESULTS',
                   help='only add oracle_gain (see visibility) to the records of a results JSON made '
                        'before it existed, from the cached data, and print the table')
    p.add_argument('--redo-errors', metavar='RESULTS',
                   help='re-evaluate only the realisations of a results JSON that raised an error (after '
                        'a fix), with this checkout\'s code; the others are kept, the fix is noted in '
                        'the config (redone, at_commit)')
    p.add_argument('--redo', nargs='+', metavar='EFFECT:GENERATOR:SEED',
                   help='with --redo-errors: also re-evaluate these realisations (a change that alters '
                        'only their inputs, shown to leave every other one as it was)')
    return p


def main(argv=None):
    p = parser()
    a = p.parse_args(argv)
    bad = [e for e in a.effects + (a.only or []) if e not in CASES]
    if bad:
        p.error(f'unknown effect(s) {bad}; known: {", ".join(CASES)}')
    if a.add_visibility:
        return _add_visibility(a.add_visibility)
    if a.redo_errors:
        return _redo_errors(a.redo_errors, a.redo or ())
    if a.ts:      # before the workers fork: they inherit the lab's rate
        from . import lab
        lab.TS = a.ts
        a.cache = str(Path(a.cache) / f'ts{1000 * a.ts:g}ms')
    if a.beyond:
        if a.beyond <= 1:
            p.error(f'--beyond {a.beyond}: F must exceed 1 (sizes from the range\'s upper end to F times it)')
        realise.BEYOND = a.beyond
        a.cache = str(Path(a.cache) / f'beyond{a.beyond:g}')
    tasks = [(e, s, g, a.cache, not a.no_fit, a.horizon_s, a.states)
             for e, s, g in plan(a.effects, a.n, a.seed, a.generators) if not a.only or e in a.only]
    config = {'n': a.n, 'effects': a.effects, 'only': a.only, 'seed': a.seed, 'jobs': a.jobs, 'model': MODEL,
              'fit': not a.no_fit, 'cache': a.cache, 'cache_version': CACHE_VERSION, 'horizon_s': a.horizon_s,
              'states': a.states, 'ts': a.ts, 'generators': a.generators, 'beyond': a.beyond}
    done, elapsed = [], 0.0
    if a.resume:
        done, elapsed, earlier = _resumed(a.resume, config)
        config['resumed'] = {'from': a.resume, 'records_kept': len(done), 'at_commit': _commit(),
                             'earlier': {k: v for k, v in earlier.items() if k in ('note', 'resumed')}}
        have = {(r['effect'], r['seed'], r['generator']) for r in done}
        tasks = [t for t in tasks if t[:3] not in have]
    print(f'campaign: {len(tasks)} realisations ({a.n} x {len(a.effects)} cases{", " + str(len(done)) + " kept" if done else ""}), '
          f'{a.jobs} jobs, cache {a.cache}', flush=True)

    res = run_pool(_task, tasks, a.jobs, a.out, config, summarise, record_line, done=done, elapsed_s=elapsed)
    print(table(res['summary']))
    rd = sum(s['redraws'] for s in res['summary'].values())
    nd = sum(s['n'] for s in res['summary'].values())
    print(f'lab re-draws: {rd} over {nd} realisations ({100 * rd / max(rd + nd, 1):.1f} % of draws failed)')
    print('campaign ' + run_time(res, a.out))
    return 0


def record_line(rec):
    """One realisation's progress line (a record of :func:`evaluate`)."""
    if rec['effect'] == 'none':
        return f'needed={rec["needed"]} best={rec["best"]}'
    se = '-' if rec.get('size_err') is None else f'{100 * rec["size_err"]:.0f}%'
    return f'top1={rec["top1"]} best={rec["best"]} size err {se}'


def run_time(res, out):
    """The closing line of a campaign's run (:func:`run_pool`'s result), naming its results file."""
    return (f'run time {res["elapsed_s"]:.0f} s ({res["elapsed_s"] / max(res["done"], 1):.0f} s per '
            f'realisation); results in {out}')


RESUME_KEYS = ('n', 'effects', 'seed', 'fit', 'horizon_s', 'states', 'ts', 'generators', 'beyond')
"""What a resumed run must share with the run it continues (the draws and the method). Not
``only``: a run of some cases' realisations (``--only``) is part of the same plan, so a whole
campaign may resume from it."""


def _resumed(path, config):
    """(records kept, their run's elapsed s, its config) of an earlier results JSON, refused with
    the reason when it was another campaign (:data:`RESUME_KEYS`). Records with an error are run
    again."""
    try:
        res = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise SystemExit(f'--resume {path}: cannot read it ({e})')
    cfg = res.get('config', {})
    # a file from before 'states' was recorded ran with the origins of then: 'smoothed'; one from
    # before 'generators' with the two engines of then
    before = {'states': 'smoothed', 'generators': list(realise.GENERATORS)}
    there = {k: cfg.get(k, before.get(k)) for k in RESUME_KEYS}
    diff = [f'{k} {there[k]!r} there, {config[k]!r} here' for k in RESUME_KEYS if there[k] != config[k]]
    if diff:
        raise SystemExit(f'--resume {path}: another campaign ({"; ".join(diff)})')
    planned = set(plan(config['effects'], config['n'], config['seed'], config['generators']))
    kept = [r for r in res.get('records', []) if 'error' not in r
            and (r['effect'], r['seed'], r['generator']) in planned]
    return kept, float(res.get('elapsed_s', 0.0)), cfg


def _commit():
    import subprocess
    try:
        return subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True,
                              cwd=Path(__file__).resolve().parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def _redo_errors(path, also=()):
    res = json.loads(Path(path).read_text())
    cfg = res['config']
    commit = _commit()
    redone = []
    for i, rec in enumerate(res['records']):
        if 'error' not in rec and f'{rec["effect"]}:{rec["generator"]}:{rec["seed"]}' not in also:
            continue
        new = _task((rec['effect'], rec['seed'], rec['generator'], cfg['cache'], cfg['fit'], cfg.get('horizon_s'),
                      cfg.get('states', 'smoothed')))
        new['redone_after'] = rec.get('error', 'a change of its inputs')
        res['records'][i] = new
        redone.append(f'{rec["effect"]} {rec["generator"]} {rec["seed"]}')
        was = rec.get('error') or f'top1={rec.get("top1")}'
        print(f'{redone[-1]}: was {was}; now ' + (new.get('error') or f'top1={new.get("top1")}'), flush=True)
    cfg.setdefault('redone', []).append({'at_commit': commit, 'realisations': redone})
    return _rewrite(path, res)


def _rewrite(path, res):
    """Summarise an amended results JSON, write it atomically, print its table."""
    res['summary'] = summarise(res['records'])
    tmp = Path(path + '.tmp')
    tmp.write_text(json.dumps(res, indent=1, default=float))
    os.replace(tmp, path)
    print(table(res['summary']))
    return 0


def _add_visibility(path):
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    res = json.loads(Path(path).read_text())
    for rec in res['records']:
        if 'error' in rec or 'oracle_gain' in rec:
            continue
        truth = json.loads((Path(rec['folder']) / 'truth.json').read_text())
        rec['oracle_gain'] = visibility(select(load_runs(rec['folder']), THESIS_ANGLE_LIMIT_PCT), truth)
    return _rewrite(path, res)


if __name__ == '__main__':
    sys.exit(main())
