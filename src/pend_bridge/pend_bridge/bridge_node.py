"""``serial_bridge``: the real plant (its Arduino Due firmware, protocol v2) as ROS 2 topics.

Publishes ``joint_states`` (sensor_msgs/JointState: ``cart`` m / m/s / effort N, ``pole`` rad /
rad/s; one message per INFO frame, stamped with the firmware's sample time ``t_ms`` mapped onto
the host clock (:class:`pend_bridge.kinematics.FirmwareClock`), velocities by backward difference
over ``t_ms``, the cart effort the nominal force of the PWM the firmware applies, as ``plant_sim``
reports it), ``pwm_applied`` (std_msgs/Float64, that PWM in %) and ``/diagnostics`` (link state,
frame and error counters per reason, host latency, firmware flags) at 2 Hz and on every event.
Subscribes ``pwm_cmd`` (std_msgs/Float64, % PWM -> ``<PWM#..>``), ``setpoint`` (std_msgs/Float64,
m -> ``<SPX#..>`` for the on-board controller) and ``cart_goto`` (std_msgs/Float64, m ->
``<POSX#..>``). Services: ``~/reference`` (std_srvs/Trigger: ``<SETX>`` + ``<SET0>``),
``~/enable`` (std_srvs/SetBool: ``<START>`` / ``<PWM#0>`` + ``<STOP>``), ``~/onboard_control``
(std_srvs/SetBool: ``<CTRL#..>``), ``~/reset`` (std_srvs/Trigger: ``<RESET>``, clears a trip);
each waits for the firmware's flags to confirm.

Safety (:mod:`pend_bridge.safety`): the node starts disarmed (``<STOP>`` on connect); ``auto_enable``
arms once, on the first connection, never after a trip. Sensor loss, link loss, leaving the
operating limits, a non-finite ``pwm_cmd`` or two ``pwm_cmd`` publishers send PWM 0 + STOP and
latch a trip until ``~/reset``; ``command_timeout`` s without ``pwm_cmd`` sends PWM 0; after enable
the first command must be 0; commands are clamped to ``u_max`` (70 %). ``<HB>`` every 0.1 s keeps
the firmware's host watchdog fed: if this node dies, the firmware stops every motion. Shutdown
(SIGINT, SIGTERM) sends PWM 0 + STOP. Without a port, or while the port cannot be opened, the
node keeps retrying every ``reconnect_period`` s and reports the reason as ERROR on /diagnostics.
See docs/bridge.md.
"""
import math
import signal
import threading
import time
from collections import deque

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_plant import units
from pend_plant.limits import OperatingLimits
from pend_plant.model import load_model

from .emulator import DEFAULT_GAINS
from .kinematics import FirmwareClock, InfoToJoint, cart_m_to_pct
from .link import OPEN, SerialLink
from .protocol import PROTOCOL_VERSION, Flags, FrameError, Info, encode, flag_names
from .safety import COMMAND_STALE, SENSOR_BACK, SENSOR_LOST, BridgeSafety

FIRMWARE_TS = 0.01
"""The firmware's sample time, s (INFO every Ts; the on-board PI-DF runs at it)."""

HEARTBEAT_PERIOD = 0.1
"""s between ``<HB>`` frames (the firmware stops everything after 0.5 s without a host frame)."""

FLOATS = {  # name: (default, lo, hi, unit, meaning)
    'sensor_timeout': (0.1, 0.02, 5.0, 's', 'no INFO for this long: PWM 0 + STOP, trip'),
    'command_timeout': (0.2, 0.02, 5.0, 's', 'no pwm_cmd for this long: PWM 0'),
    'reconnect_period': (1.0, 0.1, 10.0, 's', 'retry period while the port is missing'),
    'reply_timeout': (0.5, 0.05, 5.0, 's', 'how long services wait for the firmware flags'),
    'rail_length': (units.RAIL_LENGTH_M, 0.1, 5.0, 'm', 'rail length (100 % of the cart range)'),
    'u_max': (70.0, 1.0, 100.0, '% PWM', 'pwm_cmd is clamped to +-u_max (the thesis used 70)'),
    'malformed_warn_rate': (1.0, 0.0, 1000.0, 'frames/s',
                            'malformed frames per second (over 5 s) that raise WARN'),
}
INTS = {
    'baud': (115200, 300, 4000000, 'baud', 'serial baud rate'),
    'fan_pct': (0, 0, 100, '% PWM', 'cooling fan duty sent on connect and on change'),
}


