"""``serial_bridge``: the real plant (its Arduino Due firmware, protocol v1) as ROS 2 topics.

Publishes ``joint_states`` (sensor_msgs/JointState: ``cart`` m / m/s, ``pole`` rad / rad/s,
one message per INFO frame, velocities by backward difference over the firmware time stamps),
``pwm_applied`` (std_msgs/Float64, the PWM % the firmware applies) and ``/diagnostics`` (link
state, frame counters, firmware flags) at 2 Hz and on every event. Subscribes ``pwm_cmd``
(std_msgs/Float64, % PWM -> ``<PWM#..>``), ``setpoint`` (std_msgs/Float64, m -> ``<SPX#..>`` for
the on-board controller) and ``cart_goto`` (std_msgs/Float64, m -> ``<POSX#..>``). Services:
``reference`` (std_srvs/Trigger: ``<SETX>`` + ``<SET0>``), ``enable`` (std_srvs/SetBool:
``<START>`` / ``<PWM#0>`` + ``<STOP>``), ``onboard_control`` (std_srvs/SetBool: ``<CTRL#..>``);
each waits for the firmware's flags to confirm.

Safety (:mod:`pend_bridge.safety`): the node starts disarmed (``<STOP>`` on connect) unless
``auto_enable``; ``sensor_timeout`` s without INFO sends PWM 0 + STOP and latches a trip until the
next ``enable``; ``command_timeout`` s without ``pwm_cmd`` sends PWM 0; shutdown sends PWM 0 +
STOP. Without a port, or while the port cannot be opened, the node keeps retrying every
``reconnect_period`` s and reports the reason as ERROR on /diagnostics. See docs/bridge.md.
"""
import math
import signal
import threading
import time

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

from .emulator import DEFAULT_GAINS
from .kinematics import InfoToJoint, cart_m_to_pct
from .link import OPEN, SerialLink
from .protocol import PROTOCOL_VERSION, Flags, Info, flag_names
from .safety import COMMAND_STALE, SENSOR_BACK, SENSOR_LOST, BridgeSafety

