"""The bridge's safety rules as a small state machine (no ROS, times in s of any monotonic clock).

The bridge is the second line of defence behind the controllers (and the firmware's own
``checkLimits()`` and heartbeat the third): whatever a controller publishes, these rules decide
what reaches ``<PWM#..>``.

* Sensor loss: no INFO frame for ``sensor_timeout`` s while the link is open. The bridge sends
  ``<PWM#0>`` and ``<STOP>`` and latches a trip.
* Link loss, leaving the operating limits (cart 5-95 % of the rail, |theta| <= 36 deg, checked on
  every INFO of a referenced plant), a non-finite ``pwm_cmd`` and a second node publishing
  ``pwm_cmd`` trip the same way.
* A trip latches: :meth:`arm` refuses until :meth:`reset` (the ``~/reset`` service), whatever
  comes back (INFO frames, the link, ``auto_enable``).
* Command loss: armed, but no ``pwm_cmd`` for ``command_timeout`` s. The bridge sends
  ``<PWM#0>`` once per outage (the firmware's own watchdog also zeroes a stale PWM).
* Arming applies nothing at once: after :meth:`arm` commands are held at 0 % until one within
  +-:data:`ARM_ZERO_BAND` % arrives (a controller that is still disabled publishes 0 %).
* Commands are clamped to +-``u_max`` (default 70 %, the thesis firmware's limit).

:meth:`BridgeSafety.check` returns the events that need an action, each at most once per outage.
"""
import math

from pend_plant.limits import OperatingLimits

SENSOR_LOST = 'sensor_lost'
SENSOR_BACK = 'sensor_back'
COMMAND_STALE = 'command_stale'

ARM_ZERO_BAND = 1.0
"""|pwm_cmd| (%) that counts as zero for the first command after arming."""


class BridgeSafety:
    """``armed``: commands may reach the motor; ``reason``: why not (or the last trip)."""

    def __init__(self, sensor_timeout=0.1, command_timeout=0.2, u_max=70.0, limits=None):
        self.sensor_timeout = float(sensor_timeout)
        self.command_timeout = float(command_timeout)
        self.u_max = float(u_max)
        self.limits = limits if limits is not None else OperatingLimits()
        self.armed = False
        self.reason = 'not enabled (call enable)'
        self.tripped = False
        self.sensor_lost = False
        self.command_stale = True
        self.awaiting_zero = False
        self._last_info = None
        self._last_cmd = None
        self._watch_since = None

    def watch(self, now):
        """The link opened at ``now``: INFO frames are expected from now on."""
        self._watch_since = now
        self._last_info = None

    def unwatch(self):
        """The link closed (its own error is reported elsewhere)."""
        self._watch_since = None
        self._last_info = None

    def on_info(self, now):
        self._last_info = now

    def info_age(self, now):
        ref = self._last_info if self._last_info is not None else self._watch_since
        return None if ref is None else now - ref

    def arm(self, now):
        """(success, message). Refused while tripped: only :meth:`reset` clears a trip."""
        if self.tripped:
            return False, f'tripped ({self.reason}): call reset before enable'
        self.armed = True
        self.reason = 'enabled'
        self._last_cmd = None
        self.command_stale = True
        self.awaiting_zero = True
        return True, 'enabled: pwm_cmd drives the motor once it has been 0'

    def disarm(self, reason, trip=False):
        """Stop forwarding commands; ``trip`` latches (the first trip's reason is kept)."""
        self.armed = False
        if trip and not self.tripped:
            self.tripped = True
            self.reason = reason
        elif not self.tripped:
            self.reason = reason

    def reset(self):
        """Clear a latched trip (disarmed; call arm to drive again)."""
        self.tripped = False
        self.armed = False
        self.reason = 'trip cleared by reset: not enabled (call enable)'

    def on_state(self, x, theta, referenced):
        """An INFO in SI (x m, theta rad). Trips when armed and outside the operating limits;
        returns the reason or None. Unreferenced positions mean nothing and are not judged."""
        if not (self.armed and referenced):
            return None
        why = self.limits.violation(x, theta)
        if why is not None:
            self.disarm(f'bridge limit check: {why}', trip=True)
        return why

    def on_publishers(self, count):
        """Nodes publishing ``pwm_cmd`` now. More than one trips (whose command would it be?)."""
        if count > 1 and self.armed:
            self.disarm(f'{count} nodes publish pwm_cmd: motor stopped (one controller at a time)',
                        trip=True)
            return True
        return False

    def command(self, u, now):
        """The PWM to send for a ``pwm_cmd`` of ``u`` %: (pwm % or None for nothing, note).

        Non-finite: 0 % and a trip. Not armed: nothing. Armed but waiting for a zero: 0 %.
        Otherwise u clamped to +-u_max."""
        u = float(u)
        if not math.isfinite(u):
            was = self.armed
            self.disarm(f'non-finite pwm_cmd {u}: motor stopped', trip=True)
            return (0.0 if was else None), self.reason
        if not self.armed:
            return None, self.reason
        self._last_cmd = now
        self.command_stale = False
        if self.awaiting_zero:
            if abs(u) > ARM_ZERO_BAND:
                return 0.0, (f'pwm_cmd {u} % held at 0: after enable the first command must be '
                             f'within +-{ARM_ZERO_BAND} %')
            self.awaiting_zero = False
        if abs(u) > self.u_max:
            return math.copysign(self.u_max, u), f'pwm_cmd {u} % clamped to +-{self.u_max} %'
        return u, ''

    def check(self, now):
        events = []
        age = self.info_age(now)
        if age is not None and age > self.sensor_timeout:
            if not self.sensor_lost:
                self.sensor_lost = True
                events.append(SENSOR_LOST)
                if self.armed:
                    self.disarm(f'no INFO from the firmware for {self.sensor_timeout} s: '
                                'motor stopped, call reset then enable when the data is back',
                                trip=True)
        elif self.sensor_lost and self._last_info is not None:
            self.sensor_lost = False
            events.append(SENSOR_BACK)
        if self.armed and not self.command_stale:
            if self._last_cmd is None or now - self._last_cmd > self.command_timeout:
                self.command_stale = True
                events.append(COMMAND_STALE)
        return events
