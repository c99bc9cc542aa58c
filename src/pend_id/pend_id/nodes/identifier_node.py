"""``identifier``: run an identification experiment on the plant, record it, fit ARMAX, diagnose.

Excitation: a PRMLS or conditioned PRMLS (:mod:`pend_id.excitation`, SPEC §3) generated at ``start``.

* ``mode: open_loop``: on every ``joint_states`` the node publishes ``pwm_cmd`` = the excitation
  (nothing else may publish ``pwm_cmd``).
* ``mode: on_controller``: the controller runs with its output remapped to ``pwm_ctrl``
  (``--ros-args -r pwm_cmd:=pwm_ctrl``); the node forwards every ``pwm_ctrl`` to ``pwm_cmd``, adding the
  excitation while an experiment runs (clipped to ``+-pwm_limit``). Outside the operating limits or without
  fresh joint_states it publishes 0 % instead of forwarding.

The excitation is indexed by the joint_states header stamps (sample ``k = round((t - t0) / Ts)``), its
sign follows the measured angle when conditioned. The experiment stops when the duration is reached, the
``stop`` service is called, the state leaves the operating limits, joint_states stop for
``sensor_timeout`` s or (on_controller) pwm_ctrl stops for ``command_timeout`` s; the last three publish
0 % PWM at once (a late check, the node itself stalled, waits one more tick: the states that arrived
meanwhile are still queued, no sensor loss). Recording goes on for ``tail`` s after the stop, then the
bag is closed in a thread of its own (pwm_ctrl is still forwarded meanwhile) and the outcome is published
on /diagnostics and in the log.

Recorded (raw CDR, receive time stamps, :class:`pend_id.bagfile.BagRecorder`): joint_states, pwm_cmd, pwm_applied,
setpoint, excitation, pwm_ctrl, in ``<bag_folder>/id_<UTC time>/``.

Services (std_srvs/Trigger): ``start``, ``stop``, ``fit`` (ARMAX theta/u and x/theta on the last recording
-> ``<bag>/model.json``, summary on /diagnostics), ``diagnose`` (the diagnosis ladder on the last
recording -> report in ``<bag>/diagnosis/``, summary on /diagnostics).

Ctrl-C / SIGTERM: 0 % PWM is published, the bag closed, then the node exits.
"""
import math
import signal
import threading

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from pend_plant.limits import OperatingLimits

from ..bagfile import STORAGES, BagError, BagRecorder, typestore
from ..excitation import Experiment, prmls
from .common import describe, number_in, one_of, set_result, status, validate
from ..identifier.fit import fit_message, fit_recording, write_model
from .recorder_node import new_bag_path

FLOAT = 'std_msgs/msg/Float64'
JOINTS = 'sensor_msgs/msg/JointState'
NAME = 'identifier'
DEPTH = 100
"""Subscription queue depth: a stalled node catches up instead of losing samples of the recording."""
WATCH = 0.05
"""Period of the timeout watch, s."""


def _orders(v):
    vals = list(v)
    if len(vals) != 4 or any(isinstance(x, bool) or not isinstance(x, int) for x in vals):
        return f'must be 4 integers [na, nb, nc, nk], got {vals}'
    if vals[0] < 1 or vals[1] < 1 or vals[2] < 0 or vals[3] < 0 or max(vals) > 20:
        return f'must be [na >= 1, nb >= 1, nc >= 0, nk >= 0], each <= 20, got {vals}'
    return None


def _nonempty(v):
    return None if isinstance(v, str) and v.strip() else 'must be a non-empty string'


