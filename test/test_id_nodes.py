"""identifier, recorder and replay as real nodes on real DDS, with plant_sim and real rosbag2 bags."""
import json
import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters as SetParams
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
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
    """Put the simulated pole back upright (it falls while the nodes start), then start the experiment;
    retried until the identifier has heard the plant (discovery takes a moment)."""
    end = time.monotonic() + timeout
    while True:
        assert probe.call(Trigger, 'reset', Trigger.Request()).success
        reply = probe.call(Trigger, 'start', Trigger.Request())
        if reply.success or time.monotonic() > end:
            return reply
        probe.spin_for(0.2)


def lqr_gain():
    """A state-feedback stand-in for the controller nodes: discrete LQR of the linearised utfpr2022
    plant, % PWM per (m, m/s, rad, rad/s)."""
    from scipy.linalg import solve_discrete_are
    from pend_plant.linearize import discrete_model
    from pend_plant.model import load_model
    Ad, Bd, _ = discrete_model(load_model('utfpr2022'), 'pwm')
    Q, R = np.diag([100.0, 1.0, 100.0, 1.0]), np.array([[1.0]])
    P = solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad).ravel()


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


def test_conditioned_prmls_experiment_is_recorded_and_fitted(launch, probe, tmp_path):
    sim = launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.02, 0.0],
                                            'noise_std': [1e-4, 1e-3], 'seed': 3})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'duration': 3.0, 'amplitude': 30.0,
                                           'levels': 8, 'min_hold': 0.1, 'seed': 0, 'storage': 'mcap',
                                           'chunk_duration': 0.2, **ROBUST})
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    for attempt in range(3):       # a loaded machine may stall a node mid-run: like the thesis, keep good runs
        reply = start(probe)
        assert reply.success, reply.message + idn.output() + sim.output()
        assert probe.call(Trigger, 'start', Trigger.Request()).success is False     # one at a time
        last = ended(probe, diags, before=attempt)
        assert 'duration of 3 s reached' in last.message or 'operating limits' in last.message, last.message
        bag = Path(reply.message.split('recording to ')[1])
        info = bag_info(bag)
        if info['topics']['/joint_states']['count'] > 60:
            break
    assert info['topics']['/joint_states']['count'] > 60
    assert info['storage'] == 'mcap' and len(info['files']) >= 3
    assert info['custom_data']['identifier.excitation'] == 'conditioned'
    # the recorded commands: levels of the PRMLS magnitude, sign of the pole angle just before
    msgs = read_messages(bag, ['joint_states', 'excitation'])
    levels = np.abs(np.linspace(-30.0, 30.0, 8))
    theta, agree, n = None, 0, 0
    for topic, _, _, msg in msgs:
        if topic == '/joint_states':
            theta = msg.position[1]
        elif theta is not None and msg.data != 0.0:
            assert np.min(np.abs(levels - abs(msg.data))) < 1e-9
            n, agree = n + 1, agree + (np.sign(msg.data) == np.sign(theta))
    assert n > 40 and agree >= 0.95 * n
    # the loader reads it and the run starts upright
    (run,) = load_runs(bag)
    assert run.Ts == pytest.approx(0.01, rel=0.05) and abs(run.theta[0]) < 0.05
    # fit: model.json next to the bag files, summary on /diagnostics
    reply = probe.call(Trigger, 'fit', Trigger.Request(), timeout=60.0)
    assert reply.success, reply.message + idn.output()
    model = json.loads((bag / 'model.json').read_text())
    assert set(model['models']) == {'theta_u', 'x_theta'}
    assert len(model['models']['theta_u']['model']['tf'][0]['poles']) == 3
    assert probe.spin_until(lambda: statuses(diags, 'identifier: model'), 5)
    keys = {v.key for v in statuses(diags, 'identifier: model')[-1].values}
    assert {'theta_u.fit_1step_pct', 'theta_u.poles', 'x_theta.fit_sim_pct'} <= keys


def test_unconditioned_prmls_stops_at_the_limits_with_zero_pwm(launch, probe, tmp_path):
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.05, 0.0]})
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


