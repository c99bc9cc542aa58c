"""Benchmark: the whole loop (``pend-id ladder``) on a rail that is not level (labsim.tilt).

Every realisation is the campaign's "none" draw (3 closed-loop runs of 20 s, random gain,
weights, excitation, noise) on a stand tilted by 0.3-3 deg either way, made by the engines'
own gravity (hybrid solve_ivp, PyBullet; MuJoCo with ``--generators mujoco``). To the model a
tilt is a pole angle offset of the tilt and a bias force of -(M + m) g sin(tilt) on the cart, or
the catalog's ``rail_tilt``. The ladder runs twice per realisation: without ``rail_tilt`` among the
candidates (criterion, labsim/tilt.py, written before the first run: it adds exactly those two, each
sized within 25 %, in >= 90 % of the realisations) and with the whole catalog (criterion written
before its first run: it adds ``rail_tilt`` alone, sized within 25 %, in >= 90 %). Prints one line per realisation, the summary,
its run time, and the time per realisation as a ratio to one ``compare`` of the nominal model on
the first realisation's draw on a level rail, measured in the same process after the run
(:func:`labsim.campaign.bench`).

    python bench/tilt_probe.py --n 10 --jobs 2 --out bench/results/tilt_probe.json
"""
import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign, realise, tilt  # noqa: E402


def parser():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--n', type=int, default=10, help='realisations (default 10)')
    p.add_argument('--generators', nargs='+', default=list(realise.GENERATORS), choices=realise.ENGINES,
                   help='engines, alternating (default hybrid bullet)')
    campaign.common_args(p, 'tilt_probe.json')
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    tasks = [t + (a.cache,) for t in tilt.plan(a.n, a.seed, tuple(a.generators))]
    config = {'n': a.n, 'seed': a.seed, 'jobs': a.jobs, 'model': campaign.MODEL, 'cache': a.cache,
              'generators': a.generators, 'tilt_deg': tilt.TILT_DEG}
    print(f'tilt probe: {len(tasks)} realisations, {a.jobs} jobs, cache {a.cache}', flush=True)

    def line(rec):
        w, c = rec['without_law'], rec['whole_catalog']
        se = {k: '-' if v is None else f'{100 * v:.0f}%' for k, v in w['size_err'].items()}
        ce = '-' if c['size_err'] is None else f'{100 * c["size_err"]:.1f}%'
        return (f'tilt {rec["tilt_deg"]:+.2f} deg: without the law passed={w["passed"]} added={w["added"]} '
                f'size err {se}; whole catalog passed={c["passed"]} added={c["added"]} size err {ce}')
    res = campaign.run_pool(tilt.task, tasks, a.jobs, a.out, config, tilt.summarise, line)
    print(json.dumps(res['summary'], indent=1))
    print(campaign.run_time(res, a.out))
    return 0


def first_case(a, res):
    """The baseline's realisation: the campaign's "none" draw of the first seed, on a level rail."""
    rseed, gen = tilt.plan(1, a.seed, tuple(a.generators))[0]
    return 'none', rseed, gen


if __name__ == '__main__':
    sys.exit(campaign.bench(main, parser, first_case, sys.argv[1:]))
