"""The bridge's safety rules as a small state machine (no ROS, times in s of any monotonic clock).

* Sensor loss: no INFO frame for ``sensor_timeout`` s while the link is open. The bridge sends
  ``<PWM#0>`` and ``<STOP>`` and latches a trip: commands are not forwarded until ``enable`` is
  called again, even when INFO frames come back.
* Command loss: armed, but no ``pwm_cmd`` for ``command_timeout`` s. The bridge sends
  ``<PWM#0>`` once per outage (the firmware's own watchdog also zeroes a stale PWM).

:meth:`BridgeSafety.check` returns the events that need an action, each at most once per outage.
"""
SENSOR_LOST = 'sensor_lost'
SENSOR_BACK = 'sensor_back'
COMMAND_STALE = 'command_stale'


class BridgeSafety:
    """``armed``: commands may reach the motor; ``reason``: why not (or the last trip)."""

    def __init__(self, sensor_timeout=0.1, command_timeout=0.2):
        self.sensor_timeout = float(sensor_timeout)
        self.command_timeout = float(command_timeout)
        self.armed = False
        self.reason = 'not enabled (call enable)'
        self.tripped = False
        self.sensor_lost = False
        self.command_stale = True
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

    def on_command(self, now):
        self._last_cmd = now
        self.command_stale = False

    def info_age(self, now):
        ref = self._last_info if self._last_info is not None else self._watch_since
        return None if ref is None else now - ref

    def arm(self, now):
        self.armed, self.tripped = True, False
        self.reason = 'enabled'
        self._last_cmd = None
        self.command_stale = True

    def disarm(self, reason, trip=False):
        self.armed = False
        self.tripped = self.tripped or trip
        self.reason = reason

    def check(self, now):
        events = []
        age = self.info_age(now)
        if age is not None and age > self.sensor_timeout:
            if not self.sensor_lost:
                self.sensor_lost = True
                events.append(SENSOR_LOST)
                if self.armed:
                    self.disarm(f'no INFO from the firmware for {self.sensor_timeout} s: '
                                'motor stopped, call enable when the data is back', trip=True)
        elif self.sensor_lost and self._last_info is not None:
            self.sensor_lost = False
            events.append(SENSOR_BACK)
        if self.armed and not self.command_stale:
            if self._last_cmd is None or now - self._last_cmd > self.command_timeout:
                self.command_stale = True
                events.append(COMMAND_STALE)
        return events
