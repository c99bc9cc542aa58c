"""Benchmark: the origin correction under stick-slip, one step against the iterated one.

Data: one campaign realisation made by PyBullet (labsim, no code shared with the estimator):
hidden pivot Stribeck friction (realisation seed 100003 of ``bench/diagnosis_campaign.py``,
b_s = 13 mN m, eta_s = 0.059 rad/s), three closed-loop runs of 20 s. Prints, for the true law at
its true size (utfpr2022 at the true actuator gain), its estimation cost and its held-out
prediction error relative to the same model without the effect, with the origin correction run
as one Gauss-Newton step (``ORIGIN_ITERS = 1``) and as shipped; then what ``diagnose`` names
among the pivot candidates, as shipped. Below 1 means the true law is better than no law, as it
must be. The wall time of each variant is printed as a ratio to the one-step run.

    python bench/origin_correction.py
"""
import json
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import realise  # noqa: E402
from pend_plant.effects import make_effect  # noqa: E402
from pend_plant.model import load_model  # noqa: E402

from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select  # noqa: E402
from pend_id.diagnosis import api, estimate  # noqa: E402
from pend_id.diagnosis.session import Session  # noqa: E402


def ratios(runs, truth):
    base = load_model('utfpr2022').with_params({'actuator.gain': truth['gain']})
    true = base.with_effects(make_effect('pole_stribeck', **{k.split('.', 1)[1]: v
                                                             for k, v in truth['params'].items()}))
    s = Session(runs)
    s.set_weights_from(base)
    est = s.fit(true, names=()).sse / s.fit(base, names=()).sse
    val = s.prediction(true)['sse'] / s.prediction(base)['sse']
    return est, val


def main():
    folder = Path(os.environ.get('LABSIM_CACHE', tempfile.mkdtemp())) / 'pole_stribeck_bullet_100003'
    truth = realise.realise('pole_stribeck', 100003, folder, 'bullet')
    print(json.dumps({'hidden': truth['params'], 'gain': truth['gain'], 'generator': truth['generator']}))
    runs = select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT)
    shipped = estimate.ORIGIN_ITERS
    times = {}
    for iters in (1, shipped):
        estimate.ORIGIN_ITERS = iters
        t0 = time.perf_counter()
        est, val = ratios(runs, truth)
        times[iters] = time.perf_counter() - t0
        print(f'ORIGIN_ITERS={iters}: true law / no law: estimation cost {est:.2f}, held-out error {val:.2f} '
              f'(time ratio {times[iters] / times[1]:.2f})')
    estimate.ORIGIN_ITERS = shipped
    d = api.diagnose(runs, 'utfpr2022', include=['pole_stribeck', 'pole_viscous', 'pole_coulomb', 'pole_air_drag'])
    c = d['candidates'][0]
    print(f'diagnose names {d["best"]} first: {c["params"]}, held-out gain {100 * (c["heldout_gain"] or 0):.0f} %')
    return 0


if __name__ == '__main__':
    sys.exit(main())
