"""``pend-plant``: the effect catalog, model linearisation and quick simulations from the shell.

    pend-plant effects [--json] [--model M]  every effect: id, kind, parameters with units, story
                                             (--model: only those that apply to that model's plant)
    pend-plant linearize [MODEL]             A, B about the upright, discrete poles at Ts
                                             (an arm model: about its 45 deg trim, G1(s), G(z))
    pend-plant simulate [MODEL] --theta0 DEG --duration S [--pwm PCT] [--plot FILE]
    pend-plant simulate cefetmg2024 --theta0 0 --duration 10 --volts 6
"""
import argparse
import json
import sys

import numpy as np

from .effects import CATALOG
from .model import ModelError, load_model


def _catalog(model_name):
    if model_name is None:
        return CATALOG
    model = load_model(model_name)
    if model.kind == 'arm':
        from .arm import ARM_CATALOG
        return ARM_CATALOG
    return CATALOG


def cmd_effects(args):
    catalog = _catalog(args.model)
    rows = [cls().describe() for cls in catalog.values()]
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        print()
        return 0
    if args.model is not None:
        print(f'effects that apply to {args.model}:')
        if catalog is not CATALOG:
            print('(on the arm, pole_* effects act on the arm pivot and input effects on the motor voltage)')
    for cls in catalog.values():
        print(f'{cls.id:22s} [{cls.kind}] {cls.story}')
        for p in cls.params:
            print(f'{"":24s}{p.name} = {p.default:g} {p.unit}  ({p.doc}; {p.lower:g}..{p.upper:g})')
        if cls.aliases:
            print(f'{"":24s}looks like: {", ".join(cls.aliases)}; tell apart by: {cls.tell_apart}')
    return 0


def _linearize_arm(model, theta_deg):
    from . import arm
    r = arm.reduced_models(model, np.radians(theta_deg))
    A, B, _, _ = arm.linearize(model, np.radians(theta_deg))
    np.set_printoptions(precision=4, suppress=True)
    print(f'model {model.name}: trim at {theta_deg:g} deg: {r["op"].voltage:.4f} V '
          f'(motor {r["op"].omega:.4f} rad/s, {r["op"].current:.4f} A)')
    print('state (theta, omega, L*i, thetadot), input V, output theta rad')
    print('A =\n', A)
    print('B =', B.ravel())
    print('G(s) den =', r['G'][1], ' num =', r['G'][0])
    print(f'fast pole {r["fast_pole"]:.2f} rad/s dropped: G1(s) = {r["G1"][0][0]:.4f} / ',
          np.round(r['G1'][1], 4))
    print(f'G(z) at Ts = {r["Ts"]} s: num =', np.round(r['Gz'][0], 6), ' den =', np.round(r['Gz'][1], 4))
    return 0


def cmd_linearize(args):
    from .linearize import c2d, linearize
    model = load_model(args.model)
    if model.kind == 'arm':
        return _linearize_arm(model, args.theta)
    A, B = linearize(model, input=args.input)
    Ad, _ = c2d(A, B, model.plant.sample_time)
    np.set_printoptions(precision=4, suppress=True)
    print(f'model {model.name}: state (x, xdot, theta, thetadot), input {args.input}')
    print('A =\n', A)
    print('B =', B.ravel())
    print(f'discrete poles at Ts = {model.plant.sample_time} s:', np.round(np.linalg.eigvals(Ad), 4))
    return 0


def _simulate_arm(model, args):
    from . import arm
    K = int(round(args.duration / model.plant.sample_time))
    r = arm.forced_response(model, np.full(K, args.volts), arm.rest_state(np.radians(args.theta0)))
    print(f'{model.name}: {args.duration} s from theta0 = {args.theta0} deg at {args.volts} V')
    print(f'final theta = {np.degrees(r.states[-1, 0]):.2f} deg (measured '
          f'{np.degrees(r.theta[-1]):.2f} deg), motor {r.states[-1, 2]:.3f} rad/s')
    return 0


def cmd_simulate(args):
    from .simulate import forced_response, upright
    model = load_model(args.model)
    if model.kind == 'arm':
        return _simulate_arm(model, args)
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
    p.add_argument('--model', help='list only the effects that apply to this model (e.g. cefetmg2024)')
    p.set_defaults(func=cmd_effects)
    p = sub.add_parser('linearize', help='linearise a model about the upright')
    p.add_argument('model', nargs='?', default='utfpr2022')
    p.add_argument('--input', choices=('force', 'pwm'), default='force')
    p.add_argument('--theta', type=float, default=45.0, help='arm models: operating angle, deg')
    p.set_defaults(func=cmd_linearize)
    p = sub.add_parser('simulate', help='open-loop simulation')
    p.add_argument('model', nargs='?', default='utfpr2022')
    p.add_argument('--theta0', type=float, default=5.0, help='initial angle, deg')
    p.add_argument('--duration', type=float, default=5.0, help='s')
    p.add_argument('--pwm', type=float, default=0.0, help='constant command, %%')
    p.add_argument('--volts', type=float, default=0.0, help='arm models: constant voltage, V')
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
