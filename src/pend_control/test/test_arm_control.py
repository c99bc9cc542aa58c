"""The arm's controllers against seed 002: gains, transfer function and the section 4 validation run.

Tolerances are those of docs/helicopter.md ("Pass criteria"), fixed before the runs. Criteria our
reproduction misses are marked xfail(strict=True) with the measured value and the reason, so the
suite stays honest both ways: they fail today, and a change that makes them pass is noticed.
"""
import math

import numpy as np
import pytest

from pend_plant import arm
from pend_control.arm_control import (ArmPID, ArmStateFeedback, arm_state_feedback,
                                      design_poles, design_state_feedback, error_indices,
                                      step_metrics, validation_setpoint)


def test_pid_difference_equation_is_eq_36():
    num, den = ArmPID().transfer_function()
    np.testing.assert_allclose(num, [2.257, -2.35, 0.6], rtol=1e-3)
    np.testing.assert_allclose(np.sort(np.roots(num)), [0.4486, 0.5926], atol=2e-3)
    np.testing.assert_array_equal(den, [1, -1, 0])


def test_pid_step_matches_its_transfer_function_and_anti_windup_freezes_the_integral():
    pid = ArmPID(u_min=-1e9, u_max=1e9)
    e = np.sin(np.arange(50) * 0.3)
    u = [pid.step((0.0, 0.0), ek) for ek in e]
    num, den = pid.transfer_function()
    from scipy import signal
    np.testing.assert_allclose(u, signal.lfilter(num, den, e), atol=1e-12)
    pid = ArmPID()                       # 0-8.5 V
    for _ in range(100):
        u = pid.step((0.0, 0.0), 10.0)   # a huge error: saturated at 8.5 V
    assert u == 8.5 and pid.ui < 8.5     # the integral stopped growing at the limit
    assert pid.step((1.0, 0.0), -10.0) == 0.0


def test_state_feedback_and_observer_gains_reproduce_eqs_45_to_50():
    poles, zeta, wn = design_poles(0.02, 2.0)
    assert (zeta, wn) == (pytest.approx(0.7797, abs=1e-4), pytest.approx(2.5650, abs=1e-3))
    np.testing.assert_allclose(np.exp(poles * 0.1)[:2].real, [0.8082, 0.8082], atol=1e-3)
    r = arm.reduced_models('cefetmg2024')
    d = design_state_feedback(*r['G1'], r['Ts'])
    np.testing.assert_allclose(d.Ad, [[0.549, -2.710, -4.347], [0.078, 0.856, -0.238],
                                      [0.004, 0.095, 0.992]], atol=1.5e-3)
    np.testing.assert_allclose(d.K, [12.9922, 105.177, 319.086], rtol=1e-2)
    assert d.Ka == pytest.approx(5.3649, rel=1e-2)
    np.testing.assert_allclose(d.Ke, [-3.2542, 0.7006, 0.1867], rtol=1e-2)
    n = 3
    Aa = np.block([[d.Ad, np.zeros((n, 1))], [-d.Cd @ d.Ad, np.ones((1, 1))]])
    Ba = np.vstack((d.Bd, -d.Cd @ d.Bd))
    closed = np.linalg.eigvals(Aa - Ba @ np.append(d.K, -d.Ka)[None, :])
    np.testing.assert_allclose(np.sort_complex(closed), np.sort_complex(d.poles), atol=1e-8)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(d.Ad - np.outer(d.Ke, d.Cd)).real),
                               [0.2, 0.21, 0.22], atol=1e-8)


def _disturbance(t):
    return -0.5 if t >= 16.0 - 1e-9 else 0.0   # fixed before the run, docs/helicopter.md


