"""Evaluation: the ranking's tie rule, with and without parsimony, on the campaign's cached data.

``diagnose`` orders candidates by cross-validated held-out gain; neighbours within 0.02 are ordered
by BIC, and since the parsimony rule a candidate with more parameters never goes ahead of a simpler
one that predicts the held-out runs at least as well (``pend_id.diagnosis.candidates._order``).
This runs ``diagnose`` once on every cached realisation of the chosen effects (the current
generator versions only), keeps each candidate list, and orders it by both rules: the named effect
(first candidate, if worth adding) right or wrong, per effect.

Criterion written before the first run: adopt the rule if it names at least as many realisations
right for every effect and more in all.

    python bench/ranking_rules.py --jobs 2 --out bench/results/ranking_rules.jsonl
    python bench/ranking_rules.py --from bench/results/ranking_rules.jsonl      # re-order only

Realisations come from ``.labsim_cache/`` (``LABSIM_CACHE``), filled by bench/diagnosis_campaign.py
and ``make test-campaign``.
"""
import argparse
import collections
import json
import os
import sys
import time
from multiprocessing import Pool
from pathlib import Path

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign  # noqa: E402

EFFECTS = ('none', 'cart_coulomb', 'cart_stribeck', 'pole_coulomb', 'pole_stribeck')
KEYS = ('effect', 'cv_gain', 'heldout_gain', 'delta_bic', 'refined', 'params', 'worth_adding')


def folders(cache, effects):
    """Cached realisations of ``effects`` made by the current generator versions, sorted."""
    out = []
    for gen, version in campaign.CACHE_VERSION.items():
        root = Path(cache) / f'v{version}'
        for eff in effects:
            out += [f for f in root.glob(f'{eff}_{gen}_*') if (f / 'truth.json').exists()]
    return sorted(out)


def diagnose(folder):
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from pend_id.diagnosis import api
    folder = Path(folder)
    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    res = api.diagnose(runs, campaign.MODEL)
    return {'realisation': folder.name, 'truth': json.loads((folder / 'truth.json').read_text()),
            'needed': res['needed'], 'best': res['best'],
            'cands': [{k: c.get(k) for k in KEYS} for c in res['candidates']]}


def named(cands, parsimony):
    from pend_id.diagnosis.candidates import _order
    ordered = _order([dict(c) for c in cands], parsimony=parsimony)
    return ordered[0]['effect'] if ordered and ordered[0]['worth_adding'] else None


def table(records):
    tab = collections.defaultdict(collections.Counter)
    changed = []
    for r in records:
        eff = r['truth']['effect']
        right = {eff, *campaign.TWINS.get(eff, ())}
        names = {rule: named(r['cands'], rule == 'parsimony') for rule in ('bic', 'parsimony')}
        for rule, name in names.items():
            tab[eff][rule] += (name is None) if eff == 'none' else (name in right)
        tab[eff]['n'] += 1
        if names['bic'] != names['parsimony']:
            changed.append((r['realisation'], eff, names['bic'], names['parsimony']))
    print(f'{"hidden effect":15s} {"n":>3s} {"BIC tie":>8s} {"parsimony":>10s}   (named right; none: nothing needed)')
    for eff, c in sorted(tab.items()):
        print(f'{eff:15s} {c["n"]:3d} {c["bic"]:8d} {c["parsimony"]:10d}')
    print(f'{"all":15s} {sum(c["n"] for c in tab.values()):3d} {sum(c["bic"] for c in tab.values()):8d} '
          f'{sum(c["parsimony"] for c in tab.values()):10d}')
    for realisation, eff, a, b in changed:
        print(f'changed: {realisation} (hidden {eff}): {a} -> {b}')
    ok = all(c['parsimony'] >= c['bic'] for c in tab.values()) and \
        sum(c['parsimony'] for c in tab.values()) > sum(c['bic'] for c in tab.values())
    print('criterion (at least as many right for every effect, more in all):', 'met' if ok else 'not met')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--effects', nargs='+', default=list(EFFECTS))
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--out', help='JSON lines file for the diagnoses (appended, done ones skipped)')
    ap.add_argument('--from', dest='source', help='re-order the diagnoses of this file, run nothing')
    a = ap.parse_args(argv)
    if a.source:
        return table([json.loads(line) for line in open(a.source)])
    cache = os.environ.get('LABSIM_CACHE', str(campaign.DEFAULT_CACHE))
    todo = folders(cache, a.effects)
    if not todo:
        raise SystemExit(f'no cached realisations of {a.effects} in {cache}: run bench/diagnosis_campaign.py first')
    done = {}
    if a.out and os.path.exists(a.out):
        done = {r['realisation']: r for r in map(json.loads, open(a.out))}
    records = [done[f.name] for f in todo if f.name in done]
    todo = [f for f in todo if f.name not in done]
    print(f'{len(records) + len(todo)} realisations, {len(todo)} to diagnose on {a.jobs} processes', flush=True)
    t0 = time.perf_counter()
    out = open(a.out, 'a') if a.out else None
    with Pool(a.jobs) as pool:
        for i, r in enumerate(pool.imap_unordered(diagnose, [str(f) for f in todo])):
            records.append(r)
            if out:
                out.write(json.dumps(r, default=float) + '\n')
                out.flush()
            print(f'  [{i + 1}/{len(todo)}] {r["realisation"]}: {r["best"] or "nothing"} '
                  f'({time.perf_counter() - t0:.0f} s)', flush=True)
    table(records)
    print(f'run time {time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
