"""Controller nodes on real DDS: balancing with plant_sim, live parameters, safety stops."""
import math
import os
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

pytestmark = pytest.mark.ros


class Probe:
    """The test's own node: listens to pwm_cmd, joint_states and /diagnostics, calls services."""

    def __init__(self, controller):
        rclpy.init()
        self.node = rclpy.create_node('probe')
        self.controller = controller
        self.pwm = []            # (monotonic time, value)
        self.states = []         # (time, x, theta)
        self.stamps = []         # the states' header stamps, s
        self.diag = []           # DiagnosticStatus of the controller
        self.clients = {}
        self.node.create_subscription(Float64, 'pwm_cmd', self._on_pwm, 50)
        self.node.create_subscription(JointState, 'joint_states', self._on_state, 50)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50)
        self.state_pub = self.node.create_publisher(JointState, 'joint_states', 10)
        self.setpoint_pub = self.node.create_publisher(Float64, 'setpoint', 10)

    def _on_pwm(self, msg):
        self.pwm.append((time.monotonic(), msg.data))

    def _on_state(self, msg):
        i, j = msg.name.index('cart'), msg.name.index('pole')
        self.states.append((time.monotonic(), msg.position[i], msg.position[j]))
        self.stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def _on_diag(self, msg):
        self.diag += [s for s in msg.status if s.name.startswith(self.controller)]

    def spin(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.01)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def spin_simulated(self, seconds, wall_timeout=120.0):
        """Spin until the states' stamps have advanced ``seconds`` (plant_sim's simulated time)."""
        end = self.stamps[-1] + seconds
        assert self.spin(wall_timeout, until=lambda: self.stamps[-1] >= end), 'the simulated time stopped'

    def simulated_run(self, after):
        """The states (stamp, x, theta) stamped after ``after`` s."""
        return [(t, x, th) for t, (_, x, th) in zip(self.stamps, self.states) if t > after]

    def call(self, srv_type, name, request, timeout=10.0):
        if name not in self.clients:      # one client per service, kept: no re-discovery race
            self.clients[name] = self.node.create_client(srv_type, name)
            assert self.clients[name].wait_for_service(timeout_sec=timeout), f'no service {name}'
            self.spin(0.2)
        future = self.clients[name].call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        assert future.done(), f'{name} did not answer'
        return future.result()

    def enable(self, on=True):
        return self.call(SetBool, f'/{self.controller}/enable', SetBool.Request(data=on))

    def set_param(self, name, value, node=None):
        """One parameter through the real SetParameters service; returns its SetParametersResult."""
        v = ParameterValue()
        if isinstance(value, str):
            v.type, v.string_value = ParameterType.PARAMETER_STRING, value
        elif isinstance(value, (list, tuple)):
            v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [float(a) for a in value]
        else:
            v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
        req = SetParameters.Request(parameters=[Parameter(name=name, value=v)])
        return self.call(SetParameters, f'/{node or self.controller}/set_parameters', req).results[0]

    def start_tilted(self, theta):
        """Enable control with plant_sim resting upright, then tilt the pole to theta (rad):
        changing plant_sim's initial_state resets the simulated plant there."""
        # the controller answers each state with a (zero) command once it hears the plant
        assert self.spin(15.0, until=lambda: len(self.pwm) > 5), 'no pwm_cmd'
        ok = self.enable()
        assert ok.success, ok.message
        result = self.set_param('initial_state', [-1.0, 0.0, theta, 0.0], node='plant_sim')
        assert result.successful, result.reason
        assert self.spin(15.0, until=lambda: self.stamps), 'no joint_states'

    def publish_state(self, x, theta, xd=0.0, thd=0.0):
        msg = JointState()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.name = ['cart', 'pole']
        msg.position = [x, theta]
        msg.velocity = [xd, thd]
        msg.effort = [0.0, 0.0]
        self.state_pub.publish(msg)

    def close(self):
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def probe_factory():
    made = []

    def make(controller):
        p = Probe(controller)
        made.append(p)
        return p
    yield make
    for p in made:
        p.close()


def test_plant_sim_and_cascade_balance_for_20_s(launch, probe_factory):
    # On the plant's simulated time, the plant in lockstep: a stall of this machine pauses the
    # experiment instead of tripping the controller's 0.1 s state timeout (on wall time a 110 ms
    # stall of plant_sim tripped it once and the pole fell). The 20 s are simulated seconds,
    # counted from the states' stamps; the run is the same however the machine is loaded.
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'lockstep': True,
                                       'publish_clock': True, 'watchdog_timeout': 5.0})
    ctrl = launch('pend_control', 'cascade_pidf', {'preset': 'armax_rootlocus', 'use_sim_time': True})
    probe = probe_factory('cascade_pidf')
    probe.start_tilted(0.05)
    t0 = probe.stamps[-1]
    probe.spin_simulated(10.0)
    # a gain changed live: accepted, the plant is not reset and keeps balancing
    result = probe.set_param('outer.Kp', 0.07)
    assert result.successful, result.reason
    probe.spin_simulated(10.0)
    run = probe.simulated_run(t0)
    assert run[-1][0] - t0 > 19.5
    assert max(abs(th) for _, _, th in run) < math.radians(10), ctrl.output()
    assert abs(run[-1][2]) < math.radians(2)
    assert all(0.0433 < x < 0.8227 for _, x, _ in run)
    assert not [d for d in probe.diag if d.level == DiagnosticStatus.ERROR]
    assert 'outer.Kp = 0.07' in ctrl.output()


