"""Benchmark: the diagnosis on plants whose mechanical values are not the model file's (labsim).

Two kinds of realisation (:mod:`labsim.offnominal`), each 3 closed-loop runs of 20 s from the
campaign's engines (hybrid solve_ivp or PyBullet) with the campaign's random draws:

* ``nominal``: one of cart mass (up 15-50 %: reflected belt and rotor inertia), pole mass, centre
  of mass distance or pole inertia (15-50 % either way) off, nothing hidden. Passed: diagnose's
  first nominal candidate is that value or a look-alike it declares, and no effect is said to be
  needed unless that candidate beats the best effect.
* ``effect``: one of those values off by 5-20 %, and one hidden effect (rail Coulomb, rail viscous,
  pivot Coulomb, actuator lag, input delay). Passed: the campaign's criterion (named first, size
  within 25 %).

Criteria and goal (>= 90 % passed per case) in docs/diagnosis.md, "Off-nominal plants", written
before the first run. Prints the table, its run time and the time per realisation as a ratio to
one ``compare`` of the nominal model measured in the same process.

    python bench/offnominal_probe.py --n 4 --jobs 2 --out offnominal_probe.json
"""
import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign, offnominal  # noqa: E402


def parser():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--n', type=int, default=4, help='realisations per case (default 4)')
    campaign.common_args(p, 'offnominal_probe.json')
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    tasks = [t + (a.cache,) for t in offnominal.plan(a.n, a.seed)]
    config = {'n': a.n, 'seed': a.seed, 'jobs': a.jobs, 'model': campaign.MODEL, 'cache': a.cache,
              'factors': offnominal.FACTORS, 'effects': offnominal.EFFECTS}
    print(f'off-nominal probe: {len(tasks)} realisations, {a.jobs} jobs, cache {a.cache}', flush=True)

    def line(rec):
        if rec['kind'] == 'nominal':
            return (f'{rec["plant_value"]} x{rec["plant_factor"]:.2f}: passed={rec["passed"]} first nominal '
                    f'{rec["nominal_first"]} ({100 * (rec["nominal_first_gain"] or 0):.0f} %) needed={rec["needed"]} '
                    f'best={rec["best"]}')
        se = '-' if rec.get('size_err') is None else f'{100 * rec["size_err"]:.0f}%'
        return (f'{rec["plant_value"]} x{rec["plant_factor"]:.2f}: passed={rec["passed"]} best={rec["best"]} '
                f'size err {se}')
    res = campaign.run_pool(offnominal.task, tasks, a.jobs, a.out, config, offnominal.summarise, line)
    print(offnominal.table(res['summary']))
    print(campaign.run_time(res, a.out))
    return 0


if __name__ == '__main__':
    sys.exit(campaign.bench(main, parser, lambda a, res: campaign.plan(['none'], 1, res['config']['seed'])[0],
                            sys.argv[1:]))
