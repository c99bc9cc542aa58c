"""The controller nodes' ROS-free core (pend_control.control_loop): parameters, set-point, enable,
reset, the stamp check and the arm's limits, driven with plain numbers."""
import math

import pytest

from pend_control.arm_control import ArmPID
from pend_control.control_loop import ArmLoop, CartPoleLoop, Spec, arm_specs, cartpole_specs
from pend_control.supervisor import DISABLED, RUNNING, TRIPPED
from pend_plant.model import load_model

MID = (0.433, 0.0, 0.01, 0.0)       # cart at mid-rail, pole 0.6 deg: inside every limit


class Echo:
    """A controller that sends the set-point it was given (its memory: the resets)."""

    def __init__(self):
        self.resets, self.gain = 0, 1.0

    def reset(self):
        self.resets += 1

    def step(self, measurement, setpoint):
        return self.gain * setpoint


def cartpole(**overrides):
    specs = {s.name: s for s in [Spec('gain', 1.0, 0.0, 10.0, 'gain')] + cartpole_specs(load_model('utfpr2022'))}
    values = {**{n: s.default for n, s in specs.items()}, **overrides}
    applied = []

    def apply(controller, name, value):
        if value == 7.0:
            raise ValueError(f'{name} = 7 refused by the controller')
        applied.append((name, value))
        controller.gain = value
    loop = CartPoleLoop(specs, values, Echo(), apply)
    return loop, applied


def test_spec_checks_type_finiteness_and_range_and_says_why():
    s = Spec('theta_max', 0.5, 0.0, 2.0, 'largest |theta|', 'rad', why='the pole cannot be caught')
    assert s.check(1) == 1.0 and isinstance(s.check(1), float)
    for bad, word in [(True, 'double'), ('x', 'double'), (math.nan, 'finite'), (math.inf, 'finite'),
                      (2.5, r'outside \[0.0, 2.0\] rad: the pole cannot be caught')]:
        with pytest.raises(ValueError, match=word):
            s.check(bad)
    assert s.description == 'largest |theta| [rad] (the pole cannot be caught)'
    assert Spec('b', 1.0, 0.0, 1.0, 'weight').description == 'weight'


def test_cartpole_specs_take_the_limits_from_the_rail():
    specs = {s.name: s for s in cartpole_specs(load_model('utfpr2022'))}
    assert list(specs) == ['u_max', 'state_timeout', 'max_state_age', 'cart_min', 'cart_max', 'theta_max']
    assert specs['cart_min'].default == pytest.approx(0.05 * 0.866)
    assert specs['cart_max'].default == pytest.approx(0.95 * 0.866)
    assert specs['theta_max'].hi == pytest.approx(math.radians(36.0))


def test_enable_holds_the_position_it_started_at_until_a_setpoint_comes():
    loop, _ = cartpole()
    assert loop.answer(0.0, MID, 0.0) == (0.0, None)                # disabled: 0 %
    assert loop.enable(0.05) == (True, 'control enabled')
    assert loop.controller.resets == 1 and loop.hold == 0.433
    assert loop.answer(0.06, MID, 0.06) == (0.433, None)
    assert loop.set_setpoint(0.9) == 'refused setpoint 0.9 m: outside [0.0433, 0.8227] m'
    assert loop.set_setpoint(math.nan).startswith('refused setpoint nan m')
    assert loop.set_setpoint(0.5) is None
    assert loop.answer(0.07, MID, 0.07) == (0.5, None)
    assert loop.disable()[0] and loop.answer(0.08, MID, 0.08) == (0.0, None)


def test_leaving_the_limits_trips_and_reset_clears_the_trip():
    loop, _ = cartpole()
    loop.answer(0.0, MID, 0.0)
    loop.enable(0.0)
    u, why = loop.answer(0.01, (0.433, 0.0, math.radians(40.0), 0.0), 0.01)
    assert u == 0.0 and 'pole at 40.0 deg' in why and loop.supervisor.state == TRIPPED
    tripped, message, values = loop.diagnostics()
    assert tripped and message == why and ('state', TRIPPED) in values
    assert not loop.enable(0.02)[0]                                  # latched
    assert loop.reset() == 'controller reset; trip cleared by reset; control disabled (call enable)'
    assert loop.supervisor.state == DISABLED and loop.controller.resets == 2
    loop.answer(0.03, MID, 0.03)
    assert loop.enable(0.03)[0]
    assert loop.check_timeout(0.05) is None
    assert 'no state message' in loop.check_timeout(1.0)