@pytest.mark.parametrize('kind', ['lqr', 'smc'])
def test_lqr_and_smc_nodes_balance_plant_sim(launch, probe_factory, kind):
    from ament_index_python.packages import get_package_share_directory
    config = os.path.join(get_package_share_directory('pend_control'), 'config', f'{kind}.yaml')
    # simulated time and lockstep, as above: the 5 s are the plant's, whatever the load
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'lockstep': True,
                                       'publish_clock': True, 'watchdog_timeout': 5.0})
    ctrl = launch('pend_control', kind, args=['--ros-args', '--params-file', config, '-p', 'use_sim_time:=true'])
    probe = probe_factory(kind)
    probe.start_tilted(0.05)
    t0 = probe.stamps[-1]
    probe.spin_simulated(5.0)
    run = probe.simulated_run(t0)
    assert run[-1][0] - t0 > 4.9
    assert max(abs(th) for _, _, th in run) < math.radians(6), ctrl.output()
    assert abs(run[-1][2]) < math.radians(2)


def test_gain_changes_take_effect_at_once_and_bad_values_are_refused(launch, probe_factory):
    # no inner integral: for a constant lean the command is exactly -Kp * theta[%]
    ctrl = launch('pend_control', 'cascade_pidf', {'preset': 'armax_rootlocus', 'inner.Ki': 0.0,
                                                   'state_timeout': 5.0})
    probe = probe_factory('cascade_pidf')
    theta = math.radians(0.5)
    theta_pct = 0.5 / 180 * 100

    def feed(seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            probe.publish_state(0.433, theta)
            probe.spin(0.01)
    feed(15.0, until=lambda: len(probe.pwm) > 20)          # the node is up and hears us
    assert probe.pwm and all(u == 0.0 for _, u in probe.pwm)        # starts disabled: 0 %
    assert probe.enable().success, ctrl.output()
    feed(0.3)
    before = probe.pwm[-1][1]
    assert before == pytest.approx(95.7 * theta_pct, rel=1e-6)
    result = probe.set_param('inner.Kp', -200.0)
    assert result.successful, result.reason
    t_set = time.monotonic()
    feed(0.1)
    after = [u for t, u in probe.pwm if t > t_set]
    assert after and after[0] == pytest.approx(200.0 * theta_pct, rel=1e-6)   # the very next one
    # refused by the declared range and type (rclpy) or by the node's own check, with a reason
    for name, value, why in [('inner.Kp', math.nan, 'nan'), ('inner.Kp', math.inf, 'inf'),
                             ('u_max', 150.0, '150'), ('inner.Tf', 0.001, 'inner.Tf'),
                             ('inner.Kp', 'fast', 'type'), ('cart_min', 0.85, 'cart_min')]:
        result = probe.set_param(name, value)
        assert not result.successful, (name, value)
        assert why in result.reason, result.reason
    feed(0.1)
    assert probe.pwm[-1][1] == pytest.approx(200.0 * theta_pct, rel=1e-6)     # the accepted gain


def test_leaving_the_limits_or_losing_states_stops_the_motor(launch, probe_factory):
    ctrl = launch('pend_control', 'cascade_pidf', {'state_timeout': 0.2})
    probe = probe_factory('cascade_pidf')

    def feed(seconds, x, theta, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            probe.publish_state(x, theta)
            probe.spin(0.01)
    feed(15.0, 0.433, 0.03, until=lambda: len(probe.pwm) > 20)
    probe.enable(False)                                             # connects the clients
    probe.call(Trigger, '/cascade_pidf/reset', Trigger.Request())
    feed(0.3, 0.433, 0.03)
    assert probe.enable().success
    feed(0.3, 0.433, 0.03)
    assert abs(probe.pwm[-1][1]) > 1.0                              # the motor is driven
    t_out = time.monotonic()
    feed(0.5, 0.433, math.radians(40.0))                            # beyond +-36 deg
    after = [u for t, u in probe.pwm if t > t_out]
    assert after and all(u == 0.0 for u in after[1:])
    assert probe.spin(2.0, until=lambda: any(d.level == DiagnosticStatus.ERROR and 'pole' in d.message
                                             for d in probe.diag))
    assert ctrl.wait_for_output('control stopped: pole at 40.0 deg', 2.0)
    feed(0.3, 0.433, 0.03)                                          # back inside: stays off
    # (the first command after t_out may answer a state sent before it, as above)
    assert all(u == 0.0 for u in [u for t, u in probe.pwm if t > t_out][1:])
    # reset clears the trip, enable again, then the state messages stop
    assert probe.call(Trigger, '/cascade_pidf/reset', Trigger.Request()).success
    assert probe.enable().success
    feed(0.3, 0.433, 0.03)
    assert abs(probe.pwm[-1][1]) > 1.0
    probe.diag.clear()
    t_quiet = time.monotonic()
    assert probe.spin(3.0, until=lambda: any(d.level == DiagnosticStatus.ERROR
                                             and 'no state message' in d.message for d in probe.diag))
    assert [u for t, u in probe.pwm if t > t_quiet] == [0.0]           # one stop command
    assert ctrl.wait_for_output('control stopped: no state message', 2.0)
    refused = probe.enable()
    assert not refused.success and 'call reset' in refused.message     # the trip latches
    assert probe.call(Trigger, '/cascade_pidf/reset', Trigger.Request()).success
    refused = probe.enable()
    assert not refused.success and 'no recent state' in refused.message
