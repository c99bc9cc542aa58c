"""Off-nominal plants: the campaign's lab, with one mechanical value the model file does not know.

Every campaign recording (:mod:`labsim.realise`) is made with the nominal geometry of SPEC section
1, the values ``utfpr2022.yaml`` carries. A rig, or another team's simulator, is built from its own
numbers: a cart whose belt, pulleys and motor rotor add reflected inertia to the weighed mass; a
pole inertia taken about the pivot instead of the centre of mass (the model file's own note); a
centre of mass measured elsewhere. This module draws such a plant, one value off at a time, and
runs the campaign's lab on it (same engines, same LQR designed on the *nominal* values as a lab
would, same excitation, encoders and unknown gain), so that the diagnosis can be judged on two
questions the campaign does not ask:

* ``nominal`` cases (a value well off, nothing hidden): does ``diagnose`` point at the value (its
  ``nominal_candidates``, :mod:`pend_id.diagnosis.nominal`), or does it take the mismatch for a
  missing effect?
* ``effect`` cases (a value moderately off, one hidden effect): is the effect still named first
  and sized within 25 %, as on the nominal plant?

The pass criteria are in docs/diagnosis.md ("Off-nominal plants"), written before the first run.

Nothing here uses ``pend_plant``'s kernel or the estimator: the engines take the plant values
(``params`` of :class:`labsim.hybrid.HybridEngine`, :class:`labsim.bullet.BulletEngine`).
"""
import math
from pathlib import Path

import numpy as np

from . import lab, realise

PLANT_VALUES = {
    # diagnose's nominal candidate: (the engines' symbol, nominal value, directions drawn)
    'cart_mass': ('M', lab.M, (+1,)),          # reflected belt/pulley/rotor inertia only adds
    'pole_mass': ('m', lab.m, (-1, +1)),
    'pole_com_distance': ('l', lab.l, (-1, +1)),
    'pole_inertia': ('I', lab.I, (-1, +1)),
}
"""The mechanical values drawn off, by the name of diagnose's nominal candidate for them."""

FACTORS = {'nominal': (1.15, 1.5), 'effect': (1.05, 1.2)}
"""Size of the error, a factor drawn log-uniform in this range (or its inverse, downwards)."""

EFFECTS = ('cart_coulomb', 'cart_viscous', 'pole_coulomb', 'actuator_lag', 'input_delay')
"""The hidden effects of the ``effect`` cases: rail and pivot friction (dry and viscous) and the
drive's timing, the effects a mismatch of masses and inertia could be mistaken for."""


def cases(kind):
    """The case names of a kind: 'nominal' -> the plant values; 'effect' -> the hidden effects."""
    return tuple(PLANT_VALUES) if kind == 'nominal' else EFFECTS


def draw(kind, case, seed, generator=None):
    """Realisation (kind, case, seed): the campaign's own draw (:func:`labsim.realise.draw`) of
    the hidden effect ('none' for a nominal case) plus ``plant``, the one value off. With the
    campaign's seeds and generator an ``effect`` case is the campaign's realisation on another plant.

    For an ``effect`` case the value off is drawn too (one of :data:`PLANT_VALUES`)."""
    effect = 'none' if kind == 'nominal' else case
    d = realise.draw(effect, seed, generator)
    rng = np.random.default_rng([seed, 991, sorted(PLANT_VALUES).index(case) if kind == 'nominal'
                                 else 50 + EFFECTS.index(case)])
    name = case if kind == 'nominal' else sorted(PLANT_VALUES)[int(rng.integers(len(PLANT_VALUES)))]
    sym, nominal, dirs = PLANT_VALUES[name]
    lo, hi = FACTORS[kind]
    f = math.exp(rng.uniform(math.log(lo), math.log(hi))) ** int(rng.choice(dirs))
    d.update(kind=kind, case=case, plant={sym: nominal * f}, plant_value=name, plant_factor=f)
    return d


def realise_off(kind, case, seed, folder, generator=None):
    """Generate realisation (kind, case, seed) into ``folder``; returns the truth dict (cached:
    a folder with ``truth.json`` is not generated again). A lab that fails is re-drawn with the
    campaign's re-draw, the value off kept."""
    return realise.realise('none' if kind == 'nominal' else case, seed, folder, generator,
                           base=draw(kind, case, seed, generator),
                           keep=('kind', 'case', 'plant', 'plant_value', 'plant_factor'))


