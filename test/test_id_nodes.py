"""identifier, recorder and replay as real nodes on real DDS, with plant_sim and real rosbag2 bags.

Closed loops run plant_sim in ``lockstep`` (each step waits for the command answering the last
state): the loop has one period of delay however loaded the machine is, so these tests do not
depend on its speed; waits are on conditions (messages, statuses), never fixed sleeps for results.
"""
import json
import math
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters as SetParams
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from pend_id.data.bagfile import bag_info, mcap_chunks, read_messages, read_raw
from pend_id.data import load_runs
from pend_id.identification.excitation import prmls

pytestmark = pytest.mark.ros

ROBUST = {'sensor_timeout': 2.0, 'command_timeout': 2.0}
"""The test machine is shared: a node may stall for half a second; the safety stops get their own test."""
LOCKSTEP = {'sensor_timeout': 3.0, 'command_timeout': 3.0}
"""With a lockstep plant (watchdog 1 s) nobody commands before the start: a state every second."""


def statuses(diags, name):
    return [s for d in diags for s in d.status if s.name == name]


def start(probe, timeout=15.0):
    """Start the experiment, retried until the identifier has heard the plant (discovery takes a moment;
    the time counts from the first answer, a node starting on a loaded machine may take longer).
    The plants start exactly upright at rest and nothing moves them before the start: no reset, whose
    states from before it may still be queued in the identifier when the start comes."""
    end = None
    while True:
        reply = probe.call(Trigger, '/identifier/start', Trigger.Request(), timeout=180.0)
        end = end or time.monotonic() + timeout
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


def job_outcome(probe, jobs, what, timeout):
    """The last status of job ``what`` on ~/job once it is done or failed, and all its statuses."""
    def mine():
        return [j for j in jobs if {v.key: v.value for v in j.values}.get('job') == what]

    def over():
        return [j for j in mine() if {v.key: v.value for v in j.values}.get('state') in ('done', 'failed')]
    assert probe.spin_until(lambda: over(), timeout), [j.message for j in mine()]
    return over()[-1], mine()


def lqr_gain(model):
    """Discrete LQR of the linearised ``model``, % PWM per (m, m/s, rad, rad/s)."""
    from scipy.linalg import solve_discrete_are
    from pend_plant.linearize import discrete_model
    Ad, Bd, _ = discrete_model(model, 'pwm')
    Q, R = np.diag([100.0, 1.0, 100.0, 1.0]), np.array([[10.0]])
    P = solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad).ravel()


class StandIn:
    """A state-feedback stand-in for the controller nodes (:func:`lqr_gain`), its output on pwm_ctrl as a
    controller node's is remapped. It runs in a thread and DDS participant of its own, so it keeps
    answering while the test waits, one command per state (what a lockstep plant waits for)."""

    def __init__(self, x_ref, model):
        self.x_ref, self.K, self.sent = x_ref, lqr_gain(model), []
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('stand_in_controller', context=self.context)
        self.pub = self.node.create_publisher(Float64, 'pwm_ctrl', 10)
        self.node.create_subscription(JointState, 'joint_states', self._on_state, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on_state(self, msg):
        s = np.array([msg.position[0] - self.x_ref, msg.velocity[0], msg.position[1], msg.velocity[1]])
        u = float(np.clip(-self.K @ s, -70.0, 70.0))
        self.sent.append(u)
        self.pub.publish(Float64(data=u))

    def _spin(self):
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, RuntimeError):
            pass

    def close(self):
        rclpy.shutdown(context=self.context)
        self.thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def controller(ros_domain):
    """``controller(x_ref, model)`` starts a :class:`StandIn` balancing at x_ref m; closed at teardown."""
    made = []
    yield lambda x_ref, model: made.append(StandIn(x_ref, model)) or made[-1]
    for c in made:
        c.close()


