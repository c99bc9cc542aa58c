"""The safety chain across processes (issue 9, section 3): real nodes, real DDS, a real pty.

Each fault ends with the motor at 0 % within one period of the rule that catches it, and a trip
that only an explicit reset clears.
"""
import math
import signal
import time

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_bridge.emulator import FirmwareEmulator
from pend_bridge.protocol import HEARTBEAT_TIMEOUT, Flags
from pend_plant.effect_spec import parse_effect
from pend_plant.model import load_model

pytestmark = pytest.mark.ros


def state_msg(probe, x, theta, age=0.0):
    msg = JointState()
    stamp = probe.node.get_clock().now().nanoseconds - int(age * 1e9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.name = ['cart', 'pole']
    msg.position = [x, theta]
    msg.velocity = [0.0, 0.0]
    return msg


def test_controller_nan_stale_latch_and_signals(launch, probe):
    pwm = probe.collect(Float64, 'pwm_cmd')
    states = probe.node.create_publisher(JointState, 'joint_states', 10)
    lean = math.radians(1.0)

    def feed(seconds, theta=lean, age=0.0, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            states.publish(state_msg(probe, 0.433, theta, age))
            probe.spin_for(0.01)

    def first_zero(n):
        return next(k for k in range(n, len(pwm)) if pwm[k].data == 0.0)

    def zero_at_once(n):
        # the answer to the faulty state is 0 %; at most one earlier answer may still be in
        # flight (the probe published states right before it)
        probe.spin_until(lambda: any(m.data == 0.0 for m in pwm[n:]), 2)
        return any(m.data == 0.0 for m in pwm[n:n + 2])

    for sig in (signal.SIGTERM, signal.SIGINT):
        ctrl = launch('pend_control', 'cascade_pidf', {'state_timeout': 0.5})
        pwm.clear()
        feed(20.0, until=lambda: len(pwm) > 5)
        assert pwm, ctrl.output()
        assert probe.call(SetBool, '/cascade_pidf/enable', SetBool.Request(data=True)).success
        feed(0.2)
        assert abs(pwm[-1].data) > 1.0
        if sig == signal.SIGTERM:
            # a NaN state: 0 % at once (the very answer to it), tripped, latched
            n = len(pwm)
            states.publish(state_msg(probe, 0.433, math.nan))
            assert zero_at_once(n)
            feed(0.2)
            assert all(m.data == 0.0 for m in pwm[first_zero(n):])
            reply = probe.call(SetBool, '/cascade_pidf/enable', SetBool.Request(data=True))
            assert not reply.success and 'call reset' in reply.message
            assert probe.call(Trigger, '/cascade_pidf/reset', Trigger.Request()).success
            assert probe.call(SetBool, '/cascade_pidf/enable', SetBool.Request(data=True)).success
            feed(0.2)
            assert abs(pwm[-1].data) > 1.0
            # a state stamped 5 s ago (a replay): rejected and tripped, 0 % at once
            n = len(pwm)
            states.publish(state_msg(probe, 0.433, lean, age=5.0))
            assert zero_at_once(n)
            assert ctrl.wait_for_output('replayed or stale data', 2)
            feed(0.2)
            assert all(m.data == 0.0 for m in pwm[first_zero(n):])
            assert probe.call(Trigger, '/cascade_pidf/reset', Trigger.Request()).success
            assert probe.call(SetBool, '/cascade_pidf/enable', SetBool.Request(data=True)).success
            feed(0.2)
            assert abs(pwm[-1].data) > 1.0
        # the signal: the last word on pwm_cmd is 0 %, exit code 0
        n = len(pwm)
        assert ctrl.stop(sig) == 0, ctrl.output()
        probe.spin_for(0.2)
        log = ctrl.log_path.read_text()
        assert len(pwm) > n and pwm[-1].data == 0.0, log
        assert 'published pwm_cmd 0 %' in log


def test_controller_refuses_flipped_gain_signs_and_wide_angle_limits(launch, probe):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    launch('pend_control', 'cascade_pidf')

    def set_param(name, value):
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        req = SetParameters.Request(parameters=[Parameter(name=name, value=v)])
        return probe.call(SetParameters, '/cascade_pidf/set_parameters', req).results[0]
    for name, value in [('inner.Kp', 95.7), ('outer.Kp', -0.1), ('inner.Ki', 10.0),
                        ('theta_max', math.radians(60))]:
        result = set_param(name, value)
        assert not result.successful, name
        # refused by the declared range (rclpy says so; the descriptor's text says why)
        assert 'out of range' in result.reason or 'feedback' in result.reason, result.reason
    assert set_param('inner.Kp', -90.0).successful


@pytest.fixture
def emulator(tmp_path):
    # a viscous cart and a stiff pivot (the pole stays up without a controller): the motor can
    # run open loop inside the limits, so only the fault under test stops it
    model = load_model('utfpr2022').with_effects(parse_effect('cart_viscous:b_v=2.0'),
                                                 parse_effect('pole_coulomb:b_c=2.0'))
    emu = FirmwareEmulator(model, [0.433, 0.0, 0.0, 0.0], link=str(tmp_path / 'due')).start()
    yield emu
    emu.close()


def srv(probe, name, data=None):
    if data is None:
        return probe.call(Trigger, f'/serial_bridge/{name}', Trigger.Request())
    return probe.call(SetBool, f'/serial_bridge/{name}', SetBool.Request(data=data))


def pwm_after(emu, t):
    return [f.values[0] for tt, f in emu.received if tt > t and f.command == 'PWM']


def stopped_within(emu, t0, limit=HEARTBEAT_TIMEOUT + 0.02):
    """The firmware's PWM reached 0 within ``limit`` s of firmware time after ``t0`` (its INFO
    history: seq k is the sample at k Ts)."""
    deadline = time.monotonic() + 3
    while emu.pwm != 0.0 and time.monotonic() < deadline:
        time.sleep(0.005)
    stops = [seq * emu.Ts for seq, _, p in emu.history if seq * emu.Ts >= t0 and p == 0.0]
    return bool(stops) and stops[0] - t0 <= limit


def test_bridge_second_line_of_defence(launch, probe, emulator):
    emu = emulator
    # sensor_timeout 0.5 s: the emulator shares this process with the probe, and on a loaded
    # machine INFO gaps of 0.1 s happen (the sensor-loss rule is tested in test_bridge_node.py)
    bridge = launch('pend_bridge', 'serial_bridge', {'port': emu.link, 'auto_enable': True,
                                                     'reconnect_period': 0.2,
                                                     'sensor_timeout': 0.5})
    states = probe.collect(JointState, 'joint_states')
    assert probe.spin_until(lambda: len(states) > 10, 20), bridge.output()
    assert srv(probe, 'reference').success
    cmd = probe.node.create_publisher(Float64, 'pwm_cmd', 10)
    assert probe.spin_until(lambda: cmd.get_subscription_count() > 0, 5)

    def drive(u, seconds=0.1):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            cmd.publish(Float64(data=u))
            probe.spin_for(0.01)

    sign = [1.0]

    def run_motor():
        # 0 first (the rule after enable), then +-5 % in turn: the cart stays mid-rail
        drive(0.0, 0.05)
        sign[0] = -sign[0]
        drive(5.0 * sign[0], 0.1)
        assert probe.spin_until(lambda: emu.pwm == 5.0 * sign[0], 1), bridge.output()

    # armed by auto_enable; the first command must be 0: a running 20 % is held at 0
    drive(20.0, 0.2)
    assert set(pwm_after(emu, 0.0)) <= {0.0}
    run_motor()

    # a second node publishes pwm_cmd: motor stopped within a watchdog tick, tripped
    t0 = emu.sim.t
    other = probe.node.create_publisher(Float64, 'pwm_cmd', 10)
    assert probe.spin_until(lambda: not emu.connected, 2), bridge.output()
    assert emu.last_pwm_command()[1] == 0.0 and emu.commands('STOP')[-1] >= t0
    assert 'nodes publish pwm_cmd' in bridge.output()
    probe.node.destroy_publisher(other)
    probe.spin_for(0.3)
    drive(5.0, 0.1)
    assert emu.last_pwm_command()[1] == 0.0                     # latched
    assert not srv(probe, 'enable', True).success
    assert srv(probe, 'reset').success and srv(probe, 'enable', True).success

    # a NaN command: 0 % at once, tripped
    run_motor()
    cmd.publish(Float64(data=math.nan))
    assert probe.spin_until(lambda: not emu.connected, 1)
    assert emu.last_pwm_command()[1] == 0.0 and emu.pwm == 0.0
    assert bridge.wait_for_output('non-finite pwm_cmd nan', 1)
    assert srv(probe, 'reset').success and srv(probe, 'enable', True).success

    # the cable is pulled while the motor runs: the firmware's heartbeat stops it; the bridge
    # trips and, plugged back in, reconnects but does not re-arm (auto_enable is spent)
    run_motor()
    t0 = emu.sim.t
    emu.unplug()
    assert stopped_within(emu, t0)        # the PWM watchdog (0.1 s) or the heartbeat (0.3 s)
    assert probe.spin_until(lambda: emu.host_lost, 1)
    assert bridge.wait_for_output('serial link lost', 3)
    emu.replug()
    n = len(states)
    assert probe.spin_until(lambda: len(states) > n + 30, 10), bridge.output()
    drive(0.0, 0.05)
    drive(5.0, 0.2)
    assert not emu.connected and emu.pwm == 0.0
    assert not srv(probe, 'enable', True).success               # reset first
    assert srv(probe, 'reset').success and srv(probe, 'enable', True).success
    assert not emu.host_lost and emu.connected

    # kill -9 the bridge while the motor runs: the firmware stops within HEARTBEAT_TIMEOUT
    run_motor()
    t0 = emu.sim.t
    bridge.stop(signal.SIGKILL)
    assert stopped_within(emu, t0)
    assert probe.spin_until(lambda: emu.host_lost, 1) and not emu.flags & Flags.CONNECTED


def test_bridge_refuses_a_v1_firmware_by_name(launch, probe):
    with FirmwareEmulator('utfpr2022', protocol=1).start() as emu:
        bridge = launch('pend_bridge', 'serial_bridge', {'port': emu.port, 'auto_enable': True})
        assert bridge.wait_for_output('firmware speaks protocol v1', 20), bridge.output()
        reply = srv(probe, 'enable', True)
        assert not reply.success and 'protocol v1' in reply.message
        assert not [f for _, f in emu.received if f.command == 'START']


def test_replay_with_live_control_next_to_a_running_plant_refuses_before_publishing(launch, probe,
                                                                                      tmp_path):
    """A replay told to publish on the live names (live_control) next to plant_sim: it looks for a
    live plant long enough for DDS discovery, refuses (exit 2), and not one recorded command
    reaches /pwm_cmd. (Checked at once, it saw no plant yet and its first messages went out.)"""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    F64 = ts.types['std_msgs/msg/Float64']
    bag = tmp_path / 'bag'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection('/pwm_cmd', F64.__msgtype__, typestore=ts)
        for k in range(300):
            w.write(conn, 1_700_000_000_000_000_000 + k * 10_000_000,
                    ts.serialize_cdr(F64(5.0), F64.__msgtype__))
    launch('pend_plant', 'plant_sim')
    cmds = probe.collect(Float64, 'pwm_cmd')
    assert probe.spin_until(lambda: probe.node.count_publishers('/joint_states') > 0, 15)
    rep = launch('pend_id', 'replay', {'bag': str(bag), 'live_control': True, 'delay': 0.0})
    assert rep.proc.wait(timeout=30) == 2, rep.output()
    assert 'live_control refused' in rep.output()
    probe.spin_for(0.5)
    assert cmds == []
