"""A rail that is not level: the campaign's lab on a tilted stand, and the whole loop on it.

A rig stands on a lab table, and tables are seldom level: a rail rising by 1 mm every 6 cm is a
1 deg tilt. Along a rail tilted by
``tilt`` (rad, rising toward +x; :func:`labsim.lab.plant_values`) gravity pulls cart and pole
with (M + m) g sin(tilt) toward -x, and the pole, whose angle the encoder reads from the rail's
normal, balances where it hangs vertical: at theta = tilt. That is the catalog's ``rail_tilt``
(added when this probe found it missing, below), and to first order two older laws at once, in a
fixed ratio:

* ``pole_angle_offset`` of ``tilt`` (the true upright reads tilt), and
* ``cart_bias_force`` of f_b = -(M + m) g sin(tilt) (toward the lower end),

up to terms of order tilt x theta (the cart's coupling sees cos(theta) of the angle from the rail's
normal, the two laws cos of the angle from vertical). Each of the two alone the loop names and
sizes (docs/diagnosis.md); here the tilt is made by the engines' own gravity (hybrid: the tilted
gravity in its equations; PyBullet and MuJoCo: their world's gravity vector turned), with the
campaign's random draws of everything else.

Each realisation is run through ``pend_id.diagnosis.api.ladder`` twice, as ``pend-id ladder DATA
--model utfpr2022`` runs it: with the catalog as it was before it had ``rail_tilt`` (every other
effect a candidate: ``without_law``) and with the whole catalog (``whole_catalog``).

* Without the law, ``passed``: the ladder added ``pole_angle_offset`` and ``cart_bias_force`` and
  nothing else, each sized within 25 % of the equivalent above (nominal masses: the engines are
  built from them). **Criterion, written before the first run:** passed in >= 90 % of the
  realisations. **Missed**: 5 of 10 (the first run 5 of the 9 it evaluated, one lost to a code
  change under its running workers; re-run with the catalog minus ``rail_tilt``, the nine came out
  the same and the tenth added nothing). Where the ladder failed it added nothing or a belt play:
  each law alone can make the prediction worse or hardly better (the tilt's pull on the cart and
  its lean of the pole cancel in the pole's equation), so the pair is not reached one law at a
  time. Hence the catalog's ``rail_tilt`` (:class:`pend_plant.effects.stand.RailTilt`). Where
  the pair was added, the fit's reading (:mod:`pend_id.diagnosis.readings`) named it a tilt, 5 of 5.
* With the whole catalog, ``passed``: the ladder added ``rail_tilt`` and nothing else, sized
  within 25 % of the true tilt. **Criterion, written before its first run:** passed in >= 90 %.
  **Met**: 10 of 10, size errors 0.0-0.6 % (median 0.17 %), ``bench/results/tilt_probe.json``.

The tilt is drawn log-uniform in 0.3-3 deg, either way.
"""
import math
from pathlib import Path

import numpy as np

from . import lab, realise

TILT_DEG = (0.3, 3.0)
"""Range of |tilt|, deg (log-uniform, either sign): the campaign's ``rail_tilt`` range
(:data:`labsim.realise.RANGES`), drawn here on a stream of its own (the probe's draws came first)."""
LAWS = ('cart_bias_force', 'pole_angle_offset')
SIZE_TOL = 0.25


def equivalents(tilt):
    """The catalog laws a tilt of ``tilt`` rad is to the model: {law.param: value} (SI)."""
    return {'cart_bias_force.f_b': -(lab.M + lab.m) * lab.g * math.sin(tilt),
            'pole_angle_offset.offset': float(tilt)}


def draw(seed, generator=None):
    """The campaign's own draw of 'none' (:func:`labsim.realise.draw`) on a tilted stand."""
    d = realise.draw('none', seed, generator)
    rng = np.random.default_rng([seed, 4711])
    mag = math.exp(rng.uniform(math.log(TILT_DEG[0]), math.log(TILT_DEG[1])))
    tilt = math.radians(mag) * float(rng.choice([-1.0, 1.0]))
    d.update(case='rail_tilt', plant={'tilt': tilt}, tilt=tilt)
    return d


def realise_tilted(seed, folder, generator=None):
    """Generate (once) the realisation of ``seed`` into ``folder``; returns the truth dict. A lab
    that fails is re-drawn with the campaign's re-draw, the tilt kept."""
    return realise.realise('none', seed, folder, generator, base=draw(seed, generator),
                           keep=('case', 'plant', 'tilt'))


