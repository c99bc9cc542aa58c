"""Sensor glitches and jumps (``pend_id.data.glitches``): false repairs on recordings that hold none,
and what is found when some are put in.

    python bench/glitch_scan.py [--cache DIR] [--realise N] [--inject N] [--seed S]

1. **False alarms.** Every realisation the campaigns cached (``LABSIM_CACHE``, default
   ``.labsim_cache/``: the hybrid, PyBullet and MuJoCo engines; ``bench/diagnosis_campaign.py`` and
   the other campaigns fill it), the thesis' 28 real runs and the arm example are loaded as
   ``pend-id`` loads them and every glitch and jump found is printed. The engines' recordings hold
   none, so each one found there is a false alarm. ``--realise N`` first makes (or finds cached)
   N realisations of every case of the campaign's plan on each of the three engines (hybrid and
   PyBullet alternating, then MuJoCo; seed 1: the realisations ``bench/diagnosis_campaign.py``
   draws first), 19 x 2 x N of them, about 5 s each. Also printed: the largest ratio of a sample's
   distance off its neighbours' line to the threshold (1 would be a repair), per signal: the margin.
2. **Put in** (``--inject N``, default 1000): N copies of cached realisations, each with one glitch
   (one or two samples, cart 5-500 mm or angle 1-60 deg, log-uniform, either sign) or one jump (cart
   20-400 mm or angle 5-60 deg, held to the run's end) at a random sample of a random run, away from
   its first and last 10 samples. Counted: found at the right sample (a glitch repaired to within
   the noise floor of the value before), by size bin. Criterion, written before the first run: no
   false alarm in part 1 outside the thesis runs' jumps; at least 95 % of the glitches over 50 mm
   or 5 deg and of every jump found.
3. **At the ends** (since the ends are tested too, :func:`pend_id.data.glitches.neighbours`): a
   quarter of the glitches put in sit in the first or last two samples of their run instead (the
   ``end`` rows). Criterion, written before that run: no false alarm in part 1 (the ends
   included) outside the thesis runs' jumps and the glitches of their ends it shows; at least 95 %
   of the end glitches over 50 mm or 5 deg found.
"""
import argparse
import glob
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ('pend_plant', 'pend_id'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from pend_id.data import glitches as G  # noqa: E402

SCALE = {'x': (1e3, 'mm'), 'theta': (180 / math.pi, 'deg')}


def margin(v):
    """The largest ratio, over the samples, of the glitch test's distance to its threshold."""
    v = np.asarray(v, float)
    if len(v) < 2 * G.MAX_GLITCH + 5:
        return 0.0
    floor = G.noise_floor(v)
    inner = max(float(np.max(least / np.maximum(motion, floor)))
                for _, least, _, motion in (G._off_line(v, w) for w in range(1, G.MAX_GLITCH + 1)))
    ends = max(least / max(motion, floor)
               for w in range(1, G.MAX_GLITCH + 1) for _, least, _, motion in G._edge_off_line(v, w))
    return max(inner, ends)


def jump_margin(v):
    """The largest ratio of a step to the jump test's threshold (1 would be a split)."""
    v = np.asarray(v, float)
    if len(v) < 7:
        return 0.0
    k, d, threshold = G.jump_test(v)
    return float(np.max(np.abs(d[k]) / threshold))


def raw_runs(folder):
    from pend_id.data.runs import _load
    return _load(folder, None)


def scan(folders):
    found, worst = [], {'x': 0.0, 'theta': 0.0, 'x jump': 0.0, 'theta jump': 0.0}
    for d in folders:
        for r in raw_runs(d):
            for f in ('x', 'theta'):
                v = getattr(r, f)
                if v is None or len(v) < 9:
                    continue
                worst[f] = max(worst[f], margin(v))
                worst[f + ' jump'] = max(worst[f + ' jump'], jump_margin(G.repair(v, G.find_glitches(v))))
                for a, b, size in G.find_glitches(v):
                    found.append((d, r.name, f, 'glitch', r.t[a], size))
                for k, size in G.find_jumps(G.repair(v, G.find_glitches(v))):
                    found.append((d, r.name, f, 'jump', r.t[k], size))
    return found, worst


def inject(folders, n, rng):
    bins = {}
    for i in range(n):
        d = folders[rng.integers(len(folders))]
        runs = [r for r in raw_runs(d) if len(r) > 40]
        r = runs[rng.integers(len(runs))]
        f = 'x' if rng.random() < 0.5 else 'theta'
        v = np.array(getattr(r, f), float)
        k = int(rng.integers(10, len(v) - 10))
        kind = 'glitch' if rng.random() < 0.5 else 'jump'
        factor, unit = SCALE[f]
        lo, hi = {('glitch', 'x'): (5, 500), ('glitch', 'theta'): (1, 60),
                  ('jump', 'x'): (20, 400), ('jump', 'theta'): (5, 60)}[kind, f]
        size = math.exp(rng.uniform(math.log(lo), math.log(hi))) * rng.choice([-1, 1]) / factor
        w = v.copy()
        end = False
        if kind == 'glitch':
            width = int(rng.integers(1, 3))
            if rng.random() < 0.25:         # at an end: the first or last two samples
                end = True
                k = int(rng.integers(0, 3 - width)) if rng.random() < 0.5 else len(v) - width - int(rng.integers(0, 3 - width))
            w[k:k + width] += size
            got = G.find_glitches(w)
            nb = G.neighbours(k, k + width - 1, len(v))
            ok = any(a == k and b == k + width - 1 for a, b, _ in got) and \
                np.max(np.abs(G.repair(w, got)[k:k + width] - v[k:k + width])) <= max(G.noise_floor(v), 4 * np.max(np.abs(np.diff(v[min(k, nb[0]):max(k + width, nb[-1] + 1)]))))
            big = abs(size) * factor >= (50 if f == 'x' else 5)
        else:
            w[k:] += size
            ok = any(j == k for j, _ in G.find_jumps(G.repair(w, G.find_glitches(w))))
            big = True
        if not ok and os.environ.get('GLITCH_SCAN_VERBOSE'):
            print('  missed:', kind, f, os.path.relpath(d), r.name, k, f'{size * factor:+.4g} {unit}',
                  np.round(w[max(0, k - 3):k + 4] * factor, 2))
        key = (kind + (' end' if end else ''), f, big)
        bins.setdefault(key, []).append(ok)
    return bins


def realise_plan(cache, n):
    """The campaign plan's first ``n`` realisations of every case on each engine, generated into
    ``cache`` where they are not there yet."""
    from labsim import campaign, realise
    tasks = campaign.plan(campaign.CASES, n, 1, ('hybrid', 'bullet')) + campaign.plan(campaign.CASES, n, 1, ('mujoco',))
    for k, (effect, rseed, generator) in enumerate(tasks):
        folder = campaign.folder_of(cache, effect, rseed, generator)
        if not (folder / 'truth.json').exists():
            print(f'realising {k + 1}/{len(tasks)}: {effect} {generator} {rseed}', flush=True)
        realise.realise(effect, rseed, folder, generator)


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--cache', default=os.environ.get('LABSIM_CACHE', os.path.normpath(os.path.join(HERE, '..', '.labsim_cache'))))
    p.add_argument('--realise', type=int, default=0, metavar='N',
                   help='first make N realisations of every case on each engine (cached)')
    p.add_argument('--inject', type=int, default=1000)
    p.add_argument('--seed', type=int, default=1)
    args = p.parse_args()
    t0 = time.time()
    if args.realise:
        sys.path.insert(0, os.path.join(HERE, '..'))
        realise_plan(args.cache, args.realise)
    engines = sorted(d for d in glob.glob(os.path.join(args.cache, '*', '*'))
                     if os.path.isdir(d) and glob.glob(os.path.join(d, 'run*.csv')))
    real = [os.path.join(HERE, '..', 'data', 'tcc_identification'), os.path.join(HERE, '..', 'data', 'arm_labsim_example')]
    for name, folders in (('engines', engines), ('real runs and the arm example', real)):
        found, worst = scan(folders)
        print(f'{name}: {len(folders)} folder(s), {len(found)} found; largest ratio to the threshold (1: found): '
              f'glitch x {worst["x"]:.2f}, theta {worst["theta"]:.2f}; jump x {worst["x jump"]:.2f}, '
              f'theta {worst["theta jump"]:.2f}', flush=True)
        for d, run, f, kind, t, size in found:
            factor, unit = SCALE[f]
            print(f'  {os.path.relpath(d)} {run}: {kind} of {f} at t = {t:.3f} s, {factor * size:+.4g} {unit}')
    if args.inject and engines:
        bins = inject(engines, args.inject, np.random.default_rng(args.seed))
        print(f'put in: {args.inject} faults in copies of the engines\' recordings (seed {args.seed})')
        for (kind, f, big), oks in sorted(bins.items()):
            what = 'every size' if kind == 'jump' else ('over 50 mm' if f == 'x' else 'over 5 deg') if big else \
                ('5-50 mm' if f == 'x' else '1-5 deg')
            print(f'  {kind:10s} {f:5s} {what:11s} found {sum(oks):4d} of {len(oks):4d} ({100 * np.mean(oks):5.1f} %)')
    print(f'{time.time() - t0:.0f} s')


if __name__ == '__main__':
    main()
