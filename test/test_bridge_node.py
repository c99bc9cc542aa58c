"""serial_bridge on real DDS against the firmware emulator on a real pty (no mocks).

The emulator runs in the test process (so the test can look inside the "firmware" and inject
faults); the bridge is the installed executable, started as `ros2 run` would.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_bridge.emulator import FirmwareEmulator
from pend_plant.effect_spec import parse_effect
from pend_plant.model import load_model

pytestmark = pytest.mark.ros


@pytest.fixture
def emulator():
    # a viscous cart, so that a short push does not coast into the end stop
    # a viscous cart and a stiff pivot: a short push neither coasts into the end stop nor lets
    # the pole fall past the bridge's own limit check
    model = load_model('utfpr2022').with_effects(parse_effect('cart_viscous:b_v=5.0'),
                                                 parse_effect('pole_coulomb:b_c=2.0'))
    emu = FirmwareEmulator(model, [0.433, 0.0, 0.0, 0.0]).start()
    yield emu
    emu.close()


def bridge_status(diags):
    """The bridge's last DiagnosticStatus as (level, message, {key: value})."""
    for arr in reversed(diags):
        for s in arr.status:
            if s.name == 'pend_bridge: serial link':
                return s.level[0] if isinstance(s.level, bytes) else s.level, s.message, {
                    kv.key: kv.value for kv in s.values}
    return None, '', {}


def test_bridge_streams_si_states_obeys_commands_and_stops_safely(launch, probe, emulator):
    emu = emulator
    bridge = launch('pend_bridge', 'serial_bridge', {
        'port': emu.port, 'sensor_timeout': 0.5, 'command_timeout': 0.2})
    states = probe.collect(JointState, 'joint_states')
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    assert probe.spin_until(lambda: len(states) >= 20, 20), bridge.output()
    assert list(states[-1].name) == ['cart', 'pole']
    assert states[-1].position[0] == pytest.approx(0.0, abs=1e-9)   # not referenced: boot offset
    assert 'not referenced' in bridge_status(diags)[1] or probe.spin_until(
        lambda: 'not referenced' in bridge_status(diags)[1], 3)

    reply = probe.call(Trigger, '/serial_bridge/reference', Trigger.Request())
    assert reply.success, reply.message
    n = len(states)
    assert probe.spin_until(lambda: len(states) > n + 5)
    assert states[-1].position[0] == pytest.approx(0.433, abs=2e-5)     # SI, m
    assert states[-1].position[1] == pytest.approx(0.0, abs=2e-5)       # rad

    # not enabled yet: commands are not forwarded
    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 10)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 5)
    pub.publish(Float64(data=10.0))
    assert bridge.wait_for_output('pwm_cmd ignored: not enabled', 3)
    assert all(f.values[0] == 0.0 for _, f in emu.received if f.command == 'PWM')

    reply = probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=True))
    assert reply.success, reply.message
    pub.publish(Float64(data=0.0))                     # after enable the first command is 0
    probe.spin_for(0.02)
    n0 = len(states)
    x_start = states[-1].position[0]
    for _ in range(25):                                # 0.25 s of +10 % PWM at 100 Hz
        pub.publish(Float64(data=10.0))
        probe.spin_for(0.01)
    assert any(f.command == 'PWM' and f.values[0] == 10.0 for _, f in emu.received)
    probe.spin_for(0.6)                                # stop commanding
    moved = states[n0:]
    assert max(s.position[0] for s in moved) > x_start + 0.005
    t_zero, last = emu.last_pwm_command()
    assert last == 0.0
    t_last_10 = max(t for t, f in emu.received if f.command == 'PWM' and f.values[0] == 10.0)
    assert 0.0 < t_zero - t_last_10 < 0.2 + 0.15      # command_timeout plus one watchdog tick
    assert 'no pwm_cmd for 0.2 s' in bridge.output()

    # the published states are the emulator's plant, in SI, velocities by backward difference
    hist = np.array([np.r_[y, pwm] for _, y, pwm in emu.history])
    checked = 0
    for s in moved:
        err = np.abs(hist[:, 0] - s.position[0]) + np.abs(hist[:, 2] - s.position[1])
        k = int(np.argmin(err))
        assert err[k] < 4e-5
        if k > 0 and abs(hist[k, 0] - hist[k - 1, 0]) > 1e-4:   # a moving sample
            assert s.velocity[0] == pytest.approx(hist[k, 1], abs=2e-3)
            assert s.velocity[1] == pytest.approx(hist[k, 3], abs=4e-3)
            checked += 1
    assert checked >= 10

    # garbage on the line: counted on /diagnostics, the stream goes on
    probe.spin_until(lambda: bridge_status(diags)[2].get('frames_malformed') is not None, 2)
    bad0 = int(bridge_status(diags)[2]['frames_malformed'])
    emu.inject(b'<PWM#oops><INFO#1,2>\xff\xfe<GAIN#1,2')
    n = len(states)
    assert probe.spin_until(lambda: int(bridge_status(diags)[2]['frames_malformed']) >= bad0 + 3, 3)
    assert probe.spin_until(lambda: len(states) > n + 20, 3)

    # the firmware goes silent: ERROR on /diagnostics, PWM 0 and STOP sent, trip latched
    reply = probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=True))
    assert reply.success, reply.message
    # stamps come from the firmware's t_ms: uniform at Ts whatever the host's receive times
    stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states[-20:]]
    assert np.allclose(np.diff(stamps), 0.01, atol=2e-3), np.diff(stamps)
    assert reply.success, reply.message
    t_mute = emu.sim.t
    emu.mute(1.5)
    assert probe.spin_until(lambda: 'no INFO' in bridge_status(diags)[1], 3), bridge.output()
    assert bridge_status(diags)[0] == 2               # DiagnosticStatus.ERROR
    assert probe.spin_until(lambda: any(t > t_mute for t in emu.commands('STOP')), 1)
    assert [f.values[0] for t, f in emu.received if t > t_mute and f.command == 'PWM'] == [0.0]
    assert not emu.connected
    n = len(states)
    assert probe.spin_until(lambda: len(states) > n + 10, 4)          # data back...
    probe.spin_for(0.3)
    level, message, values = bridge_status(diags)
    assert values['tripped'] == 'True' and values['armed'] == 'False'   # ...motor stays off
    pub.publish(Float64(data=10.0))
    probe.spin_for(0.1)
    assert emu.last_pwm_command()[1] == 0.0
    reply = probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=True))
    assert not reply.success and 'call reset' in reply.message    # latched until reset
    reply = probe.call(Trigger, '/serial_bridge/reset', Trigger.Request())
    assert reply.success, reply.message
    assert probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=True)).success

    # Ctrl-C: PWM 0 and STOP, exit 0
    n_stop = len(emu.commands('STOP'))
    assert bridge.stop() == 0, bridge.log_path.read_text()
    assert 'sent PWM 0 and STOP' in bridge.log_path.read_text()
    probe.spin_for(0.1)
    assert len(emu.commands('STOP')) > n_stop


