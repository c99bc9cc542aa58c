"""Benchmark: ``pend-id diagnose --model cefetmg2024`` on helicopter-arm recordings from a generator
that shares no code with the estimator (``labsim/arm.py``: its own equations, LSODA integrator,
regularised dry friction, PID, ADC, noise; the thrust coefficient drawn within +-10 %), one hidden
effect per realisation at a random size (``labsim.arm.SIZES``) or none. 4 closed-loop runs of 20 s.

Pass criterion (written before the first run, docs/helicopter.md "Diagnosis of the arm"):

(a) none: no false alarm (nothing worth adding) in every realisation;
(b) each hidden effect (pivot Coulomb friction, air drag, input delay): of the realisations where
    it is visible (its true law removes more than 20 % of the held-out error, the margin), >= 90 %
    name it first, and >= 90 % of those size it within 25 %; the held-out fit rises in every one
    named;
(c) where it is invisible the realisation is reported, neither pass nor fail; naming another
    effect there is reported as a wrong finding.

Prints per effect: realisations, visible, named first, sized within 25 %, the median size error,
the median held-out fit before and after, wrong findings; the run time per realisation as a ratio
to one ``compare`` of the nominal model measured in the same process.

    python bench/arm_diagnosis_campaign.py --n 10 --jobs 2 --out bench/results/arm_diagnosis_campaign.json
    python bench/arm_diagnosis_campaign.py --n 1 --effects input_delay
"""
import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

import numpy as np  # noqa: E402

from labsim import arm as generator  # noqa: E402
from pend_id.data import load_runs  # noqa: E402
from pend_id.diagnosis import arm as armdiag  # noqa: E402

EFFECTS = ('none', 'pole_coulomb', 'pole_air_drag', 'input_delay')
MODEL = 'cefetmg2024'
SIZE_TOL = 0.25


def realise(effect, seed, cache):
    folder = os.path.join(cache, f'{effect}_{seed}')
    truth = generator.generate(folder, effect, seed)
    return folder, truth


def evaluate(effect, seed, cache):
    """One realisation: generate, diagnose, score against the truth."""
    t0 = time.monotonic()
    folder, truth = realise(effect, seed, cache)
    runs = load_runs(folder)
    d = armdiag.diagnose(runs, MODEL)
    by = {c['effect']: c for c in d['candidates']}
    rec = {'effect': effect, 'seed': seed, 'truth': truth, 'best': d['best'], 'needed': d['needed'],
           'ranked': [(c['effect'], c['cv_gain']) for c in d['candidates']],
           'fit_before': d['baseline']['heldout_fit_pct'], 'elapsed_s': time.monotonic() - t0}
    if effect == 'none':
        rec['false_alarm'] = bool(d['needed'])
        return rec
    true = by[effect]
    rec['visible'] = bool(true['cv_gain'] > armdiag.HELDOUT_MARGIN)
    rec['true_cv_gain'] = true['cv_gain']
    rec['named_first'] = d['best'] == effect
    rec['wrong_finding'] = bool(d['needed'] and d['best'] != effect)
    if rec['named_first']:
        (name, value), = truth['params'].items()
        est = by[effect]['params'][name]
        rec['estimate'] = est
        rec['size_err'] = abs(est / value - 1.0)
        rec['sized'] = rec['size_err'] <= SIZE_TOL
        rec['fit_after'] = by[effect]['heldout_fit_pct']
    return rec


def _task(args):
    try:
        return evaluate(*args)
    except Exception as e:  # a failed realisation is a result, said, not a crash of the campaign
        return {'effect': args[0], 'seed': args[1], 'error': f'{type(e).__name__}: {e}'}


def summarise(records):
    out = {}
    for eff in EFFECTS:
        rs = [r for r in records if r['effect'] == eff and 'error' not in r]
        s = {'n': len(rs), 'errors': sum(1 for r in records if r['effect'] == eff and 'error' in r)}
        if eff == 'none':
            s['false_alarms'] = sum(r['false_alarm'] for r in rs)
            s['passed'] = s['false_alarms'] == 0 and s['errors'] == 0
        else:
            vis = [r for r in rs if r['visible']]
            named = [r for r in vis if r['named_first']]
            sized = [r for r in named if r['sized']]
            s.update(visible=len(vis), named_first=len(named), sized=len(sized),
                     named_first_all=sum(r['named_first'] for r in rs),
                     wrong_findings=sum(r['wrong_finding'] for r in rs),
                     size_err_median=float(np.median([r['size_err'] for r in named])) if named else None,
                     fit_rises=all(r['fit_after'] > r['fit_before'] for r in named))
            s['passed'] = bool(s['errors'] == 0 and (not vis or (len(named) >= 0.9 * len(vis) and
                               len(sized) >= 0.9 * len(named) and s['fit_rises'])))
        fb = [r['fit_before'] for r in rs]
        fa = [r.get('fit_after', r['fit_before']) for r in rs]
        s['heldout_fit_median'] = [float(np.median(fb)), float(np.median(fa))] if rs else None
        out[eff] = s
    return out