@pytest.mark.timeout(1200)   # lockstep: each of the 300 steps waits for a round trip (slow on a loaded machine)
def test_conditioned_prmls_experiment_is_recorded_fitted_and_diagnosed(launch, probe, tmp_path):
    # exactly upright at rest; in lockstep the plant steps when the identifier's command for the last
    # state is in (or after watchdog_timeout s without one, with 0 %: before the start)
    sim = launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'lockstep': True,
                                            'watchdog_timeout': 1.0, 'noise_std': [1e-4, 1e-3], 'seed': 3})
    chunk, amplitude = 0.2, 10.0
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'duration': 3.0, 'amplitude': amplitude,
                                           'levels': 8, 'min_hold': 0.1, 'seed': 0, 'storage': 'mcap',
                                           'chunk_duration': chunk, 'diagnose.max_steps': 1,
                                           'diagnose.include': ['cart_viscous'], **LOCKSTEP})
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    jobs = probe.collect(DiagnosticStatus, '/identifier/job')
    reply = start(probe)
    assert reply.success, reply.message + idn.output() + sim.output()
    assert probe.call(Trigger, '/identifier/start', Trigger.Request(), timeout=60.0).success is False  # one at a time
    last = ended(probe, diags, timeout=300.0)
    assert 'duration of 3 s reached' in last.message or 'operating limits' in last.message, last.message
    bag = Path(reply.message.split('recording to ')[1])
    info = bag_info(bag)
    assert info['storage'] == 'mcap' and info['custom_data']['identifier.excitation'] == 'conditioned'
    # every command recomputed from the recorded states: the PRMLS level in force at the state's stamp
    # (Ts = 0.01 s from the first state), magnitude only, with the sign of that state's angle
    msgs = read_messages(bag, ['joint_states', 'pwm_cmd', 'pwm_applied_stamped'])
    states = [(m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec, m.position[0], m.position[1])
              for topic, _, _, m in msgs if topic == '/joint_states']
    cmds = [m.data for topic, _, _, m in msgs if topic == '/pwm_cmd']
    seq = prmls(3.0, 0.01, 8, 0.1, amplitude, 0)
    n = cmds.index(0.0)                   # the excitation, then 0 % from the stop on (the recorded tail)
    assert n >= 50 and set(cmds[n:]) == {0.0}, (n, idn.output())
    t0 = states[0][0]

    def level(stamp):
        return seq[int(min(max(round((stamp - t0) * 1e-9 / 0.01), 0), seq.size - 1))]

    expected = [abs(level(t)) * np.sign(th) if th != 0.0 else level(t) for t, _, th in states[:n]]
    assert cmds[:n] == expected
    assert set(np.abs(cmds[:n])) <= set(np.abs(np.linspace(-amplitude, amplitude, 8)))
    # stamped commands: the plant applied after each state the command computed from it, or 0 % where
    # its watchdog (1 s of wall time without the answer: a stalled machine) zeroed the step; the late
    # answer then acts over the next step (pwm_cmd carries no stamp: the plant cannot tell it is late)
    applied = {m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec: m.effort[0]
               for topic, _, _, m in msgs if topic == '/pwm_applied_stamped'}
    got = [applied[t] for t, _, _ in states[:n]]
    off = [k for k, (a, e) in enumerate(zip(got, expected)) if a != e]
    zeroed = [k for k in off if got[k] == 0.0]
    late = [k for k in off if got[k] != 0.0]
    assert all(k - 1 in zeroed and got[k] == expected[k - 1] for k in late), (off, got, expected)
    assert len(zeroed) < sim.output().count('command zeroed'), zeroed
    t_stop, x_stop, th_stop = states[n]   # the state that ended it
    if 'duration' in last.message:
        assert round((t_stop - t0) * 1e-9 / 0.01) >= seq.size
    else:
        assert not (0.05 * 0.866 <= x_stop <= 0.95 * 0.866 and abs(th_stop) <= math.radians(36.0))
    # one MCAP file of chunks of less than chunk_duration of record time each (each flushed to the
    # disk when closed), as many as the record times need
    needed, first = 0, None
    for t in sorted(t for _, _, t, _ in read_raw(bag)):
        if first is None or t - first >= chunk * 1e9:
            needed, first = needed + 1, t
    chunks = mcap_chunks(bag)
    assert len(info['files']) == 1
    assert len(chunks) >= max(3, needed), (needed, chunks)
    assert all(end - start < chunk * 1e9 for start, end, _ in chunks)
    assert sum(c[2] for c in chunks) == info['message_count']
    # the loader reads it (commands paired by stamp) and the run starts upright
    (run,) = load_runs(bag)
    assert run.Ts == pytest.approx(0.01, rel=0.05) and abs(run.theta[0]) < 0.05
    assert list(run.u[:n]) == got
    # fit: a job; the call returns at once, model.json next to the bag files, summary on /diagnostics
    reply = probe.call(Trigger, '/identifier/fit', Trigger.Request(), timeout=60.0)
    assert reply.success and 'fit started' in reply.message, reply.message
    outcome, _ = job_outcome(probe, jobs, 'fit', 300)
    assert outcome.level == DiagnosticStatus.OK, outcome.message
    model = json.loads((bag / 'model.json').read_text())
    assert set(model['models']) == {'theta_u', 'x_theta'}
    assert len(model['models']['theta_u']['model']['tf'][0]['poles']) == 3
    assert probe.spin_until(lambda: statuses(diags, 'identifier: model'), 5)
    keys = {v.key for v in statuses(diags, 'identifier: model')[-1].values}
    assert {'theta_u.fit_1step_pct', 'theta_u.poles', 'x_theta.fit_sim_pct'} <= keys
    # diagnose: a job too (one candidate effect, one step: the ladder's machinery, not its search);
    # while it runs the node refuses a second job, and stays responsive; it reports progress, then
    # the ladder's outcome and report
    reply = probe.call(Trigger, '/identifier/diagnose', Trigger.Request(), timeout=60.0)
    assert reply.success and 'diagnose started' in reply.message, reply.message
    busy = probe.call(Trigger, '/identifier/fit', Trigger.Request(), timeout=5.0)
    finished_first = any({v.key: v.value for v in j.values}.get('state') == 'done' for j in jobs
                         if {v.key: v.value for v in j.values}.get('job') == 'diagnose')
    assert finished_first or (not busy.success and 'diagnose is already running' in busy.message), busy.message
    outcome, seen = job_outcome(probe, jobs, 'diagnose', 600)
    assert outcome.level == DiagnosticStatus.OK, outcome.message
    assert len(seen) >= 3                 # started, progress, done
    diag = statuses(diags, 'identifier: diagnosis')[-1]
    report = Path({v.key: v.value for v in diag.values}['report'])
    assert report.exists() and report.is_relative_to(bag / 'diagnosis')


