"""Two hidden effects at once: the whole loop (``pend-id ladder``) on data from other engines.

A real rig has more than one thing missing from its model, and the single-effect campaign
(:mod:`labsim.campaign`) does not show whether the loop finds them one after the other: the first
effect's candidates are ranked with the second still missing, and each added effect is refitted
with the next. Here every realisation hides a *pair* (:data:`PAIRS`, each effect drawn over its
own range of :data:`labsim.realise.RANGES`, everything else drawn as in the single-effect
campaign), and ``pend_id.diagnosis.api.ladder`` runs on it with ``utfpr2022`` exactly as
``pend-id ladder DATA --model utfpr2022`` does. Scored per realisation:

* ``found``: every hidden effect (or its one-law twin) is among the effects the ladder added;
* ``extra``: the effects it added that are not hidden (a wrong step);
* ``exact``: found, and nothing extra;
* ``size_err``: per hidden effect, |final estimate - truth| / truth of its size parameter
  (the ladder's final refit with everything added);
* ``oracle_gain``: per hidden effect, the share of the held-out error of the true plant *without*
  that effect (both effects at their true sizes, the true gain) that adding it removes: how
  visible it is beside the other; ``visible`` when over the diagnosis' 20 % margin.

Goal, written before the first run (the single-effect goal of issue 8 carried over): per pair,
``exact`` in >= 90 % of realisations, and in >= 90 % of those every hidden effect sized within
25 %.
"""
import argparse
import sys
import time

from . import campaign, realise

PAIRS = ('cart_coulomb+pwm_deadband', 'cart_viscous+cart_coulomb', 'cart_coulomb+pole_coulomb',
         'input_delay+cart_coulomb', 'actuator_lag+pole_coulomb', 'cart_bias_force+pole_stribeck')
"""The pairs, fixed before the first run: rail dry friction with a dead band (issue 8's case,
look-alikes both), with viscous rail friction (a real rail has both), with pivot dry friction
(two bodies), behind an input delay; pivot dry friction behind an actuator lag; a rail bias with
pivot Stribeck friction."""
SIZE_TOL = 0.25


def _class(effect):
    return frozenset({effect, *campaign.TWINS.get(effect, ())})


def visibility(runs, truth):
    """Per hidden effect, the share of the held-out H-step error of the true plant without it
    (every other hidden effect at its true size, the true gain) that adding it removes."""
    from pend_plant.effects import make_effect
    from pend_plant.model import load_model
    from pend_id.diagnosis.session import Session
    hidden = {}
    for k, v in truth['params'].items():       # truth.json: 'effect.param' keys
        e, name = k.split('.', 1)
        hidden.setdefault(e, {})[name] = v
    base = load_model(campaign.MODEL).with_params({'actuator.gain': truth['gain']})
    s = Session(runs)
    s.set_weights_from(base)
    every = base.with_effects(*(make_effect(e, **p) for e, p in hidden.items()))
    full = s.prediction(every)
    out = {}
    for e in hidden:
        without = s.prediction(base.with_effects(*(make_effect(o, **p) for o, p in hidden.items() if o != e)))
        out[e] = (None if full is None or without is None or without['sse'] <= 0
                  else float(1.0 - full['sse'] / without['sse']))
    return out


def evaluate(folder, truth, progress=None):
    """The ladder on the realisation in ``folder``; the record of scores."""
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from pend_id.diagnosis import api
    from pend_plant.effects import CATALOG

    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    t0 = time.perf_counter()
    lad = api.ladder(runs, campaign.MODEL, progress=progress)
    hidden = realise.parts(truth['effect'])
    added = list(lad['added'])
    classes = [_class(e) for e in hidden]
    found = {e: next((a for a in added if a in c), None) for e, c in zip(hidden, classes)}
    extra = [a for a in added if not any(a in c for c in classes)]
    fp = lad['final_params']
    final = lad['_model']         # every parameter of the added effects, free or held (the delay)
    size_err = {}
    for e, named in found.items():
        sp = campaign.size_param(e)
        # the one-law twin's coefficient is the hidden one's (cart_viscous.b_v <-> motor_back_emf.k_e)
        est = None if named is None else final.get(f'{named}.{CATALOG[named].params[0].name}')
        size_err[e] = None if est is None else campaign._rel(est, truth['params'][sp])
    gain = fp.get('actuator.gain')
    rec = {'effect': truth['effect'], 'generator': truth['generator'], 'seed': truth['seed'],
           'folder': str(folder), 'added': added, 'found': all(found.values()), 'extra': extra,
           'exact': all(found.values()) and not extra, 'size_err': size_err,
           'true_params': truth['params'], 'true_gain': truth['gain'], 'gain_est': gain,
           'gain_err': None if gain is None else campaign._rel(gain, truth['gain']),
           'fit_pct': {'start': lad['steps'][0]['fit_pct'], 'end': lad['steps'][-1]['fit_pct']},
           'final_params': fp, 'redraws': truth['redraws'], 'ladder_s': lad['elapsed_s'],
           'data_sha256': campaign.data_digest(folder)}
    rec['oracle_gain'] = visibility(runs, truth)
    rec['evaluate_s'] = time.perf_counter() - t0
    return rec


