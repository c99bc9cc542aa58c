"""The PI-DF law against its transfer function, the presets' zpk round trip, anti-windup."""
import math

import numpy as np
import pytest
from scipy import signal

from pend_control.pidf import PIDF, gains_to_zpk, zpk_to_gains
from pend_control.presets import PRESETS, ZPK


def test_law_is_the_forward_euler_transfer_function():
    """With r = 0 the output is -C(z) y: the difference equations realise Matlab's pid()."""
    c = PIDF(Kp=0.088, Ki=0.008, Kd=0.078, Tf=0.25, Ts=0.01)
    y = np.random.default_rng(1).normal(size=300)
    y[0] = 0.0      # the law starts without derivative memory, the filter from rest
    u = np.array([c.step(v, 0.0) for v in y])
    num, den = c.tf()
    expected = -signal.lfilter(num, den, y)
    assert np.allclose(u, expected, rtol=1e-9, atol=1e-9)


def test_setpoint_weights_b1_c0_derivative_on_measurement_only():
    c = PIDF(Kp=2.0, Ki=0.0, Kd=1.0, Tf=0.05, Ts=0.01)
    assert c.step(0.0, 0.0) == 0.0
    # a set-point step moves only the proportional part (c = 0: no derivative kick)
    assert c.step(0.0, 1.0) == pytest.approx(2.0)
    c2 = PIDF(Kp=2.0, Ki=0.0, Kd=1.0, Tf=0.05, Ts=0.01, c=1.0)
    c2.step(0.0, 0.0)
    assert c2.step(0.0, 1.0) == pytest.approx(2.0 + 1.0 / 0.05)


@pytest.mark.parametrize('name', ['whitebox_rootlocus', 'armax_rootlocus'])
@pytest.mark.parametrize('loop', ['inner', 'outer'])
def test_presets_round_trip_with_the_root_locus_controllers(name, loop):
    """Tables 7 and 14 (printed to 3 digits) are the zpk controllers of eqs. 89, 92, 97, 100."""
    z = ZPK[name][loop]
    g = PRESETS[name][loop]
    Kp, Ki, Kd, Tf = zpk_to_gains(z['zeros'], z['pole'], z['k'], 0.01)
    for got, printed in zip((Kp, Ki, Kd, Tf), (g['Kp'], g['Ki'], g['Kd'], g['Tf'])):
        assert got == pytest.approx(printed, rel=0.02, abs=5e-4)
    zeros, poles, k = gains_to_zpk(g['Kp'], g['Ki'], g['Kd'], g['Tf'], 0.01)
    assert sorted(poles.real) == pytest.approx(sorted([1.0, z['pole']]), abs=0.01)
    assert sorted(zeros.real) == pytest.approx(sorted(z['zeros']), abs=0.002)
    assert k == pytest.approx(z['k'], rel=0.01)
    # and exactly back again
    back = zpk_to_gains(zeros, poles.real.min(), k, 0.01)
    assert back == pytest.approx((g['Kp'], g['Ki'], g['Kd'], g['Tf']))


def test_anti_windup_limits_the_integral_and_recovers_fast():
    c = PIDF(Kp=1.0, Ki=10.0, Kd=0.0, Tf=0.05, Ts=0.01, u_max=5.0)
    for _ in range(1000):                      # a long saturating error
        assert c.step(0.0, 10.0) == 5.0
    assert abs(c.i) <= 5.0
    # when the error reverses, the output leaves saturation within a few samples
    outs = [c.step(0.0, -1.0) for _ in range(60)]
    assert min(outs) < 0.0
    assert next(k for k, u in enumerate(outs) if u < 0) < 55


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match='Tf'):
        PIDF(1, 1, 1, Tf=0.004, Ts=0.01)
    c = PIDF(1, 1, 1, Tf=0.02, Ts=0.01)
    with pytest.raises(ValueError, match='finite'):
        c.set_gains(Kp=math.nan)
    with pytest.raises(ValueError):
        c.set_limit(-1.0)