def table(summary):
    lines = ['| hidden | n | visible | named first | sized within 25 % | median size error | '
             'held-out fit before -> after (median) | wrong findings / false alarms | pass |',
             '|---|---|---|---|---|---|---|---|---|']
    for eff, s in summary.items():
        fit = '-' if not s['heldout_fit_median'] else '{:.1f} -> {:.1f} %'.format(*s['heldout_fit_median'])
        if eff == 'none':
            lines.append(f'| none | {s["n"]} | - | - | - | - | {fit} | {s["false_alarms"]} | '
                         f'{"yes" if s["passed"] else "NO"} |')
            continue
        se = '-' if s['size_err_median'] is None else f'{100 * s["size_err_median"]:.1f} %'
        lines.append(f'| {eff} | {s["n"]} | {s["visible"]} | {s["named_first"]} of {s["visible"]} | '
                     f'{s["sized"]} of {s["named_first"]} | {se} | {fit} | {s["wrong_findings"]} | '
                     f'{"yes" if s["passed"] else "NO"} |')
    return '\n'.join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--n', type=int, default=10, help='realisations per hidden effect (default 10)')
    p.add_argument('--effects', nargs='+', default=list(EFFECTS), choices=EFFECTS)
    p.add_argument('--seed', type=int, default=1, help='first seed (realisation i has seed + i)')
    p.add_argument('--jobs', type=int, default=2)
    p.add_argument('--cache', default=None, help='folder for the generated runs (default: a temporary one)')
    p.add_argument('--out', default=None, help='write the records and the summary as JSON')
    a = p.parse_args(argv)
    cache = a.cache or tempfile.mkdtemp(prefix='arm_campaign_')
    tasks = [(e, a.seed + i, cache) for i in range(a.n) for e in a.effects]
    # baseline in this process: one compare of the nominal model on the first realisation
    folder, _ = realise(tasks[0][0], tasks[0][1], cache)
    runs = load_runs(folder)
    armdiag.compare(runs, MODEL)
    t0 = time.monotonic()
    armdiag.compare(runs, MODEL)
    base_s = time.monotonic() - t0
    print(f'arm diagnosis campaign: {len(tasks)} realisations, {a.jobs} jobs, data in {cache}', flush=True)
    t0 = time.monotonic()
    records = []
    with multiprocessing.get_context('fork').Pool(a.jobs) as pool:
        for rec in pool.imap_unordered(_task, tasks):
            records.append(rec)
            if 'error' in rec:
                print(f'  {rec["effect"]} {rec["seed"]}: ERROR {rec["error"]}', flush=True)
                continue
            extra = '' if rec['effect'] == 'none' else (
                f' visible={rec["visible"]} (true law {100 * rec["true_cv_gain"]:.0f} %)'
                + (f' size err {100 * rec["size_err"]:.1f} %' if rec['named_first'] else ''))
            print(f'  [{len(records)}/{len(tasks)}] {rec["effect"]} seed {rec["seed"]}: best {rec["best"]}{extra} '
                  f'({rec["elapsed_s"]:.0f} s)', flush=True)
    elapsed = time.monotonic() - t0
    summary = summarise(records)
    print(table(summary))
    per = np.mean([r['elapsed_s'] for r in records if 'error' not in r])
    print(f'campaign run time {elapsed:.0f} s; one realisation (generate + diagnose) {per:.0f} s = '
          f'{per / base_s:.0f} x one compare of the nominal model ({base_s:.2f} s, same process)')
    if a.out:
        with open(a.out, 'w') as fh:
            json.dump({'config': vars(a), 'elapsed_s': elapsed, 'compare_s': base_s, 'summary': summary,
                       'records': sorted(records, key=lambda r: (r['effect'], r['seed']))}, fh, indent=1)
        print(f'results in {a.out}')
    return 0 if all(s['passed'] for s in summary.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
