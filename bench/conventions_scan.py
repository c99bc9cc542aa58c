"""False alarms of the sign-convention and units check (``pend_id.diagnosis.consistency.conventions``) on every
realisation the campaigns have generated: each cached folder of ``LABSIM_CACHE`` (default
``.labsim_cache/``, filled by ``bench/diagnosis_campaign.py``, ``bench/swing_campaign.py`` and the
other campaigns: the hybrid, PyBullet and MuJoCo engines, other sample rates, off-nominal plants,
laws the catalog lacks, free swings) is loaded as ``pend-id`` loads it and checked with utfpr2022.
All of them were recorded with the model's conventions and in the units their columns say, so every
verdict but ``ok`` (or ``undetermined``: nothing significant to vote with) is a false alarm. Prints
the counts, the range of the units check's two ratios (data / model: the pole coupling's magnitude
and its gravity term, ``consistency.units_check``) and every realisation that is not ``ok``.

    python bench/conventions_scan.py [--cache DIR]

About 0.35 s per realisation.
"""
import argparse
import collections
import glob
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select  # noqa: E402
from pend_id.diagnosis import consistency  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--cache', default=os.environ.get('LABSIM_CACHE', os.path.normpath(os.path.join(HERE, '..', '.labsim_cache'))))
    args = p.parse_args()
    t0 = time.time()
    folders = sorted(d for d in glob.glob(os.path.join(args.cache, '*', '*'))
                     if os.path.isdir(d) and glob.glob(os.path.join(d, '*.csv')))
    count, shown, ratios = collections.Counter(), [], {'coupling_ratio': [], 'gravity_ratio': []}
    for k, d in enumerate(folders):
        runs = select(load_runs(d), THESIS_ANGLE_LIMIT_PCT)
        if runs[0].plant != 'cartpole' or len(runs) < 2:
            count['skipped (arm, or one run)'] += 1
            continue
        c = consistency.check_runs(runs, 'utfpr2022')['conventions']
        count[c['verdict']] += 1
        for key, values in ratios.items():
            if c['units'][key] is not None:
                values.append((c['units'][key], os.path.relpath(d, args.cache)))
        if c['verdict'] != 'ok':
            shown.append(f'  {os.path.relpath(d, args.cache)}: {c["verdict"]} - {c["reason"]}')
        if (k + 1) % 100 == 0:
            print(f'{k + 1} of {len(folders)} realisations ...', file=sys.stderr)
    false = sum(v for key, v in count.items() if key not in ('ok', 'undetermined', 'skipped (arm, or one run)'))
    print(f'{len(folders)} realisations in {args.cache}: ' + ', '.join(f'{key} {v}' for key, v in sorted(count.items()))
          + f'; false alarms {false} ({time.time() - t0:.0f} s)')
    for key, values in ratios.items():
        lo, hi = min(values), max(values)
        print(f'{key} (data / model) over {len(values)} realisations: {lo[0]:.3g} ({lo[1]}) to {hi[0]:.3g} ({hi[1]})')
    print('\n'.join(shown))


if __name__ == '__main__':
    main()
