"""The serial bridge's logic, without ROS: what ``serial_bridge`` (:mod:`.bridge_node`) maps onto
topics, services and parameters.

:class:`Bridge` owns the serial link (:class:`.link.SerialLink`), the safety rules
(:class:`.safety.BridgeSafety`), the INFO -> SI conversion (:class:`.kinematics.InfoToJoint`) and
the firmware clock (:class:`.kinematics.FirmwareClock`). The node hands it host commands
(:meth:`Bridge.command`, :meth:`Bridge.setpoint`, :meth:`Bridge.goto`), service requests
(:meth:`Bridge.reference`, :meth:`Bridge.enable`, :meth:`Bridge.reset`, :meth:`Bridge.onboard`, each
``(ok, message)``), parameter changes (:meth:`Bridge.set_params`) and its 100 Hz tick
(:meth:`Bridge.watchdog`); it receives every state through ``on_state`` and is told to publish
diagnostics through ``on_event``. Parameters: :data:`PARAMS`, :data:`LIVE`, :func:`check_param`.
See docs/bridge.md.
"""
import math
import threading
import time
from collections import deque

from pend_plant import units
from pend_plant.limits import OperatingLimits
from pend_plant.params import Param, integer_in, number_in, refusal

from .emulator import DEFAULT_GAINS
from .kinematics import FirmwareClock, InfoToJoint, cart_m_to_pct
from .link import OPEN, SerialLink
from .protocol import PROTOCOL_VERSION, Flags, FrameError, Info, encode, flag_names
from .safety import COMMAND_STALE, SENSOR_BACK, SENSOR_LOST, BridgeSafety

OK, WARN, ERROR = 'OK', 'WARN', 'ERROR'
"""Levels of :meth:`Bridge.status` (the node maps them onto diagnostic_msgs)."""

FIRMWARE_TS = 0.01
"""The firmware's sample time, s (INFO every Ts; the on-board PI-DF runs at it)."""

HEARTBEAT_PERIOD = 0.1
"""s between ``<HB>`` frames (the firmware stops everything after 0.5 s without a host frame)."""

def _gains_refused(value):
    try:
        check_gains(value)
    except (ValueError, TypeError) as exc:
        return str(exc)
    return None


def _number(default, lo, hi, unit, text):
    return Param(default, f'{text} [{unit}]', number_in(lo, hi, unit), lo, hi)


PARAMS = {
    'port': Param('', 'serial device of the Arduino Due (e.g. /dev/ttyACM0) or an emulator pty',
                  lambda v: None if isinstance(v, str) else 'must be a device path string'),
    'sensor_timeout': _number(0.1, 0.02, 5.0, 's', 'no INFO for this long: PWM 0 + STOP, trip'),
    'command_timeout': _number(0.2, 0.02, 5.0, 's', 'no pwm_cmd for this long: PWM 0'),
    'reconnect_period': _number(1.0, 0.1, 10.0, 's', 'retry period while the port is missing'),
    'reply_timeout': _number(0.5, 0.05, 5.0, 's', 'how long services wait for the firmware flags'),
    'rail_length': _number(units.RAIL_LENGTH_M, 0.1, 5.0, 'm', 'rail length (100 % of the cart range)'),
    'u_max': _number(70.0, 1.0, 100.0, '% PWM', 'pwm_cmd is clamped to +-u_max (the thesis used 70)'),
    'malformed_warn_rate': _number(1.0, 0.0, 1000.0, 'frames/s',
                                   'malformed frames per second (over 5 s) that raise WARN'),
    'baud': Param(115200, 'serial baud rate [baud]', integer_in(300, 4000000, 'baud'), 300, 4000000),
    'fan_pct': Param(0, 'cooling fan duty sent on connect and on change [% PWM]',
                     integer_in(0, 100, '% PWM'), 0, 100),
    'gains': Param(list(DEFAULT_GAINS), 'on-board cascade PI-DF gains sent as GAIN: inner Kp, Ki, Kd, '
                   'Tf, outer Kp, Ki, Kd, Tf (percent units, s)', _gains_refused),
    'auto_enable': Param(False, 'send START on the first connection (else wait for ~/enable); never '
                         're-arms after a trip or a link loss'),
    'follow_host_clock': Param(True, 'stamp states with the firmware time mapped onto the host clock '
                               'and following it (default); false: the firmware time from the first '
                               'frame on (an emulator in lockstep, whose time runs slower than the '
                               "host's)", read_only=True),
    'model': Param('utfpr2022', 'plant model whose actuator gain turns the applied PWM into the cart '
                   'effort (N) of joint_states', read_only=True),
}
"""The parameters of ``serial_bridge`` (:mod:`pend_plant.ros_params` declares them)."""
LIVE = ('port', 'sensor_timeout', 'command_timeout', 'reconnect_period', 'reply_timeout', 'rail_length',
        'u_max', 'malformed_warn_rate', 'baud', 'fan_pct', 'gains')
