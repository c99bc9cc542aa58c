"""plant_sim as a real node on real DDS: publishes joint_states, obeys pwm_cmd, watchdog, reset."""
import math

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger


pytestmark = pytest.mark.ros


def test_plant_sim_publishes_obeys_commands_and_watchdog(launch, probe):
    sim = launch('pend_plant', 'plant_sim', {
        'initial_state': [0.433, 0.0, math.pi, 0.0], 'watchdog_timeout': 0.2})
    states = probe.collect(JointState, 'joint_states')
    assert probe.spin_until(lambda: len(states) >= 20, 30), sim.output()
    first = states[-1]
    assert list(first.name) == ['cart', 'pole']
    assert first.position[1] == pytest.approx(math.pi, abs=1e-6)
    assert first.effort[0] == 0.0
    # rate: stamps 10 ms apart on average
    stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 for s in states[-10:]]
    assert (stamps[-1] - stamps[0]) / 9 == pytest.approx(0.01, rel=0.5)

    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 10)
    x_start = states[-1].position[0]
    n0 = len(states)
    for _ in range(50):          # 0.5 s of +40 % PWM
        pub.publish(Float64(data=40.0))
        probe.spin_for(0.01)
    assert any(s.effort[0] > 1.0 for s in states[n0:])
    assert states[-1].position[0] > x_start + 0.01
    # stop commanding: after the watchdog period the force is zero and the warning is logged once
    probe.spin_for(0.6)
    assert states[-1].effort[0] == 0.0
    assert sim.output().count('command zeroed') == 2  # once at start-up, once for this outage

    reply = probe.call(Trigger, 'reset', Trigger.Request())
    assert reply.success
    n1 = len(states)
    probe.spin_until(lambda: len(states) > n1 + 3)
    assert states[-1].position[0] == pytest.approx(0.433, abs=1e-4)


def test_plant_sim_with_effects_and_noise_parameters(launch, probe):
    launch('pend_plant', 'plant_sim', {
        'initial_state': [0.3, 0.0, 0.1, 0.0], 'noise_std': [0.0, 0.0],
        'effects': ['encoder_quantization:pole_counts_per_rev=400', 'pole_viscous:b_v=0.001']})
    states = probe.collect(JointState, 'joint_states')
    assert probe.spin_until(lambda: len(states) >= 30, 30)
    q = 2 * math.pi / 400
    for s in states:
        assert s.position[1] / q == pytest.approx(round(s.position[1] / q), abs=1e-6)
    assert abs(states[-1].position[1]) > 0.1  # the pole falls