FLOATS = {  # name: (default, lo, hi, unit, meaning)
    'sensor_timeout': (0.1, 0.02, 5.0, 's', 'no INFO for this long: PWM 0 + STOP, trip'),
    'command_timeout': (0.2, 0.02, 5.0, 's', 'no pwm_cmd for this long: PWM 0'),
    'reconnect_period': (1.0, 0.1, 10.0, 's', 'retry period while the port is missing'),
    'reply_timeout': (0.5, 0.05, 5.0, 's', 'how long services wait for the firmware flags'),
    'rail_length': (units.RAIL_LENGTH_M, 0.1, 5.0, 'm', 'rail length (100 % of the cart range)'),
    'u_max': (100.0, 1.0, 100.0, '% PWM', 'pwm_cmd is clamped to +-u_max'),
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
        g = [float(v) for v in value]
        if len(g) != 8 or not all(map(math.isfinite, g)) or g[3] <= 0 or g[7] <= 0:
            raise ValueError('gains must be 8 finite numbers: inner Kp, Ki, Kd, Tf, outer Kp, Ki, '
                             'Kd, Tf (percent units, Tf > 0 s)')
        return g
    if name == 'port' and not isinstance(value, str):
        raise ValueError('port must be a device path string')
    return value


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
            description='send START on every connection (else wait for the enable service)'))
        self.p = {}
        for name in ['port', 'gains', *FLOATS, *INTS]:
            self.p[name] = check_param(name, self.get_parameter(name).value)
        self._lock = threading.Lock()
        self.safety = BridgeSafety(self.p['sensor_timeout'], self.p['command_timeout'])
        self.kin = InfoToJoint(self.p['rail_length'])
        self.info = None                 # last Info
        self.version = None              # firmware protocol version (VER reply)
        self.firmware_gains = None
        self.info_count = 0
        self._last_diag_key = None
        self._pub_js = self.create_publisher(JointState, 'joint_states', 100)  # slow readers catch up
        self._pub_pwm = self.create_publisher(Float64, 'pwm_applied', 10)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Float64, 'pwm_cmd', self._on_pwm, 10)
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)
        self.create_subscription(Float64, 'cart_goto', self._on_goto, 10)
        services = MutuallyExclusiveCallbackGroup()   # they wait for the firmware; timers go on
        self.create_service(Trigger, 'reference', self._on_reference, callback_group=services)
        self.create_service(SetBool, 'enable', self._on_enable, callback_group=services)
        self.create_service(SetBool, 'onboard_control', self._on_onboard, callback_group=services)
        self.add_on_set_parameters_callback(self._on_params)
        self.link = SerialLink(self._on_frame, self._on_connect, port=self.p['port'],
                               baud=self.p['baud'], reconnect_period=self.p['reconnect_period'])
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
            self.safety.watch(self._now())
            self._auto_pending = bool(self.get_parameter('auto_enable').value)
        if self.safety.armed:
            self.safety.disarm('not enabled (call enable)')
        self.get_logger().info(f'connected to {self.link.port}; asking the firmware version')
        self.link.send('PWM', 0.0)
        self.link.send('STOP')
        self.link.send('VER')
        self.link.send('GAIN', *self.p['gains'])
        self.link.send('FAN_SPD', self.p['fan_pct'])

    def _maybe_auto_enable(self):
        if self._auto_pending and self.version == PROTOCOL_VERSION and self.info is not None:
            self._auto_pending = False
            self.link.send('START')
            self.safety.arm(self._now())
            self.get_logger().info('auto_enable: sent START, pwm_cmd drives the motor')

    def _on_frame(self, frame):
        if frame.command == 'INFO':
            info = Info.from_frame(frame)
            now = self._now()
            with self._lock:
                reading = self.kin.update(info)
                self.info = info
                self.info_count += 1
                self.safety.on_info(now)
            msg = JointState()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.name = ['cart', 'pole']
            msg.position = [reading.x, reading.theta]
            msg.velocity = [reading.xdot, reading.thetadot]
            self._pub_js.publish(msg)
            self._pub_pwm.publish(Float64(data=reading.pwm_pct))
            self._maybe_auto_enable()
        elif frame.command == 'VER':
            self.version = frame.values[0] if frame.values else None
            if self.version != PROTOCOL_VERSION:
                self.get_logger().error(f'firmware speaks protocol v{self.version}, this bridge '
                                        f'v{PROTOCOL_VERSION}: commands are not forwarded')
                self.safety.disarm(f'protocol mismatch: firmware v{self.version}, bridge '
                                   f'v{PROTOCOL_VERSION}')
                self.link.send('STOP')
            else:
                self.get_logger().info(f'firmware protocol v{self.version}')
        elif frame.command == 'GAIN':
            self.firmware_gains = list(frame.values)

    # --- ROS side -------------------------------------------------------------------------------
    def _on_pwm(self, msg):
        u = msg.data
        if not math.isfinite(u):
            self.get_logger().warn(f'ignored non-finite pwm_cmd {u}', throttle_duration_sec=2.0)
            return
        if not self.safety.armed:
            if u != 0.0:
                    self.get_logger().warn(f'pwm_cmd ignored: {self.safety.reason}',
                                       throttle_duration_sec=5.0)
            return
        u_max = self.p['u_max']
        if abs(u) > u_max:
            self.get_logger().warn(f'pwm_cmd {u} % clamped to +-{u_max} %',
                                   throttle_duration_sec=5.0)
            u = math.copysign(u_max, u)
        self.safety.on_command(self._now())
        self.link.send('PWM', u)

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
        if self.safety.sensor_lost or self.info is None:
            return 'no INFO frames from the firmware'
        if self.version != PROTOCOL_VERSION:
            return f'firmware protocol v{self.version}, bridge v{PROTOCOL_VERSION}'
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
        if request.data and problem is None:
            self.link.send('START')
            if self._wait_flags(Flags.CONNECTED, Flags.LIMIT_TRIP):
                self.safety.arm(self._now())
                response.success, response.message = True, 'enabled: pwm_cmd drives the motor'
            else:
                problem = 'the firmware did not confirm START'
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
            self.get_logger().error(f'serial link lost: {self.link.error}; reconnecting')
        self._was_open = is_open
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
                                           'limits (checkLimits); call enable to re-arm')
        if not info.flags & Flags.REF_X or not info.flags & Flags.REF_THETA:
            return DiagnosticStatus.WARN, 'encoders not referenced: call reference'
        if not self.safety.armed:
            return DiagnosticStatus.OK, self.safety.reason
        return DiagnosticStatus.OK, 'streaming, enabled'

    def _publish_diagnostics(self):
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
            'last_malformed': self.link.parser.last_error,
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