"""Those :class:`Bridge` takes and may change while running (:meth:`Bridge.set_params`)."""


def check_param(name, value):
    """The checked value of parameter ``name`` of :data:`PARAMS` (numbers as float, gains as 8
    floats), or raise ValueError with the reason."""
    if name == 'gains':
        return check_gains(value)
    reason = refusal({name: PARAMS[name]}, {name: value})
    if reason:
        raise ValueError(reason)
    return float(value) if isinstance(PARAMS[name].default, float) else value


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


class Bridge:
    """The bridge between the host and the firmware (see the module docstring).

    ``p``: checked parameter values (every name of :data:`FLOATS`, :data:`INTS`, ``port``,
    ``gains``); ``force_per_pct``, ``sat_pct``: the model's actuator gain (N/%) and saturation (%),
    for the cart effort of each state; ``auto_enable``: arm once, on the first connection;
    ``follow_host_clock``: see :class:`.kinematics.FirmwareClock`; ``log``: a logger with ``info``,
    ``warn`` and ``error`` (the node's); ``on_state(reading, stamp_s, effort_n)``: every INFO as
    SI; ``on_event()``: the state changed (publish diagnostics now); ``host_time()``: the host
    clock the stamps are meant for, s (the node's ROS clock).
    """

    def __init__(self, p, *, force_per_pct, sat_pct, log, on_state, on_event, auto_enable=False,
                 follow_host_clock=True, host_time=time.time):
        self.p = dict(p)
        self.log, self.on_state, self.on_event, self.host_time = log, on_state, on_event, host_time
        self._force_per_pct, self._sat_pct = force_per_pct, sat_pct
        self._auto_enable = bool(auto_enable)
        self._lock = threading.Lock()
        self.safety = BridgeSafety(self.p['sensor_timeout'], self.p['command_timeout'],
                                   self.p['u_max'], OperatingLimits.for_rail(self.p['rail_length']))
        self.kin = InfoToJoint(self.p['rail_length'])
        self.clock = FirmwareClock(follow=follow_host_clock)
        self.latency = deque(maxlen=500)   # host latency of the last INFO frames, s
        self._malformed_hist = deque(maxlen=12)  # (monotonic s, malformed count) at 2 Hz
        self.info = None                 # last Info
        self.version = None              # firmware protocol version (VER reply)
        self.firmware_gains = None
        self.info_count = 0
        self._auto_used = self._auto_pending = self._was_open = False
        self.link = SerialLink(self._on_frame, self._on_connect, port=self.p['port'],
                               baud=self.p['baud'], reconnect_period=self.p['reconnect_period'],
                               heartbeat_period=HEARTBEAT_PERIOD)

    def start(self):
        if not self.p['port']:
            self.log.error('no serial port set: run with --ros-args -p port:=/dev/ttyACM0 '
                           '(or the path firmware_emulator prints); waiting')
        else:
            self.log.info(f'serial bridge on {self.p["port"]} at {self.p["baud"]} baud')
        self.link.start()

    @staticmethod
    def _now():
        return time.monotonic()

    # --- serial side (reader thread) ------------------------------------------------------------
    def _on_connect(self):
        """A new connection: motor off and disarmed until the firmware proves alive (INFO, VER)."""
        with self._lock:
            self.version = None
            self.info = None
            self.kin.reset()
            self.clock.reset()
            self.safety.watch(self._now())
            # once per node, on the first connection: a reconnection after a loss never re-arms
            self._auto_pending = self._auto_enable and not self._auto_used and not self.safety.tripped
        if self.safety.armed:
            self.safety.disarm('not enabled (call enable)')
        self.log.info(f'connected to {self.link.port}; asking the firmware version')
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
                self.log.info('auto_enable: sent START, pwm_cmd drives the motor')
            else:
                self.log.warn(f'auto_enable refused: {message}')

    def _on_frame(self, frame):
        if frame.command == 'INFO':
            info = Info.from_frame(frame)
            now = self._now()
            host_s = self.host_time()
            with self._lock:
                reading = self.kin.update(info)
                stamp, latency = self.clock.update(info.t_ms, host_s)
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
            pwm = min(max(reading.pwm_pct, -self._sat_pct), self._sat_pct)
            self.on_state(reading, stamp, self._force_per_pct * pwm)
            self._maybe_auto_enable()
        elif frame.command == 'VER':
            self.version = frame.values[0] if frame.values else None
            if self.version != PROTOCOL_VERSION:
                self.log.error(
                    f'firmware speaks protocol v{self.version}, this bridge v{PROTOCOL_VERSION} '
                    '(CRC on every frame, host heartbeat): refused, nothing is forwarded; flash '
                    'the firmware of src/pend_bridge/firmware')
                self.safety.disarm(f'protocol mismatch: firmware v{self.version}, bridge '
                                   f'v{PROTOCOL_VERSION}')
                self.link.send('STOP')
            else:
                self.log.info(f'firmware protocol v{self.version}')
        elif frame.command == 'GAIN':
            self.firmware_gains = list(frame.values)

    # --- host commands --------------------------------------------------------------------------
    def command(self, u):
        """A ``pwm_cmd`` (%): forwarded as PWM if the safety rules let it through."""
        was_armed = self.safety.armed
        value = u
        u, note = self.safety.command(value, self._now())
        if was_armed and not self.safety.armed:          # a non-finite command tripped
            self._stop_motor(note)
            return
        if u is None:
            if value != 0.0:
                self.log.warn(f'pwm_cmd ignored: {note}', throttle_duration_sec=5.0)
            return
        if note:
            self.log.warn(note, throttle_duration_sec=5.0)
        self.link.send('PWM', u)

    def _stop_motor(self, why):
        """PWM 0 and STOP at once; the trip is already latched in ``safety``."""
        self.link.send('PWM', 0.0)
        self.link.send('STOP')
        self.log.error(f'motor stopped: {why}; call reset, then enable')
        self.on_event()

    def _position_pct(self, what, x):
        pct = cart_m_to_pct(x, self.p['rail_length']) if math.isfinite(x) else math.nan
        if not 0.0 <= pct <= 100.0:
            self.log.warn(f'refused {what} {x} m: outside the rail [0, '
                          f'{self.p["rail_length"]}] m')
            return None
        return pct

    def setpoint(self, x):
        """The on-board controller's set-point, m."""
        pct = self._position_pct('setpoint', x)
        if pct is not None:
            self.link.send('SPX', pct)

    def goto(self, x):
        """Move the cart to ``x`` m (the firmware's goTo)."""
        pct = self._position_pct('cart_goto', x)
        if pct is not None and self.safety.armed:
            self.link.send('POSX', pct)
        elif pct is not None:
            self.log.warn(f'cart_goto ignored: {self.safety.reason}')

    # --- requests that wait for the firmware ----------------------------------------------------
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

    def link_problem(self):
        if self.link.state != OPEN:
            return f'serial link {self.link.state}: {self.link.error}'
        if self.version is not None and self.version != PROTOCOL_VERSION:
            return f'firmware protocol v{self.version}, bridge v{PROTOCOL_VERSION}'
        if self.safety.sensor_lost or self.info is None:
            return 'no INFO frames from the firmware'
        if self.version != PROTOCOL_VERSION:
            return 'the firmware did not answer VER'
        return None

    def reference(self):
        """SETX + SET0, confirmed by the firmware's flags: (ok, message)."""
        problem = self.link_problem()
        if problem is None:
            self.link.send('SETX')
            self.link.send('SET0')
            if self._wait_flags(Flags.REF_X | Flags.REF_THETA):
                return True, 'cart and pole encoders referenced'
            problem = 'the firmware did not confirm the references'
        return False, f'reference failed: {problem}'

    def enable(self, on):
        """START (arm) or PWM 0 + STOP (disarm): (ok, message)."""
        if not on:
            self.link.send('PWM', 0.0)
            self.link.send('STOP')
            self.safety.disarm('disabled by the enable service')
            ok = self.link.state == OPEN and self._wait_flags(Flags(0), Flags.CONNECTED)
            return ok, ('disabled: motor stopped' if ok else
                        'disabled here, but the firmware did not confirm STOP')
        problem = self.link_problem()
        if problem is None and self.safety.tripped:
            problem = f'tripped ({self.safety.reason}): call reset first'
        if problem is None:
            self.link.send('START')
            if self._wait_flags(Flags.CONNECTED, Flags.LIMIT_TRIP | Flags.HOST_LOST):
                return self.safety.arm(self._now())
            problem = ('the firmware did not confirm START (a latched LIMIT_TRIP or '
                       'HOST_LOST needs reset)')
        return False, f'enable refused: {problem}'

    def reset(self):
        """Clear the bridge's trip and the firmware's LIMIT_TRIP / HOST_LOST; stays disabled."""
        problem = self.link_problem()
        if problem is None:
            self.link.send('PWM', 0.0)
            self.link.send('STOP')
            self.link.send('RESET')
            if self._wait_flags(Flags(0), Flags.LIMIT_TRIP | Flags.HOST_LOST | Flags.CONNECTED):
                self.safety.reset()
                return True, 'trips cleared: motor off, call enable to drive'
            problem = 'the firmware did not confirm RESET'
        return False, f'reset refused: {problem}'

    def onboard(self, on):
        """The on-board cascade on or off (CTRL): (ok, message)."""
        problem = self.link_problem()
        if problem is None and on and not self.safety.armed:
            problem = self.safety.reason
        if problem is None:
            self.link.send('CTRL', 1 if on else 0)
            want, unwanted = (Flags.CONTROL_ON, Flags(0)) if on else (Flags(0), Flags.CONTROL_ON)
            if self._wait_flags(want, unwanted):
                return True, f'on-board control {"on" if on else "off"}'
            problem = 'the firmware did not confirm (is the plant referenced and able?)'
        return False, f'onboard_control refused: {problem}'

    def set_params(self, values):
        """Apply parameter changes {name: value}; the reason they are refused, or None."""
        new = {}
        for name, value in values.items():
            if name not in self.p:
                return f'unknown parameter {name}'
            try:
                new[name] = check_param(name, value)
            except (ValueError, TypeError) as exc:
                return str(exc)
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
            self.log.info(f'{name} = {value}')
        return None

    # --- the 100 Hz tick ------------------------------------------------------------------------
    def watchdog(self, pwm_publishers):
        """Link loss, two ``pwm_cmd`` publishers, sensor loss, stale commands."""
        is_open = self.link.state == OPEN
        if self._was_open and not is_open:
            self.safety.unwatch()
            self.safety.disarm(f'serial link lost: {self.link.error}', trip=True)
            self.log.error(f'serial link lost: {self.link.error}; reconnecting (the '
                           'trip stays latched: call reset, then enable)')
        self._was_open = is_open
        if self.safety.on_publishers(pwm_publishers):
            self._stop_motor(self.safety.reason)
        for event in self.safety.check(self._now()):
            if event == SENSOR_LOST:
                self.link.send('PWM', 0.0)
                self.link.send('STOP')
                self.log.error(f'no INFO for {self.safety.sensor_timeout} s: sent PWM 0 '
                               'and STOP; call enable when the data is back')
            elif event == SENSOR_BACK:
                self.log.info('INFO frames are back (motor stays disabled until enable)')
            elif event == COMMAND_STALE:
                self.link.send('PWM', 0.0)
                self.log.warn(f'no pwm_cmd for {self.safety.command_timeout} s: sent PWM 0')

    # --- what /diagnostics says -----------------------------------------------------------------
    def status(self):
        """(level, message) of the bridge now: level one of OK, WARN, ERROR."""
        info = self.info
        if self.link.state != OPEN:
            return ERROR, f'serial link {self.link.state}: {self.link.error}'
        if self.safety.sensor_lost:
            return ERROR, (f'no INFO from the firmware for more than '
                           f'{self.safety.sensor_timeout} s: motor stopped')
        if self.version is not None and self.version != PROTOCOL_VERSION:
            return ERROR, self.safety.reason
        if info is None:
            return WARN, 'port open, waiting for INFO frames'
        if self.safety.tripped:
            return WARN, self.safety.reason
        if info.flags & Flags.LIMIT_TRIP:
            return WARN, ('the firmware stopped the motor at the operating limits (checkLimits); '
                          'call reset, then enable')
        if info.flags & Flags.HOST_LOST:
            return WARN, ('the firmware stopped every motion: its host heartbeat timed out; call '
                          'reset, then enable')
        rate = self._malformed_rate()
        if rate > self.p['malformed_warn_rate']:
            return WARN, f'noisy line: {rate:.1f} malformed frames/s (see the error_* counters)'
        if not info.flags & Flags.REF_X or not info.flags & Flags.REF_THETA:
            return WARN, 'encoders not referenced: call reference'
        if not self.safety.armed:
            return OK, self.safety.reason
        return OK, 'streaming, enabled'

    def _malformed_rate(self):
        """Malformed frames per second over the last ~5 s (from the 2 Hz diagnostics samples)."""
        hist = self._malformed_hist
        if len(hist) < 2 or hist[-1][0] <= hist[0][0]:
            return 0.0
        return (hist[-1][1] - hist[0][1]) / (hist[-1][0] - hist[0][0])

    def diagnostics(self):
        """(level, message, {key: value}) for /diagnostics; samples the malformed-frame rate."""
        self._malformed_hist.append((self._now(), self.link.parser.malformed))
        level, message = self.status()
        info = self.info
        age = self.safety.info_age(self._now())
        lat = sorted(self.latency)
        values = {
            'port': self.link.port, 'baud': self.link.baud, 'link': self.link.state,
            'link_error': self.link.error, 'connections': self.link.opens,
            'protocol_bridge': PROTOCOL_VERSION,
            'protocol_firmware': '' if self.version is None else self.version,
            **self.link.parser.stats(), 'info_frames': self.info_count, 'info_dropped': self.kin.dropped,
            **{f'error_{k}': v for k, v in self.link.parser.errors.items()},
            'malformed_per_s': f'{self._malformed_rate():.2f}',
            'last_malformed': self.link.parser.last_error,
            'reader_errors': self.link.callback_errors,
            'latency_p50_ms': f'{lat[len(lat) // 2] * 1e3:.2f}' if lat else '',
            'latency_max_ms': f'{lat[-1] * 1e3:.2f}' if lat else '',
            'info_age_s': '' if age is None else f'{age:.3f}',
            'armed': self.safety.armed, 'tripped': self.safety.tripped,
            'reason': self.safety.reason,
            'firmware_flags': '' if info is None else ' '.join(flag_names(info.flags)) or 'none',
            'firmware_flags_raw': '' if info is None else int(info.flags),
            'pwm_applied_pct': '' if info is None else info.pwm_pct,
            'firmware_gains': '' if self.firmware_gains is None else
            ','.join(f'{g:g}' for g in self.firmware_gains),
        }
        return level, message, values

    def shutdown(self):
        """PWM 0 and STOP, then close the port."""
        if self.link.state == OPEN:
            self.link.send('PWM', 0.0)
            self.link.send('STOP')
            self.log.info('sent PWM 0 and STOP')
        self.link.stop()
