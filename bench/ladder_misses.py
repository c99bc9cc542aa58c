"""Benchmark: the ladder campaign's misses, read off the data: is the search at fault, or do the
data prefer another model to the truth?

Data: the ladder campaign's realisations (labsim's PyBullet engine, no code shared with the
estimator), three closed-loop runs of 20 s each (``bench/results/ladder_campaign_states_smoothed.json``;
the first two are misses of the re-run with the refitted origins too, ``ladder_campaign.json``):
``input_delay+cart_coulomb`` seed 100004 (the ladder added an extra 2.2 ms actuator lag with the
delay read 27.5 ms for a true 31.3 ms) and seed 100008 (only the delay, not a 0.056 N friction);
``actuator_lag+pole_coulomb`` seed 100005 (pivot viscous friction instead of 1.6 mN m of pivot
Coulomb friction). For each, ``pend-id fit`` (``pend_id.diagnosis.api.fit``) of utfpr2022 with fixed input delays, the
named effects started at the given sizes and refitted with the actuator gain (a delay held where
given); printed: the fitted parameters, the held-out run's squared prediction error (the
diagnosis' 0.25 s windows) and the estimation BIC, each row against the true laws at their true
sizes (the first row of each case, the baseline of this run).

What it showed (docs/diagnosis.md, "Two hidden effects at once"): on seed 100004 the ladder's
model (27.5 ms, 2.2 ms lag) predicts the held-out run with 0.55 of the truth's error and a BIC
lower by about 4700; along the delay without a lag the held-out error is rugged (0.95-1.15 of
the truth's between 28.5 and 32 ms) and the estimation BIC is lowest below the true delay. The
data ask for the lag, not a search that stopped short: something in PyBullet's recording (the
largest rail friction of the campaign's six, 1.56 N, as a velocity motor with a force limit,
behind a 31 ms delay) that our laws at their true sizes do not reproduce; the three hybrid
(exact stick-slip) realisations of the pair were found exactly. On seed 100008 the delay alone at 29.5 ms explains the held-out run as well as the truth
(29.7 ms and 0.056 N): 0.2 ms of delay and the friction are one law to these limit-cycling runs.
Seed 100005 of the other pair: see docs/diagnosis.md.

    python bench/ladder_misses.py
"""
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import realise  # noqa: E402
from pend_id.data import load_runs  # noqa: E402
from pend_id.diagnosis import api  # noqa: E402

CASES = (('input_delay+cart_coulomb', 100004), ('input_delay+cart_coulomb', 100008),
         ('actuator_lag+pole_coulomb', 100005))


def rows(pair, case, truth):
    """(label, effects to add) per row; the first row: the true laws at their true sizes."""
    if pair == 'actuator_lag+pole_coulomb':
        tau, b = truth['actuator_lag.tau'], truth['pole_coulomb.b_c']
        return [('truth', (f'actuator_lag:tau={tau}', f'pole_coulomb:b_c={b}')),
                ('ladder: lag + pivot viscous', (f'actuator_lag:tau={tau}', 'pole_viscous:b_v=0.0006')),
                ('lag alone', (f'actuator_lag:tau={tau}',)),
                ('lag + pivot Coulomb, fitted', (f'actuator_lag:tau={tau}', 'pole_coulomb:b_c=0.001')),
                # PyBullet's own pivot damping, about 2.5e-4 N m s/rad at any step (labsim/bullet.py)
                ('truth + pivot viscous, fitted', (f'actuator_lag:tau={tau}', f'pole_coulomb:b_c={b}',
                                                   'pole_viscous:b_v=0.00025'))]
    d, b = truth['input_delay.delay'], truth['cart_coulomb.b_c']
    true = (f'input_delay:delay={d}', f'cart_coulomb:b_c={b}')
    if case == 100004:
        return [('truth', true),
                ('ladder: 27.5 ms + lag', ('input_delay:delay=0.0275', f'cart_coulomb:b_c={b}',
                                           'actuator_lag:tau=0.0022')),
                ('27.5 ms, no lag', ('input_delay:delay=0.0275', f'cart_coulomb:b_c={b}')),
                ('true delay + lag', (*true, 'actuator_lag:tau=0.0022'))] + \
               [(f'{1e3 * v:.1f} ms, no lag', (f'input_delay:delay={v}', f'cart_coulomb:b_c={b}'))
                for v in (0.0285, 0.029, 0.030, 0.032)]
    return [('truth', true),
            ('true delay alone', (f'input_delay:delay={d}',)),
            ('29.5 ms alone', ('input_delay:delay=0.0295',)),
            ('29.5 ms + friction from truth', ('input_delay:delay=0.0295', f'cart_coulomb:b_c={b}'))]


def main():
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for pair, case in CASES:
            folder = os.path.join(tmp, f'{pair}_{case}')
            truth = realise.realise(pair, case, folder, 'bullet')['params']
            runs = load_runs(folder)
            print(f'{pair} PyBullet seed {case}: ' + ', '.join(f'{k} {v:.4g}' for k, v in truth.items()), flush=True)
            base = None
            for label, add in rows(pair, case, truth):
                r = api.fit(runs, 'utfpr2022', add=add)
                a = r['after']
                base = base or a
                params = ', '.join(f'{k} {v:.4g}' for k, v in r['params'].items())
                print(f'  {label:30s} held-out error x{a["sse"] / base["sse"]:.2f} the truth\'s, '
                      f'BIC {a["bic"] - base["bic"]:+8.0f}; fitted {params}', flush=True)
    print(f'{time.perf_counter() - t0:.0f} s')


if __name__ == '__main__':
    main()
