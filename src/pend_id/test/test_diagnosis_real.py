"""The ladder on the real plant's identification runs, from the thesis' white-box model.

Pins the result reported in the README and docs/diagnosis.md (``pend-id ladder
data/tcc_identification --model utfpr2022 --exclude-inconsistent``): the consistency check leaves
out the nine runs whose cart motion the recorded command does not explain (exp02, 03, 04, 05, 06,
14, 16, 17, 18); on the other 19 the real plant needs viscous resistance on the cart (viscous rail
friction or, indistinguishably on these runs, motor back-EMF), the actuator gain falls well below
the nominal 0.262 N/%, and the held-out 0.25 s prediction fit rises by the amounts below. Runs cut
at the thesis' 18.64 % of 180 degrees. Tolerances: b_v 15 %, gain 10 %, fits 5 points (x) and 15
points (theta).

Both window-origin rules are pinned (``states``, :data:`pend_id.diagnosis.session.STATES`):
``smoothed`` with the criteria it has had since it was the only rule; ``refitted`` (each
prediction window's origin refitted on its lookback) with the values its first run on these runs
gave (session 14, docs/diagnosis.md) and the same tolerances. Its rise thresholds (> 20 points x,
> 60 points theta) were set after that run measured 33 and 95: its start is already much better
than the smoothed rule's, so the smoothed thresholds (40, 150) do not apply to it.
"""
from pathlib import Path

import pytest

from pend_id.data import load_runs, select
from pend_id.diagnosis import api

pytestmark = pytest.mark.timeout(1200)   # the ladder on 19 runs: minutes on a loaded 2-core machine

DATA = Path(__file__).resolve().parents[3] / 'data' / 'tcc_identification'
ODD = {'exp02_Planilha2', 'exp03_Planilha3', 'exp04_Planilha4', 'exp05_Planilha5', 'exp06_Planilha6',
       'exp14_Planilha14', 'exp16_Planilha16', 'exp17_Planilha17', 'exp18_Planilha18'}


PINS = {   # states: (start x, start theta, end x, end theta, x rise, theta rise), held-out fit %
    'smoothed': (17.0, -265, 69.8, -59.5, 40, 150),
    'refitted': (49.0, -71.0, 82.1, 23.8, 20, 60),
}


@pytest.fixture(scope='module', params=sorted(PINS))
def ladder(request):
    runs = select(load_runs(DATA))
    res = api.ladder(runs, 'utfpr2022', exclude_inconsistent=True, states=request.param)
    res['_states'] = request.param
    return res


def test_runs_the_command_does_not_explain_are_left_out(ladder):
    assert set(ladder['consistency']['excluded']) == ODD
    assert not ODD & set(ladder['split']['estimation'] + ladder['split']['heldout'])


def test_real_plant_needs_viscous_cart_resistance(ladder):
    assert ladder['added'][0] in ('cart_viscous', 'motor_back_emf')
    step = ladder['steps'][1]
    assert {a['effect'] for a in step['alike']} & {'cart_viscous', 'motor_back_emf'}
    b = [v for k, v in ladder['final_params'].items() if k in ('cart_viscous.b_v', 'motor_back_emf.k_e')][0]
    # Re-pinned (same tolerances) when the baseline's weights came to be taken from the fitted
    # baseline instead of the nominal model (diagnosis.api._base): b 5.74 -> 5.17 N s/m, gain 0.177
    # -> 0.160 N/%, held-out fits 10.4 / -294 -> 64.9 / -62.9 % before, 17.0 / -265 -> 69.8 / -59.5 %
    # now (x / theta).
    assert b == pytest.approx(5.17, rel=0.15)
    assert ladder['final_params']['actuator.gain'] == pytest.approx(0.160, rel=0.1)


def test_real_plant_held_out_fit_rises(ladder):
    start, end = ladder['steps'][0]['fit_pct'], ladder['steps'][-1]['fit_pct']
    x0, th0, x1, th1, dx, dth = PINS[ladder['_states']]
    assert start['x'] == pytest.approx(x0, abs=5)
    assert start['theta'] == pytest.approx(th0, abs=15)
    assert end['x'] == pytest.approx(x1, abs=5)
    assert end['theta'] == pytest.approx(th1, abs=15)
    assert end['x'] - start['x'] > dx and end['theta'] - start['theta'] > dth


def test_the_black_box_is_reported_beside(ladder):
    bb = ladder['blackbox']
    assert set(bb['physical_fit_pct']) == {'x', 'theta'} and set(bb['blackbox_fit_pct']) == {'x', 'theta'}
