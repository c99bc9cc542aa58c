"""The ladder on the real plant's 28 identification runs, from the thesis' white-box model.

Pins the result reported in the README and docs/diagnosis.md: the real plant needs viscous
resistance on the cart (viscous rail friction or, indistinguishably on these runs, motor back-EMF),
the actuator gain falls well below the nominal 0.262 N/%, and the held-out 0.25 s prediction fit
rises by the amounts below. Runs cut at the thesis' 18.64 % of 180 degrees.
"""
from pathlib import Path

import pytest

from pend_id.data import load_runs, select
from pend_id.diagnosis import api

DATA = Path(__file__).resolve().parents[3] / 'data' / 'tcc_identification'


@pytest.fixture(scope='module')
def ladder():
    runs = select(load_runs(DATA))
    return api.ladder(runs, 'utfpr2022')


def test_real_plant_needs_viscous_cart_resistance(ladder):
    assert ladder['added'][0] in ('cart_viscous', 'motor_back_emf')
    step = ladder['steps'][1]
    assert {a['effect'] for a in step['alike']} & {'cart_viscous', 'motor_back_emf'}
    b = [v for k, v in ladder['final_params'].items() if k in ('cart_viscous.b_v', 'motor_back_emf.k_e')][0]
    assert b == pytest.approx(4.3, rel=0.15)
    assert ladder['final_params']['actuator.gain'] == pytest.approx(0.155, rel=0.1)


def test_real_plant_held_out_fit_rises(ladder):
    start, end = ladder['steps'][0]['fit_pct'], ladder['steps'][-1]['fit_pct']
    assert start['x'] == pytest.approx(20.7, abs=4)
    assert start['theta'] == pytest.approx(-68, abs=10)
    assert end['x'] == pytest.approx(46.3, abs=4)
    assert end['theta'] == pytest.approx(16.2, abs=8)
    assert end['x'] - start['x'] > 20 and end['theta'] - start['theta'] > 60
