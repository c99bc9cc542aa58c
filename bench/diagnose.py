"""Benchmark: the ladder over the whole effect catalog on 60 s of 100 Hz closed-loop data.

Data: three 20 s closed-loop experiments (pend_id.diagnosis.synthetic) of utfpr2022 with a hidden
Coulomb friction on the rails and viscous pivot friction; the ladder starts from the nominal model.
Prints the wall time, the number of model simulations (one simulation = one window of one
candidate parameter vector), and the ratio to a baseline run in the same process: the estimation
of the nominal model's free actuator gain on the same data (one multiple-shooting fit).
Also times one ``diagnose`` (the ladder's first step alone) on the same data. Goals (issue 8): the
ladder under 60 s, ``diagnose`` under 20 s on the project's 2-core machine.

    python bench/diagnose.py
    python bench/diagnose.py --states refitted     # where the prediction windows start (diagnose's --states)
"""
import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from pend_plant.effects import make_effect  # noqa: E402
from pend_plant.model import load_model  # noqa: E402

from pend_id.diagnosis import api, synthetic  # noqa: E402
from pend_id.diagnosis.session import DEFAULT_STATES, STATES, Session  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--states', choices=STATES, default=DEFAULT_STATES,
                   help=f"diagnose's and the ladder's --states (default {DEFAULT_STATES!r}, theirs)")
    states = p.parse_args(argv).states
    nominal = load_model('utfpr2022')
    true = nominal.with_effects(make_effect('cart_coulomb', b_c=0.8), make_effect('pole_viscous', b_v=3e-3))
    runs = synthetic.experiments(true, 3, 20.0, seed=100)
    n = sum(len(r.t) for r in runs)
    print(f'data: {len(runs)} runs, {n} samples ({n * runs[0].Ts:.0f} s at {1 / runs[0].Ts:.0f} Hz)')
    # warm-up (numba compilation is cached on disk, but the first call still loads it)
    Session(runs[:1]).fit(nominal)
    t0 = time.perf_counter()
    s = Session(runs)
    s.fit(nominal)
    t_base = time.perf_counter() - t0
    print(f'baseline: fit of the free actuator gain: {t_base:.2f} s, {s.n_sim} simulations')
    t0 = time.perf_counter()
    d = api.diagnose(runs, nominal, states=states)
    t_d = time.perf_counter() - t0
    print(f'diagnose (--states {states}): {t_d:.1f} s, {d["n_simulations"]} simulations, {t_d / t_base:.1f} x the baseline fit '
          f'({"under" if t_d < 20 else "OVER"} the 20 s goal); best: {d["best"]}')
    t0 = time.perf_counter()
    lad = api.ladder(runs, nominal, states=states, progress=lambda m: print('  ' + m, file=sys.stderr, flush=True))
    t = time.perf_counter() - t0
    for st in lad['steps']:
        print(f'  {str(st["effect"]):16s} held-out fit x {st["fit_pct"]["x"]:6.2f} %  theta {st["fit_pct"]["theta"]:6.2f} %')
    print(f'ladder: {t:.1f} s, {lad["n_simulations"]} simulations, {t / t_base:.1f} x the baseline fit '
          f'({"under" if t < 60 else "OVER"} the 60 s goal)')


if __name__ == '__main__':
    main()
