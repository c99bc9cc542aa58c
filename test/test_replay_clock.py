"""``replay`` with ``clock``: ``/clock`` carries each message's recorded time, for nodes run with
``use_sim_time``. A bag written here (recorded times 2 s + 10 ms * k) is played at rate 5: ``/clock``
gets every recorded time, in order, beside the messages; without ``clock`` the node publishes no
``/clock``. (The replay starts without a bag and is given it once it is up, as in test_id_nodes:
its publishers then match the probe within the delay.)"""
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from pend_id.data.bagfile import BagRecorder

pytestmark = pytest.mark.ros

N, T0, DT = 60, 2_000_000_000, 10_000_000


def _play(launch, probe, tmp_path, clock):
    with BagRecorder(tmp_path / 'b', 'mcap', 0.5) as bag:
        for k in range(N):
            bag.write('/pwm_cmd', 'std_msgs/msg/Float64', serialize_message(Float64(data=float(k))), T0 + k * DT)
    ticks, msgs = [], []
    clock_sub = probe.node.create_subscription(
        Clock, '/clock', lambda m: ticks.append(m.clock.sec * 10 ** 9 + m.clock.nanosec), 1000)
    sub = probe.node.create_subscription(Float64, '/replay/pwm_cmd', lambda m: msgs.append(m.data), 1000)
    rep = launch('pend_id', 'replay', {'clock': clock, 'rate': 5.0, 'delay': 3.0})
    if clock:
        assert probe.spin_until(lambda: clock_sub.get_publisher_count() > 0, 60), rep.output()
    res = probe.call(SetParameters, '/replay/set_parameters', SetParameters.Request(parameters=[
        Parameter('bag', value=str(tmp_path / 'b')).to_parameter_msg()]), timeout=60)
    assert res.results[0].successful, res.results[0].reason
    assert probe.spin_until(lambda: sub.get_publisher_count() > 0, 10), rep.output()
    assert probe.spin_until(lambda: rep.proc.poll() is not None and len(msgs) >= N, 60), rep.output()
    probe.spin_for(0.3)
    assert rep.proc.returncode == 0, rep.output()
    assert msgs == [float(k) for k in range(N)]
    return ticks


def test_replay_drives_clock_from_the_recorded_times(launch, probe, tmp_path):
    assert _play(launch, probe, tmp_path, True) == [T0 + k * DT for k in range(N)]


def test_replay_without_clock_publishes_none(launch, probe, tmp_path):
    assert _play(launch, probe, tmp_path, False) == []
