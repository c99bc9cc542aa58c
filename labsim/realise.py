"""One realisation of the campaign: draw everything at random, run the lab 3 x 20 s, write the files.

A realisation is fixed by (effect, seed): the hidden effect's size (:data:`RANGES`), the actuator
gain (0.08-0.3 N/%, never told to the diagnosis: the model file says 0.262), the lab's own belief of
that gain for its LQR design (within -20/+25 % of the truth), the LQR weights, the excitation
(random-level multi-sine or PRMLS) and its rms amplitude, the cart set-point steps, the velocity
filter, the position noise and the encoder phases. A draw whose experiment fails (the controller
loses the pole or the cart reaches a rail end) is re-drawn with the next sub-seed, and the number
of re-draws is kept in ``truth.json``.

Output folder: ``run1.csv``, ``run2.csv``, ``run3.csv`` in the thesis format
(``t_ms,pwm_pct,x_pct,theta_pct,x_setpoint_pct``, percent via :mod:`pend_plant.units`) and
``truth.json`` (generator, effect, parameters in the catalog's names and SI units, gain, seeds,
weights, amplitude, re-draws).
"""
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from pend_plant.effects import make_effect
from pend_plant.units import angle_rad_to_pct, cart_m_to_pct

from . import lab

GENERATORS = ('hybrid', 'bullet')
"""The engines a campaign alternates by default (its draws were made with these two)."""
ENGINES = GENERATORS + ('mujoco', 'mujoco_hard')
"""Every engine a realisation can be made in: also MuJoCo (``--generators mujoco``), with its
default soft friction constraints or with hard ones (``mujoco_hard``; :mod:`labsim.mujoco_engine`)."""
N_RUNS = 3
DURATION = 20.0
MAX_REDRAWS = 25

EFFECTS = ('cart_viscous', 'cart_coulomb', 'cart_stribeck', 'pole_viscous', 'pole_coulomb',
           'pole_stribeck', 'pole_air_drag', 'cart_bias_force', 'motor_back_emf', 'pwm_deadband',
           'actuator_lag', 'input_delay', 'belt_backlash', 'encoder_quantization', 'pole_angle_offset',
           'actuator_asymmetry', 'cart_spring', 'rail_tilt')
"""The 18 effects of the catalog (``pend-plant effects``), each implemented here on its own (those
added later last: every other effect keeps its stream of random draws)."""

EXC_RMS = (4.0, 12.0)
"""rms of the excitation added to the command, % PWM (uniform)."""