def test_on_controller_adds_excitation_to_the_controller_output(launch, probe, tmp_path):
    x_ref = 0.433
    launch('pend_plant', 'plant_sim', {'initial_state': [x_ref, 0.0, 0.0, 0.0], 'watchdog_timeout': 0.5})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'mode': 'on_controller',
                                           'excitation': 'prmls', 'duration': 1.5, 'amplitude': 3.0,
                                           'levels': 3, 'min_hold': 0.05, **ROBUST})
    cmds = probe.collect(Float64, 'pwm_cmd')
    excs = probe.collect(Float64, 'excitation')
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    states = probe.collect(JointState, 'joint_states')
    assert probe.spin_until(lambda: len(states) > 5, 15)
    end, reply = time.monotonic() + 10, None
    while time.monotonic() < end and (reply is None or 'joint_states' in reply.message):
        reply = probe.call(Trigger, 'start', Trigger.Request())
    assert not reply.success and 'pwm_ctrl' in reply.message, reply.message     # no controller yet
    # the stand-in controller, remapped as a controller node would be: output on pwm_ctrl
    K, sent = lqr_gain(), []
    ctrl = probe.node.create_publisher(Float64, 'pwm_ctrl', 10)

    def control(msg):
        s = np.array([msg.position[0] - x_ref, msg.velocity[0], msg.position[1], msg.velocity[1]])
        sent.append(float(np.clip(-K @ s, -70.0, 70.0)))
        ctrl.publish(Float64(data=sent[-1]))

    probe.node.create_subscription(JointState, 'joint_states', control, 10)
    assert probe.call(Trigger, 'reset', Trigger.Request()).success
    assert probe.spin_until(lambda: len(cmds) > 50, 15), idn.output()
    assert all(c.data in sent for c in cmds[-20:])                 # forwarded unchanged while idle
    n0 = len(cmds)
    reply = probe.call(Trigger, 'start', Trigger.Request())
    assert reply.success, reply.message
    last = ended(probe, diags)
    assert 'duration of 1.5 s reached' in last.message, last.message   # balanced through the excitation
    during = [(c.data, e.data) for c, e in zip(cmds[n0:], excs[n0:]) if e.data != 0.0]
    assert len(during) > 60
    for c, e in during:
        assert abs(e) == 3.0 and min(abs(c - e - v) for v in sent) < 1e-9
    n1 = len(cmds)
    probe.spin_for(0.5)
    assert len(cmds) > n1 + 20 and all(c.data in sent for c in cmds[-20:])   # forwarding again
    assert all(abs(s.position[1]) < 0.3 for s in states[-50:])
    bag = only_bag(tmp_path)
    assert {'/pwm_ctrl', '/pwm_cmd', '/joint_states', '/excitation'} <= set(bag_info(bag)['topics'])


def test_sensor_loss_and_sigterm_stop_the_motor_and_close_the_bag(launch, probe, tmp_path):
    sim = launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'watchdog_timeout': 5.0})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path / 'a'), 'excitation': 'prmls',
                                           'amplitude': 5.0, 'duration': 20.0, 'sensor_timeout': 0.3,
                                           'limits.theta_max': 3.1, 'tail': 0.0})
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
    assert probe.call(SetParams, '/identifier/set_parameters', SetParams.Request(parameters=[
        Parameter('bag_folder', value=str(tmp_path / 'b')).to_parameter_msg()])).results[0].successful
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
    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 10)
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

    got, stamps = [], []
    probe.node.create_subscription(Float64, 'pwm_cmd', lambda m: (got.append(m.data), stamps.append(
        time.monotonic())), 200)
    rep = launch('pend_id', 'replay', {'bag': str(bag), 'rate': 2.0, 'delay': 1.5})
    assert probe.spin_until(lambda: rep.proc.poll() is not None and len(got) >= 150, 20), rep.output()
    probe.spin_for(0.2)
    assert got == values                                             # same messages, same order
    mean_dt = (stamps[-1] - stamps[0]) / (len(stamps) - 1)
    assert 0.005 / 2 < mean_dt < 0.005 * 2                           # recorded 10 ms apart, rate 2
    assert rep.proc.returncode == 0 and 'replay pass 1 done: 150 messages' in rep.output(), rep.output()
    # loop, and parameters changed while playing
    got.clear()
    rep = launch('pend_id', 'replay', {'bag': str(bag), 'rate': 10.0, 'loop': True, 'delay': 1.5})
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
    pub = probe.node.create_publisher(Float64, 'pwm_cmd', 10)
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