def check_param(name, value):
    """The checked value of parameter ``name``, or raise ValueError with the reason."""
    if name in FLOATS:
        _, lo, hi, unit, _ = FLOATS[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{name} must be a number, got {value!r}')
        value = float(value)
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f'{name} = {value} must be finite and within [{lo}, {hi}] {unit}')
        return value
    if name in INTS:
        _, lo, hi, unit, _ = INTS[name]
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise ValueError(f'{name} = {value!r} must be an integer within [{lo}, {hi}] {unit}')
        return value
    if name == 'gains':
        return check_gains(value)
    if name == 'port' and not isinstance(value, str):
        raise ValueError('port must be a device path string')
    return value


def check_gains(value):
    """The 8 on-board PI-DF gains as floats, or ValueError saying why they would be unsafe."""
    g = [float(v) for v in value]
    if len(g) != 8 or not all(map(math.isfinite, g)):
        raise ValueError('gains must be 8 finite numbers: inner Kp, Ki, Kd, Tf, outer Kp, Ki, '
                         'Kd, Tf (percent units, s)')
    for tf in (g[3], g[7]):
        if not tf > FIRMWARE_TS / 2:
            raise ValueError(f'gains: Tf = {tf} s must exceed Ts/2 = {FIRMWARE_TS / 2} s (the '
                             'explicit-Euler derivative filter of the firmware is unstable below)')
    if any(v > 0 for v in g[:3]) or any(v < 0 for v in g[4:7]):
        raise ValueError('gains: inner Kp, Ki, Kd must be <= 0 and outer Kp, Ki, Kd >= 0 on this '
                         'plant (a flipped sign is positive feedback)')
    try:
        encode('GAIN', *g)
    except FrameError as exc:     # the firmware would drop it
        raise ValueError(f'gains cannot be sent: {exc}') from None
    return g


