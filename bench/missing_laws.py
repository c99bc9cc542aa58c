"""Probe: laws a rig may have that the catalog once lacked, diagnosed with and without them.

How ``actuator_asymmetry`` and ``cart_spring`` were found: labsim's lab (no ``pend_plant`` code)
ran the campaign's "none" draws with one law added that the catalog did not have, and ``diagnose``
named a look-alike for it (a bias force for a drive stronger one way; pivot air drag, or nothing,
for a cable's pull). Each probe is diagnosed twice on the same recordings: with the catalog minus
that law (what a user saw before it was added) and with the whole catalog. A probe passes when
the whole catalog names the law first, says it is needed, and sizes it within 25 %.

    python bench/missing_laws.py [--out bench/results/missing_laws.json]

Prints one line per probe and diagnosis, and the run time as a ratio to one ``compare`` of the
nominal model on the first probe's recordings, measured in the same process.
"""
import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign, lab, realise  # noqa: E402

PROBES = (
    # (law, its parameters, seed of the campaign's "none" draw, engine)
    ('actuator_asymmetry', {'asym': 0.3}, 7001, 'hybrid'),
    ('actuator_asymmetry', {'asym': -0.2}, 7002, 'bullet'),
    ('cart_spring', {'k': 2.0, 'x0': 0.5 * lab.RAIL}, 7003, 'hybrid'),
    ('cart_spring', {'k': 1.0, 'x0': 0.5 * lab.RAIL}, 7004, 'bullet'),
)


def probe_folder(cache, law, params, seed, gen):
    """Generate (once) the probe's recordings: the "none" draw of ``seed`` on ``gen`` with the law
    added; returns (folder, truth)."""
    tag = '_'.join(f'{k}{v:.4g}' for k, v in params.items())
    folder = os.path.join(cache, 'missing_laws', f'{law}_{tag}_{gen}_{seed}')
    base = dict(realise.draw('none', seed, gen), effect=law, params=dict(params))
    return folder, realise.realise(law, seed, folder, gen, base=base)


def summary(res, law, params):
    cands = res['candidates']
    mine = next((c for c in cands if c['effect'] == law), None)
    out = {'needed': res['needed'], 'best': res['best'],
           'first': [(c['effect'], c.get('cv_gain'), c['params']) for c in cands[:3]],
           'elapsed_s': res['elapsed_s']}
    if mine is not None:
        sp = campaign.size_param(law)
        est = mine['params'].get(sp)
        out['estimate'] = mine['params']
        out['size_err'] = None if est is None else campaign._rel(est, params[sp.split('.', 1)[1]])
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--out', default='missing_laws.json', help='result JSON')
    p.add_argument('--cache', default=os.environ.get('LABSIM_CACHE', str(campaign.DEFAULT_CACHE)))
    a = p.parse_args(argv)
    from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select
    from pend_id.diagnosis import api
    t0 = time.perf_counter()
    recs = []
    base_s = None
    for law, params, seed, gen in PROBES:
        folder, truth = probe_folder(a.cache, law, params, seed, gen)
        runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
        if base_s is None:
            t = time.perf_counter()
            api.compare(runs, campaign.MODEL)
            base_s = time.perf_counter() - t
        rec = {'law': law, 'params': params, 'seed': seed, 'generator': gen, 'gain': truth['gain'],
               'data_sha256': campaign.data_digest(folder)}
        for key, exclude in (('without_it', (law,)), ('whole_catalog', ())):
            r = summary(api.diagnose(runs, campaign.MODEL, exclude=exclude), law, params)
            rec[key] = r
            first = r['first'][0] if r['first'] else (None, None, {})
            print(f'{law} {params} {gen} {seed} [{key}]: needed={r["needed"]} first={first[0]} '
                  f'cv_gain={100 * (first[1] or 0):.1f} % {first[2]}', flush=True)
        w = rec['whole_catalog']
        rec['passed'] = bool(w['needed'] and w['best'] == law and w.get('size_err') is not None
                             and w['size_err'] <= 0.25)
        recs.append(rec)
    elapsed = time.perf_counter() - t0
    n_pass = sum(r['passed'] for r in recs)
    print(f'passed {n_pass} of {len(recs)}; {elapsed:.0f} s, {elapsed / base_s:.0f} x one compare '
          f'({base_s:.2f} s)')
    with open(a.out, 'w') as f:
        json.dump({'probes': recs, 'elapsed_s': elapsed, 'compare_s': base_s, 'commit': campaign._commit()},
                  f, indent=1, default=float)
    return 0 if n_pass == len(recs) else 1


if __name__ == '__main__':
    sys.exit(main())
