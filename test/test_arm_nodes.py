"""The helicopter arm on real DDS: plant_sim serving cefetmg2024 with the arm's PID and state feedback.

plant_sim runs at 20 Hz of wall time with Ts = 0.1 s per tick (twice real time: the controllers
step on each state message, so the loop is the same, only faster). Waits are on conditions.
"""
import math
import signal

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

pytestmark = pytest.mark.ros

SIM = {'model': 'cefetmg2024', 'rate_hz': 20.0, 'watchdog_timeout': 1.0}
# Generous silences before the safety stops act: the shared test machine stalls processes for
# tenths of a second; the trips themselves are what the tests check.
CTRL = {'state_timeout': 1.0}


def _set(probe, node, name, value):
    v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    req = SetParameters.Request(parameters=[Parameter(name=name, value=v)])
    return probe.call(SetParameters, f'/{node}/set_parameters', req).results[0]


def _arm(states):
    return states[-1].position[0] if states else float('nan')


def _start(probe, node, setpoint, *procs):
    """Wait for the loop to be up, enable the controller and send the set-point (rad)."""
    states = probe.collect(JointState, 'joint_states')
    volts = probe.collect(Float64, 'voltage_cmd')
    assert probe.spin_until(lambda: len(volts) > 5 and len(states) > 5, 60), \
        (len(states), len(volts), [p.output() for p in procs])
    assert list(states[-1].name) == ['arm']
    assert probe.call(SetBool, f'/{node}/enable', SetBool.Request(data=True)).success
    pub = probe.node.create_publisher(Float64, 'setpoint', 10)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 30), [p.output() for p in procs]
    pub.publish(Float64(data=setpoint))
    return states, volts


def test_arm_pid_lifts_the_arm_to_45_deg_and_a_crash_stops_the_motor(launch, probe):
    sim = launch('pend_plant', 'plant_sim', SIM)
    ctrl = launch('pend_control', 'arm_pid', CTRL)
    states, volts = _start(probe, 'arm_pid', math.radians(45.0), sim, ctrl)
    # 45 deg from hanging: settled within 0.5 deg (about 6 s of simulated time for the PID)
    assert probe.spin_until(lambda: abs(_arm(states) - math.radians(45)) < math.radians(0.5)
                            and len(states) > 120, 60), (ctrl.output(), _arm(states))
    assert all(0.0 <= m.data <= 8.5 for m in volts)
    assert max(m.data for m in volts) > 6.0
    # refused parameter says why; an accepted one applies live
    bad = _set(probe, 'arm_pid', 'Kp', -1.0)
    assert not bad.successful and 'range' in bad.reason
    assert _set(probe, 'arm_pid', 'Ki', 4.0).successful
    assert probe.spin_until(lambda: 'Ki = 4.0' in ctrl.output(), 10)
    # the controller is killed: plant_sim's watchdog zeroes the voltage, the arm falls
    ctrl.stop(signal.SIGKILL)
    assert probe.spin_until(lambda: _arm(states) < math.radians(10), 30), sim.output()
    assert 'no voltage_cmd' in sim.output()


def test_arm_state_feedback_tracks_and_trips_when_the_plant_is_lost(launch, probe):
    sim = launch('pend_plant', 'plant_sim', SIM)
    ctrl = launch('pend_control', 'arm_state_feedback', CTRL)
    diag = probe.collect(DiagnosticArray, '/diagnostics')
    states, volts = _start(probe, 'arm_state_feedback', math.radians(45.0), sim, ctrl)
    assert probe.spin_until(lambda: abs(_arm(states) - math.radians(45)) < math.radians(0.5)
                            and len(states) > 120, 60), (ctrl.output(), _arm(states))
    assert all(0.0 <= m.data <= 8.5 for m in volts)
    # a live redesign is accepted and keeps the loop
    assert _set(probe, 'arm_state_feedback', 'settling_time', 2.5).successful
    assert probe.spin_until(lambda: 'redesigned' in ctrl.output(), 10)
    # the plant stops: the controller trips on the silence, sends 0 V and reports ERROR, latched
    sim.stop(signal.SIGKILL)
    assert probe.spin_until(lambda: 'control stopped' in ctrl.output(), 10), ctrl.output()
    assert probe.spin_until(lambda: volts and volts[-1].data == 0.0, 5)

    def errors():
        return [s for d in diag for s in d.status
                if s.name.startswith('arm_state_feedback') and s.level == DiagnosticStatus.ERROR]
    assert probe.spin_until(lambda: errors(), 5)
    # a refused enable after an accepted one is answered, and the trip stays latched (it once
    # raised in the node: its reply was logged from one call site at two severities)
    refused = probe.call(SetBool, '/arm_state_feedback/enable', SetBool.Request(data=True))
    assert not refused.success and 'call reset before enable' in refused.message, refused.message
    assert probe.spin_until(lambda: 'call reset before enable' in ctrl.output(), 5), ctrl.output()
    reply = probe.call(Trigger, '/arm_state_feedback/reset', Trigger.Request())
    assert reply.success and 'disabled' in reply.message
