"""``identifier``: run an identification experiment on the plant, record it, fit ARMAX, diagnose.

Excitation: a PRMLS or conditioned PRMLS (:mod:`pend_id.identification.excitation`, SPEC §3) generated at ``start``.

* ``mode: open_loop``: on every ``joint_states`` the node publishes ``pwm_cmd`` = the excitation
  (nothing else may publish ``pwm_cmd``).
* ``mode: on_controller``: the controller runs with its output remapped to ``pwm_ctrl`` (``--ros-args -r
  pwm_cmd:=pwm_ctrl -r pwm_cmd_stamped:=pwm_ctrl_stamped``); the node forwards every command to ``pwm_cmd``
  (the stamped one when the controller sends it: paired with the excitation of the state it answers), adding the
  excitation while an experiment runs (clipped to ``+-pwm_limit``). Outside the operating limits or without
  fresh joint_states it publishes 0 % instead of forwarding. With ``setpoint.period`` > 0 the experiment
  also steps the controller's ``setpoint`` (m) through ``setpoint.levels``, by the states' stamps.

The experiment, its stops and the recording's tail: :class:`pend_id.identifier.core.IdentifierCore`
(no ROS), which this node maps onto topics, parameters and services.

Recorded (raw CDR, receive time stamps, :class:`pend_id.data.bagfile.BagRecorder`): joint_states, pwm_cmd, pwm_applied,
pwm_applied_stamped, setpoint, excitation, pwm_ctrl, pwm_ctrl_stamped, in ``<bag_folder>/id_<UTC time>/``.

Services (std_srvs/Trigger), under the node's name: ``~/start``, ``~/stop``, ``~/fit`` (ARMAX theta/u and
x/theta on the last recording -> ``<bag>/model.json``, summary on /diagnostics), ``~/diagnose`` (the
diagnosis ladder on the last recording -> report in ``<bag>/diagnosis/``, summary on /diagnostics).
``fit`` and ``diagnose`` are long jobs: the call returns at once ("fit started on <bag>"); progress and
the outcome are published on ``~/job`` (diagnostic_msgs/DiagnosticStatus, value ``state`` = running |
done | failed) and /diagnostics (``identifier: job``, then ``identifier: model`` / ``identifier: diagnosis``).

Action ``~/diagnose`` (``pend_interfaces/action/Diagnose``): the same diagnose job as a ROS action, for
a client that wants its own progress and result: every progress line as feedback, the result (success,
summary, bag, report, added effects) when the ladder ends. A goal the job cannot start (an experiment
running, another job running, no recording yet) is accepted and aborted at once with the reason in
the result's ``message``. The ladder cannot be cancelled (cancel requests are refused).

Ctrl-C / SIGTERM: 0 % PWM is published, the bag closed, then the node exits.
"""
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from pend_interfaces.action import Diagnose
from rclpy.action import ActionServer, CancelResponse
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from rclpy.task import Future
from std_srvs.srv import Trigger

from pend_plant import ros_run

from ..data.bagfile import typestore
from ..identifier.core import PARAMS, IdentifierCore, check_params
from ..identifier.diagnose import diagnose_job
from ..identifier.fit import fit_job
from .common import declare, log_at, offered_qos, other_publishers, refusal, reply, set_result, stamp_ns, status
from .recorder_node import new_bag_path

FLOAT, JOINTS, NAME = 'std_msgs/msg/Float64', 'sensor_msgs/msg/JointState', 'identifier'
TYPES = {FLOAT: Float64, JOINTS: JointState}
DEPTH = 100
"""Subscription queue depth: a stalled node catches up instead of losing samples of the recording."""
WATCH = 0.05
"""Period of the timeout watch, s."""


