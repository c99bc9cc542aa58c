"""The identifier's logic without ROS: experiment state machine, recording, safety stops, jobs.

:class:`IdentifierCore` is fed what the node receives (``on_joints``, ``on_ctrl``, ``record``, the
periodic ``watch``) with receive times in ns, and answers the services (``start``, ``stop``,
``fit``, ``diagnose``). It acts through two callables given by the node: ``publish(u, e)`` (the
command on pwm_cmd and the excitation, % PWM) and ``report(what, level, text, values)`` (a status
on /diagnostics and a log line; ``what`` is ``experiment``, ``model``, ``diagnosis`` or ``job``).

Timing rules (see the node's docstring for the topics): the excitation is indexed by the
joint_states stamps; the experiment stops at the duration, on ``stop``, outside the operating
limits, or when joint_states (``sensor_timeout``) or, on_controller, pwm_ctrl (``command_timeout``)
stop, the last three with 0 % at once. A watch that comes late by far means the node itself was
stalled: the states that arrived meanwhile are still queued, so that watch defers the age check to
the next one; the next one checks whatever happens (a machine overloaded for good still trips).

``fit`` and ``diagnose`` are jobs: they start a thread on the last recording and return at once;
progress and the outcome are reported as ``what='job'`` (and ``model`` / ``diagnosis`` at the end).
"""
from __future__ import annotations

import math
import threading

from pend_plant.limits import OperatingLimits
from pend_plant.params import Param, nonempty, number_in, one_of

from ..data.bagfile import STORAGES, BagError, BagRecorder
from ..identification.excitation import Experiment, prmls

FIRMWARE_PWM_LIMIT = 70.0
"""% PWM the thesis firmware never exceeded (the controllers' default ``u_max``)."""

RECORDED_KEYS = ('mode', 'excitation', 'levels', 'min_hold', 'amplitude', 'duration', 'sample_time',
                 'seed', 'deadband', 'pwm_limit', 'setpoint.levels', 'setpoint.period')
"""Parameters written into the bag's custom data."""


def _orders(v):
    vals = list(v)
    if len(vals) != 4 or any(isinstance(x, bool) or not isinstance(x, int) for x in vals):
        return f'must be 4 integers [na, nb, nc, nk], got {vals}'
    if vals[0] < 1 or vals[1] < 1 or vals[2] < 0 or vals[3] < 0 or max(vals) > 20:
        return f'must be [na >= 1, nb >= 1, nc >= 0, nk >= 0], each <= 20, got {vals}'
    return None


def _levels(v):
    vals = list(v)
    if not vals or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                       for x in vals):
        return f'must be one or more finite positions in m, got {vals}'
    return None


def _effect_ids(v):
    from pend_plant.effects import CATALOG
    bad = [e for e in v if e.strip() and e not in CATALOG]
    return f'names unknown effects {bad}; known: {", ".join(CATALOG)}' if bad else None


def _n(default, text, lo, hi, unit='', open_low=False):
    return Param(default, text, number_in(lo, hi, unit, open_low=open_low), lo, hi)


