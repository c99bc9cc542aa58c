"""What MuJoCo's dry friction dissipates, against its ``frictionloss`` and the diagnosed size.

MuJoCo solves a joint's ``frictionloss`` as a soft constraint toward a reference acceleration
(-v / (dmax timeconst / 2) with its default ``solreffriction``), bounded by the frictionloss: the
force is whatever brings the joint's acceleration to that reference within the bound. A body the
drive brakes harder than the reference is pushed *with* its motion by up to the full level. So the
friction a MuJoCo recording shows is not Coulomb friction of the size MuJoCo was given.

For every dry-friction realisation of a MuJoCo campaign results file this re-runs its three
recordings in MuJoCo (the same draw, seeds and re-draw; checked against the stored commands),
logs the friction force the engine applied at every step, and prints the fraction ``s`` of the
power that Coulomb/Stribeck friction of the given size would dissipate at the same speeds,
sum(-f v) / sum(level(v) |v|), the fraction of the steps in which the joint moves (over 1e-3 m/s
or rad/s) that its friction pushed with the motion, and the diagnosed size over the truth.

    python bench/mujoco_friction.py bench/results/diagnosis_campaign_mujoco.json

Writes the lines also into ``--out`` (JSON). Run time as a ratio to one re-run without logging.
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import lab, mujoco_engine, realise  # noqa: E402
from pend_id.data import load_runs  # noqa: E402

DRY = {'cart_coulomb': 0, 'cart_stribeck': 0, 'pole_coulomb': 1, 'pole_stribeck': 1}
"""The dry-friction effects and the MuJoCo dof they act on (0 the slide, 1 the hinge)."""


class Logged(mujoco_engine.MujocoEngine):
    """The MuJoCo engine, logging (speed at the step's start, friction force or torque) per dof."""
    log = []

    def _step(self, F):
        v = self.data.qvel.copy()
        super()._step(F)
        Logged.log.append((v[0], self.data.qfrc_constraint[0], v[1], self.data.qfrc_constraint[1]))


def draw_of(truth):
    """The draw a truth.json was made from (its one effect's parameters by their own names)."""
    d = dict(truth)
    d['params'] = {k.split('.', 1)[1]: v for k, v in truth['params'].items()}
    return d


def dissipated_fraction(rec, folder):
    truth = json.loads((folder / 'truth.json').read_text())
    d = draw_of(truth)
    Logged.log = []
    stored = load_runs(folder)
    for i in range(realise.N_RUNS):
        res = realise.experiment(d, i, truth['redraws'], engine=Logged)
        if not np.allclose(res['u'], stored[i].u, atol=1e-5):
            raise SystemExit(f'{folder}: run {i + 1} does not reproduce its stored commands')
    a = np.array(Logged.log)
    dof = DRY[rec['effect']]
    v, f = a[:, 2 * dof], a[:, 2 * dof + 1]
    mech = lab.Mechanics({rec['effect']: d['params']})
    level = np.array([(mech.cart_kinetic if dof == 0 else mech.pole_kinetic)(x) for x in v])
    s = float(np.sum(-f * v) / np.sum(level * np.abs(v)))
    moving = np.abs(v) > 1e-3
    with_motion = float(np.mean(f[moving] * v[moving] > 0))
    return s, with_motion


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('results', help='a MuJoCo campaign results JSON (bench/diagnosis_campaign.py --generators mujoco)')
    ap.add_argument('--out', default='mujoco_friction.json', help='the lines as JSON')
    a = ap.parse_args(argv)
    res = json.loads(open(a.results).read())
    recs = [r for r in res['records'] if r['effect'] in DRY and r['generator'] == 'mujoco' and 'error' not in r]
    if not recs:
        raise SystemExit(f'{a.results}: no MuJoCo dry-friction record')
    t0 = time.perf_counter()
    realise.experiment(draw_of(json.loads((Path(recs[0]['folder']) / 'truth.json').read_text())), 0)
    base_s = time.perf_counter() - t0
    out = []
    t0 = time.perf_counter()
    print(f'{"effect":14s} {"seed":>7s} {"named":>6s} {"dissipated s":>12s} {"est/true":>9s} {"with motion":>11s}')
    for r in recs:
        s, wm = dissipated_fraction(r, Path(r['folder']))
        name = next(iter(realise.RANGES[r['effect']]))
        key = f'{r["effect"]}.{name}'
        est = (r.get('est_params') or {}).get(key)
        ratio = None if est is None else est / r['true_params'][key]
        out.append({'effect': r['effect'], 'seed': r['seed'], 'top1': r['top1'], 'dissipated_fraction': s,
                    'est_over_true': ratio, 'with_motion_fraction': wm})
        print(f'{r["effect"]:14s} {r["seed"]:7d} {str(r["top1"]):>6s} {s:12.3f} '
              f'{"-" if ratio is None else f"{ratio:.3f}":>9s} {wm:11.3f}', flush=True)
    el = time.perf_counter() - t0
    ok = [o for o in out if o['est_over_true'] is not None]
    if ok:
        print(f'diagnosed size over truth: median {np.median([o["est_over_true"] for o in ok]):.3f}; dissipated '
              f'fraction: median {np.median([o["dissipated_fraction"] for o in out]):.3f}; pushed with the motion in '
              f'{100 * np.median([o["with_motion_fraction"] for o in out]):.0f} % of the moving steps (median)')
    print(f'{len(out)} realisations in {el:.1f} s, {el / base_s:.1f} x one recording without logging')
    with open(a.out, 'w') as fh:
        json.dump({'results': a.results, 'lines': out}, fh, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