def set_param(probe, name, value):
    if isinstance(value, str):
        v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    elif isinstance(value, list):
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=value)
    else:
        v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    req = SetParameters.Request(parameters=[Parameter(name=name, value=v)])
    return probe.call(SetParameters, '/serial_bridge/set_parameters', req).results[0]


def test_emulator_executable_and_a_bridge_started_without_port(launch, probe, tmp_path):
    link = str(tmp_path / 'due')
    emu = launch('pend_bridge', 'firmware_emulator', args=['--link', link])
    assert emu.wait_for_output('serving on', 20), emu.output()
    bridge = launch('pend_bridge', 'serial_bridge', {'auto_enable': True})
    states = probe.collect(JointState, 'joint_states')
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    assert probe.spin_until(lambda: 'no port' in bridge_status(diags)[1], 10), bridge.output()
    assert bridge_status(diags)[0] == 2
    assert not states

    bad = set_param(probe, 'sensor_timeout', math.nan)
    assert not bad.successful and 'nan' in bad.reason
    bad = set_param(probe, 'gains', [1.0, 2.0, 3.0])
    assert not bad.successful and 'gains must be 8' in bad.reason
    ok = set_param(probe, 'port', link)
    assert ok.successful, ok.reason
    assert probe.spin_until(lambda: len(states) >= 20, 10), bridge.output()
    assert probe.spin_until(lambda: 'CONNECTED' in bridge_status(diags)[2].get(
        'firmware_flags', ''), 5), bridge_status(diags)
    assert bridge_status(diags)[2]['protocol_firmware'] == '2'

    # the firmware's own cascade PI-DF: set-point over ROS (m -> SPX %), switched on by service
    assert probe.call(Trigger, '/serial_bridge/reference', Trigger.Request()).success
    sp = probe.node.create_publisher(Float64, 'setpoint', 10)
    assert probe.spin_until(lambda: sp.get_subscription_count() > 0, 5)
    sp.publish(Float64(data=0.52))
    reply = probe.call(SetBool, '/serial_bridge/onboard_control', SetBool.Request(data=True))
    assert reply.success, reply.message
    probe.spin_for(2.5)
    assert states[-1].position[0] == pytest.approx(0.52, abs=0.02)
    assert max(abs(s.position[1]) for s in states[-50:]) < 0.02
    assert 'CONTROL_ON' in bridge_status(diags)[2]['firmware_flags']

    reply = probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=False))
    assert reply.success, reply.message
    assert emu.stop() == 0
    assert probe.spin_until(lambda: bridge_status(diags)[0] == 2, 5)   # link or data lost