def _score_pair(lad, tilt):
    added = list(lad['added'])
    eq = equivalents(tilt)
    final = lad['_model']
    size_err = {}
    for key, true in eq.items():
        law = key.split('.', 1)[0]
        est = final.get(key) if law in added else None
        size_err[law] = None if est is None else abs(est - true) / abs(true)
    exact = sorted(added) == sorted(LAWS)
    return {'added': added, 'exact': exact, 'size_err': size_err,
            'estimates': {k: final.get(k) if k.split('.', 1)[0] in added else None for k in eq},
            'passed': bool(exact and all(e is not None and e <= SIZE_TOL for e in size_err.values()))}


def _score_law(lad, tilt):
    added = list(lad['added'])
    est = lad['_model'].get('rail_tilt.alpha') if 'rail_tilt' in added else None
    err = None if est is None else abs(est - tilt) / abs(tilt)
    exact = added == ['rail_tilt']
    return {'added': added, 'exact': exact, 'size_err': err, 'estimate': est,
            'passed': bool(exact and err is not None and err <= SIZE_TOL)}


def evaluate(folder, truth, progress=None):
    """The ladder on a tilted realisation, without the law and with the whole catalog; its record."""
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from pend_id.diagnosis import api
    from pend_plant.effects import CATALOG
    from . import campaign

    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    rec = {'effect': 'rail_tilt', 'generator': truth['generator'], 'seed': truth['seed'],
           'folder': str(folder), 'tilt_deg': math.degrees(truth['tilt']), 'tilt': truth['tilt'],
           'equivalents': equivalents(truth['tilt']), 'true_gain': truth['gain'], 'redraws': truth['redraws'],
           'data_sha256': campaign.data_digest(folder)}
    for key, include, score in (('without_law', [e for e in CATALOG if e != 'rail_tilt'], _score_pair),
                                ('whole_catalog', None, _score_law)):
        lad = api.ladder(runs, campaign.MODEL, include=include, progress=progress)
        r = score(lad, truth['tilt'])
        gain = lad['final_params'].get('actuator.gain')
        r.update(readings=lad.get('readings'), gain_est=gain,
                 gain_err=None if gain is None else abs(gain - truth['gain']) / truth['gain'],
                 fit_pct={'start': lad['steps'][0]['fit_pct'], 'end': lad['steps'][-1]['fit_pct']},
                 final_params=lad['final_params'], ladder_s=lad['elapsed_s'])
        rec[key] = r
    rec['passed'] = rec['whole_catalog']['passed']
    return rec


def plan(n, seed, generators=realise.GENERATORS):
    """[(realisation seed, generator)]: generators alternating, the first by the seed."""
    return [(seed * 100003 + 50000 + i, generators[(seed + i) % len(generators)]) for i in range(n)]


def task(args):
    """One realisation for :func:`labsim.campaign.run_pool`: generate (cached), evaluate; an
    exception is a result."""
    import time
    rseed, gen, cache = args
    folder = Path(cache) / 'tilt' / f'rail_tilt_{gen}_{rseed}'
    t0 = time.perf_counter()
    try:
        truth = realise_tilted(rseed, folder, gen)
        gen_s = time.perf_counter() - t0
        rec = evaluate(folder, truth)
        rec['generate_s'] = gen_s
    except Exception as e:
        rec = {'effect': 'rail_tilt', 'generator': gen, 'seed': rseed, 'folder': str(folder),
               'error': f'{type(e).__name__}: {e}'}
    return rec


def summarise(records):
    """Per ladder (without the law, whole catalog): n, passed, exact, what was added instead, the
    sizes within 25 % and their median error; and per generator the passes of the whole catalog."""
    rs = [r for r in records if 'error' not in r]
    out = {'n': len(rs), 'errors': len(records) - len(rs)}
    for key in ('without_law', 'whole_catalog'):
        sub = [r[key] for r in rs]
        s = {'passed': sum(r['passed'] for r in sub), 'exact': sum(r['exact'] for r in sub),
             'added_instead': sorted({'+'.join(r['added']) or 'nothing' for r in sub if not r['exact']})}
        if key == 'without_law':
            for law in LAWS:
                errs = [r['size_err'][law] for r in sub if r['size_err'].get(law) is not None]
                s[f'{law}_within_25'] = sum(e <= SIZE_TOL for e in errs)
        else:
            errs = [r['size_err'] for r in sub if r['size_err'] is not None]
            s['within_25'] = sum(e <= SIZE_TOL for e in errs)
            s['size_err_median'] = float(np.median(errs)) if errs else None
            s['size_err_max'] = float(np.max(errs)) if errs else None
        out[key] = s
    out['by_generator'] = {g: f'{sum(r["passed"] for r in rs if r["generator"] == g)} of '
                              f'{sum(r["generator"] == g for r in rs)}'
                           for g in sorted({r['generator'] for r in rs})}
    return out
