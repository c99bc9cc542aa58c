"""Why the campaign's pivot Stribeck miss on hybrid seed 100010 is the sensor's, not the law's.

In that realisation (b_s 2.7 mN m, eta_s 0.022 rad/s) the hidden law itself, at its true size and
the true actuator gain, makes the held-out 0.25 s prediction 21 % *worse* than the nominal model
(its ``oracle_gain``, :func:`labsim.campaign.visibility`). This regenerates the same draw (same
seed, same engine, same controller and excitation) four ways, changing only the measurement: the
campaign's pole encoder (2400 counts/rev) or one 16 x finer, with the drawn angle noise or none,
and prints the oracle gain of each. If the law or the kernel's stick-slip were at fault the gain
would stay low with clean measurements; if the angle's resolution is, it rises toward 1.

    python bench/stribeck_resolution.py [--seed 100010] [--generator hybrid] [--diagnose [--states S]] [--jobs 2]

``--generator bullet --seed 100005`` does the same for the campaign's other pivot Stribeck miss
(PyBullet, b_s 3.8 mN m, eta_s 0.057 rad/s, 0.93 mrad angle noise).

Each variant is generated afresh into a temporary folder (about a minute each on one core).
"""
import argparse
import multiprocessing
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

VARIANTS = {  # name: (pole encoder counts per rev multiplier, keep the drawn noise)
    'campaign encoder, drawn noise': (1, True),
    '16 x finer encoder, drawn noise': (16, True),
    'campaign encoder, no noise': (1, False),
    '16 x finer encoder, no noise': (16, False),
}


def oracle(name, seed, root, generator='hybrid', diagnose=False, states=None):
    from labsim import campaign, lab, realise
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    finer, noisy = VARIANTS[name]
    lab.POLE_COUNTS_PER_REV *= finer
    draw = realise.draw

    def measured_as_told(*a, **k):
        d = draw(*a, **k)
        if not noisy:
            d['noise'] = [0.0, 0.0]
        return d
    realise.draw = measured_as_told
    folder = os.path.join(root, f'variant{list(VARIANTS).index(name)}')
    truth = realise.realise('pole_stribeck', seed, folder, generator)
    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    rec = campaign.evaluate(folder, truth, do_fit=False, states=states) if diagnose else None
    return name, truth, campaign.visibility(runs, truth, states=states), rec


def main(argv=None):
    from pend_id.diagnosis.session import DEFAULT_STATES, STATES
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seed', type=int, default=100010, help='realisation seed (default 100010)')
    ap.add_argument('--generator', choices=['hybrid', 'bullet'], default='hybrid',
                    help='the engine that makes the data (default hybrid, as in the campaign for 100010)')
    ap.add_argument('--diagnose', action='store_true',
                    help='also run diagnose on each variant, as the campaign does (a minute or two more each)')
    ap.add_argument('--states', choices=STATES, default=DEFAULT_STATES,
                    help=f"where the windows start from, for the oracle and --diagnose (default "
                         f"{DEFAULT_STATES!r}, diagnose's own; 'estimated' fits each window's origin freely)")
    ap.add_argument('--jobs', type=int, default=2, help='worker processes (default 2)')
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='stribeck_resolution_') as root, \
            ProcessPoolExecutor(args.jobs, mp_context=multiprocessing.get_context('spawn'),
                                max_tasks_per_child=1) as pool:     # each variant in a fresh process
        n = len(VARIANTS)
        results = list(pool.map(oracle, VARIANTS, [args.seed] * n, [root] * n, [args.generator] * n,
                                [args.diagnose] * n, [args.states] * n))
    truth = results[0][1]
    print(f"hidden pole_stribeck {truth['params']}, gain {truth['gain']:.3f} N/%, drawn angle noise "
          f"{truth['noise'][1] * 1e3:.2f} mrad; {args.generator} engine, seed {args.seed}")
    print("held-out error the true law removes (oracle gain; the diagnosis' margin is 20 %):")
    for name, _, gain, rec in results:
        line = f'  {name:34s} {gain * 100:7.1f} %'
        if rec is not None:
            named = rec['best'] if rec['needed'] else 'nothing'
            size = (f", b_s {rec['est_params'].get('pole_stribeck.b_s', float('nan')) * 1e3:.2f} mN m"
                    if 'pole_stribeck.b_s' in (rec.get('est_params') or {}) else '')
            line += f'   diagnose: {named} (ranking {rec["ranking"][:3]}){size}'
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