ACTION_SETTLE = 1.0
"""Seconds a new action client spins after it sees the server, before its first goal (see the test)."""


@pytest.mark.timeout(1200)
def test_diagnose_action_gives_progress_and_the_report_across_processes(launch, probe, tmp_path):
    """The identifier's Diagnose action (pend_interfaces, built here by colcon) from this process to
    the identifier's. Pass criteria (written before the run): before any recording a goal is
    aborted at once with the reason; after a 3 s experiment a goal gets the job's start and the
    ladder's progress as feedback and succeeds with the bag, a report in <bag>/diagnosis/ and the
    summary, the same outcome the job topic (~/job, kept for the console) carries. A one-step ladder
    over one candidate effect, as in the service's test."""
    from action_msgs.msg import GoalStatus
    from pend_interfaces.action import Diagnose
    from rclpy.action import ActionClient
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0], 'lockstep': True,
                                       'watchdog_timeout': 1.0, 'noise_std': [1e-4, 1e-3], 'seed': 3})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'duration': 3.0, 'amplitude': 10.0,
                                           'levels': 8, 'min_hold': 0.1, 'seed': 0, 'diagnose.max_steps': 1,
                                           'diagnose.include': ['cart_viscous'], **LOCKSTEP})
    client = ActionClient(probe.node, Diagnose, '/identifier/diagnose')
    assert probe.spin_until(client.server_is_ready, 120), idn.output()
    # server_is_ready is the client's view of the match; with rmw_fastrtps the identifier's reply
    # writer may not have matched this client's reply reader yet, and then drops the goal response
    # ("failed to send response (timeout)", the first goal never answered: one fresh-clone CI run).
    # No rclpy call shows the server's side of the match, so the client settles after discovery as
    # rosprobe.Probe.call's clients do (longer here: nothing in this test goes stale meanwhile).
    probe.spin_for(ACTION_SETTLE)

    def goal(feedback, timeout):
        sent = client.send_goal_async(Diagnose.Goal(), feedback_callback=lambda m: feedback.append(m.feedback.message))
        assert probe.spin_until(sent.done, 60), idn.output()
        assert sent.result().accepted
        result = sent.result().get_result_async()
        assert probe.spin_until(result.done, timeout), idn.output()
        return result.result()

    early = goal([], 60)
    assert early.status == GoalStatus.STATUS_ABORTED and not early.result.success
    assert 'no recording yet' in early.result.message, early.result.message
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    jobs = probe.collect(DiagnosticStatus, '/identifier/job')
    reply = start(probe)
    assert reply.success, reply.message + idn.output()
    ended(probe, diags, timeout=300.0)
    bag = Path(reply.message.split('recording to ')[1])
    feedback = []
    done = goal(feedback, 600)
    assert done.status == GoalStatus.STATUS_SUCCEEDED and done.result.success, done.result.message
    assert done.result.bag == str(bag) and done.result.message.startswith(f'diagnosis of {bag} ')
    report = Path(done.result.report)
    assert report.is_file() and report.is_relative_to(bag / 'diagnosis'), report
    assert done.result.added_effects in ('none', 'cart_viscous'), done.result.added_effects
    # feedback and result travel on different topics: wait for the feedback sent before the result
    assert probe.spin_until(lambda: len(feedback) >= 2, 30), feedback
    assert feedback[0].startswith(f'diagnose started on {bag}'), feedback
    outcome, _ = job_outcome(probe, jobs, 'diagnose', 60)
    assert outcome.level == DiagnosticStatus.OK and outcome.message == done.result.message


