"""Readings of fitted effects together (pend_id.diagnosis.readings): a tilted rail's two laws."""
import math

import pytest

from pend_id.diagnosis import readings
from pend_plant.effects import make_effect
from pend_plant.model import load_model

BASE = load_model('utfpr2022')
WEIGHT = (BASE.plant.cart_mass + BASE.plant.pole_mass) * BASE.plant.gravity


def _model(f_b=None, offset=None):
    effs = []
    if f_b is not None:
        effs.append(make_effect('cart_bias_force', f_b=f_b))
    if offset is not None:
        effs.append(make_effect('pole_angle_offset', offset=offset))
    return BASE.with_effects(*effs)


@pytest.mark.parametrize('tilt_deg', [-2.5, -0.4, 0.5, 1.0, 3.0])
def test_a_bias_and_an_offset_in_a_tilts_ratio_read_as_that_tilt(tilt_deg):
    tilt = math.radians(tilt_deg)
    r = readings.rail_tilt(_model(-WEIGHT * math.sin(tilt) * 1.1, tilt))
    assert r['cause'] == 'rail_tilt' and r['consistent']
    assert r['tilt_deg'] == pytest.approx(tilt_deg)
    assert r['bias_of_that_tilt_N'] == pytest.approx(-WEIGHT * math.sin(tilt))
    assert 'spirit level' in r['text'] and 'one cause' in r['text']
    assert readings.readings(_model(-WEIGHT * math.sin(tilt), tilt)) != []


def test_a_bias_of_the_other_sign_or_size_is_not_a_tilt_unless_the_fits_cannot_tell():
    tilt = math.radians(1.0)
    expected = -WEIGHT * math.sin(tilt)
    for f_b in (-expected, 2.0 * expected, 0.5 * expected):
        r = readings.rail_tilt(_model(f_b, tilt))
        assert not r['consistent'] and 'not in the ratio' in r['text']
    # the same mismatch within two standard deviations of the fits: a tilt cannot be ruled out
    sd = {'cart_bias_force.f_b': abs(expected), 'pole_angle_offset.offset': 0.0}
    assert readings.rail_tilt(_model(2.0 * expected, tilt), sd)['consistent']


def test_one_law_alone_reads_as_nothing():
    assert readings.rail_tilt(_model(f_b=0.2)) is None
    assert readings.rail_tilt(_model(offset=0.02)) is None
    assert readings.readings(BASE) == []