PARAMS = {
    'mode': Param('open_loop', 'open_loop: publish the excitation on pwm_cmd; on_controller: forward pwm_ctrl '
                  '(the controller remapped) plus the excitation', one_of('open_loop', 'on_controller')),
    'excitation': Param('conditioned', 'conditioned: PRMLS magnitude with the sign of theta; prmls: as generated',
                        one_of('conditioned', 'prmls')),
    'levels': _n(8, 'number of PRMLS levels, evenly spaced over [-amplitude, amplitude]', 2, 101),
    'min_hold': _n(0.1, 'minimum hold time of a level, s', 0.001, 10.0, 's'),
    'amplitude': _n(50.0, 'largest PRMLS magnitude, % PWM', 0.0, 100.0, '%', True),
    'duration': _n(4.0, 'experiment length, s', 0.0, 600.0, 's', True),
    'sample_time': _n(0.01, 'PRMLS sample time Ts, s (the plant publishes joint_states every Ts)', 0.0, 1.0, 's',
                      True),
    'seed': _n(0, 'PRMLS random seed (same seed, same sequence)', 0, 2 ** 31 - 1),
    'deadband': _n(0.0, 'conditioning: |theta| below this (rad) keeps the PRMLS own sign', 0.0, 0.1, 'rad'),
    'pwm_limit': _n(70.0, 'clip of the published command, % PWM (above 70 %, the firmware limit, warns)',
                    0.0, 100.0, '%', True),
    'limits.cart_min': _n(0.05 * 0.866, 'operating limit: lowest cart position, m from the left end', -10.0, 10.0,
                          'm'),
    'limits.cart_max': _n(0.95 * 0.866, 'operating limit: highest cart position, m', -10.0, 10.0, 'm'),
    'limits.theta_max': _n(math.radians(36.0), 'operating limit: largest |theta|, rad', 0.0, math.pi, 'rad', True),
    'sensor_timeout': _n(0.2, 's without joint_states that stops the experiment', 0.01, 5.0, 's'),
    'command_timeout': _n(0.2, 'on_controller: s without pwm_ctrl that stops the experiment', 0.01, 5.0, 's'),
    'setpoint.levels': Param([0.433], 'cart set-points, m, stepped through while an experiment runs '
                             '(published on setpoint for the controller)', _levels),
    'setpoint.period': _n(0.0, 's each set-point is held; 0: the identifier publishes no set-point', 0.0, 600.0,
                          's'),
    'tail': _n(0.2, 's recorded after the excitation stops (counted in joint_states samples)', 0.0, 5.0, 's'),
    'bag_folder': Param('bags', 'folder for new bags (id_<UTC time>)', nonempty),
    'storage': Param('mcap', 'rosbag2 storage: mcap or sqlite3', one_of(*STORAGES)),
    'chunk_duration': _n(0.5, 's of record time per bag file: what a SIGKILL can lose', 0.05, 60.0, 's'),
    'fit.orders_theta_u': Param([3, 3, 2, 1], 'ARMAX orders [na, nb, nc, nk] of theta/u', _orders),
    'fit.orders_x_theta': Param([3, 3, 2, 0], 'ARMAX orders [na, nb, nc, nk] of x/theta', _orders),
    'fit.angle_limit_pct': _n(18.64, 'fit data selection: cut each run at |theta| > this % of 180 deg',
                              0.0, 100.0, '%', True),
    'diagnose.model': Param('utfpr2022', 'plant model the diagnosis starts from (name or YAML path)', nonempty),
    'diagnose.max_steps': _n(4, 'most effects the diagnosis ladder adds', 1, 10),
    'diagnose.include': Param([''], 'effects the ladder may add (ids of the catalog); empty: all', _effect_ids),
}


def check_params(values):
    """Cross-parameter problems of ``values`` (the single-value checks are the node's), or None."""
    if values['limits.cart_min'] >= values['limits.cart_max']:
        return (f'limits.cart_min ({values["limits.cart_min"]:g} m) must be below '
                f'limits.cart_max ({values["limits.cart_max"]:g} m)')
    if values['setpoint.period'] > 0:
        out = [x for x in values['setpoint.levels'] if not values['limits.cart_min'] < x < values['limits.cart_max']]
        if out:
            return (f'setpoint.levels {out} m outside the operating limits ({values["limits.cart_min"]:g}, '
                    f'{values["limits.cart_max"]:g}) m')
    return None