@pytest.mark.timeout(1200)
def test_on_controller_adds_excitation_to_the_controller_output(launch, probe, controller, tmp_path):
    from pend_plant.model import load_model
    x_ref, model = 0.433, load_model('utfpr2022')
    launch('pend_plant', 'plant_sim', {'initial_state': [x_ref, 0.0, 0.0, 0.0], 'lockstep': True,
                                       'noise_std': [1e-4, 1e-3], 'watchdog_timeout': 1.0})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'mode': 'on_controller',
                                           'excitation': 'prmls', 'duration': 1.5, 'amplitude': 3.0,
                                           'levels': 3, 'min_hold': 0.05, **LOCKSTEP})
    cmds = probe.collect(Float64, 'pwm_cmd', 1000)
    excs = probe.collect(Float64, 'excitation', 1000)
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    states = probe.collect(JointState, 'joint_states', 1000)
    assert probe.spin_until(lambda: len(states) > 5, 60)
    end, reply = time.monotonic() + 30, None
    while time.monotonic() < end and (reply is None or 'joint_states' in reply.message):
        reply = probe.call(Trigger, '/identifier/start', Trigger.Request(), timeout=120.0)
    assert not reply.success and 'pwm_ctrl' in reply.message, reply.message     # no controller yet
    stand_in = controller(x_ref, model)
    assert probe.call(Trigger, '/plant_sim/reset', Trigger.Request(), timeout=60.0).success
    n = len(cmds)
    assert probe.spin_until(lambda: len(cmds) > n + 50, 120), idn.output()
    reply = probe.call(Trigger, '/identifier/start', Trigger.Request())
    assert reply.success, reply.message
    last = ended(probe, diags, timeout=300.0)
    assert 'duration of 1.5 s reached' in last.message, last.message   # balanced through the excitation
    m = len(cmds)
    assert probe.spin_until(lambda: len(cmds) > m + 30, 120)
    # every forward publishes pwm_cmd then excitation: the i-th of each go together
    pairs = [(c.data, e.data) for c, e in zip(cmds, excs)]
    sent = set(stand_in.sent)
    on = [i for i, (_, e) in enumerate(pairs) if e != 0.0]
    before, during, after = pairs[:on[0]], pairs[on[0]:on[-1] + 1], pairs[on[-1] + 1:]
    assert len(before) > 50 and all(c in sent and e == 0.0 for c, e in before), [  # forwarded as it is
        (i, c, e) for i, (c, e) in enumerate(before) if c not in sent or e != 0.0]
    assert len(on) > 60                      # 100 of the 150 samples of the sequence are +-3 %
    for c, e in during:
        assert abs(e) in (0.0, 3.0) and min(abs(c - e - v) for v in sent) < 1e-9  # controller + excitation
    assert len(after) > 20 and all(c in sent and e == 0.0 for c, e in after), [   # forwarding again
        (i, c, e) for i, (c, e) in enumerate(after) if c not in sent or e != 0.0]
    assert all(abs(s.position[1]) < 0.3 for s in states[-50:])
    bag = only_bag(tmp_path)
    assert {'/pwm_ctrl', '/pwm_cmd', '/joint_states', '/excitation'} <= set(bag_info(bag)['topics'])


