"""``pend-tune``: offline tuning of the cascade PI-DF and the LQR (seed 000 section 4, seed 003).

Subcommands::

    pend-tune ranges  [--preset armax_rootlocus]           stable root-locus gain ranges
    pend-tune rlocus  --preset NAME --loop inner|outer --png FILE
    pend-tune step    [--preset NAME] [--c-outer 0] [--png FILE]   Table 20 step metrics
    pend-tune zpk2pid --zeros Z1 Z2 --pole P --k K        zpk -> Kp Ki Kd Tf (Matlab pid())
    pend-tune pid2zpk --kp KP --ki KI --kd KD --tf TF     Kp Ki Kd Tf -> zpk
    pend-tune zn      --kcr 0.40 --pcr 1.29 [--kind PID]  Ziegler-Nichols sustained oscillation
    pend-tune lqr     [--model londrina2022:viscous] [--q 1 1 1 1] [--r 1] [--continuous] [--q-int 0]
    pend-tune report  --out DIR                           everything above, with PNG plots
"""
import argparse
import os
import sys

import numpy as np

from . import tuning
from .pidf import gains_to_zpk, zpk_to_gains
from .presets import PRESETS, ZIEGLER_NICHOLS_TEST, ZPK

ROOT_LOCUS_PRESETS = tuple(ZPK)
SEED003_K = (1.0, 11.4366, 43.2641, 7.5058)


def _fmt_range(r):
    return ', '.join(f'{lo:.4g} ... {hi:.4g}' for lo, hi in r) or 'none'


def cmd_ranges(args, out=print):
    for name in ([args.preset] if args.preset else ROOT_LOCUS_PRESETS):
        inner, outer = tuning.preset_ranges(name, args.model)
        ref = tuning.RANGES[name]
        out(f'{name}{" on " + args.model if args.model else ""}: inner {_fmt_range(inner)} (thesis {ref["inner"][0]} ... {ref["inner"][1]}); '
            f'outer {_fmt_range(outer)} (thesis {ref["outer"][0]} ... {ref["outer"][1]})')


def _loop(name, loop):
    model = PRESETS[name]['model']
    if loop == 'inner':
        return tuning.inner_loop_gain(model, ZPK[name]['inner'])
    return tuning.outer_loop_gain(model, PRESETS[name]['inner'], ZPK[name]['outer'])


