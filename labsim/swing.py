"""Free swings of the hanging pole: the experiment the diagnosis names for the pivot's losses.

In 20 s of balancing the pole barely turns, and a small pivot viscous friction or air drag removes
less of the held-out error than the 20 % an effect must clear (docs/diagnosis.md: the campaign's
two misses). The experiment the catalog names to see them large is a free swing: the H-bridge off
(0 % PWM), the pole released from a deflection of its hanging rest, left to swing for 20 s; the
cart rolls in reaction. Viscous friction takes a fixed fraction of each swing, quadratic drag a
larger fraction of large swings, dry friction the same angle from every swing.

This module runs that experiment in the campaign's engines (:class:`labsim.hybrid.HybridEngine`,
:class:`labsim.bullet.BulletEngine`: nothing of ``pend_plant``) with the campaign's draws of the
pivot effects' sizes (:data:`labsim.realise.RANGES`), its encoders and position noise, three runs
per realisation from random deflections (0.15-1.2 rad, either side), and writes the thesis CSV
format, so that ``pend-id diagnose DATA --model utfpr2022`` reads it as a user's recording (the
loader keeps a run that starts hanging whole). Criterion: docs/diagnosis.md, "Free swings".
"""
import json
import math
from pathlib import Path

import numpy as np

from . import lab, realise

CASES = ('none', 'pole_viscous', 'pole_air_drag', 'pole_coulomb', 'pole_stribeck')
AMPLITUDE = (0.15, 1.2)
"""Deflection from the hanging rest at release, rad (uniform, either side)."""


def draw(effect, seed, generator):
    """Realisation (effect, seed): the pivot effect's size over the campaign's range, the three
    deflections, noise and encoder phases."""
    rng = np.random.default_rng([seed, 4242, CASES.index(effect)])
    params = {} if effect == 'none' else {
        name: realise._draw(rng, law, lo, hi, 0.0) for name, (law, lo, hi) in realise.RANGES[effect].items()}
    return {'generator': generator, 'effect': effect, 'params': params, 'seed': int(seed),
            'gain': lab.MODEL_GAIN,      # no drive: the gain is not seen, the model's is kept
            'deflections': [float(rng.choice([-1.0, 1.0]) * rng.uniform(*AMPLITUDE)) for _ in range(realise.N_RUNS)],
            'noise': [float(rng.uniform(0, 3e-5)), float(rng.uniform(0, 1e-3))],
            'phases': [[float(rng.random()), float(rng.random())] for _ in range(realise.N_RUNS)],
            'noise_seed': int(rng.integers(1 << 30))}


def swing_run(d, i):
    """Run ``i`` of draw ``d``: 20 s of free swing with the motor off; the lab's arrays."""
    engine = realise.engine_class(d['generator'])
    hidden = {d['effect']: dict(d['params'])} if d['effect'] != 'none' else {}
    rng = np.random.default_rng([d['noise_seed'], i])
    x0 = 0.5 * lab.RAIL
    state = np.array([x0, 0.0, math.pi + d['deflections'][i], 0.0])
    eng = engine(lab.Mechanics(hidden), state.copy(), 0.0)
    ce = lab.Encoder(1.0 / lab.CART_COUNTS_PER_M, d['phases'][i][0])
    pe = lab.Encoder(2 * math.pi / lab.POLE_COUNTS_PER_REV, d['phases'][i][1])
    n = int(round(realise.DURATION / lab.TS))
    xs, ths = np.zeros(n), np.zeros(n)
    for k in range(n):
        if not (lab.RAIL_MIN <= state[0] <= lab.RAIL_MAX):
            raise lab.LabFailure(f'cart at {state[0]:.3f} m left the rail limits at t = {k * lab.TS:.2f} s')
        xs[k] = ce.read(state[0] + d['noise'][0] * rng.standard_normal())
        ths[k] = pe.read(state[2] + d['noise'][1] * rng.standard_normal())
        state = eng.advance([(lab.TS, 0.0)])
    return {'t': np.arange(n) * lab.TS, 'u': np.zeros(n), 'x': xs, 'theta': ths, 'setpoint': np.full(n, x0)}


def realise_swing(effect, seed, folder, generator):
    """Generate realisation (effect, seed) into ``folder`` (cached by ``truth.json``); the truth."""
    folder = Path(folder)
    tj = folder / 'truth.json'
    if tj.exists():
        return json.loads(tj.read_text())
    d = draw(effect, seed, generator)
    runs = [swing_run(d, i) for i in range(realise.N_RUNS)]
    return realise.save(folder, runs, dict(d, params={f'{effect}.{k}': v for k, v in d['params'].items()},
                                           redraws=0, experiment='free swing, motor off',
                                           n_runs=realise.N_RUNS, duration_s=realise.DURATION))


def task(args):
    """One realisation for :func:`labsim.campaign.run_pool` (generate, then the campaign's own
    :func:`labsim.campaign.evaluate`)."""
    import time
    from . import campaign
    effect, rseed, gen, cache = args
    folder = Path(cache) / 'swing' / f'{effect}_{gen}_{rseed}'
    t0 = time.perf_counter()
    try:
        truth = realise_swing(effect, rseed, folder, gen)
        gen_s = time.perf_counter() - t0
        rec = campaign.evaluate(folder, truth)
        rec['generate_s'] = gen_s
    except Exception as e:
        rec = {'effect': effect, 'generator': gen, 'seed': rseed, 'folder': str(folder),
               'error': f'{type(e).__name__}: {e}'}
    return rec
