"""Reproduction of the thesis' root-locus ranges, Table 20 step metrics and Ziegler-Nichols."""
import pytest

from pend_control import tuning
from pend_control.presets import PRESETS, ZIEGLER_NICHOLS_TEST


@pytest.mark.parametrize('name', ['whitebox_rootlocus', 'armax_rootlocus'])
def test_inner_stable_gain_range(name):
    (inner,), _ = tuning.preset_ranges(name)
    lo, hi = tuning.RANGES[name]['inner']
    assert inner[0] == pytest.approx(lo, rel=0.05)     # -8454 vs -8290, -1135 vs -1100
    assert inner[1] == pytest.approx(hi, rel=0.25)     # -239 vs -308, -5.88 vs -6.42
    # and the chosen gains (-2000, -222.7) are inside
    k = tuning.ZPK[name]['inner']['k']
    assert inner[0] < k < inner[1]


@pytest.mark.parametrize('name', ['whitebox_rootlocus', 'armax_rootlocus'])
def test_outer_stable_gain_range_upper_limit(name):
    _, outer = tuning.preset_ranges(name)
    assert len(outer) == 1
    lo, hi = outer[0]
    assert hi == pytest.approx(tuning.RANGES[name]['outer'][1], rel=0.1)   # 28.0 vs 25.6; 0.873 vs 0.888
    assert lo < tuning.RANGES[name]['outer'][0]
    assert lo < tuning.ZPK[name]['outer']['k'] < hi


def test_table20_armax_cascade_step():
    info = tuning.preset_step_info('armax_rootlocus')
    ref = tuning.TABLE20['armax_rootlocus']
    assert info['peak_time'] == pytest.approx(ref['peak_time'], rel=0.2)
    assert info['settling_time'] == pytest.approx(ref['settling_time'], rel=0.2)
    assert info['overshoot'] == pytest.approx(ref['overshoot'], abs=1.5)


def test_table20_whitebox_cascade_step_matches_a_one_dof_outer_loop():
    """The printed white-box numbers follow the outer controller acting on the error (c = 1),
    closest on the unrounded white-box model (utfpr2022): 1.26 s, 4.40 s, 38.8 %."""
    ref = tuning.TABLE20['whitebox_rootlocus']
    exact = tuning.preset_step_info('whitebox_rootlocus', c_outer=1.0, model='utfpr2022')
    assert exact['peak_time'] == pytest.approx(ref['peak_time'], rel=0.05)
    assert exact['settling_time'] == pytest.approx(ref['settling_time'], rel=0.05)
    assert exact['overshoot'] == pytest.approx(ref['overshoot'], abs=1.0)
    printed = tuning.preset_step_info('whitebox_rootlocus', c_outer=1.0)   # 4-digit eqs. 87-88
    assert printed['settling_time'] == pytest.approx(ref['settling_time'], rel=0.1)
    pid_d = tuning.preset_step_info('whitebox_rootlocus', model='utfpr2022')   # SPEC's c = 0
    assert pid_d['settling_time'] > 1.5 * exact['settling_time']


def test_our_white_box_model_gives_the_thesis_transfer_functions():
    """utfpr2022 discretised (ZOH, 10 ms) is eqs. 87-88 to their printed digits."""
    (nt, dt), (nx, dx) = tuning.plant_tfs('utfpr2022')
    assert nt == pytest.approx([-2.387e-4, -2.387e-4], rel=1e-3)
    assert dt == pytest.approx([1.0, -2.003, 1.0], abs=5e-4)
    assert nx / nx[0] * -0.3057 == pytest.approx([-0.3057, 0.3057 * 2.001, -0.3057 * 0.998], abs=2e-3)
    assert nx[0] == pytest.approx(-0.3057, rel=1e-3)
    assert dx == pytest.approx([1.0, -2.0, 1.0])


@pytest.mark.parametrize('name,peak,settle', [('whitebox_rootlocus', 0.05, 0.91),
                                              ('armax_rootlocus', 0.03, 0.27)])
def test_inner_impulse_metrics(name, peak, settle):
    info = tuning.preset_impulse_info(name)
    assert info['peak_time'] == pytest.approx(peak, abs=0.011)
    assert info['settling_time'] == pytest.approx(settle, abs=0.08)


def test_ziegler_nichols_tables_17_18():
    zn = tuning.ziegler_nichols(ZIEGLER_NICHOLS_TEST['Kcr'], ZIEGLER_NICHOLS_TEST['Pcr_tables'])
    assert zn['Kp'] == pytest.approx(0.24)
    assert zn['Ti'] == pytest.approx(0.665)
    assert zn['Td'] == pytest.approx(0.16625)
    assert zn['Kid'] == pytest.approx(0.36e-2, rel=0.01)
    assert zn['Kdd'] == pytest.approx(3.99, rel=0.001)
    assert PRESETS['ziegler_nichols']['outer']['Ki'] == pytest.approx(zn['Ki'])
    pi = tuning.ziegler_nichols(0.40, 1.33, 'PI')
    assert (pi['Kp'], pi['Ti']) == pytest.approx((0.18, 1.1083), rel=1e-3)


def test_actuator_gain_from_the_armax_model():
    assert tuning.actuator_gain_from_armax('utfpr2022') == pytest.approx(0.262, abs=5e-4)


def test_stable_gain_ranges_of_a_known_loop():
    """1 + K/(z - 0.5): the root 0.5 - K is inside the circle for -0.5 < K < 1.5."""
    (r,) = tuning.stable_gain_ranges([1.0], [1.0, -0.5])
    assert r == pytest.approx((-0.5, 1.5))
