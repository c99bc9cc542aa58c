"""identifier, recorder and replay as real nodes on real DDS, with plant_sim and real rosbag2 bags."""
import math
import signal
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters as SetParams
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from pend_id.bagfile import bag_info, read_messages
from pend_id.data import load_runs

pytestmark = pytest.mark.ros

ROBUST = {'sensor_timeout': 2.0, 'command_timeout': 2.0}
"""The test machine is shared: a node may stall for half a second; the safety stops get their own test."""


def statuses(diags, name):
    return [s for d in diags for s in d.status if s.name == name]


def start(probe, timeout=15.0):
    """Start the experiment, retried until the identifier has heard the plant (discovery takes a moment).
    The plants start exactly upright at rest and nothing moves them before the start: no reset, whose
    states from before it may still be queued in the identifier when the start comes."""
    end = time.monotonic() + timeout
    while True:
        reply = probe.call(Trigger, 'start', Trigger.Request())
        if reply.success or time.monotonic() > end:
            return reply
        probe.spin_for(0.2)


def ended(probe, diags, timeout=15.0, before=0):
    """The status of the experiment that ends after ``before`` others have."""
    def done():
        return [s for s in statuses(diags, 'identifier: experiment') if 'experiment ended' in s.message]
    assert probe.spin_until(lambda: len(done()) > before, timeout)
    return done()[-1]


def only_bag(folder):
    bags = [p for p in Path(folder).iterdir() if (p / 'metadata.yaml').exists()]
    assert len(bags) == 1, bags
    return bags[0]


def test_unconditioned_prmls_stops_at_the_limits_with_zero_pwm(launch, probe, tmp_path):
    # exactly upright at rest until the excitation starts, however long reset -> start takes
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0]})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'excitation': 'prmls',
                                           'duration': 10.0, 'amplitude': 100.0, 'levels': 2, 'min_hold': 0.3,
                                           'storage': 'sqlite3', 'tail': 0.3, **ROBUST})
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    cmds = probe.collect(Float64, 'pwm_cmd')
    for service in ('fit', 'diagnose', 'stop'):
        reply = probe.call(Trigger, service, Trigger.Request())
        assert not reply.success and ('no recording' in reply.message or 'no experiment' in reply.message)
    assert start(probe).success, idn.output()
    last = ended(probe, diags, timeout=12.0)
    assert 'operating limits' in last.message and last.level == DiagnosticStatus.WARN, last.message
    assert 'experiment stopped: operating limits' in idn.output()
    probe.spin_for(0.3)
    assert cmds and cmds[-1].data == 0.0
    bag = only_bag(tmp_path)
    assert bag_info(bag)['storage'] == 'sqlite3'
    values = [m.data for _, _, _, m in read_messages(bag, ['pwm_cmd'])]
    halt = values.index(0.0)                              # the halt is in the bag (recorded tail)
    assert halt > 5 and set(values[:halt]) <= {-100.0, 100.0} and set(values[halt:]) == {0.0}
    # parameter refused with a reason
    req = SetParams.Request(parameters=[Parameter('amplitude', value=math.nan).to_parameter_msg()])
    res = probe.call(SetParams, '/identifier/set_parameters', req)
    assert not res.results[0].successful and res.results[0].reason


def test_sensor_loss_and_sigterm_stop_the_motor_and_close_the_bag(launch, probe, tmp_path):
    # the plant does not hear the commands (remapped away): it stays upright and the experiment runs
    # until the sensor is lost, however late the test reacts on a loaded machine
    sim = launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0]},
                 args=['--ros-args', '-r', 'pwm_cmd:=pwm_unheard'])
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path / 'a'), 'excitation': 'prmls',
                                           'amplitude': 5.0, 'duration': 20.0, 'sensor_timeout': 0.5,
                                           'tail': 0.0})
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    cmds = probe.collect(Float64, 'pwm_cmd')
    assert start(probe).success, idn.output()
    assert probe.spin_until(lambda: len(cmds) > 20, 10)
    sim.proc.send_signal(signal.SIGSTOP)                  # the plant goes silent
    try:
        last = ended(probe, diags, timeout=10.0)
    finally:
        sim.proc.send_signal(signal.SIGCONT)
    assert 'no joint_states' in last.message and last.level == DiagnosticStatus.ERROR, last.message
    assert cmds[-1].data == 0.0
    assert load_runs(only_bag(tmp_path / 'a'))            # what was recorded before the loss is usable
    # a second experiment, ended by SIGTERM: 0 % published, bag closed
    assert all(r.successful for r in probe.call(SetParams, '/identifier/set_parameters', SetParams.Request(
        parameters=[Parameter('bag_folder', value=str(tmp_path / 'b')).to_parameter_msg(),
                    Parameter('sensor_timeout', value=ROBUST['sensor_timeout']).to_parameter_msg()])).results)
    assert start(probe).success
    n = len(cmds)
    assert probe.spin_until(lambda: len(cmds) > n + 30, 10)
    assert idn.stop(signal.SIGTERM) == 0
    probe.spin_for(0.3)
    assert cmds[-1].data == 0.0
    bag = only_bag(tmp_path / 'b')
    assert not any(p.name.startswith('.') for p in bag.iterdir())
    assert bag_info(bag)['topics']['/joint_states']['count'] > 30
    assert 'node shutting down' in Path(idn.log_path).read_text()