# name: (default, description, check, descriptor range (lo, hi) or None)
PARAMS = {
    'mode': ('open_loop', 'open_loop: publish the excitation on pwm_cmd; on_controller: forward pwm_ctrl '
             '(the controller remapped) plus the excitation', one_of('open_loop', 'on_controller'), None),
    'excitation': ('conditioned', 'conditioned: PRMLS magnitude with the sign of theta; prmls: as generated',
                   one_of('conditioned', 'prmls'), None),
    'levels': (8, 'number of PRMLS levels, evenly spaced over [-amplitude, amplitude]',
               number_in(2, 101), (2, 101)),
    'min_hold': (0.1, 'minimum hold time of a level, s', number_in(0.001, 10.0, 's'), (0.001, 10.0)),
    'amplitude': (50.0, 'largest PRMLS magnitude, % PWM', number_in(0.0, 100.0, '%', open_low=True),
                  (0.0, 100.0)),
    'duration': (4.0, 'experiment length, s', number_in(0.0, 600.0, 's', open_low=True), (0.0, 600.0)),
    'sample_time': (0.01, 'PRMLS sample time Ts, s (the plant publishes joint_states every Ts)',
                    number_in(0.0, 1.0, 's', open_low=True), (0.0, 1.0)),
    'seed': (0, 'PRMLS random seed (same seed, same sequence)', number_in(0, 2 ** 31 - 1), (0, 2 ** 31 - 1)),
    'deadband': (0.0, 'conditioning: |theta| below this (rad) keeps the PRMLS own sign',
                 number_in(0.0, 0.1, 'rad'), (0.0, 0.1)),
    'pwm_limit': (100.0, 'clip of the published command, % PWM', number_in(0.0, 100.0, '%', open_low=True),
                  (0.0, 100.0)),
    'limits.cart_min': (0.05 * 0.866, 'operating limit: lowest cart position, m from the left end',
                        number_in(-10.0, 10.0, 'm'), (-10.0, 10.0)),
    'limits.cart_max': (0.95 * 0.866, 'operating limit: highest cart position, m', number_in(-10.0, 10.0, 'm'),
                        (-10.0, 10.0)),
    'limits.theta_max': (math.radians(36.0), 'operating limit: largest |theta|, rad',
                         number_in(0.0, math.pi, 'rad', open_low=True), (0.0, math.pi)),
    'sensor_timeout': (0.2, 's without joint_states that stops the experiment', number_in(0.01, 5.0, 's'),
                       (0.01, 5.0)),
    'command_timeout': (0.2, 'on_controller: s without pwm_ctrl that stops the experiment',
                        number_in(0.01, 5.0, 's'), (0.01, 5.0)),
    'tail': (0.2, 's recorded after the excitation stops (counted in joint_states samples)',
             number_in(0.0, 5.0, 's'), (0.0, 5.0)),
    'bag_folder': ('bags', 'folder for new bags (id_<UTC time>)', _nonempty, None),
    'storage': ('mcap', 'rosbag2 storage: mcap or sqlite3', one_of(*STORAGES), None),
    'chunk_duration': (0.5, 's of record time per bag file: what a SIGKILL can lose',
                       number_in(0.05, 60.0, 's'), (0.05, 60.0)),
    'fit.orders_theta_u': ([3, 3, 2, 1], 'ARMAX orders [na, nb, nc, nk] of theta/u', _orders, None),
    'fit.orders_x_theta': ([3, 3, 2, 0], 'ARMAX orders [na, nb, nc, nk] of x/theta', _orders, None),
    'fit.angle_limit_pct': (18.64, 'fit data selection: cut each run at |theta| > this % of 180 deg',
                            number_in(0.0, 100.0, '%', open_low=True), (0.0, 100.0)),
    'diagnose.model': ('utfpr2022', 'plant model the diagnosis starts from (name or YAML path)',
                       _nonempty, None),
}
RULES = {name: spec[2] for name, spec in PARAMS.items()}