def _task(args):
    pair, rseed, gen, cache = args
    folder = campaign.folder_of(cache, pair, rseed, gen)
    t0 = time.perf_counter()
    try:
        truth = realise.realise(pair, rseed, folder, gen)
        gen_s = time.perf_counter() - t0
        rec = evaluate(folder, truth)
        rec['generate_s'] = gen_s
    except Exception as e:  # a failed case is a result, not a crash of the campaign
        rec = {'effect': pair, 'generator': gen, 'seed': rseed, 'folder': str(folder),
               'error': f'{type(e).__name__}: {e}'}
    return rec


def summarise(records):
    """Per pair: n, exact and found rates, per-effect size errors (median, share within 25 % of the
    exact realisations), the effects added wrongly, gain error median, re-draws."""
    out = {}
    for pair in dict.fromkeys(r['effect'] for r in records):
        rs = [r for r in records if r['effect'] == pair and 'error' not in r]
        s = {'n': len(rs), 'errors': sum(1 for r in records if r['effect'] == pair and 'error' in r),
             'redraws': sum(r['redraws'] for r in rs)}
        if rs:
            exact = [r for r in rs if r['exact']]
            s['exact_rate'] = len(exact) / len(rs)
            s['found_rate'] = sum(r['found'] for r in rs) / len(rs)
            s['sized_of_exact'] = (sum(all(v is not None and v <= SIZE_TOL for v in r['size_err'].values())
                                       for r in exact) / len(exact)) if exact else None
            s['size_err_median'] = {e: campaign._q([r['size_err'][e] for r in rs], 50)
                                    for e in realise.parts(pair)}
            s['missed'] = {e: sum(1 for r in rs if r['size_err'][e] is None) for e in realise.parts(pair)}
            s['invisible'] = {e: sum(1 for r in rs if (r['oracle_gain'].get(e) or 0.0) <= campaign.VISIBLE)
                              for e in realise.parts(pair)}
            s['extra'] = sorted({a for r in rs for a in r['extra']})
            s['gain_err_median'] = campaign._q([r['gain_err'] for r in rs], 50)
        out[pair] = s
    return out


def table(summary):
    """The summary as a Markdown table (docs/diagnosis.md)."""
    def f(v):
        return '-' if v is None else f'{round(100 * v)} %'
    lines = ['| hidden pair | n | both added, nothing else | both added | sized within 25 % (of exact) | '
             'size err median | missed (of which invisible beside the other) | added wrongly | gain err median |',
             '|---|---|---|---|---|---|---|---|---|']
    for pair, s in summary.items():
        if not s['n']:
            lines.append(f'| {pair} | 0 ({s["errors"]} errors) | - | - | - | - | - | - | - |')
            continue
        effs = realise.parts(pair)
        lines.append(f'| {pair} | {s["n"]} | {f(s["exact_rate"])} | {f(s["found_rate"])} | '
                     f'{f(s["sized_of_exact"])} | {" / ".join(f(s["size_err_median"][e]) for e in effs)} | '
                     f'{" / ".join(str(s["missed"][e]) for e in effs)} '
                     f'({" / ".join(str(s["invisible"][e]) for e in effs)}) | {", ".join(s["extra"]) or "-"} | '
                     f'{f(s["gain_err_median"])} |')
    return '\n'.join(lines)


def parser():
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--n', type=int, default=6, help='realisations per pair (default 6)')
    p.add_argument('--pairs', nargs='+', default=list(PAIRS), metavar='A+B',
                   help='pairs of catalog effects to hide together (default: PAIRS)')
    campaign.common_args(p, 'ladder_campaign.json')
    return p


def main(argv=None):
    p = parser()
    a = p.parse_args(argv)
    for pair in a.pairs:
        try:
            if len(realise.parts(pair)) < 2:
                p.error(f'{pair!r}: a pair is two effects joined by "+"')
        except ValueError as e:
            p.error(str(e))
    tasks = [(e, s, g, a.cache) for e, s, g in campaign.plan(a.pairs, a.n, a.seed)]
    from pend_id.diagnosis.session import DEFAULT_STATES
    config = {'n': a.n, 'pairs': a.pairs, 'seed': a.seed, 'jobs': a.jobs, 'model': campaign.MODEL,
              'cache': a.cache, 'cache_version': campaign.CACHE_VERSION, 'states': DEFAULT_STATES}
    print(f'ladder campaign: {len(tasks)} realisations ({a.n} x {len(a.pairs)} pairs), {a.jobs} jobs, '
          f'cache {a.cache}', flush=True)

    def line(rec):
        se = ', '.join(f'{e} {"-" if v is None else f"{100 * v:.0f}%"}' for e, v in rec['size_err'].items())
        return f'exact={rec["exact"]} added {rec["added"]}; size err {se}'
    res = campaign.run_pool(_task, tasks, a.jobs, a.out, config, summarise, line)
    print(table(res['summary']))
    print(f'campaign run time {res["elapsed_s"]:.0f} s ({res["elapsed_s"] / max(res["done"], 1):.0f} s per '
          f'realisation); results in {a.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