def plot_rlocus(name, loop, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    num, den = _loop(name, loop)
    ranges = tuning.stable_gain_ranges(num, den)
    lo, hi = ranges[0] if ranges else (-1.0, 1.0)
    span = max(abs(lo), abs(hi))
    sign = -1.0 if hi <= 0 else 1.0
    gains = sign * np.concatenate(([0.0], np.geomspace(span * 1e-4, span * 3, 3000)))
    roots = tuning.root_locus(num, den, gains)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, zoom in zip(axes, (False, True)):
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), 'k:', lw=0.8)
        ax.plot(roots.real, roots.imag, '.', ms=1.0)
        ax.plot(np.roots(den).real, np.roots(den).imag, 'kx', label='open-loop poles')
        z = np.roots(num) if len(num) > 1 else np.array([])
        ax.plot(z.real, z.imag, 'ko', mfc='none', label='zeros')
        k_design = ZPK[name][loop]['k']
        r = np.roots(np.polyadd(den, k_design * np.asarray(num)))
        ax.plot(r.real, r.imag, 'r*', ms=8, label=f'K = {k_design:g}')
        ax.set_aspect('equal')
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_xlim(0.85, 1.12)
            ax.set_ylim(-0.12, 0.12)
            ax.set_title('zoom near z = 1')
        else:
            ax.set_xlim(-1.6, 1.6)
            ax.set_ylim(-1.3, 1.3)
            ax.set_title(f'{name} {loop} loop: stable K {_fmt_range(ranges)}')
            ax.legend(fontsize=8, loc='lower left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cmd_rlocus(args, out=print):
    out(plot_rlocus(args.preset, args.loop, args.png))


def plot_steps(path, c_outer=0.0):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name in ROOT_LOCUS_PRESETS:
        t, y = tuning.preset_step(name, 40.0, c_outer)
        info = tuning.step_info(t, y, final=1.0)
        ax.plot(t, y, label=f'{name}: tp {info["peak_time"]:.2f} s, ts {info["settling_time"]:.2f} s, '
                f'OS {info["overshoot"]:.0f} %')
    ax.axhline(1.0, color='k', lw=0.6)
    ax.set_xlabel('t (s)')
    ax.set_ylabel('x / x_sp (linear model it was designed on)')
    ax.set_title(f'Cascade step response (outer c = {c_outer:g})')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cmd_step(args, out=print):
    for name in ([args.preset] if args.preset else ROOT_LOCUS_PRESETS):
        info = tuning.preset_step_info(name, c_outer=args.c_outer, model=args.model)
        ref = tuning.TABLE20[name]
        imp = tuning.preset_impulse_info(name)
        out(f'{name}{" on " + args.model if args.model else ""} (outer c = {args.c_outer:g}): peak {info["peak_time"]:.2f} s, settling '
            f'{info["settling_time"]:.2f} s, overshoot {info["overshoot"]:.1f} % (Table 20: '
            f'{ref["peak_time"]} s, {ref["settling_time"]} s, {ref["overshoot"]:.0f} %); inner impulse '
            f'peak {imp["peak_time"]:.2f} s, settling {imp["settling_time"]:.2f} s')
    if args.png:
        out(plot_steps(args.png, args.c_outer))


def cmd_zpk2pid(args, out=print):
    Kp, Ki, Kd, Tf = zpk_to_gains(args.zeros, args.pole, args.k, args.ts)
    out(f'Kp = {Kp:.6g}, Ki = {Ki:.6g}, Kd = {Kd:.6g}, Tf = {Tf:.6g} s')


def cmd_pid2zpk(args, out=print):
    zeros, poles, k = gains_to_zpk(args.kp, args.ki, args.kd, args.tf, args.ts)
    out(f'k = {k:.6g}, zeros = {np.round(zeros, 5).tolist()}, poles = {np.round(poles, 5).tolist()}')


def cmd_zn(args, out=print):
    zn = tuning.ziegler_nichols(args.kcr, args.pcr, args.kind, args.ts)
    out(', '.join(f'{k} = {v:.5g}' for k, v in zn.items()))


def cmd_lqr(args, out=print):
    from pend_plant.model import load_model
    from .lqr import design
    model = load_model(args.model)
    if args.inertia is not None:
        model = model.with_params({'plant.pole_inertia': args.inertia})
    K = design(model, args.q, args.r, discrete=not args.continuous, q_int=args.q_int)[0]
    F = -K
    terms = ' '.join(f'{v:+.4f} {s}' for v, s in zip(F, ('x', 'xdot', 'theta', 'thetadot', 'xi')))
    out(f'{model.name} (J = {model.plant.pole_inertia:.5g} kg m^2, '
        f'{"continuous" if args.continuous else "discrete"}): F = {terms}  [N, SI state]')
    if model.name.startswith('londrina2022'):
        doc = np.array(SEED003_K)
        rel = (F[:4] - doc) / doc * 100
        out('seed 003 (mapped to our theta sign): F = ' + ' '.join(
            f'{v:+.4f} {s}' for v, s in zip(doc, ('x', 'xdot', 'theta', 'thetadot'))))
        out('difference: ' + ', '.join(f'{r:+.1f} %' for r in rel))


def cmd_report(args, out=print):
    os.makedirs(args.out, exist_ok=True)
    ns = argparse.Namespace
    cmd_ranges(ns(preset=None, model=None), out)
    cmd_ranges(ns(preset='whitebox_rootlocus', model='utfpr2022'), out)
    for name in ROOT_LOCUS_PRESETS:
        for loop in ('inner', 'outer'):
            out(plot_rlocus(name, loop, os.path.join(args.out, f'rlocus_{name}_{loop}.png')))
    cmd_step(ns(preset=None, c_outer=0.0, model=None, png=os.path.join(args.out, 'step_c0.png')), out)
    cmd_step(ns(preset=None, c_outer=1.0, model=None, png=os.path.join(args.out, 'step_c1.png')), out)
    for c_outer in (0.0, 1.0):
        cmd_step(ns(preset='whitebox_rootlocus', c_outer=c_outer, model='utfpr2022', png=None), out)
    zn = ZIEGLER_NICHOLS_TEST
    cmd_zn(ns(kcr=zn['Kcr'], pcr=zn['Pcr_tables'], kind='PID', ts=0.01), out)
    for J in (None, 0.0129):
        cmd_lqr(ns(model='londrina2022:viscous', inertia=J, q=[1, 1, 1, 1], r=1.0,
                   continuous=True, q_int=0.0), out)
    out(f'actuator gain from the ARMAX model: {tuning.actuator_gain_from_armax():.4f} N/%')


def build_parser():
    p = argparse.ArgumentParser(prog='pend-tune', description=__doc__.split('\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest='command', required=True)
    s = sub.add_parser('ranges', help='stable root-locus gain ranges of the thesis tunings')
    s.add_argument('--preset', choices=ROOT_LOCUS_PRESETS)
    s.add_argument('--model', help='pend_plant model (e.g. utfpr2022) instead of the printed TFs')
    s.set_defaults(run=cmd_ranges)
    s = sub.add_parser('rlocus', help='root-locus plot (PNG)')
    s.add_argument('--preset', choices=ROOT_LOCUS_PRESETS, default='armax_rootlocus')
    s.add_argument('--loop', choices=('inner', 'outer'), default='inner')
    s.add_argument('--png', required=True)
    s.set_defaults(run=cmd_rlocus)
    s = sub.add_parser('step', help='cascade step metrics (Table 20), optional PNG')
    s.add_argument('--preset', choices=ROOT_LOCUS_PRESETS)
    s.add_argument('--c-outer', type=float, default=0.0)
    s.add_argument('--model', help='pend_plant model (e.g. utfpr2022) instead of the printed TFs')
    s.add_argument('--png')
    s.set_defaults(run=cmd_step)
    s = sub.add_parser('zpk2pid', help='zpk controller -> Kp Ki Kd Tf')
    s.add_argument('--zeros', type=float, nargs=2, required=True)
    s.add_argument('--pole', type=float, required=True)
    s.add_argument('--k', type=float, required=True)
    s.add_argument('--ts', type=float, default=0.01)
    s.set_defaults(run=cmd_zpk2pid)
    s = sub.add_parser('pid2zpk', help='Kp Ki Kd Tf -> zpk controller')
    for g in ('kp', 'ki', 'kd', 'tf'):
        s.add_argument(f'--{g}', type=float, required=True)
    s.add_argument('--ts', type=float, default=0.01)
    s.set_defaults(run=cmd_pid2zpk)
    s = sub.add_parser('zn', help='Ziegler-Nichols from Kcr, Pcr')
    s.add_argument('--kcr', type=float, required=True)
    s.add_argument('--pcr', type=float, required=True)
    s.add_argument('--kind', choices=('P', 'PI', 'PID'), default='PID')
    s.add_argument('--ts', type=float, default=0.01)
    s.set_defaults(run=cmd_zn)
    s = sub.add_parser('lqr', help='LQR gain from a model file')
    s.add_argument('--model', default='londrina2022:viscous')
    s.add_argument('--inertia', type=float, help='override plant.pole_inertia, kg m^2')
    s.add_argument('--q', type=float, nargs=4, default=[1.0, 1.0, 1.0, 1.0])
    s.add_argument('--r', type=float, default=1.0)
    s.add_argument('--q-int', type=float, default=0.0)
    s.add_argument('--continuous', action='store_true')
    s.set_defaults(run=cmd_lqr)
    s = sub.add_parser('report', help='all reproductions, with PNG plots in --out')
    s.add_argument('--out', required=True)
    s.set_defaults(run=cmd_report)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        args.run(args)
    except (ValueError, KeyError) as exc:
        print(f'pend-tune: error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