class Identifier(Node):
    def __init__(self):
        super().__init__(NAME)
        for name, (default, text, _, rng) in PARAMS.items():
            lo, hi = rng if rng else (None, None)
            self.declare_parameter(name, default, describe(text, lo=lo, hi=hi, integer=isinstance(default, int)))
        reason = self._check(self.params())
        if reason:
            raise ValueError(reason)
        self._lock = threading.RLock()
        self._state = 'idle'          # idle | running | tail | closing (the bag closes in a thread)
        self._busy = None             # 'fit' | 'diagnose' while a service works on the last bag
        self._joint = None            # (receive ns, stamp ns, x m, theta rad)
        self._ctrl = None             # (receive ns, % PWM)
        self._bag = None
        self.last_bag = None
        self._exp = None
        self._t0 = None
        self._stop_info = None
        self._tail_states = 0
        self._warned = set()
        self._last_watch = None       # ns of the last timeout check
        self._closer = None           # thread closing the last bag
        typestore()                   # built once now, not in the first start (a stall of the loop)
        self._pub = self.create_publisher(Float64, 'pwm_cmd', 10)
        self._pub_exc = self.create_publisher(Float64, 'excitation', 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(JointState, 'joint_states', self._on_joints, DEPTH, raw=True)
        self.create_subscription(Float64, 'pwm_ctrl', self._on_ctrl, DEPTH, raw=True)
        self._topic_cmd = self.resolve_topic_name('pwm_cmd')
        self._topic_joints = self.resolve_topic_name('joint_states')
        self._topic_ctrl = self.resolve_topic_name('pwm_ctrl')
        for topic in ('pwm_cmd', 'pwm_applied', 'setpoint', 'excitation'):
            name = self.resolve_topic_name(topic)
            self.create_subscription(Float64, topic, lambda d, n=name: self._record(n, FLOAT, d), DEPTH,
                                     raw=True)
        self.create_service(Trigger, 'start', self._on_start)
        self.create_service(Trigger, 'stop', self._on_stop)
        slow = MutuallyExclusiveCallbackGroup()
        self.create_service(Trigger, 'fit', self._on_fit, callback_group=slow)
        self.create_service(Trigger, 'diagnose', self._on_diagnose, callback_group=slow)
        self.add_on_set_parameters_callback(self._on_params)
        self.create_timer(WATCH, self._watch)
        self.create_timer(1.0, self._heartbeat)
        self.get_logger().info(f'identifier ready ({self.p("mode")}, {self.p("excitation")}); '
                               'call start to run an experiment')

    # ------------------------------------------------------------------ parameters
    def p(self, name):
        return self.get_parameter(name).value

    def params(self):
        return {name: self.p(name) for name in PARAMS}

    @staticmethod
    def _check(values):
        reason = validate(RULES, values)
        if reason is None and values['limits.cart_min'] >= values['limits.cart_max']:
            reason = (f'limits.cart_min ({values["limits.cart_min"]:g} m) must be below '
                      f'limits.cart_max ({values["limits.cart_max"]:g} m)')
        return reason

    def _on_params(self, params):
        if self._state != 'idle':
            return set_result('an experiment is running: change parameters after it ends')
        merged = dict(self.params(), **{q.name: q.value for q in params})
        return set_result(self._check(merged))

    def _limits(self):
        return OperatingLimits(self.p('limits.cart_min'), self.p('limits.cart_max'), self.p('limits.theta_max'))

    # ------------------------------------------------------------------ inputs
    def _now(self):
        return self.get_clock().now().nanoseconds

    def _record(self, topic, msgtype, data):
        with self._lock:
            if self._bag is not None:
                try:
                    self._bag.write(topic, msgtype, data, self._now())
                except BagError as err:
                    self._warn_once('bag', f'recording error: {err}')

    def _warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warn(text)

    def _on_joints(self, data):
        now = self._now()
        msg = deserialize_message(data, JointState)
        names = list(msg.name)
        if 'cart' not in names or 'pole' not in names or len(msg.position) < len(names):
            self._warn_once('joints', f'joint_states without positions of joints cart and pole (names {names})')
            return
        x, theta = msg.position[names.index('cart')], msg.position[names.index('pole')]
        if not (math.isfinite(x) and math.isfinite(theta)):
            self._warn_once('nan', 'joint_states with NaN/inf positions ignored')
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec or now
        with self._lock:
            self._joint = (now, stamp, x, theta)
            self._record(self._topic_joints, JOINTS, data)
            if self._state == 'running':
                self._step_running(stamp, x, theta)
            elif self._state == 'tail':
                self._tail_states -= 1
                if self.p('mode') == 'open_loop':
                    self._publish(0.0, 0.0)

    def _step_running(self, stamp, x, theta):
        if self._t0 is None:
            self._t0 = stamp
        t = (stamp - self._t0) * 1e-9
        reason = self._exp.limits.violation(x, theta)
        if reason:
            return self._finish(f'operating limits: {reason}', 'warn', halt=True)
        if self._exp.finished(t):
            return self._finish(f'duration of {self._exp.duration:g} s reached', 'ok')
        if self.p('mode') == 'open_loop':
            self._publish(*self._exp.command(t, theta))

    def _on_ctrl(self, data):
        now = self._now()
        value = deserialize_message(data, Float64).data
        with self._lock:
            self._record(self._topic_ctrl, FLOAT, data)
            if self.p('mode') != 'on_controller':
                self._warn_once('ctrl', 'pwm_ctrl received but mode is open_loop: ignored')
                return
            if not math.isfinite(value):
                self._warn_once('ctrl_nan', f'non-finite pwm_ctrl {value} replaced by 0 %')
                value = 0.0
            self._ctrl = (now, value)
            if self._state == 'running' and self._t0 is not None:
                _, stamp, _, theta = self._joint
                self._publish(*self._exp.command((stamp - self._t0) * 1e-9, theta, base=value))
            elif self._safe_to_forward(now):
                limit = self.p('pwm_limit')
                self._publish(min(max(value, -limit), limit), 0.0)
            else:
                self._publish(0.0, 0.0)

    def _safe_to_forward(self, now):
        if self._joint is None or (now - self._joint[0]) * 1e-9 > self.p('sensor_timeout'):
            self._warn_once('fwd_stale', 'no fresh joint_states: publishing 0 % instead of pwm_ctrl')
            return False
        if self._limits().violation(self._joint[2], self._joint[3]):
            self._warn_once('fwd_limits', 'outside the operating limits: publishing 0 % instead of pwm_ctrl')
            return False
        self._warned.discard('fwd_stale')
        self._warned.discard('fwd_limits')
        return True

    def _publish(self, u, e):
        self._pub.publish(Float64(data=float(u)))
        self._pub_exc.publish(Float64(data=float(e)))

    # ------------------------------------------------------------------ experiment
    def _other_cmd_publishers(self):
        me = (self.get_name(), self.get_namespace())
        return [f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                for i in self.get_publishers_info_by_topic(self._topic_cmd)
                if (i.node_name, i.node_namespace) != me]

    def _refusal(self):
        """Why an experiment cannot start now, or None."""
        now = self._now()
        if self._state == 'closing':
            return f'the last recording ({self.last_bag}) is still being closed: start after it ends'
        if self._state != 'idle':
            return f'an experiment is running (recording to {self._bag.path if self._bag else self.last_bag})'
        if self._busy:
            return f'{self._busy} is working on the last recording: start after it ends'
        if self._joint is None or (now - self._joint[0]) * 1e-9 > self.p('sensor_timeout'):
            return 'no fresh joint_states: is the plant (plant_sim or the serial bridge) running?'
        reason = self._limits().violation(self._joint[2], self._joint[3])
        if reason:
            return f'the plant is outside the operating limits: {reason}'
        others = self._other_cmd_publishers()
        if others:
            hint = ('remap its output: --ros-args -r pwm_cmd:=pwm_ctrl' if self.p('mode') == 'on_controller'
                    else 'use mode on_controller and remap its output to pwm_ctrl')
            return f'{", ".join(others)} also publish pwm_cmd: {hint}'
        if self.p('mode') == 'on_controller' and (
                self._ctrl is None or (now - self._ctrl[0]) * 1e-9 > self.p('command_timeout')):
            return 'mode on_controller but no fresh pwm_ctrl: is the controller running with pwm_cmd:=pwm_ctrl?'
        return None

    def _on_start(self, request, response):
        with self._lock:
            reason = self._refusal()
            if reason is None:
                try:
                    reason = self._begin()
                except (ValueError, OSError) as err:
                    reason = str(err)
            response.success = reason is None
            response.message = reason or f'recording to {self._bag.path}'
        if reason:
            self.get_logger().warn(f'start refused: {reason}')
            self._diag('experiment', 'warn', f'start refused: {reason}')
        return response

    def _begin(self):
        p = self.params()
        seq = prmls(p['duration'], p['sample_time'], p['levels'], p['min_hold'], p['amplitude'], p['seed'])
        self._exp = Experiment(seq, p['sample_time'], conditioned=p['excitation'] == 'conditioned',
                               deadband=p['deadband'], limits=self._limits(), pwm_limit=p['pwm_limit'])
        path = new_bag_path(p['bag_folder'], 'id')
        path.parent.mkdir(parents=True, exist_ok=True)
        keys = ('mode', 'excitation', 'levels', 'min_hold', 'amplitude', 'duration', 'sample_time', 'seed',
                'deadband', 'pwm_limit')
        self._bag = BagRecorder(path, p['storage'], p['chunk_duration'],
                                custom_data={'identifier.' + k: p[k] for k in keys}, threaded=True)
        self.last_bag = path
        self._t0, self._stop_info, self._state = None, None, 'running'
        text = (f'experiment started: {p["excitation"]} PRMLS, {p["levels"]} levels, +-{p["amplitude"]:g} %, '
                f'hold >= {p["min_hold"]:g} s, {p["duration"]:g} s, seed {p["seed"]}, {p["mode"]}; '
                f'recording to {path}')
        self.get_logger().info(text)
        self._diag('experiment', 'ok', text, {'bag': path})
        return None

    def _on_stop(self, request, response):
        with self._lock:
            if self._state == 'running':
                self._finish('stopped by the stop service', 'ok')
                response.success, response.message = True, f'stopped; bag {self.last_bag}'
            elif self._state == 'tail':
                response.success, response.message = True, f'already stopping; bag {self.last_bag}'
            else:
                response.success, response.message = False, 'no experiment running'
        return response

    def _finish(self, reason, level, halt=False):
        """Stop the excitation (``halt``: publish 0 % at once); the bag closes after ``tail`` s."""
        if self._state != 'running':
            return
        if halt or self.p('mode') == 'open_loop':
            self._publish(0.0, 0.0)
        self._state = 'tail'
        # the tail ends after `tail` s worth of states (a stalled machine delays them, it does not
        # drop them), or after tail + sensor_timeout s of wall time if the states stopped
        self._tail_states = int(round(self.p('tail') / self.p('sample_time')))
        self._stop_info = (reason, level, self._now() + int((self.p('tail') + self.p('sensor_timeout')) * 1e9))
        self._log(level, f'experiment stopped: {reason}')

    def _log(self, level, text):
        # one call site per severity: rclpy refuses to change the severity of a call site
        if level == 'error':
            self.get_logger().error(text)
        elif level == 'warn':
            self.get_logger().warn(text)
        else:
            self.get_logger().info(text)

    def _close_bag(self, wait=False):
        """Close the bag in a thread of its own (state ``closing`` until it is done): closing waits for
        the writer to catch up, and in on_controller mode the controller's commands must keep being
        forwarded meanwhile. ``wait``: close here and now (shutdown)."""
        bag, self._bag, self._state = self._bag, None, 'closing'
        args = (bag, *self._stop_info[:2])
        if wait:
            self._closed(*args)
        else:
            self._closer = threading.Thread(target=self._closed, args=args, name='close bag', daemon=True)
            self._closer.start()

    def _closed(self, bag, reason, level):
        try:
            bag.close()
        except BagError as err:
            reason, level = f'{reason}; {err}', 'error'
            self.get_logger().error(str(err))
        counts = bag.counts
        with self._lock:
            self._state = 'idle'
        text = f'experiment ended: {reason}; bag {bag.path}'
        self.get_logger().info(text + f' ({", ".join(f"{t}: {n}" for t, n in sorted(counts.items()))})')
        self._diag('experiment', level, text, dict({'bag': bag.path, 'stop_reason': reason},
                                                   **{f'messages {t}': n for t, n in counts.items()}))

    def _watch(self):
        now = self._now()
        # This timer late by far means the node itself was stalled (a loaded machine): the states that
        # arrived meanwhile wait in the queue behind this callback, so judge their age at the next tick.
        stalled = self._last_watch is not None and (now - self._last_watch) * 1e-9 > 3 * WATCH
        self._last_watch = now
        with self._lock:
            if self._bag is not None:
                try:
                    self._bag.tick(now)
                except BagError as err:
                    self._warn_once('bag', f'recording error: {err}')
            if self._state == 'running' and not stalled:
                age = (now - self._joint[0]) * 1e-9
                if age > self.p('sensor_timeout'):
                    self._finish(f'no joint_states for {age:.2f} s', 'error', halt=True)
                elif self.p('mode') == 'on_controller' and (now - self._ctrl[0]) * 1e-9 > self.p('command_timeout'):
                    self._finish(f'no pwm_ctrl for {(now - self._ctrl[0]) * 1e-9:.2f} s', 'error', halt=True)
            if self._state == 'tail' and (self._tail_states < 0 or now >= self._stop_info[2]):
                self._close_bag()

    def shutdown(self):
        """Ctrl-C / SIGTERM: motor to 0 %, bag closed."""
        with self._lock:
            if self._state == 'running':
                self._finish('node shutting down', 'warn', halt=True)
            elif self.p('mode') == 'on_controller':
                self._publish(0.0, 0.0)          # the controller's output is no longer forwarded
            if self._bag is not None:
                self._close_bag(wait=True)
        if self._closer is not None:
            self._closer.join()

    # ------------------------------------------------------------------ diagnostics
    def _diag(self, what, level, message, values=None):
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status(f'{NAME}: {what}', level, message, values)]
        self._pub_diag.publish(msg)

    def _heartbeat(self):
        with self._lock:
            if self._state == 'running':
                t = 0.0 if self._t0 is None else (self._joint[1] - self._t0) * 1e-9
                self._diag('experiment', 'ok', f'running: {t:.1f} of {self._exp.duration:g} s',
                           {'bag': self._bag.path})
            elif self._state == 'idle':
                self._diag('experiment', 'ok', 'idle', {'last_bag': self.last_bag or ''})

    # ------------------------------------------------------------------ fit and diagnose
    def _claim(self, what):
        with self._lock:
            if self._state != 'idle':
                return 'an experiment is running: call it after the experiment ends'
            if self._busy:
                return f'{self._busy} is already running'
            if self.last_bag is None:
                return 'no recording yet: run an experiment (start) first'
            self._busy = what
            return None

    def _job(self, what, status, response, work):
        """Run ``work(bag) -> (text, values)`` on the last recording as service ``what``; errors
        (bad or too short data, ...) are answered and reported, and the node stays up."""
        reason = self._claim(what)
        if reason:
            response.success, response.message = False, reason
            return response
        bag = self.last_bag
        try:
            text, values = work(bag)
            self.get_logger().info(text)
            self._diag(status, 'ok', text, values)
            response.success, response.message = True, text
        except Exception as err:
            text = f'{what} failed on {bag}: ' + (str(err) if isinstance(err, ValueError)
                                                  else f'{type(err).__name__}: {err}')
            self.get_logger().error(text)
            self._diag(status, 'error', text, {'bag': bag})
            response.success, response.message = False, text
        finally:
            self._busy = None
        return response

    def _on_fit(self, request, response):
        def work(bag):
            self.get_logger().info(f'fitting ARMAX models on {bag}')
            result = fit_recording(bag, self.p('fit.orders_theta_u'), self.p('fit.orders_x_theta'),
                                   self.p('fit.angle_limit_pct'))
            return fit_message(result, write_model(result, bag))
        return self._job('fit', 'model', response, work)

    def _on_diagnose(self, request, response):
        def work(bag):
            from ..identifier.diagnose import diagnose_recording
            self.get_logger().info(f'diagnosing {bag} against model {self.p("diagnose.model")}')
            return diagnose_recording(bag, self.p('diagnose.model'))
        return self._job('diagnose', 'diagnosis', response, work)

def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        node = Identifier()
    except (ValueError, ParameterException) as err:
        rclpy.logging.get_logger(NAME).fatal(str(err))
        rclpy.try_shutdown()
        raise SystemExit(2)
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