class SerialBridge(Node):
    def __init__(self):
        super().__init__('serial_bridge')
        self.declare_parameter('port', '', ParameterDescriptor(
            description='serial device of the Arduino Due (e.g. /dev/ttyACM0) or an emulator pty'))
        for name, (default, lo, hi, unit, doc) in FLOATS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=f'{doc} [{unit}]', floating_point_range=[
                    FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]))
        for name, (default, lo, hi, unit, doc) in INTS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=f'{doc} [{unit}]',
                integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)]))
        self.declare_parameter('gains', list(DEFAULT_GAINS), ParameterDescriptor(
            description='on-board cascade PI-DF gains sent as GAIN: inner Kp, Ki, Kd, Tf, '
                        'outer Kp, Ki, Kd, Tf (percent units, s)'))
        self.declare_parameter('auto_enable', False, ParameterDescriptor(
            description='send START on the first connection (else wait for ~/enable); never '
                        're-arms after a trip or a link loss'))
        self.declare_parameter('follow_host_clock', True, ParameterDescriptor(
            description='stamp states with the firmware time mapped onto the host clock and '
                        'following it (default); false: the firmware time from the first frame '
                        'on (an emulator in lockstep, whose time runs slower than the host\'s)',
            read_only=True))
        self.declare_parameter('model', 'utfpr2022', ParameterDescriptor(
            description='plant model whose actuator gain turns the applied PWM into the cart '
                        'effort (N) of joint_states', read_only=True))
        actuator = load_model(self.get_parameter('model').value).actuator
        self._force_per_pct, self._sat_pct = actuator.gain, actuator.saturation
        self.p = {}
        for name in ['port', 'gains', *FLOATS, *INTS]:
            self.p[name] = check_param(name, self.get_parameter(name).value)
        self._lock = threading.Lock()
        self.safety = BridgeSafety(self.p['sensor_timeout'], self.p['command_timeout'],
                                   self.p['u_max'], OperatingLimits.for_rail(self.p['rail_length']))
        self.kin = InfoToJoint(self.p['rail_length'])
        self.clock = FirmwareClock(follow=self.get_parameter('follow_host_clock').value)
        self.latency = deque(maxlen=500)   # host latency of the last INFO frames, s
        self._malformed_hist = deque(maxlen=12)  # (monotonic s, malformed count) at 2 Hz
        self.info = None                 # last Info
        self.version = None              # firmware protocol version (VER reply)
        self.firmware_gains = None
        self.info_count = 0
        self._last_diag_key = None
        self._pub_js = self.create_publisher(JointState, 'joint_states', 100)  # slow readers catch up
        self._auto_used = False
        self._pub_pwm = self.create_publisher(Float64, 'pwm_applied', 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Float64, 'pwm_cmd', self._on_pwm, 10)
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)
        self.create_subscription(Float64, 'cart_goto', self._on_goto, 10)
        services = MutuallyExclusiveCallbackGroup()   # they wait for the firmware; timers go on
        self.create_service(Trigger, '~/reference', self._on_reference, callback_group=services)
        self.create_service(SetBool, '~/enable', self._on_enable, callback_group=services)
        self.create_service(SetBool, '~/onboard_control', self._on_onboard,
                            callback_group=services)
        self.create_service(Trigger, '~/reset', self._on_reset, callback_group=services)
        self.add_on_set_parameters_callback(self._on_params)
        self.link = SerialLink(self._on_frame, self._on_connect, port=self.p['port'],
                               baud=self.p['baud'], reconnect_period=self.p['reconnect_period'],
                               heartbeat_period=HEARTBEAT_PERIOD)
        self._was_open = False
        self._auto_pending = False
        self.create_timer(0.01, self._watchdog)
        self.create_timer(0.5, self._publish_diagnostics)
        if not self.p['port']:
            self.get_logger().error('no serial port set: run with --ros-args -p port:=/dev/ttyACM0 '
                                    '(or the path firmware_emulator prints); waiting')
        else:
            self.get_logger().info(f'serial bridge on {self.p["port"]} at {self.p["baud"]} baud')
        self.link.start()

    # --- serial side (reader thread) ------------------------------------------------------------
    def _now(self):
        return time.monotonic()

    def _on_connect(self):
        """A new connection: motor off and disarmed until the firmware proves alive (INFO, VER)."""
        with self._lock:
            self.version = None
            self.info = None
            self.kin.reset()
            self.clock.reset()
            self.safety.watch(self._now())
            # once per node, on the first connection: a reconnection after a loss never re-arms
            self._auto_pending = (bool(self.get_parameter('auto_enable').value)
                                  and not self._auto_used and not self.safety.tripped)
        if self.safety.armed:
            self.safety.disarm('not enabled (call enable)')
        self.get_logger().info(f'connected to {self.link.port}; asking the firmware version')
        self.link.send('PWM', 0.0)
        self.link.send('STOP')
        # negotiation: VER without a CRC, so that a v1 firmware understands and answers it
        self.link.send_raw(encode('VER', version=1))
        self.link.send('GAIN', *self.p['gains'])
        self.link.send('FAN_SPD', self.p['fan_pct'])

    def _maybe_auto_enable(self):
        if self._auto_pending and self.version == PROTOCOL_VERSION and self.info is not None:
            self._auto_pending, self._auto_used = False, True
            ok, message = self.safety.arm(self._now())
            if ok:
                self.link.send('START')
                self.get_logger().info('auto_enable: sent START, pwm_cmd drives the motor')
            else:
                self.get_logger().warn(f'auto_enable refused: {message}')

    def _on_frame(self, frame):
        if frame.command == 'INFO':
            info = Info.from_frame(frame)
            now = self._now()
            host_ns = self.get_clock().now().nanoseconds
            with self._lock:
                reading = self.kin.update(info)
                stamp, latency = self.clock.update(info.t_ms, host_ns * 1e-9)
                self.latency.append(latency)
                self.info = info
                self.info_count += 1
                self.safety.on_info(now)
            referenced = (info.flags & (Flags.REF_X | Flags.REF_THETA)) == (Flags.REF_X
                                                                            | Flags.REF_THETA)
            why = self.safety.on_state(reading.x, reading.theta, referenced)
            if why is None and self.safety.armed and info.flags & (Flags.LIMIT_TRIP
                                                                   | Flags.HOST_LOST):
                why = f'the firmware stopped the motor ({" ".join(flag_names(info.flags))})'
                self.safety.disarm(why, trip=True)
            if why:
                self._stop_motor(why)
            msg = JointState()
            sec, nsec = divmod(int(round(stamp * 1e9)), 1_000_000_000)
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.name = ['cart', 'pole']
            msg.position = [reading.x, reading.theta]
            msg.velocity = [reading.xdot, reading.thetadot]
            pwm = min(max(reading.pwm_pct, -self._sat_pct), self._sat_pct)
            msg.effort = [self._force_per_pct * pwm, 0.0]
            self._pub_js.publish(msg)
            self._pub_pwm.publish(Float64(data=reading.pwm_pct))
            self._maybe_auto_enable()
        elif frame.command == 'VER':
            self.version = frame.values[0] if frame.values else None
            if self.version != PROTOCOL_VERSION:
                self.get_logger().error(
                    f'firmware speaks protocol v{self.version}, this bridge v{PROTOCOL_VERSION} '
                    '(CRC on every frame, host heartbeat): refused, nothing is forwarded; flash '
                    'the firmware of src/pend_bridge/firmware')
                self.safety.disarm(f'protocol mismatch: firmware v{self.version}, bridge '
                                   f'v{PROTOCOL_VERSION}')
                self.link.send('STOP')
            else:
                self.get_logger().info(f'firmware protocol v{self.version}')
        elif frame.command == 'GAIN':
            self.firmware_gains = list(frame.values)

    # --- ROS side -------------------------------------------------------------------------------
    def _on_pwm(self, msg):
        was_armed = self.safety.armed
        u, note = self.safety.command(msg.data, self._now())
        if was_armed and not self.safety.armed:          # a non-finite command tripped
            self._stop_motor(note)
            return
        if u is None:
            if msg.data != 0.0:
                self.get_logger().warn(f'pwm_cmd ignored: {note}', throttle_duration_sec=5.0)
            return
        if note:
            self.get_logger().warn(note, throttle_duration_sec=5.0)
        self.link.send('PWM', u)

    def _stop_motor(self, why):
        """PWM 0 and STOP at once; the trip is already latched in ``safety``."""
        self.link.send('PWM', 0.0)
        self.link.send('STOP')
        self.get_logger().error(f'motor stopped: {why}; call reset, then enable')
        self._publish_diagnostics()

    def _position_pct(self, what, x):
        pct = cart_m_to_pct(x, self.p['rail_length']) if math.isfinite(x) else math.nan
        if not 0.0 <= pct <= 100.0:
            self.get_logger().warn(f'refused {what} {x} m: outside the rail [0, '
                                   f'{self.p["rail_length"]}] m')
            return None
        return pct

    def _on_setpoint(self, msg):
        pct = self._position_pct('setpoint', msg.data)
        if pct is not None:
            self.link.send('SPX', pct)

    def _on_goto(self, msg):
        pct = self._position_pct('cart_goto', msg.data)
        if pct is not None and self.safety.armed:
            self.link.send('POSX', pct)
        elif pct is not None:
            self.get_logger().warn(f'cart_goto ignored: {self.safety.reason}')

    def _wait_flags(self, want, unwanted=Flags(0)):
        """Wait for an INFO newer than now whose flags have ``want`` and not ``unwanted``."""
        start = self.info_count
        deadline = self._now() + self.p['reply_timeout']
        while self._now() < deadline:
            info = self.info
            if info is not None and self.info_count > start + 1:
                if (info.flags & want) == want and not info.flags & unwanted:
                    return True
            time.sleep(0.005)
        return False

    def _link_problem(self):
        if self.link.state != OPEN:
            return f'serial link {self.link.state}: {self.link.error}'
        if self.version is not None and self.version != PROTOCOL_VERSION:
            return f'firmware protocol v{self.version}, bridge v{PROTOCOL_VERSION}'
        if self.safety.sensor_lost or self.info is None:
            return 'no INFO frames from the firmware'
        if self.version != PROTOCOL_VERSION:
            return 'the firmware did not answer VER'
        return None

    def _on_reference(self, request, response):
        problem = self._link_problem()
        if problem is None:
            self.link.send('SETX')
            self.link.send('SET0')
            if self._wait_flags(Flags.REF_X | Flags.REF_THETA):
                response.success, response.message = True, 'cart and pole encoders referenced'
            else:
                problem = 'the firmware did not confirm the references'
        if problem:
            response.success, response.message = False, f'reference failed: {problem}'
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _on_enable(self, request, response):
        problem = self._link_problem() if request.data else None
        if request.data and problem is None and self.safety.tripped:
            problem = f'tripped ({self.safety.reason}): call reset first'
        if request.data and problem is None:
            self.link.send('START')
            if self._wait_flags(Flags.CONNECTED, Flags.LIMIT_TRIP | Flags.HOST_LOST):
                response.success, response.message = self.safety.arm(self._now())
            else:
                problem = ('the firmware did not confirm START (a latched LIMIT_TRIP or '
                           'HOST_LOST needs reset)')
        elif not request.data:
            self.link.send('PWM', 0.0)
            self.link.send('STOP')
            self.safety.disarm('disabled by the enable service')
            ok = self.link.state == OPEN and self._wait_flags(Flags(0), Flags.CONNECTED)
            response.success = ok
            response.message = ('disabled: motor stopped' if ok else
                                'disabled here, but the firmware did not confirm STOP')
        if problem:
            response.success, response.message = False, f'enable refused: {problem}'
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _on_reset(self, request, response):
        """Clear the bridge's trip and the firmware's LIMIT_TRIP / HOST_LOST; stays disabled."""
        problem = self._link_problem()
        if problem is None:
            self.link.send('PWM', 0.0)
            self.link.send('STOP')
            self.link.send('RESET')
            if self._wait_flags(Flags(0), Flags.LIMIT_TRIP | Flags.HOST_LOST | Flags.CONNECTED):
                self.safety.reset()
                response.success = True
                response.message = 'trips cleared: motor off, call enable to drive'
            else:
                problem = 'the firmware did not confirm RESET'
        if problem:
            response.success, response.message = False, f'reset refused: {problem}'
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _on_onboard(self, request, response):
        problem = self._link_problem()
        if problem is None and request.data and not self.safety.armed:
            problem = self.safety.reason
        if problem is None:
            self.link.send('CTRL', 1 if request.data else 0)
            want, unwanted = ((Flags.CONTROL_ON, Flags(0)) if request.data
                              else (Flags(0), Flags.CONTROL_ON))
            if self._wait_flags(want, unwanted):
                response.success = True
                response.message = f'on-board control {"on" if request.data else "off"}'
            else:
                problem = 'the firmware did not confirm (is the plant referenced and able?)'
        if problem:
            response.success, response.message = False, f'onboard_control refused: {problem}'
        self.get_logger().info(response.message)
        return response

    def _on_params(self, params):
        new = {}
        for p in params:
            if p.name in ('auto_enable', 'use_sim_time'):
                continue
            if p.name not in self.p:
                return SetParametersResult(successful=False, reason=f'unknown parameter {p.name}')
            try:
                new[p.name] = check_param(p.name, p.value)
            except (ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        self.p.update(new)
        self.safety.sensor_timeout = self.p['sensor_timeout']
        self.safety.command_timeout = self.p['command_timeout']
        self.safety.u_max = self.p['u_max']
        self.safety.limits = OperatingLimits.for_rail(self.p['rail_length'])
        self.link.reconnect_period = self.p['reconnect_period']
        self.kin.rail_length = self.p['rail_length']
        if 'port' in new or 'baud' in new:
            self.link.configure(self.p['port'], self.p['baud'])
        if 'gains' in new:
            self.link.send('GAIN', *self.p['gains'])
        if 'fan_pct' in new:
            self.link.send('FAN_SPD', self.p['fan_pct'])
        for name, value in new.items():
            self.get_logger().info(f'{name} = {value}')
        return SetParametersResult(successful=True)

    def _watchdog(self):
        is_open = self.link.state == OPEN
        if self._was_open and not is_open:
            self.safety.unwatch()
            self.safety.disarm(f'serial link lost: {self.link.error}', trip=True)
            self.get_logger().error(f'serial link lost: {self.link.error}; reconnecting (the '
                                    'trip stays latched: call reset, then enable)')
        self._was_open = is_open
        if self.safety.on_publishers(self.count_publishers('pwm_cmd')):
            self._stop_motor(self.safety.reason)
        for event in self.safety.check(self._now()):
            if event == SENSOR_LOST:
                self.link.send('PWM', 0.0)
                self.link.send('STOP')
                self.get_logger().error(f'no INFO for {self.safety.sensor_timeout} s: sent PWM 0 '
                                        'and STOP; call enable when the data is back')
            elif event == SENSOR_BACK:
                self.get_logger().info('INFO frames are back (motor stays disabled until enable)')
            elif event == COMMAND_STALE:
                self.link.send('PWM', 0.0)
                self.get_logger().warn(f'no pwm_cmd for {self.safety.command_timeout} s: '
                                       'sent PWM 0')
        key = self._status()[:2]
        if key != self._last_diag_key:
            self._publish_diagnostics()

    def _status(self):
        """(level, message) of the bridge now."""
        info = self.info
        if self.link.state != OPEN:
            return DiagnosticStatus.ERROR, f'serial link {self.link.state}: {self.link.error}'
        if self.safety.sensor_lost:
            return DiagnosticStatus.ERROR, (f'no INFO from the firmware for more than '
                                            f'{self.safety.sensor_timeout} s: motor stopped')
        if self.version is not None and self.version != PROTOCOL_VERSION:
            return DiagnosticStatus.ERROR, self.safety.reason
        if info is None:
            return DiagnosticStatus.WARN, 'port open, waiting for INFO frames'
        if self.safety.tripped:
            return DiagnosticStatus.WARN, self.safety.reason
        if info.flags & Flags.LIMIT_TRIP:
            return DiagnosticStatus.WARN, ('the firmware stopped the motor at the operating '
                                           'limits (checkLimits); call reset, then enable')
        if info.flags & Flags.HOST_LOST:
            return DiagnosticStatus.WARN, ('the firmware stopped every motion: its host '
                                           'heartbeat timed out; call reset, then enable')
        rate = self._malformed_rate()
        if rate > self.p['malformed_warn_rate']:
            return DiagnosticStatus.WARN, (f'noisy line: {rate:.1f} malformed frames/s (see the '
                                           'error_* counters)')
        if not info.flags & Flags.REF_X or not info.flags & Flags.REF_THETA:
            return DiagnosticStatus.WARN, 'encoders not referenced: call reference'
        if not self.safety.armed:
            return DiagnosticStatus.OK, self.safety.reason
        return DiagnosticStatus.OK, 'streaming, enabled'

    def _malformed_rate(self):
        """Malformed frames per second over the last ~5 s (from the 2 Hz diagnostics samples)."""
        hist = self._malformed_hist
        if len(hist) < 2 or hist[-1][0] <= hist[0][0]:
            return 0.0
        return (hist[-1][1] - hist[0][1]) / (hist[-1][0] - hist[0][0])

    def _publish_diagnostics(self):
        self._malformed_hist.append((self._now(), self.link.parser.malformed))
        level, message = self._status()
        self._last_diag_key = (level, message)
        info = self.info
        stats = self.link.parser.stats()
        now = self._now()
        age = self.safety.info_age(now)
        values = {
            'port': self.link.port, 'baud': self.link.baud, 'link': self.link.state,
            'link_error': self.link.error, 'connections': self.link.opens,
            'protocol_bridge': PROTOCOL_VERSION,
            'protocol_firmware': '' if self.version is None else self.version,
            **stats, 'info_frames': self.info_count, 'info_dropped': self.kin.dropped,
            **{f'error_{k}': v for k, v in self.link.parser.errors.items()},
            'malformed_per_s': f'{self._malformed_rate():.2f}',
            'last_malformed': self.link.parser.last_error,
            'reader_errors': self.link.callback_errors,
            **self._latency_values(),
            'info_age_s': '' if age is None else f'{age:.3f}',
            'armed': self.safety.armed, 'tripped': self.safety.tripped,
            'reason': self.safety.reason,
            'firmware_flags': '' if info is None else ' '.join(flag_names(info.flags)) or 'none',
            'firmware_flags_raw': '' if info is None else int(info.flags),
            'pwm_applied_pct': '' if info is None else info.pwm_pct,
            'firmware_gains': '' if self.firmware_gains is None else
            ','.join(f'{g:g}' for g in self.firmware_gains),
        }
        status = DiagnosticStatus(level=level, name='pend_bridge: serial link', message=message,
                                  hardware_id=self.link.port or 'none')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self._pub_diag.publish(arr)

    def _latency_values(self):
        lat = sorted(self.latency)
        if not lat:
            return {'latency_p50_ms': '', 'latency_max_ms': ''}
        return {'latency_p50_ms': f'{lat[len(lat) // 2] * 1e3:.2f}',
                'latency_max_ms': f'{lat[-1] * 1e3:.2f}'}

    def shutdown(self):
        """PWM 0 and STOP, then close the port."""
        if self.link.state == OPEN:
            self.link.send('PWM', 0.0)
            self.link.send('STOP')
            self.get_logger().info('sent PWM 0 and STOP')
        self.link.stop()


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(args=None):
    # Python's own Ctrl-C handling keeps the context valid until PWM 0 and STOP are sent
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, signal.default_int_handler)   # even if started with SIGINT ignored
    signal.signal(signal.SIGTERM, _interrupt)
    node = SerialBridge()
    try:
        rclpy.spin(node, executor=MultiThreadedExecutor(num_threads=2))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
