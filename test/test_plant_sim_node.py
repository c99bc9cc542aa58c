"""plant_sim as a real node on real DDS: publishes joint_states, obeys pwm_cmd, watchdog, ~/reset;
lockstep, /clock and the stamped applied command."""
import math

import pytest
from rosgraph_msgs.msg import Clock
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
    while not any(s.effort[0] > 1.0 for s in states[n0:]) and len(states) < n0 + 3000:
        pub.publish(Float64(data=40.0))          # a loaded machine: until the plant has heard it
        probe.spin_for(0.01)
    assert any(s.effort[0] > 1.0 for s in states[n0:])
    assert states[-1].position[0] > x_start + 0.01
    # stop commanding: after the watchdog period the force is zero and the warning is logged once
    assert probe.spin_until(lambda: states[-1].effort[0] == 0.0, 30)
    assert probe.spin_until(lambda: sim.output().count('command zeroed') >= 2, 30)
    probe.spin_for(0.3)
    assert sim.output().count('command zeroed') == 2  # once at start-up, once for this outage

    reply = probe.call(Trigger, '/plant_sim/reset', Trigger.Request())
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


def test_lockstep_waits_for_each_answer_and_publishes_clock_and_stamped_commands(launch, probe):
    # A stand-in controller in the probe answers each state with a command computed from it
    # (u = 1000 * stamp index mod 7): in lockstep every state k is followed by exactly its answer,
    # however late it comes, and pwm_applied_stamped carries it with state k's stamp.
    launch('pend_plant', 'plant_sim', {'initial_state': [0.433, 0.0, 0.0, 0.0], 'lockstep': True,
                                       'publish_clock': True, 'watchdog_timeout': 2.0})
    states, applied = [], probe.collect(JointState, 'pwm_applied_stamped', 1000)
    clock = probe.collect(Clock, '/clock', 1000)
    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 10)

    def answer(msg):
        states.append(msg)
        if len(states) % 10 == 0:
            probe.spin_for(0.05)            # a slow answer: longer than the 10 ms period
        pub.publish(Float64(data=float(len(states) % 7)))
    probe.node.create_subscription(JointState, 'joint_states', answer, 1000)
    assert probe.spin_until(lambda: len(states) >= 60, 60)
    stamp = {(s.header.stamp.sec, s.header.stamp.nanosec): k + 1 for k, s in enumerate(states)}
    paired = [(stamp[(a.header.stamp.sec, a.header.stamp.nanosec)], a.effort[0]) for a in applied
              if (a.header.stamp.sec, a.header.stamp.nanosec) in stamp]
    assert len(paired) >= 50
    # the command applied after state k is the answer to state k: no step ran without it
    assert all(u == float(k % 7) for k, u in paired), paired
    ns = [s.header.stamp.sec * 10 ** 9 + s.header.stamp.nanosec for s in states]
    assert set(b - a for a, b in zip(ns, ns[1:])) == {10_000_000}   # uniform simulated time
    clock_ns = {c.clock.sec * 10 ** 9 + c.clock.nanosec for c in clock}
    assert set(ns) <= clock_ns | {ns[-1]}                          # /clock: the states' time
    # a reset puts the plant back, and the simulated time goes on without a jump (use_sim_time
    # nodes would see a jump as a long silence and trip)
    assert probe.call(Trigger, '/plant_sim/reset', Trigger.Request(), timeout=60.0).success
    n = len(states)
    assert probe.spin_until(lambda: len(states) > n + 5, 60)
    ns = [s.header.stamp.sec * 10 ** 9 + s.header.stamp.nanosec for s in states]
    assert set(b - a for a, b in zip(ns, ns[1:])) == {10_000_000}