class Identifier(Node):
    def __init__(self):
        super().__init__(NAME)
        reason = check_params(declare(self, PARAMS))
        if reason:
            raise ValueError(reason)
        typestore()                   # built once now, not in the first start (a stall of the loop)
        self._pub = self.create_publisher(Float64, 'pwm_cmd', 10)
        self._pub_exc, pub_sp = (self.create_publisher(Float64, t, 10) for t in ('excitation', 'setpoint'))
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._pub_job = self.create_publisher(DiagnosticStatus, '~/job', 10)
        self.core = IdentifierCore(self.params, self._publish, self._report, lambda f: new_bag_path(f, 'id'),
                                   self._now, WATCH, qos=lambda topic: offered_qos(self, topic),
                                   publish_setpoint=lambda x: pub_sp.publish(Float64(data=x)))
        self._topic_cmd = self.resolve_topic_name('pwm_cmd')
        # every topic is recorded as it arrives (raw CDR); these four also feed the core
        feeds = {'joint_states': self._feed_joints, 'pwm_ctrl': lambda now, m: self.core.on_ctrl(now, m.data),
                 'pwm_ctrl_stamped': self._feed_ctrl_stamped,
                 'pwm_applied_stamped': lambda now, m: self.core.on_applied(stamp_ns(m.header.stamp))}
        for topic, kind in (('joint_states', JOINTS), ('pwm_ctrl', FLOAT), ('pwm_ctrl_stamped', JOINTS),
                            ('pwm_cmd', FLOAT), ('pwm_applied', FLOAT), ('pwm_applied_stamped', JOINTS),
                            ('setpoint', FLOAT), ('excitation', FLOAT)):
            self.create_subscription(TYPES[kind], topic, partial(
                self._on_message, self.resolve_topic_name(topic), kind, feeds.get(topic)), DEPTH, raw=True)
        self.create_service(Trigger, '~/start', lambda q, r: reply(r, *self.core.start(
            self._now(), other_publishers(self, self._topic_cmd))))
        self.create_service(Trigger, '~/stop', lambda q, r: reply(r, *self.core.stop()))
        for name, what, job in (('fit', 'model', fit_job), ('diagnose', 'diagnosis', diagnose_job)):
            self.create_service(Trigger, f'~/{name}', lambda q, r, n=name, w=what, j=job: reply(
                r, *self.core.job(n, w, lambda bag, progress: j(bag, self.params(), progress))))
        self._diagnose_action = ActionServer(self, Diagnose, '~/diagnose', self._on_diagnose_goal,
                                             cancel_callback=lambda goal: CancelResponse.REJECT)
        self.add_on_set_parameters_callback(self._on_params)
        self.create_timer(WATCH, lambda: self.core.watch(self._now()))
        self.create_timer(1.0, self._heartbeat)
        self.get_logger().info(f'identifier ready ({self.p("mode")}, {self.p("excitation")}); '
                               'call ~/start to run an experiment')

    async def _on_diagnose_goal(self, goal):
        """The Diagnose action: the diagnose job, its progress lines as feedback, its outcome as the
        result (a coroutine: the executor goes on while the job's thread runs the ladder)."""
        outcome = Future()

        def feedback(text):
            goal.publish_feedback(Diagnose.Feedback(message=text))

        def work(bag, progress):
            return diagnose_job(bag, self.params(), lambda text: (progress(text), feedback(text)))

        ok, message = self.core.job('diagnose', 'diagnosis', work,
                                    done=lambda *result: outcome.set_result(result))
        if not ok:
            goal.abort()
            return Diagnose.Result(success=False, message=message)
        feedback(message)
        ok, text, values = await outcome
        if ok:
            goal.succeed()
        else:
            goal.abort()
        return Diagnose.Result(success=ok, message=text, bag=values.get('bag', ''),
                               report=values.get('report', ''), added_effects=values.get('added_effects', ''))

    def p(self, name):
        return self.get_parameter(name).value

    def params(self):
        return {name: self.p(name) for name in PARAMS}

    def _on_params(self, params):
        if self.core.state != 'idle':
            return set_result('an experiment is running: change parameters after it ends')
        values = {q.name: q.value for q in params}
        return set_result(refusal(PARAMS, values) or check_params(dict(self.params(), **values)))

    def _now(self):
        return self.get_clock().now().nanoseconds

    def _on_message(self, topic, kind, feed, data):
        now = self._now()
        self.core.record(topic, kind, data, now)
        if feed is not None:
            feed(now, deserialize_message(data, TYPES[kind]))

    def _feed_joints(self, now, msg):
        self.core.on_joint_state(now, stamp_ns(msg.header.stamp) or now, msg.name, msg.position)

    def _feed_ctrl_stamped(self, now, msg):
        if msg.effort:
            self.core.on_ctrl(now, msg.effort[0], stamp_ns(msg.header.stamp))

    def _publish(self, u, e):
        self._pub.publish(Float64(data=u))
        self._pub_exc.publish(Float64(data=e))

    def _report(self, what, level, text, values, log=True):
        if log and not (what == 'job' and (values or {}).get('state') in ('done', 'failed')):  # logged once
            log_at(self.get_logger(), level, text)
        if what == 'log':
            return
        msg = DiagnosticArray(status=[status(f'{NAME}: {what}', level, text, values)])
        msg.header.stamp = self.get_clock().now().to_msg()
        if what == 'job':
            self._pub_job.publish(msg.status[0])
        self._pub_diag.publish(msg)

    def _heartbeat(self):
        beat = self.core.heartbeat()
        if beat is not None:
            self._report('experiment', 'ok', *beat, log=False)


def main(args=None):
    # One thread: every callback is short (the bag is written by its own thread, fit and diagnose
    # run in theirs); on a signal 0 % is published and the bag closed before the context goes.
    ros_run.run(Identifier, lambda node: node.core.shutdown(), args=args, name=NAME)


if __name__ == '__main__':
    main()