RANGES = {
    # effect: {param: (law, low, high)}; 'Fdrive' ranges are fractions of gain * rms(excitation)
    'cart_viscous': {'b_v': ('log', 0.1, 4.0)},
    'motor_back_emf': {'k_e': ('log', 0.1, 4.0)},
    'cart_coulomb': {'b_c': ('Fdrive', 0.05, 1.0)},
    'cart_stribeck': {'b_s': ('Fdrive', 0.05, 1.0), 'eta_s': ('log', 0.01, 0.1)},
    'pole_viscous': {'b_v': ('log', 1e-4, 4e-3)},
    'pole_coulomb': {'b_c': ('log', 1.5e-3, 15e-3)},
    'pole_stribeck': {'b_s': ('log', 1.5e-3, 15e-3), 'eta_s': ('log', 0.02, 0.3)},
    'pole_air_drag': {'c_d': ('log', 1e-4, 3e-3)},
    'cart_bias_force': {'f_b': ('signed_log', 0.03, 0.6)},
    'pwm_deadband': {'width': ('log', 0.5, 8.0)},
    'actuator_lag': {'tau': ('log', 3e-3, 60e-3)},
    'input_delay': {'delay': ('uniform', 2e-3, 40e-3)},
    'belt_backlash': {'gap': ('log', 2e-4, 4e-3)},
    'encoder_quantization': {'cart_counts_per_m': ('log', 1000.0, 6000.0),
                             'pole_counts_per_rev': ('log', 400.0, 2000.0)},
    'pole_angle_offset': {'offset': ('signed_log', 1.7e-3, 0.05)},
    'actuator_asymmetry': {'asym': ('signed_log', 0.03, 0.4)},
    'cart_spring': {'k': ('log', 0.5, 10.0), 'x0': ('uniform', 0.3 * lab.RAIL, 0.7 * lab.RAIL)},
    'rail_tilt': {'alpha': ('signed_log', math.radians(0.3), math.radians(3.0))},
}
"""Physical size ranges of the hidden effects (SI, the catalog's parameter names). Why these:

* rail viscous / back-EMF 0.1-4 N s/m: a braking time constant (M+m)/b from 7 s down to 0.18 s;
* rail dry friction (Coulomb level, Stribeck excess) 0.05-1.0 of the rms excitation drive
  gain * rms(excitation): from well below the drive (the misses of issue 8) up to the drive;
  Stribeck speed 0.01-0.1 m/s (the balancing cart moves at a few cm/s to 0.2 m/s);
* pivot viscous 1e-4-4e-3 N m s/rad (a free-swing decay time 2 (I + m l^2)/b of 48 s down to 1.2 s);
* pivot dry friction 1.5-15 mN m (2-20 % of the gravity torque m g l = 76 mN m; issue 8's misses
  lie below 4.5 mN m); Stribeck speed 0.02-0.3 rad/s;
* pole air drag 1e-4-3e-3 N m s^2/rad^2 (at 1 rad/s like the viscous range);
* bias 0.03-0.6 N either way (a rail tilt of 0.25-5 deg for the cart's 0.71 kg);
* dead band 0.5-8 % PWM, actuator lag 3-60 ms, input delay 2-40 ms (any value, not on the 10 ms grid),
  belt play 0.2-4 mm, coarser encoders 1000-6000 counts/m and 400-2000 counts/rev (the nominal
  11547 counts/m and 2400 counts/rev quantisation is always on);
* the pole encoder's zero 0.1-3 deg either way off the true upright (``<SET0>`` with the pole held
  by eye, or a bent pole; one encoder count is 0.15 deg);
* a drive 3-40 % stronger one way than the other (``asym`` either sign: gains (1 + asym) and
  (1 - asym) times the nominal; the two halves of an H-bridge, brush timing and belt tension
  differ by a few to tens of percent on hobby-grade drives);
* cables pulling the cart toward a point 30-70 % along the rail with 0.5-10 N/m (the free cart
  would swing at 0.8-3.7 rad/s; the balancing loop's own position feedback is some 10-30 N/m);
* the rail 0.3-3 deg off level either way (a table off by 0.5-5 mm over the rig's 10 cm feet; the
  engines turn their gravity: :mod:`labsim.tilt`).
"""


BEYOND = None
"""When set (the campaign's ``--beyond F``, before its workers fork, as ``lab.TS`` for ``--ts``):
every hidden effect's size is drawn from past the upper end of its range in :data:`RANGES` up to
F times it (see :func:`ranges`). For sizes nobody here chose: a lab's effect may be larger than
the ranges above (the real plant's own rail viscous friction, about 5 N s/m, is)."""


def ranges(beyond=None):
    """The size ranges draws are made from: :data:`RANGES`, or with ``beyond`` (default
    :data:`BEYOND`) F each effect's size parameter (its first) drawn by the same law from the
    range's upper end to F times it, capped at the catalog's bound (an asymmetry's 0.6, an
    offset's 0.35 rad); an encoder from F times coarser than the range's coarsest up to that
    coarsest. The other parameters (a Stribeck speed, the cables' x0) keep their ranges."""
    f = BEYOND if beyond is None else beyond
    if not f:
        return RANGES
    out = {}
    for eff, ps in RANGES.items():
        q = dict(ps)
        if eff == 'encoder_quantization':
            q = {name: (law, lo / f, lo) for name, (law, lo, hi) in ps.items()}
        else:
            name = next(iter(ps))
            law, lo, hi = ps[name]
            cap = math.inf if law == 'Fdrive' else make_effect(eff).param(name).upper
            q[name] = (law, hi, min(f * hi, cap))
        out[eff] = q
    return out


def _draw(rng, law, lo, hi, fdrive):
    if law == 'log':
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    if law == 'uniform':
        return float(rng.uniform(lo, hi))
    if law == 'signed_log':
        return float(rng.choice([-1.0, 1.0]) * math.exp(rng.uniform(math.log(lo), math.log(hi))))
    if law == 'Fdrive':
        return float(fdrive * math.exp(rng.uniform(math.log(lo), math.log(hi))))
    raise ValueError(law)