def test_recorder_sigterm_then_replay_at_recorded_timing(launch, probe, tmp_path):
    bag = tmp_path / 'rec'
    rec = launch('pend_id', 'recorder', {'topics': ['pwm_cmd'], 'bag': str(bag), 'storage': 'sqlite3'})
    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 1000)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 15), rec.output()
    probe.spin_for(0.5)
    for k in range(150):                                             # 1.5 s at 100 Hz
        pub.publish(Float64(data=float(k)))
        probe.spin_for(0.01)
    probe.spin_for(0.3)
    assert rec.stop(signal.SIGTERM) == 0
    assert 'bag closed' in Path(rec.log_path).read_text()
    values = [m.data for _, _, _, m in read_messages(bag)]
    assert values == [float(k) for k in range(150)]
    assert not any(p.name.startswith('.') for p in bag.iterdir())
    probe.node.destroy_publisher(pub)

    got, stamps = [], []
    sub = probe.node.create_subscription(Float64, '/replay/pwm_cmd', lambda m, info: (got.append(m.data), stamps.append(
        info['source_timestamp'])), 1000)

    def replay(params):
        # started without a bag, then given one once it is up: its publisher appears in a running
        # DDS participant and is matched within the delay (a node starting up may need longer)
        rep = launch('pend_id', 'replay', dict(params, delay=2.0))
        res = probe.call(SetParams, '/replay/set_parameters', SetParams.Request(parameters=[
            Parameter('bag', value=str(bag)).to_parameter_msg()]))
        assert res.results[0].successful, res.results[0].reason
        assert probe.spin_until(lambda: sub.get_publisher_count() > 0, 10), rep.output()
        return rep

    rep = replay({'rate': 2.0})
    assert probe.spin_until(lambda: rep.proc.poll() is not None and len(got) >= 150, 20), rep.output()
    probe.spin_for(0.2)
    assert got == values                                             # same messages, same order
    mean_dt = (stamps[-1] - stamps[0]) * 1e-9 / (len(stamps) - 1)  # as sent
    assert 0.005 / 2 < mean_dt < 0.005 * 2                           # recorded 10 ms apart, rate 2
    assert rep.proc.returncode == 0 and 'replay pass 1 done: 150 messages' in rep.output(), rep.output()
    # loop, and parameters changed while playing
    got.clear()
    rep = replay({'rate': 10.0, 'loop': True})
    assert probe.spin_until(lambda: len(got) >= 400, 20), rep.output()
    assert got[:300] == values + values                              # the bag again from its start
    res = probe.call(SetParams, '/replay/set_parameters', SetParams.Request(parameters=[
        Parameter('rate', value=0.0).to_parameter_msg()]))
    assert not res.results[0].successful and 'rate' in res.results[0].reason
    res = probe.call(SetParams, '/replay/set_parameters', SetParams.Request(parameters=[
        Parameter('loop', value=False).to_parameter_msg()]))
    assert res.results[0].successful
    assert rep.proc.wait(timeout=10) == 0                            # ends with the current pass
    bad = launch('pend_id', 'replay', {'bag': str(tmp_path / 'missing')})
    assert bad.proc.wait(timeout=20) == 2 and 'no metadata.yaml' in bad.output()


def test_recorder_survives_sigkill_except_the_last_second(launch, probe, tmp_path):
    bag = tmp_path / 'killed'
    rec = launch('pend_id', 'recorder', {'topics': ['pwm_cmd'], 'bag': str(bag), 'storage': 'mcap',
                                         'chunk_duration': 0.5})
    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 1000)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 15), rec.output()
    probe.spin_for(0.5)
    n = 300
    for k in range(n):                                               # 3 s at 100 Hz
        pub.publish(Float64(data=float(k)))
        probe.spin_for(0.01)
    rec.stop(signal.SIGKILL)
    assert rec.proc.returncode == -signal.SIGKILL
    values = [m.data for _, _, _, m in read_messages(bag)]
    assert values == [float(k) for k in range(len(values))]          # a clean prefix
    assert n - len(values) <= 100                                    # at most the last second is lost
    assert len(values) >= 100