def test_unconditioned_prmls_stops_at_the_limits_with_zero_pwm(launch, probe, tmp_path):
    # exactly upright at rest until the excitation starts, however long reset -> start takes
    launch('pend_plant', 'plant_sim', {'initial_state': [-1.0, 0.0, 0.0, 0.0]})
    idn = launch('pend_id', 'identifier', {'bag_folder': str(tmp_path), 'excitation': 'prmls',
                                           'duration': 10.0, 'amplitude': 100.0, 'pwm_limit': 100.0,
                                           'levels': 2, 'min_hold': 0.3,
                                           'storage': 'sqlite3', 'tail': 0.3, **ROBUST})
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    cmds = probe.collect(Float64, 'pwm_cmd')
    for service in ('fit', 'diagnose', 'stop'):
        reply = probe.call(Trigger, f'/identifier/{service}', Trigger.Request(), timeout=120.0)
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
    bad = launch('pend_id', 'replay', {'bag': str(bag), 'wait_for_subscribers': ['joint_states']})
    assert bad.proc.wait(timeout=20) == 2
    assert 'wait_for_subscribers: joint_states is not played (playing /pwm_cmd)' in bad.output()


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


@pytest.mark.timeout(1200)   # lockstep on simulated time: slow on a loaded machine, never different
def test_a_paused_start_makes_the_closed_loop_experiment_the_same_every_run(launch, probe, tmp_path):
    """The demo's recipe (pend_id.demo): the plant paused while it is reset, the lqr armed and the
    experiment started, then the time runs. Lockstep on simulated time, the controller's commands
    paired with the excitation by their stamps, the set-point stepped by the identifier: two runs
    record the same samples bit for bit, the end of the recording included."""
    from pend_id.demo import LIVE_PARAMS
    from std_srvs.srv import SetBool
    launch('pend_plant', 'plant_sim', {**LIVE_PARAMS['plant_sim'], 'effects': ['cart_coulomb:b_c=0.8'],
                                       'initial_state': [0.33, 0.0, 0.0, 0.0], 'lockstep': True})
    launch('pend_control', 'lqr', LIVE_PARAMS['lqr'],
           args=['--ros-args', '-r', 'pwm_cmd:=pwm_ctrl', '-r', 'pwm_cmd_stamped:=pwm_ctrl_stamped'])
    launch('pend_id', 'identifier', {**LIVE_PARAMS['identifier'], 'mode': 'on_controller', 'duration': 3.0,
                                     'setpoint.levels': [0.33, 0.53], 'setpoint.period': 1.0,
                                     'bag_folder': str(tmp_path)})
    diags = probe.collect(DiagnosticArray, '/diagnostics')
    states = probe.collect(JointState, 'joint_states', 1000)
    assert probe.spin_until(lambda: len(states) > 5, 60)

    def pause(on):
        req = SetParams.Request(parameters=[Parameter('paused', value=on).to_parameter_msg()])
        assert probe.call(SetParams, '/plant_sim/set_parameters', req).results[0].successful

    runs = []
    for k in range(2):
        pause(True)
        assert probe.call(Trigger, '/plant_sim/reset', Trigger.Request()).success
        assert probe.call(Trigger, '/lqr/reset', Trigger.Request()).success
        reply = probe.call(SetBool, '/lqr/enable', SetBool.Request(data=True))
        assert reply.success, reply.message
        reply = probe.call(Trigger, '/identifier/start', Trigger.Request())
        assert reply.success, reply.message
        pause(False)
        last = ended(probe, diags, timeout=600.0, before=k)
        assert 'duration of 3 s reached' in last.message, last.message
        bag = {v.key: v.value for v in last.values}['bag']
        runs.append(load_runs(bag)[0])
    a, b = runs
    assert len(a.t) > 300 and len(a.t) == len(b.t)
    assert max(a.x) - min(a.x) > 0.1                  # the set-point steps moved the cart
    for name in ('u', 'x', 'theta'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
