"""Benchmark: how much pivot damping an engine's own integration step puts into closed-loop data.

A nothing-hidden campaign realisation (``labsim.realise``, seed 100003: 3 closed-loop runs of 20 s)
is generated in PyBullet (or ``--generator mujoco``) at each step and fitted with ``pole_viscous``
(``pend_id.diagnosis.api.fit``): the fitted b_v is the damping the data show although none was
hidden. Prints it per step, with the same fit on the hybrid engine's realisation of the same draw
as the baseline (exact integration: the estimator's own floor on such data). Why: at 1 ms the
PyBullet pivot viscous truths of the campaign understated the data's damping by about 1e-3
N m s/rad; the generator now steps at 0.1 ms (labsim/bullet.py). MuJoCo at 1 ms did the same
(labsim/mujoco_engine.py).

    python bench/engine_step.py [--generator bullet] [--steps 1e-3 2.5e-4 1e-4]
    python bench/engine_step.py --generator mujoco --steps 1e-3 1e-4
"""
import argparse
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import bullet, mujoco_engine, realise  # noqa: E402
from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select  # noqa: E402
from pend_id.diagnosis import api  # noqa: E402

SEED = 100003


def fitted_bv(folder):
    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    return api.fit(runs, 'utfpr2022', add=['pole_viscous'])['params']['pole_viscous.b_v']


def main():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--generator', choices=['bullet', 'mujoco'], default='bullet')
    p.add_argument('--steps', nargs='+', type=float, default=[1e-3, 2.5e-4, 1e-4])
    a = p.parse_args()
    engine = {'bullet': bullet, 'mujoco': mujoco_engine}[a.generator]
    label = {'bullet': 'PyBullet', 'mujoco': 'MuJoCo'}[a.generator]
    default = engine.DT
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        realise.realise('none', SEED, os.path.join(tmp, 'hybrid'), 'hybrid')
        base = fitted_bv(os.path.join(tmp, 'hybrid'))
        print(f'hybrid engine (exact): fitted pole_viscous b_v = {base:.2e} N m s/rad '
              f'({time.perf_counter() - t0:.0f} s)')
        for dt in a.steps:
            engine.DT = dt
            t0 = time.perf_counter()
            folder = os.path.join(tmp, f'{a.generator}_{dt:g}')
            realise.realise('none', SEED, folder, a.generator)
            bv = fitted_bv(folder)
            print(f'{label} step {1e3 * dt:g} ms: fitted pole_viscous b_v = {bv:.2e} N m s/rad, '
                  f'{bv - base:+.2e} beside the hybrid engine\'s ({time.perf_counter() - t0:.0f} s)', flush=True)
        engine.DT = default


if __name__ == '__main__':
    main()
