"""Benchmark: why a short input delay is taken for an actuator lag (a known failure, docs/diagnosis.md).

Data: one campaign realisation made by PyBullet (labsim, no code shared with the estimator):
a hidden input delay of 7.1 ms (realisation seed 100003 of ``bench/diagnosis_campaign.py``), three
closed-loop runs of 20 s. With utfpr2022 at the true actuator gain, prints the estimation cost and
the held-out prediction error of a range of delays and lags relative to the model without either.
What it shows: (1) the estimator's integrator switches a delayed command at its 2.5 ms steps, so
a delay of 7.1 ms acts as 7.5 ms (the same cost) and the delay is resolved on that grid only;
(2) the true delay is not where the cost is lowest, and a lag of 5-7 ms fits better than any delay.
Suspected, not yet tested: the smoothed window origins assume the command acts at once (its double
integral is a regressor of the local fit), which biases them when it acts late. The fixes to try:
a delay applied within a step (the time-weighted force of the step in which it switches, as the
PyBullet generator does) fitted as a continuous parameter, and origins smoothed with the
candidate's delay.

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


def main():
    folder = Path(os.environ.get('LABSIM_CACHE', tempfile.mkdtemp())) / 'input_delay_bullet_100003'
    truth = realise.realise('input_delay', 100003, folder, 'bullet')
    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    base = load_model('utfpr2022').with_params({'actuator.gain': truth['gain']})
    s = Session(runs)
    s.set_weights_from(base)
    e0, p0 = s.fit(base, names=()).sse, s.prediction(base)['sse']
    print(f'hidden input delay {1e3 * truth["params"]["input_delay.delay"]:.1f} ms (PyBullet), '
          f'gain {truth["gain"]:.4f} N/%; relative to no delay and no lag:')
    rows = [('input_delay', 'delay', v) for v in (2.5e-3, 5e-3, truth['params']['input_delay.delay'], 10e-3)]
    rows += [('actuator_lag', 'tau', v) for v in (2e-3, 5e-3, 7e-3)]
    for eff, name, v in rows:
        m = base.with_effects(make_effect(eff, **{name: v}))
        print(f'  {eff:13s} {1e3 * v:5.1f} ms: estimation cost {s.fit(m, names=()).sse / e0:.2f}, '
              f'held-out error {s.prediction(m)["sse"] / p0:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
