"""What each repair of a logger's real timing costs the model's score (`pend-id compare`).

The two synthetic runs of ``src/pend_id/test/test_diagnosis_cli.py`` (utfpr2022 with 3 N s/m of rail
friction, 10 s each, seed 30) are written as thesis CSV files, then rewritten as a logger on a rig
would write them, one flaw at a time and all together: integer-ms stamps jittering by up to 1.4 ms,
two lost lines per file, a line written twice, six lines lost in a row in the second file. Each
variant is loaded (``pend_id.data.load_runs``: put on the fitted grid, short gaps filled, long ones
split, duplicates dropped; the prediction windows that need a lost line's command left out) and
scored with the nominal model at 0.25 s, as ``compare`` does; the last row scores the clean files
without the windows the two lost lines cost, to show that what changes is which windows are
scored, not what the repair put in.

``--diagnose FOLDER`` also rewrites a folder of CSV runs made elsewhere (another engine:
``python -c "import labsim.realise as r; r.realise('cart_coulomb', 7, 'out/coulomb7', 'hybrid')"``)
with all the flaws at once and runs ``diagnose`` on both copies: the effect named and its estimates.

    python bench/csv_timing.py [--diagnose FOLDER]

About 5 s; with ``--diagnose``, a minute or two more.
"""
import argparse
import csv
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

import numpy as np  # noqa: E402

from pend_plant.effects import make_effect  # noqa: E402
from pend_plant.model import load_model  # noqa: E402

from pend_id.data import load_runs  # noqa: E402
from pend_id.data.runs import write_csv  # noqa: E402
from pend_id.diagnosis import api, synthetic  # noqa: E402

LOST = (150, 420)
GAP = tuple(range(600, 606))


def write_clean(folder, runs):
    folder.mkdir()
    for r in runs:
        write_csv(r, folder / f'{r.name}.csv')
    return folder


def write_messy(clean, folder, *, jitter, lost, gap, dup):
    rng = np.random.default_rng(4)
    folder.mkdir()
    for k, f in enumerate(sorted(clean.glob('*.csv'))):
        rows = list(csv.reader(f.open()))
        body = [[str(int(round(float(r[0]) + (rng.uniform(-1.4, 1.4) if jitter else 0.0))))] + r[1:]
                for r in rows[1:]]
        drop = (set(LOST) if lost else set()) | (set(GAP) if gap and k == 1 else set())
        body = [r for j, r in enumerate(body) if j not in drop]
        if dup:
            body.insert(300, list(body[299]))
        with open(folder / f.name, 'w', newline='') as out:
            csv.writer(out).writerows([rows[0]] + body)
    return folder


def score(runs):
    return api.compare(runs, 'utfpr2022', blackbox=False)['fit_pct']


def diagnosis(runs):
    d = api.diagnose(runs, 'utfpr2022', nominal_values=False)
    best = d['candidates'][0]
    named = d['best'] or 'nothing needed'
    est = ', '.join(f'{k} = {v:.4g}' for k, v in best['params'].items() if k.split('.')[0] == best['effect'])
    return f'{named} (first candidate {best["effect"]}: {est})'


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--diagnose', metavar='FOLDER', help='a folder of CSV runs to rewrite and diagnose')
    args = p.parse_args()
    true = load_model('utfpr2022').with_effects(make_effect('cart_viscous', b_v=3.0))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        clean = write_clean(tmp / 'clean', synthetic.experiments(true, 2, 10.0, seed=30))
        base = score(load_runs(clean))
        rows = [('clean files', base)]
        variants = {'stamps jitter +-1.4 ms': dict(jitter=True, lost=False, gap=False, dup=False),
                    'a line written twice': dict(jitter=False, lost=False, gap=False, dup=True),
                    'two lost lines (their windows left out)': dict(jitter=False, lost=True, gap=False, dup=False),
                    'six lines lost in a row (split)': dict(jitter=False, lost=False, gap=True, dup=False),
                    'all of them': dict(jitter=True, lost=True, gap=True, dup=True)}
        for name, kw in variants.items():
            rows.append((name, score(load_runs(write_messy(clean, tmp / name.replace(' ', '_'), **kw)))))
        filled, truth = load_runs(tmp / 'two_lost_lines_(their_windows_left_out)'), load_runs(clean)
        rows.append(('  the clean files without those windows',
                     score([dataclasses.replace(c, u_lost=r.u_lost) for r, c in zip(filled, truth)])))
    print(f'{"variant":40s} {"x fit %":>9s} {"theta fit %":>12s} {"dx":>7s} {"dtheta":>7s}')
    for name, fit in rows:
        print(f'{name:40s} {fit["x"]:9.3f} {fit["theta"]:12.3f} {fit["x"] - base["x"]:+7.3f} '
              f'{fit["theta"] - base["theta"]:+7.3f}')
    if args.diagnose:
        with tempfile.TemporaryDirectory() as tmp:
            messy = write_messy(Path(args.diagnose), Path(tmp) / 'messy', jitter=True, lost=True, gap=True, dup=True)
            print(f'diagnose {args.diagnose}: {diagnosis(load_runs(args.diagnose))}')
            print(f'diagnose it rewritten with every flaw: {diagnosis(load_runs(messy))}')


if __name__ == '__main__':
    main()