def parts(effect):
    """The hidden effects of a case name: () for 'none', ('a',) or, for a combination 'a+b',
    ('a', 'b') (each a catalog effect, none twice)."""
    if effect in (None, 'none'):
        return ()
    out = tuple(effect.split('+'))
    bad = [e for e in out if e not in RANGES]
    if bad or len(set(out)) != len(out):
        raise ValueError(f'unknown or repeated effect(s) in {effect!r}; known: {", ".join(EFFECTS)}')
    return out


def draw(effect, seed, generator=None):
    """The random draw of realisation (effect, seed): a dict with everything the lab needs and
    the truth (``effect`` None or 'none' for no hidden effect; 'a+b' hides a and b together, each
    drawn over its own range). A single effect's draw does not depend on the combinations."""
    hidden = parts(effect)
    if len(hidden) <= 1:
        key = 0 if not hidden else 1 + EFFECTS.index(hidden[0])
    else:       # a stream of its own per combination (single effects keep theirs)
        key = 1000 + sum((1 + EFFECTS.index(e)) * 16 ** i for i, e in enumerate(hidden))
    rng = np.random.default_rng([seed, key])
    gen = generator or GENERATORS[int(rng.integers(len(GENERATORS)))]
    gain = float(rng.uniform(0.08, 0.3))
    exc_rms = float(rng.uniform(*EXC_RMS))
    sizes = {}
    rg = ranges()
    for eff in hidden:
        sizes[eff] = {name: _draw(rng, law, lo, hi, gain * exc_rms) for name, (law, lo, hi) in rg[eff].items()}
    d = {
        'generator': gen, 'effect': '+'.join(hidden) or 'none',
        'params': sizes[hidden[0]] if len(hidden) == 1 else {f'{e}.{k}': v for e in hidden for k, v in sizes[e].items()},
        'gain': gain,
        'lab_gain_belief': float(gain * rng.uniform(0.8, 1.25)),
        'q': [float(math.exp(rng.uniform(math.log(a), math.log(b))))
              for a, b in ((50, 500), (0.5, 5), (30, 300), (0.3, 3))],
        'r_force': float(math.exp(rng.uniform(math.log(0.02), math.log(0.2)))),
        'excitation': str(rng.choice(['multisine', 'prmls'])), 'excitation_rms_pct': exc_rms,
        'lowpass': float(rng.choice([0.0, rng.uniform(0.1, 0.5)])),
        'noise': [float(rng.uniform(0, 3e-5)), float(rng.uniform(0, 1e-3))],
        'step_period_s': float(rng.uniform(3.0, 6.0)),
        'seed': int(seed),
    }
    if BEYOND:
        d['beyond'] = float(BEYOND)
    return d


def hidden_of(d):
    """``{effect: {param: value}}`` of a draw (its ``params`` are per parameter for one effect,
    ``effect.param`` for a combination)."""
    effs = parts(d['effect'])
    if len(effs) == 1:
        return {effs[0]: dict(d['params'])}
    out = {e: {} for e in effs}
    for k, v in d['params'].items():
        e, name = k.split('.', 1)
        out[e][name] = v
    return out