def test_a_state_stamped_away_from_the_stream_trips_and_is_not_answered():
    loop, _ = cartpole()
    loop.answer(10.0, MID, 8.0)                   # a lag of 2 s, learned while disabled
    loop.enable(10.0)
    assert loop.answer(10.01, MID, 8.01) == (0.433, None)
    u, why = loop.answer(10.02, MID, 5.0)         # 3 s older than the stream: a replay
    assert u is None and why == ('state stamped +3.020 s away from the stream (max_state_age 0.5 s): '
                                 'replayed or stale data')
    assert loop.supervisor.state == TRIPPED and loop.rejected_states == 1
    assert dict(loop.diagnostics()[2])['rejected_states'] == '1'
    assert loop.last_state == MID


def test_parameter_changes_are_checked_then_applied_and_logged():
    loop, applied = cartpole()
    log = []
    assert loop.change([('gain', 3.0), ('preset', 'x'), ('state_timeout', 0.3), ('max_state_age', 1.0),
                        ('cart_max', 0.7)], log.append) is None
    assert applied == [('gain', 3.0)] and loop.supervisor.timeout == 0.3 and loop.max_state_age == 1.0
    assert loop.supervisor.limits.cart_max == 0.7
    assert log == ['gain = 3.0', 'state_timeout = 0.3', 'max_state_age = 1.0', 'cart_max = 0.7']
    assert loop.change([('Kp', 1.0)], log.append) == 'unknown parameter Kp'
    assert 'outside' in loop.change([('u_max', 150.0)], log.append)
    assert loop.change([('cart_min', 0.8)], log.append) == 'cart_min must be below cart_max'
    assert loop.supervisor.limits.cart_min == pytest.approx(0.0433)
    # the controller refuses the second: the first stays applied, the limits are not set
    log.clear()
    assert loop.change([('gain', 2.0), ('gain', 7.0), ('cart_max', 0.8)], log.append) == 'gain = 7 refused by ' \
        'the controller'
    assert log == ['gain = 2.0'] and loop.controller.gain == 2.0 and loop.supervisor.limits.cart_max == 0.7


def test_arm_loop_limits_the_angle_and_the_controller_voltage_together():
    specs = {s.name: s for s in arm_specs()}
    values = {n: s.default for n, s in specs.items()}
    loop = ArmLoop(specs, values, ArmPID(u_min=values['u_min'], u_max=values['u_max']), None)
    with pytest.raises(ValueError, match='not an arm'):
        ArmLoop.check_model(load_model('utfpr2022'))
    ArmLoop.check_model(load_model('cefetmg2024'))
    log = []
    assert loop.change([('u_min', 9.0)], log.append) == 'a lower limit must be below its upper one'
    assert loop.change([('u_max', 6.0), ('theta_max', 1.0), ('use_sim_time', True)], log.append) is None
    assert log == ['u_max = 6.0', 'theta_max = 1.0']
    assert loop.controller.u_max == 6.0 and loop.supervisor.limits.theta_max == 1.0
    assert loop.set_setpoint(1.2) == 'refused setpoint 1.2 rad: outside [-0.1745, 1.0000] rad'
    assert loop.answer(0.0, (0.0, 0.0))[1] is None
    assert loop.enable(0.0)[0] and loop.supervisor.state == RUNNING and loop.hold == 0.0
    assert loop.set_setpoint(0.5) is None
    u, why = loop.answer(0.1, (0.0, 0.0))
    assert why is None and 0.0 < u <= 6.0
    u, why = loop.answer(0.2, (1.2, 0.0))
    assert u == 0.0 and why.startswith('arm at 68.8 deg left') and loop.supervisor.state == TRIPPED
    assert dict(loop.diagnostics()[2]) == {'state': TRIPPED, 'setpoint_rad': '0.5'}
