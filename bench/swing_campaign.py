"""Benchmark: the diagnosis on free swings of the hanging pole from other engines (labsim.swing).

The pivot's small losses (viscous friction, air drag) are mostly invisible in balancing runs (the
main campaign's misses); the experiment the catalog names for them is a free swing. For "none" and
each pivot effect, N realisations (3 free swings of 20 s with the motor off, hybrid solve_ivp or
PyBullet alternating, the campaign's size ranges, random deflections, noise, encoder phases) are
diagnosed with ``pend-id diagnose DATA --model utfpr2022`` (the API) and the named effect fitted,
scored as the campaign scores (:func:`labsim.campaign.evaluate`). Criterion and goal in
docs/diagnosis.md, "Free swings", written before the first run. Prints the campaign's table, its
run time and the time per realisation as a ratio to one ``compare`` measured in the same process.

    python bench/swing_campaign.py --n 10 --jobs 2 --out swing_campaign.json
"""
import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign, swing  # noqa: E402


def parser():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--n', type=int, default=10, help='realisations per case (default 10)')
    p.add_argument('--effects', nargs='+', default=list(swing.CASES), choices=swing.CASES, metavar='EFFECT',
                   help=f'cases (default all: {", ".join(swing.CASES)})')
    campaign.common_args(p, 'swing_campaign.json')
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    tasks = [(e, s, g, a.cache) for e, s, g in campaign.plan(a.effects, a.n, a.seed)]
    config = {'n': a.n, 'effects': a.effects, 'seed': a.seed, 'jobs': a.jobs, 'model': campaign.MODEL,
              'cache': a.cache, 'experiment': 'free swing, motor off', 'amplitude_rad': swing.AMPLITUDE}
    print(f'free-swing campaign: {len(tasks)} realisations, {a.jobs} jobs, cache {a.cache}', flush=True)
    res = campaign.run_pool(swing.task, tasks, a.jobs, a.out, config, campaign.summarise, campaign.record_line)
    print(campaign.table(res['summary']))
    print(campaign.run_time(res, a.out))
    return 0


if __name__ == '__main__':
    sys.exit(campaign.bench(main, parser, lambda a, res: campaign.plan(['none'], 1, res['config']['seed'])[0],
                            sys.argv[1:]))
