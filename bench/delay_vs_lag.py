"""Benchmark: a short input delay against an actuator lag, with and without the drive's timing in
the window origins (docs/diagnosis.md, "Where each window starts").

Data: campaign realisations made by PyBullet and the hybrid engine (labsim, no code shared with the
estimator): a hidden input delay of 7.1 ms (seed 100003, PyBullet) and a hidden actuator lag of
7.9 ms (seed 100003, hybrid), three closed-loop runs of 20 s each. With utfpr2022 at the true
actuator gain, prints the estimation cost and the held-out prediction error of a range of delays
and lags relative to the model without either, twice: origins smoothed as if the command acted at
once (the earlier method), and with the timing read off the data (``smoothing.input_shape``).

What it showed before the fix: on the delay recording a lag of 5-7 ms fitted better than any delay,
the true delay was not where the cost was lowest, and the campaign named the delay in 2 of 10
realisations. The origins were the cause: with the labsim engine's true states as origins the true
delay's cost is 1 % of the baseline's, with the smoothed ones 67 %.

    python bench/delay_vs_lag.py
"""
import os
import sys
import tempfile
from pathlib import Path

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import realise  # noqa: E402
from pend_plant.effects import make_effect  # noqa: E402
from pend_plant.model import load_model  # noqa: E402

from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select  # noqa: E402
from pend_id.diagnosis.session import Session  # noqa: E402
from pend_id.diagnosis.smoothing import input_shape  # noqa: E402

CASES = (('input_delay', 100003, 'bullet'), ('actuator_lag', 100003, 'hybrid'))
ROWS = [('input_delay', 'delay', v) for v in (2.5e-3, 5e-3, 7.5e-3, 10e-3)] + \
       [('actuator_lag', 'tau', v) for v in (2e-3, 5e-3, 8e-3, 12e-3)]


def table(runs, base, timing):
    s = Session(runs, timing=timing)
    s.set_weights_from(base)
    e0, p0 = s.fit(base, names=()).sse, s.prediction(base)['sse']
    out = {}
    for eff, name, v in ROWS:
        m = base.with_effects(make_effect(eff, **{name: v}))
        out[(eff, v)] = (s.fit(m, names=()).sse / e0, s.prediction(m)['sse'] / p0)
    return out


def main():
    cache = Path(os.environ.get('LABSIM_CACHE', tempfile.mkdtemp()))
    for effect, seed, gen in CASES:
        folder = cache / f'{effect}_{gen}_{seed}'
        truth = realise.realise(effect, seed, folder, gen)
        runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
        base = load_model('utfpr2022').with_params({'actuator.gain': truth['gain']})
        (k, v), = truth['params'].items()
        seen = [input_shape(r) for r in runs]
        print(f'hidden {k} = {1e3 * v:.1f} ms ({gen}), gain {truth["gain"]:.4f} N/%; timing read off the '
              'runs: ' + ', '.join(f'{1e3 * t["delay"]:.1f} ms delay' if t['delay'] else f'{1e3 * t["tau"]:.1f} ms lag'
                                   for t in seen))
        at_once, timed = table(runs, base, False), table(runs, base, True)
        print('  relative to no delay and no lag: estimation cost, held-out error  '
              '[origins as if at once | with the timing]')
        for eff, _, val in ROWS:
            a, b = at_once[(eff, val)], timed[(eff, val)]
            print(f'  {eff:13s} {1e3 * val:5.1f} ms: {a[0]:5.2f} {a[1]:5.2f} | {b[0]:5.2f} {b[1]:5.2f}')
        for name, t in (('as if at once', at_once), ('with the timing', timed)):
            best = min(t, key=lambda r: t[r][1])
            print(f'  best held-out, origins {name}: {best[0]} {1e3 * best[1]:.1f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