def score_nominal(res, truth):
    """The record of a ``nominal`` case from diagnose's result ``res``.

    ``named``: the first nominal candidate (best held-out gain) is the value off, or one of the
    look-alikes its candidate declares (with the gain free the data see only (M + m)/k, m l/k and
    I + m l^2 over k: m, l and I can stand in for each other); ``passed``: named, and either no
    effect is said to be needed or that candidate beats the best effect (the user is pointed at
    the value, not only at an effect)."""
    from pend_id.diagnosis import nominal
    off = truth['plant_value']
    noms = res.get('nominal_candidates', [])
    first = noms[0] if noms else None
    ok = {off, *nominal.BY_NAME[off].look_alikes}
    named = bool(first and first['candidate'] in ok and (first['heldout_gain'] or 0) > 0)
    mine = next((c for c in noms if c['candidate'] == off), None)
    true_value = PLANT_VALUES[off][1] * truth['plant_factor']
    return {'nominal_first': first['candidate'] if first else None,
            'nominal_first_gain': first['heldout_gain'] if first else None,
            'nominal_first_beats_best': bool(first and first.get('beats_best_effect')),
            'named': named, 'false_alarm': bool(res['needed']),
            'passed': bool(named and (not res['needed'] or first.get('beats_best_effect'))),
            'value_est': mine['value'] if mine else None, 'value_true': true_value,
            'value_err': abs(mine['value'] - true_value) / true_value if mine else None,
            'value_at_bound': mine['at_bound'] if mine else None}


def evaluate(folder, truth):
    """Diagnose (and, for an ``effect`` case named right, fit) a realisation; its record."""
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from pend_id.diagnosis import api
    from . import campaign

    if truth['kind'] == 'effect':
        rec = campaign.evaluate(folder, truth)
        rec['passed'] = bool(rec['top1'] and rec['size_err'] is not None and rec['size_err'] <= 0.25)
    else:
        runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
        res = api.diagnose(runs, campaign.MODEL)
        rec = {'effect': 'none', 'generator': truth['generator'], 'seed': truth['seed'], 'folder': str(folder),
               'needed': res['needed'], 'best': res['best'], 'redraws': truth['redraws'],
               'diagnose_s': res['elapsed_s'], 'data_sha256': campaign.data_digest(folder), 'true_gain': truth['gain'],
               'gain_est': res['baseline']['params'].get('actuator.gain'),
               'nominal_ranking': [(c['candidate'], c['heldout_gain']) for c in res['nominal_candidates']],
               'ranking': [c['effect'] for c in res['candidates']][:5]}
        rec.update(score_nominal(res, truth))
    rec.update(kind=truth['kind'], case=truth['case'], plant_value=truth['plant_value'],
               plant_factor=truth['plant_factor'])
    return rec


def plan(n, seed):
    """The realisations: [(kind, case, realisation seed, generator)], the campaign's seeds and
    generator alternation (:func:`labsim.campaign.plan`), nominal cases first."""
    from . import campaign
    out = []
    for kind in ('nominal', 'effect'):
        out += [(kind, c, s, g) for c, s, g in campaign.plan(cases(kind), n, seed)]
    return out


def task(args):
    """One realisation for :func:`labsim.campaign.run_pool`: generate (cached), evaluate; an
    exception is a result."""
    import time
    kind, case, rseed, gen, cache = args
    folder = Path(cache) / 'offnominal' / f'{kind}_{case}_{gen}_{rseed}'
    t0 = time.perf_counter()
    try:
        truth = realise_off(kind, case, rseed, folder, gen)
        gen_s = time.perf_counter() - t0
        rec = evaluate(folder, truth)
        rec['generate_s'] = gen_s
    except Exception as e:
        rec = {'effect': case, 'kind': kind, 'case': case, 'generator': gen, 'seed': rseed,
               'folder': str(folder), 'error': f'{type(e).__name__}: {e}'}
    return rec


def summarise(records):
    """Per kind and case: n, passed, and for nominal cases named / false alarms; for effect
    cases top-1 and sizes within 25 %."""
    out = {}
    for kind in ('nominal', 'effect'):
        for c in cases(kind):
            rs = [r for r in records if r.get('kind') == kind and r.get('case') == c and 'error' not in r]
            errs = sum(1 for r in records if r.get('kind') == kind and r.get('case') == c and 'error' in r)
            if not rs and not errs:
                continue
            s = {'n': len(rs), 'errors': errs, 'passed': sum(r['passed'] for r in rs)}
            if kind == 'nominal':
                s['named'] = sum(r['named'] for r in rs)
                s['false_alarms'] = sum(r['false_alarm'] for r in rs)
                s['effects_named'] = sorted({r['best'] for r in rs if r['needed']})
                s['first_instead'] = sorted({r['nominal_first'] or 'nothing' for r in rs if not r['named']})
            else:
                s['top1'] = sum(bool(r['top1']) for r in rs)
                s['named_instead'] = sorted({r['best'] or 'nothing' for r in rs if not r['top1']})
                s['plant_values'] = sorted({r['plant_value'] for r in rs})
            out[f'{kind}:{c}'] = s
    return out


def table(summary):
    lines = ['| case | n | passed | named / top-1 | false alarms | instead |', '|---|---|---|---|---|---|']
    for k, s in summary.items():
        kind = k.split(':', 1)[0]
        if kind == 'nominal':
            lines.append(f'| {k} | {s["n"]} | {s["passed"]} | {s["named"]} | {s["false_alarms"]} '
                         f'{", ".join(s["effects_named"])} | {", ".join(s["first_instead"])} |')
        else:
            lines.append(f'| {k} | {s["n"]} | {s["passed"]} | {s["top1"]} | - | {", ".join(s["named_instead"])} |')
    return '\n'.join(lines)