def _setpoints(rng, n, period):
    per = int(round(period / lab.TS))
    levels = rng.uniform(0.3 * lab.RAIL, 0.7 * lab.RAIL, n // per + 2)
    return np.repeat(levels, per)[:n]


def experiment(d, run_index, sub_seed=0, engine=None):
    """Run ``run_index`` of draw ``d`` (see :func:`draw`) in its generator; returns the lab's arrays.
    ``engine``: the engine class, default the generator's (a subclass that also logs, say)."""
    engine = engine or engine_class(d['generator'])
    plant = d.get('plant') or None      # mechanical values other than the nominal ones (labsim.offnominal)
    hidden = hidden_of(d)
    tilt = hidden.get('rail_tilt')
    if tilt:                            # the stand, not a force law: the engines turn their gravity
        plant = dict(plant or {}, tilt=tilt['alpha'])

    def fac(mech, state, tau):
        return engine(mech, state, tau, plant)
    rng = np.random.default_rng([d['seed'], run_index, sub_seed, 7])
    n = int(round(DURATION / lab.TS))
    gb = d['lab_gain_belief']
    K = lab.lqr_gain(d['q'], d['r_force'] * gb ** 2, gain=gb)
    exc = (lab.multisine if d['excitation'] == 'multisine' else lab.prmls)(n, d['excitation_rms_pct'], rng)
    sp = _setpoints(rng, n, d['step_period_s'])
    return lab.run_experiment(fac, hidden, gain=d['gain'], K=K, excitation=exc, setpoints=sp,
                              x0=float(sp[0]), duration=DURATION, lowpass=d['lowpass'],
                              noise=tuple(d['noise']), rng=rng,
                              encoder_phase=(float(rng.random()), float(rng.random())))


def engine_class(generator):
    """The engine class of a generator's name (:data:`ENGINES`)."""
    if generator == 'hybrid':
        from .hybrid import HybridEngine as engine
    elif generator == 'bullet':
        from .bullet import BulletEngine as engine
    elif generator == 'mujoco':
        from .mujoco_engine import MujocoEngine as engine
    elif generator == 'mujoco_hard':
        from .mujoco_engine import HardFrictionMujocoEngine as engine
    else:
        raise ValueError(f'unknown generator {generator!r}; known: {", ".join(ENGINES)}')
    return engine


def write_csv(path, res):
    """The thesis CSV format, percent converted by pend_plant.units (enough digits to keep every
    encoder count)."""
    x = cart_m_to_pct(res['x'])
    th = angle_rad_to_pct(res['theta'])
    sp = cart_m_to_pct(res['setpoint'])
    with open(path, 'w') as f:
        f.write('t_ms,pwm_pct,x_pct,theta_pct,x_setpoint_pct\n')
        for k in range(len(res['t'])):
            f.write(f'{int(round(res["t"][k] * 1000))},{res["u"][k]:.6f},{x[k]:.8f},{th[k]:.8f},{sp[k]:.6f}\n')


def realise(effect, seed, folder, generator=None, base=None, keep=()):
    """Generate realisation (effect, seed) into ``folder`` (created); returns the truth dict.
    A finished folder (``truth.json`` present) is not generated again. ``base``: a draw made
    elsewhere (default :func:`draw`'s), ``keep`` its keys a re-draw carries over
    (:mod:`labsim.offnominal`: the plant value off)."""
    folder = Path(folder)
    tj = folder / 'truth.json'
    if tj.exists():
        return json.loads(tj.read_text())
    base = draw(effect, seed, generator) if base is None else base
    failures = []
    for redraw in range(MAX_REDRAWS):
        d = base if redraw == 0 else dict(draw_again(base, redraw), **{k: base[k] for k in keep})
        try:
            runs = [experiment(d, i, redraw) for i in range(N_RUNS)]
        except lab.LabFailure as e:
            failures.append(str(e))
            continue
        truth = dict(d, params={f'{e}.{k}': v for e, ps in hidden_of(d).items() for k, v in ps.items()},
                     redraws=redraw, failures=failures, n_runs=N_RUNS, duration_s=DURATION,
                     units={'gain': 'N/%', 'excitation_rms_pct': '% PWM', 'q': 'x m, xdot m/s, theta rad, thetadot rad/s',
                            'r_force': 'per N^2', 'noise': 'm, rad'})
        return save(folder, runs, truth)
    raise lab.LabFailure(f'{effect} seed {seed}: {MAX_REDRAWS} draws all failed: {failures[-3:]}')


def save(folder, runs, truth):
    """Write the runs (``run1.csv``, ...) and ``truth.json`` (its presence marks a finished
    realisation) into ``folder``; returns ``truth``. Written into a folder of this process' own
    and renamed into place, so two processes that make the same realisation at once (the test
    suite's workers, two campaigns) never write into or read a half-written folder: the first
    rename wins, the other's copy (the same draws) is dropped."""
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f'.{folder.name}.{os.getpid()}.tmp'
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for i, r in enumerate(runs):
        write_csv(tmp / f'run{i + 1}.csv', r)
    (tmp / 'truth.json').write_text(json.dumps(truth, indent=1))
    if folder.exists() and not (folder / 'truth.json').exists():
        shutil.rmtree(folder, ignore_errors=True)      # left half-written by an interrupted run
    try:
        os.rename(tmp, folder)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / 'truth.json').exists():
            raise
    return truth


def draw_again(base, redraw):
    """A re-draw of a failed lab: a new draw with a sub-seed, keeping effect and generator."""
    d = draw(base['effect'], base['seed'] * 1000 + redraw, base['generator'])
    d['seed'] = base['seed']
    d['redraw_seed'] = base['seed'] * 1000 + redraw
    return d
