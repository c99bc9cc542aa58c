"""``pend-plant``: the effect catalog, model linearisation and quick simulations from the shell.

    pend-plant effects [--json]              every effect: id, kind, parameters with units, story
    pend-plant linearize [MODEL]             A, B about the upright, discrete poles at Ts
    pend-plant simulate [MODEL] --theta0 DEG --duration S [--pwm PCT] [--plot FILE]
"""
import argparse
import json
import sys

import numpy as np

from .effects import CATALOG
from .model import ModelError, load_model


def cmd_effects(args):
    rows = [cls().describe() for cls in CATALOG.values()]
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        print()
        return 0
    for cls in CATALOG.values():
        print(f'{cls.id:22s} [{cls.kind}] {cls.story}')
        for p in cls.params:
            print(f'{"":24s}{p.name} = {p.default:g} {p.unit}  ({p.doc}; {p.lower:g}..{p.upper:g})')
        if cls.aliases:
            print(f'{"":24s}looks like: {", ".join(cls.aliases)}; tell apart by: {cls.tell_apart}')
    return 0


def cmd_linearize(args):
    from .linearize import c2d, linearize
    model = load_model(args.model)
    A, B = linearize(model, input=args.input)
    Ad, _ = c2d(A, B, model.plant.sample_time)
    np.set_printoptions(precision=4, suppress=True)
    print(f'model {model.name}: state (x, xdot, theta, thetadot), input {args.input}')
    print('A =\n', A)
    print('B =', B.ravel())
    print(f'discrete poles at Ts = {model.plant.sample_time} s:', np.round(np.linalg.eigvals(Ad), 4))
    return 0


def cmd_simulate(args):
    from .simulate import forced_response, upright
    model = load_model(args.model)
    x0 = upright(model)
    x0[2] = np.radians(args.theta0)
    K = int(round(args.duration / model.plant.sample_time))
    r = forced_response(model, np.full(K, args.pwm), x0)
    print(f'{model.name}: {args.duration} s from theta0 = {args.theta0} deg at {args.pwm} % PWM')
    print(f'final x = {r.states[-1, 0]:.4f} m, theta = {np.degrees(r.states[-1, 2]):.2f} deg')
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
        ax[0].plot(r.t, r.states[:, 0])
        ax[0].set_ylabel('cart x [m]')
        ax[1].plot(r.t, np.degrees(r.states[:, 2]))
        ax[1].set_ylabel('pole theta [deg]')
        ax[1].set_xlabel('t [s]')
        fig.suptitle(f'{model.name}: open loop')
        fig.savefig(args.plot, dpi=100)
        print(f'plot: {args.plot}')
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog='pend-plant', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest='cmd', required=True)
    p = sub.add_parser('effects', help='list the catalog of physical effects')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_effects)
    p = sub.add_parser('linearize', help='linearise a model about the upright')
    p.add_argument('model', nargs='?', default='utfpr2022')
    p.add_argument('--input', choices=('force', 'pwm'), default='force')
    p.set_defaults(func=cmd_linearize)
    p = sub.add_parser('simulate', help='open-loop simulation')
    p.add_argument('model', nargs='?', default='utfpr2022')
    p.add_argument('--theta0', type=float, default=5.0, help='initial angle, deg')
    p.add_argument('--duration', type=float, default=5.0, help='s')
    p.add_argument('--pwm', type=float, default=0.0, help='constant command, %%')
    p.add_argument('--plot', help='PNG file')
    p.set_defaults(func=cmd_simulate)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except (ModelError, ValueError) as exc:
        print(f'pend-plant: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
