"""PRMLS and conditioned PRMLS (pend_id.identification.excitation): levels, hold times, seeds, conditioning sign."""
import math

import numpy as np
import pytest

from pend_id.identification.excitation import condition_on_angle, hold_lengths, prmls, prmls_levels


def test_levels_are_evenly_spaced_and_all_used():
    u = prmls(duration=20.0, Ts=0.01, levels=8, min_hold=0.11, amplitude=52.0, seed=3)
    expected = np.linspace(-52.0, 52.0, 8)
    assert set(np.unique(u)) <= set(expected)
    assert len(np.unique(u)) == 8          # 181 draws: every level appears
    assert np.max(np.abs(u)) == pytest.approx(52.0)
    np.testing.assert_allclose(np.diff(prmls_levels(5, 40.0)), 20.0)


def test_length_and_hold_times():
    Ts, min_hold = 0.01, 0.11
    u = prmls(duration=10.0, Ts=Ts, levels=8, min_hold=min_hold, amplitude=50.0, seed=1)
    assert len(u) == 1000
    hold = round(min_hold / Ts)
    runs = hold_lengths(u)
    assert runs.sum() == len(u)
    # every hold but the truncated last one is a whole number of slots, at least min_hold long
    assert np.all(runs[:-1] >= hold)
    assert np.all(runs[:-1] % hold == 0)
    # slot boundaries are the only places where the value may change
    changes = np.flatnonzero(np.diff(u) != 0) + 1
    assert np.all(changes % hold == 0)
    # the same level is drawn twice in a row sometimes: some holds are longer than one slot
    assert np.any(runs[:-1] > hold)


def test_seed_reproducibility():
    a = prmls(5.0, 0.01, 6, 0.05, 80.0, seed=42)
    b = prmls(5.0, 0.01, 6, 0.05, 80.0, seed=42)
    c = prmls(5.0, 0.01, 6, 0.05, 80.0, seed=43)
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)


def test_min_hold_shorter_than_a_sample_holds_one_sample():
    u = prmls(1.0, 0.01, 3, 0.001, 10.0, seed=0)
    assert len(u) == 100 and set(np.unique(u)) <= {-10.0, 0.0, 10.0}


def test_conditioning_follows_the_angle_sign():
    rng = np.random.default_rng(0)
    value = rng.uniform(-100, 100, 500)
    theta = rng.uniform(-0.5, 0.5, 500)
    out = condition_on_angle(value, theta)
    np.testing.assert_array_equal(np.sign(out), np.sign(theta))
    np.testing.assert_allclose(np.abs(out), np.abs(value))
    assert condition_on_angle(-30.0, 0.1) == 30.0
    assert condition_on_angle(30.0, -0.1) == -30.0
    assert isinstance(condition_on_angle(30.0, -0.1), float)


def test_conditioning_keeps_own_sign_inside_the_deadband():
    assert condition_on_angle(-30.0, 0.0) == -30.0
    assert condition_on_angle(40.0, 0.001, deadband=0.002) == 40.0
    assert condition_on_angle(40.0, -0.003, deadband=0.002) == -40.0


def test_conditioned_prmls_is_stabilising_for_the_angle():
    """Positive theta (top toward +x) gets a positive command (cart pushed toward +x, pole pushed back)."""
    from pend_plant.linearize import linearize
    from pend_plant.model import load_model
    A, B = linearize(load_model('utfpr2022'), input='pwm')
    u = condition_on_angle(50.0, math.radians(2.0))
    assert u > 0 and B[3, 0] * u < 0           # angular acceleration opposes the lean


@pytest.mark.parametrize('kwargs, word', [
    (dict(duration=0.0), 'duration'), (dict(duration=math.nan), 'duration'), (dict(Ts=-0.01), 'Ts'),
    (dict(levels=1), 'levels'), (dict(levels=2.5), 'levels'), (dict(levels=True), 'levels'),
    (dict(amplitude=0.0), 'amplitude'), (dict(amplitude=120.0), 'amplitude'),
    (dict(min_hold=math.inf), 'min_hold'), (dict(duration=0.001), 'shorter'),
])
def test_bad_arguments_are_refused(kwargs, word):
    args = dict(duration=2.0, Ts=0.01, levels=4, min_hold=0.1, amplitude=50.0, seed=0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        prmls(**args)


def test_bad_conditioning_input_is_refused():
    with pytest.raises(ValueError, match='finite'):
        condition_on_angle(math.nan, 0.1)
    with pytest.raises(ValueError, match='deadband'):
        condition_on_angle(10.0, 0.1, deadband=-1.0)


def test_experiment_commands_follow_the_sequence_and_stop():
    from pend_id.identification.excitation import Experiment
    from pend_plant.limits import OperatingLimits
    seq = prmls(1.0, 0.01, 4, 0.05, 60.0, seed=5)
    exp = Experiment(seq, 0.01, conditioned=False, limits=OperatingLimits.for_rail(0.866))
    # jittered stamps (+-3 ms) still pick sample k
    for k in range(100):
        t = k * 0.01 + (0.003 if k % 2 else -0.003) * (k > 0)
        assert exp.command(t, 0.1)[1] == seq[k]
        assert exp.stop_reason(t, 0.43, 0.1) is None
    assert 'duration' in exp.stop_reason(1.0, 0.43, 0.1)
    assert 'cart' in exp.stop_reason(0.5, 0.01, 0.0)
    assert 'pole' in exp.stop_reason(0.5, 0.43, 0.7)


def test_experiment_on_a_controller_adds_and_clips():
    from pend_id.identification.excitation import Experiment
    exp = Experiment([40.0, -40.0], 0.01, conditioned=True, pwm_limit=70.0)
    assert exp.command(0.0, 0.05, base=20.0) == (60.0, 40.0)
    assert exp.command(0.0, -0.05, base=20.0) == (-20.0, -40.0)
    assert exp.command(0.01, 0.05, base=50.0) == (70.0, 40.0)     # conditioned: |-40| with theta's sign
    assert exp.duration == pytest.approx(0.02)
    with pytest.raises(ValueError, match='pwm_limit'):
        Experiment([1.0], 0.01, pwm_limit=0.0)
    with pytest.raises(ValueError, match='sequence'):
        Experiment([], 0.01)