class IdentifierCore:
    """See the module docstring. ``params()`` returns the current parameter values (a dict),
    ``new_bag(folder)`` the path of a new bag folder, ``clock()`` the time in ns, ``qos(topic)`` the
    QoS the topic's publisher offers (recorded in the bag)."""

    def __init__(self, params, publish, report, new_bag, clock, watch_period, qos=None, publish_setpoint=None):
        self.params, self._publish_cb, self._report, self._new_bag = params, publish, report, new_bag
        self._publish_sp = publish_setpoint    # m -> None: the set-point schedule (setpoint.*)
        self._clock = clock          # () -> ns, the node's clock (wall or simulated time)
        self._qos = qos              # topic -> offered QoS dict or None (recorded in the bag)
        self.watch_period = watch_period
        self.lock = threading.RLock()
        self.state = 'idle'          # idle | running | tail | closing (the bag closes in a thread)
        self.busy = None             # 'fit' | 'diagnose' while a job works on the last bag
        self.joint = None            # (receive ns, stamp ns, x m, theta rad)
        self.ctrl = None             # (receive ns, % PWM)
        self.bag = None
        self.last_bag = None
        self.exp = None
        self._t0 = None
        self._stop = None            # (reason, level, wall ns the tail ends at the latest)
        self._tail_states = 0
        self._warned = set()
        self._stamped_at = None      # receive ns of the last stamped controller command
        self._held = None            # (% PWM, stamp ns): a stamped command ahead of its state
        self._applied_seen = False   # the plant stamps its applied commands (this experiment)
        self._closing_at = None      # tail over: the bag closes once this state's command is recorded
        self._schedule = None        # (set-points m, samples per level) of the running experiment
        self._last_watch = None
        self._deferred = False
        self._threads = []

    def p(self, name):
        return self.params()[name]

    def _limits(self):
        p = self.params()
        return OperatingLimits(p['limits.cart_min'], p['limits.cart_max'], p['limits.theta_max'])

    def warn_once(self, key, text):
        if key not in self._warned:
            self._warned.add(key)
            self._report('log', 'warn', text, None)

    def _publish(self, u, e):
        self._publish_cb(float(u), float(e))

    def _setpoint(self, k):
        """Publish the set-point in force at sample ``k`` of the experiment. Sent with the command
        that answers sample k - 1, just before it: the controller has answered k - 1 already, and
        the set-point reaches it before state k can (the plant steps on that command), so in
        lockstep each state is answered with the same set-point every run."""
        if self._schedule is not None:
            levels, samples_per_level = self._schedule
            self._publish_sp(levels[int(k / samples_per_level + 1e-9) % len(levels)])

    # ------------------------------------------------------------------ inputs
    def record(self, topic, msgtype, data, now):
        with self.lock:
            if self.bag is not None:
                try:
                    self.bag.write(topic, msgtype, data, now)
                except BagError as err:
                    self.warn_once('bag', f'recording error: {err}')

    def on_joint_state(self, now, stamp, names, positions):
        """A ``joint_states`` message (names, positions m/rad, stamp ns): checked, then :meth:`on_joints`."""
        names = list(names)
        if 'cart' not in names or 'pole' not in names or len(positions) < len(names):
            return self.warn_once('joints', f'joint_states without positions of cart and pole ({names})')
        x, theta = positions[names.index('cart')], positions[names.index('pole')]
        if not (math.isfinite(x) and math.isfinite(theta)):
            return self.warn_once('nan', 'joint_states with NaN/inf positions ignored')
        self.on_joints(now, stamp, x, theta)

    def on_joints(self, now, stamp, x, theta):
        with self.lock:
            self.joint = (now, stamp, x, theta)
            if self.state == 'running':
                self._step_running(stamp, x, theta)
            elif self.state == 'tail':
                self._tail_states -= 1
                if self.p('mode') == 'open_loop':
                    self._publish(0.0, 0.0)
                if self._tail_states < 0 and self._closing_at is None:
                    # at this state, not at the next watch: the same length every run; where the
                    # plant stamps its applied commands, once the one of this state is recorded too
                    if self._applied_seen:
                        self._closing_at = stamp
                    else:
                        self._close_bag()
            if self._held is not None and self._held[1] <= stamp:
                value, held_stamp = self._held
                self._held = None
                self._forward(now, value, held_stamp)

    def _step_running(self, stamp, x, theta):
        if self._t0 is None:
            self._t0 = stamp
        t = (stamp - self._t0) * 1e-9
        reason = self.exp.limits.violation(x, theta)
        if reason:
            return self.finish(f'operating limits: {reason}', 'warn', halt=True)
        if self.exp.finished(t):
            return self.finish(f'duration of {self.exp.duration:g} s reached', 'ok')
        if self.p('mode') == 'open_loop':
            self._setpoint(self.exp.index(t) + 1)
            self._publish(*self.exp.command(t, theta))

    def on_applied(self, stamp):
        """A stamped applied command (``pwm_applied_stamped``, stamp ns) has been recorded."""
        with self.lock:
            self._applied_seen = True
            if self.state == 'tail' and self._closing_at is not None and stamp >= self._closing_at:
                self._close_bag()

    def on_ctrl(self, now, value, stamp=None):
        """A controller command, % PWM (on_controller). ``stamp`` (ns): the stamp of the state it
        answers (``pwm_ctrl_stamped``). While a controller sends stamped commands (one within
        ``command_timeout``) its plain ``pwm_ctrl`` copies are not forwarded again, and a stamped
        command is paired with the excitation of its own state: one that arrives before that state
        (two topics from two nodes: no order between them) waits for it. Plain commands go with the
        last state received."""
        with self.lock:
            if self.p('mode') != 'on_controller':
                self.warn_once('ctrl', 'pwm_ctrl received but mode is open_loop: ignored')
                return
            if stamp is not None:
                self._stamped_at = now
            elif self._stamped_at is not None and (now - self._stamped_at) * 1e-9 <= self.p('command_timeout'):
                return                # its stamped copy is forwarded
            if not math.isfinite(value):
                self.warn_once('ctrl_nan', f'non-finite pwm_ctrl {value} replaced by 0 %')
                value = 0.0
            self.ctrl = (now, value)
            self._forward(now, value, stamp)

    def _forward(self, now, value, stamp):
        if self.state == 'running':
            if stamp is not None and self.joint is not None and stamp > self.joint[1]:
                self._held = (value, stamp)       # sent when its state arrives (on_joints)
                return
            if self._t0 is not None:
                _, s, _, theta = self.joint
                t = (s - self._t0) * 1e-9
                self._setpoint(self.exp.index(t) + 1)
                return self._publish(*self.exp.command(t, theta, base=value))
        if self._safe_to_forward(now):
            limit = self.p('pwm_limit')
            self._publish(min(max(value, -limit), limit), 0.0)
        else:
            self._publish(0.0, 0.0)

    def _safe_to_forward(self, now):
        if self.joint is None or (now - self.joint[0]) * 1e-9 > self.p('sensor_timeout'):
            self.warn_once('fwd_stale', 'no fresh joint_states: publishing 0 % instead of pwm_ctrl')
            return False
        if self._limits().violation(self.joint[2], self.joint[3]):
            self.warn_once('fwd_limits', 'outside the operating limits: publishing 0 % instead of pwm_ctrl')
            return False
        self._warned.discard('fwd_stale')
        self._warned.discard('fwd_limits')
        return True

    # ------------------------------------------------------------------ experiment
    def refusal(self, now, other_cmd_publishers):
        """Why an experiment cannot start now, or None."""
        if self.state == 'closing':
            return f'the last recording ({self.last_bag}) is still being closed: start after it ends'
        if self.state != 'idle':
            return f'an experiment is running (recording to {self.bag.path if self.bag else self.last_bag})'
        if self.busy:
            return f'{self.busy} is working on the last recording: start after it ends'
        if self.joint is None or (now - self.joint[0]) * 1e-9 > self.p('sensor_timeout'):
            return 'no fresh joint_states: is the plant (plant_sim or the serial bridge) running?'
        reason = self._limits().violation(self.joint[2], self.joint[3])
        if reason:
            return f'the plant is outside the operating limits: {reason}'
        if other_cmd_publishers:
            hint = ('remap its output: --ros-args -r pwm_cmd:=pwm_ctrl' if self.p('mode') == 'on_controller'
                    else 'use mode on_controller and remap its output to pwm_ctrl')
            return f'{", ".join(other_cmd_publishers)} also publish pwm_cmd: {hint}'
        if self.p('mode') == 'on_controller' and (
                self.ctrl is None or (now - self.ctrl[0]) * 1e-9 > self.p('command_timeout')):
            return 'mode on_controller but no fresh pwm_ctrl: is the controller running with pwm_cmd:=pwm_ctrl?'
        return None

    def start(self, now, other_cmd_publishers=()):
        """``(ok, message)``: start an experiment and its recording, or why not."""
        with self.lock:
            reason = self.refusal(now, other_cmd_publishers)
            if reason is None:
                try:
                    return True, self._begin()
                except (ValueError, OSError) as err:
                    reason = str(err)
        self._report('experiment', 'warn', f'start refused: {reason}', None)
        return False, reason

    def _begin(self):
        p = self.params()
        seq = prmls(p['duration'], p['sample_time'], p['levels'], p['min_hold'], p['amplitude'], p['seed'])
        self.exp = Experiment(seq, p['sample_time'], conditioned=p['excitation'] == 'conditioned',
                              deadband=p['deadband'], limits=self._limits(), pwm_limit=p['pwm_limit'])
        path = self._new_bag(p['bag_folder'])
        path.parent.mkdir(parents=True, exist_ok=True)
        self.bag = BagRecorder(path, p['storage'], p['chunk_duration'],
                               custom_data={'identifier.' + k: p[k] for k in RECORDED_KEYS}, threaded=True,
                               qos=self._qos)
        self.last_bag = path
        self._t0, self._stop, self.state = None, None, 'running'
        self._held, self._applied_seen, self._closing_at = None, False, None
        # the set-point schedule (levels m, samples per level), fixed for the experiment like its
        # parameters: no parameter lookup per sample
        self._schedule = ((tuple(float(x) for x in p['setpoint.levels']), p['setpoint.period'] / p['sample_time'])
                          if p['setpoint.period'] > 0 and self._publish_sp is not None else None)
        self._setpoint(0)
        text = (f'experiment started: {p["excitation"]} PRMLS, {p["levels"]} levels, +-{p["amplitude"]:g} %, '
                f'hold >= {p["min_hold"]:g} s, {p["duration"]:g} s, seed {p["seed"]}, {p["mode"]}; '
                f'recording to {path}')
        if p['pwm_limit'] > FIRMWARE_PWM_LIMIT:
            self._report('log', 'warn', f'pwm_limit {p["pwm_limit"]:g} % is above the {FIRMWARE_PWM_LIMIT:g} % '
                                        'the thesis firmware allowed: the real plant may hit its end stops', None)
        self._report('experiment', 'ok', text, {'bag': path})
        return f'recording to {path}'

    def stop(self):
        with self.lock:
            if self.state == 'running':
                self.finish('stopped by the stop service', 'ok')
                return True, f'stopped; bag {self.last_bag}'
            if self.state == 'tail':
                return True, f'already stopping; bag {self.last_bag}'
            return False, 'no experiment running'

    def finish(self, reason, level, halt=False):
        """Stop the excitation (``halt``: publish 0 % at once); the bag closes after ``tail`` s."""
        if self.state != 'running':
            return
        if halt or self.p('mode') == 'open_loop':
            self._publish(0.0, 0.0)
        if halt:
            self._held = None
        self.state = 'tail'
        # the tail ends after `tail` s worth of states (a stalled machine delays them, it does not
        # drop them), or after tail + sensor_timeout s of wall time if the states stopped
        self._tail_states = int(round(self.p('tail') / self.p('sample_time')))
        self._stop = (reason, level, self._clock() + int((self.p('tail') + self.p('sensor_timeout')) * 1e9))
        self._report('log', level, f'experiment stopped: {reason}', None)

    def _close_bag(self, wait=False):
        # closing waits for the writer to catch up; on_controller the controller's commands must
        # keep being forwarded meanwhile, so it runs in a thread of its own
        bag, self.bag, self.state = self.bag, None, 'closing'
        args = (bag, *self._stop[:2])
        if wait:
            self._closed(*args)
        else:
            self._spawn(self._closed, args, 'close bag')

    def _closed(self, bag, reason, level):
        try:
            bag.close()
        except BagError as err:
            reason, level = f'{reason}; {err}', 'error'
        counts = bag.counts
        with self.lock:
            self.state = 'idle'
        text = f'experiment ended: {reason}; bag {bag.path}'
        self._report('experiment', level, text, dict({'bag': bag.path, 'stop_reason': reason},
                                                     **{f'messages {t}': n for t, n in counts.items()}))

    def watch(self, now):
        """The periodic check (every ``watch_period`` s): timeouts, bag chunks, end of the tail."""
        stalled = self._last_watch is not None and (now - self._last_watch) * 1e-9 > 3 * self.watch_period
        self._last_watch = now
        with self.lock:
            if self.bag is not None:
                try:
                    self.bag.tick(now)
                except BagError as err:
                    self.warn_once('bag', f'recording error: {err}')
            defer = stalled and not self._deferred
            self._deferred = defer
            if self.state == 'running' and not defer:
                age = (now - self.joint[0]) * 1e-9
                if age > self.p('sensor_timeout'):
                    self.finish(f'no joint_states for {age:.2f} s', 'error', halt=True)
                elif self.p('mode') == 'on_controller' and (now - self.ctrl[0]) * 1e-9 > self.p('command_timeout'):
                    self.finish(f'no pwm_ctrl for {(now - self.ctrl[0]) * 1e-9:.2f} s', 'error', halt=True)
            tail_done = self._tail_states < 0 and self._closing_at is None
            if self.state == 'tail' and (tail_done or now >= self._stop[2]):
                self._close_bag()

    def progress(self):
        """Seconds of the experiment done (for the heartbeat), or None when not running."""
        with self.lock:
            if self.state != 'running':
                return None
            return 0.0 if self._t0 is None else (self.joint[1] - self._t0) * 1e-9

    def heartbeat(self):
        """The experiment's status line for /diagnostics: (text, key-values)."""
        t = self.progress()
        if t is not None:
            return f'running: {t:.1f} of {self.exp.duration:g} s', {'bag': self.last_bag}
        return ('idle', {'last_bag': self.last_bag or ''}) if self.state == 'idle' else None

    def shutdown(self):
        """Motor to 0 %, bag closed, jobs left to end (they are daemon threads)."""
        with self.lock:
            if self.state == 'running':
                self.finish('node shutting down', 'warn', halt=True)
            elif self.p('mode') == 'on_controller':
                self._publish(0.0, 0.0)          # the controller's output is no longer forwarded
            if self.bag is not None:
                self._close_bag(wait=True)
        for t in self._threads:
            if t.name == 'close bag':
                t.join()

    # ------------------------------------------------------------------ jobs
    def _spawn(self, target, args, name):
        t = threading.Thread(target=target, args=args, name=name, daemon=True)
        self._threads = [x for x in self._threads if x.is_alive()] + [t]
        t.start()
        return t

    def job(self, what, status, work, done=None):
        """Start ``work(bag, progress) -> (text, values)`` on the last recording in a thread; returns
        ``(ok, message)`` at once. Progress lines and the outcome are reported as ``job``; the
        outcome also as ``status``; errors (bad or too short data, ...) are reported, nothing raises.
        ``done(ok, text, values)``, if given, is called with the outcome after it is reported (from
        the job's thread; the identifier's Diagnose action answers with it)."""
        with self.lock:
            if self.state != 'idle':
                return False, 'an experiment is running: call it after the experiment ends'
            if self.busy:
                return False, f'{self.busy} is already running'
            if self.last_bag is None:
                return False, 'no recording yet: run an experiment (start) first'
            self.busy, bag = what, self.last_bag
        self._report('job', 'ok', f'{what} running on {bag}', {'job': what, 'state': 'running', 'bag': bag})
        self._spawn(self._run_job, (what, status, work, bag, done), what)
        return True, f'{what} started on {bag}: progress and result on /diagnostics ({status}, job)'

    def _run_job(self, what, status, work, bag, done=None):
        def progress(text):
            self._report('job', 'ok', f'{what}: {text}', {'job': what, 'state': 'running', 'bag': bag})
        try:
            text, values = work(bag, progress)
            level, state = 'ok', 'done'
        except Exception as err:     # any failure of the job is reported, the node stays up
            text = f'{what} failed on {bag}: ' + (str(err) if isinstance(err, ValueError)
                                                  else f'{type(err).__name__}: {err}')
            values, level, state = {'bag': bag}, 'error', 'failed'
        with self.lock:
            self.busy = None
        self._report(status, level, text, values)
        self._report('job', level, text, {'job': what, 'state': state, 'bag': bag})
        if done is not None:
            done(state == 'done', text, values)