@pytest.fixture(scope='module')
def runs():
    """Seed 002 section 4: 45 deg at t = 0 from rest hanging, 3.7 deg step at 10 s, disturbance at
    16 s; the shipped model (nonlinear, 10-bit ADC). Metrics on the true angle at the samples."""
    out = {}
    for name, ctrl in (('pid', ArmPID()), ('sf', arm_state_feedback())):
        r = arm.closed_loop('cefetmg2024', ctrl, 20.0, setpoint=validation_setpoint,
                            disturbance=_disturbance)
        th = r.states[:, 0]
        sp = np.array([validation_setpoint(t) for t in r.t])
        over, settle = step_metrics(r.t, th, 10.0, 16.0, math.radians(45), math.radians(48.7))
        iae, rmse = error_indices(r.t, sp - th)
        out[name] = dict(run=r, over=over, settle=settle, iae=iae, rmse=rmse)
    return out


def test_both_loops_track_and_reject_the_disturbance_within_the_limits(runs):
    for name, m in runs.items():
        r = m['run']
        assert np.all((r.u >= 0.0) & (r.u <= 8.5)), name
        assert abs(np.degrees(r.states[-1, 0]) - 48.7) < 0.3, name   # integral action after 16 s
        assert abs(np.degrees(r.states[99, 0]) - 45.0) < 0.3, name


def test_pid_overshoot(runs):
    assert abs(runs['pid']['over'] - 1.95) <= 1.0


@pytest.mark.xfail(strict=True, reason='PID settling 3.1 s vs the document 2.4 s: on the linear G(z) '
                   'the same PID settles in 3.2 s too, so the gap is in the document (see docs)')
def test_pid_settling_time(runs):
    assert abs(runs['pid']['settle'] - 2.4) <= 0.5


@pytest.mark.xfail(strict=True, reason='state feedback overshoot 4.8 % vs 2 %: 1.95 % on the linear '
                   'G1 it was designed on; the nonlinear plant and the 0.18 deg ADC add the rest')
def test_state_feedback_overshoot(runs):
    assert abs(runs['sf']['over'] - 2.0) <= 1.0


@pytest.mark.xfail(strict=True, reason='state feedback settling 2.7 s vs 2.1 s (2.3 s with an ideal '
                   'sensor, 1.5 s on the linear G1)')
def test_state_feedback_settling_time(runs):
    assert abs(runs['sf']['settle'] - 2.1) <= 0.5


def test_state_feedback_beats_pid_on_iae(runs):
    assert runs['sf']['iae'] < runs['pid']['iae']


@pytest.mark.xfail(strict=True, reason='IAE ratio SF/PID 0.62 vs 0.88: the unknown disturbance of '
                   'the document weighs differently; ours dominates the index')
def test_iae_ratio(runs):
    assert 0.70 <= runs['sf']['iae'] / runs['pid']['iae'] < 1.0


@pytest.mark.xfail(strict=True, reason='RMSE ratio SF/PID 0.77 vs 1.00 (same cause as the IAE ratio)')
def test_rmse_ratio(runs):
    assert 0.90 <= runs['sf']['rmse'] / runs['pid']['rmse'] <= 1.10


def test_state_feedback_on_the_linear_model_it_was_designed_on():
    """On the reduced discrete model itself the design meets the document's 2 % overshoot."""
    from scipy import signal
    from pend_plant.linearize import c2d
    r = arm.reduced_models('cefetmg2024')
    op = r['op']
    A, B, C, _ = signal.tf2ss(*r['G1'])
    Ad, Bd = c2d(A, B, 0.1)
    ctrl = ArmStateFeedback(design_state_feedback(*r['G1'], 0.1), op.theta, op.voltage)
    x, ys = np.zeros(3), []
    step = math.radians(3.7)
    for _ in range(60):
        y = float((C @ x)[0])
        ys.append(y)
        u = ctrl.step((op.theta + y, 0.0), op.theta + step)
        x = Ad @ x + Bd.ravel() * (u - op.voltage)
    over, settle = step_metrics(np.arange(60) * 0.1, np.array(ys), 0.0, 6.0, 0.0, step)
    assert abs(over - 2.0) <= 1.0 and settle < 2.1
