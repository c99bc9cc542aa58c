"""``pend-demo``: the project's main job on the built-in simulator, headless.

Runs the plant model, prints what it shows and writes PNG plots into ``--out``.
"""
import argparse
import math
import os
import sys

import numpy as np


def _plot(path, t, series, title):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(series), 1, sharex=True, figsize=(9, 2.2 * len(series)))
    for ax, (label, ys) in zip(np.atleast_1d(axes), series):
        for name, y in ys:
            ax.plot(t[:len(y)], y, label=name)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel('t [s]')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def open_loop_section(out):
    from .linearize import discrete_model
    from .model import load_model
    from .simulate import forced_response
    model = load_model('utfpr2022')
    Ad, _, Ts = discrete_model(model)
    print(f'[plant] {model.name}: discrete poles at Ts = {Ts} s: '
          f'{", ".join(f"{p.real:.3f}" for p in np.linalg.eigvals(Ad))}')
    general = load_model('londrina2022:general')
    r = forced_response(general, np.zeros(3000), [0, 0, math.radians(5), 0])
    r0 = forced_response(load_model('londrina2022:frictionless'), np.zeros(3000), [0, 0, math.radians(5), 0])
    print(f'[plant] seed 003 pole released at 5 deg: after 30 s at {math.degrees(r.states[-1, 2]):.1f} deg '
          f'with friction, still swinging to {math.degrees(np.ptp(r0.states[-300:, 2])):.0f} deg without')
    path = _plot(os.path.join(out, 'open_loop.png'), r.t,
                 [('theta [deg]', [('general friction', np.degrees(r.states[:, 2])),
                                   ('frictionless', np.degrees(r0.states[:, 2]))]),
                  ('x [m]', [('general friction', r.states[:, 0]), ('frictionless', r0.states[:, 0])])],
                 'seed 003 plant released near the upright')
    print(f'[plant] plot: {path}')


SECTIONS = [open_loop_section]


def main(argv=None):
    ap = argparse.ArgumentParser(prog='pend-demo', description=__doc__)
    ap.add_argument('--out', default='demo_out', help='folder for plots and reports')
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    for section in SECTIONS:
        section(args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
