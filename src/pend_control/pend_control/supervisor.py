"""Safety supervisor shared by every controller node: operating limits and a sensor watchdog.

Plain Python (no ROS). States: ``disabled`` (start; after ``disable()``), ``running``,
``tripped`` (left the operating limits, lost the state messages, got a non-finite or stale state;
the reason is kept). A trip latches: :meth:`enable` refuses until :meth:`disable` (the nodes'
``~/reset``) clears it. Only a running supervisor lets a command through; otherwise
:meth:`command` returns 0 % PWM. The firmware
did the same in ``checkLimits()`` (SPEC section 1): cart within 5-95 % of the rail, |theta| <= 36 deg.
The helicopter arm's nodes use it through :class:`ArmSupervisor` with :class:`ArmLimits`.
"""
import math

from pend_plant.limits import OperatingLimits

DISABLED, RUNNING, TRIPPED = 'disabled', 'running', 'tripped'


class Supervisor:
    """``limits``: :class:`pend_plant.limits.OperatingLimits`; ``timeout``: s without a state
    message before control is stopped. Times are in s on any monotonic clock."""

    def __init__(self, limits=None, timeout=0.1):
        self.limits = limits if limits is not None else OperatingLimits()
        self.set_timeout(timeout)
        self.state = DISABLED
        self.reason = 'control disabled (call enable)'
        self.last_time = None
        self.last_measurement = None

    def set_timeout(self, timeout):
        timeout = float(timeout)
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f'timeout = {timeout} s must be positive')
        self.timeout = timeout

    @property
    def running(self):
        return self.state == RUNNING

    def enable(self, now):
        """Try to start control; (success, message). Refused while tripped (a trip is cleared only
        by an explicit reset), outside the limits or without recent data."""
        if self.state == TRIPPED:
            return False, f'tripped ({self.reason}): call reset before enable'
        if self.last_measurement is None or self.stale(now):
            return False, 'no recent state message: cannot enable'
        why = self.limits.violation(self.last_measurement[0], self.last_measurement[2])
        if why is not None:
            return False, f'cannot enable: {why}'
        self.state = RUNNING
        self.reason = 'control running'
        return True, 'control enabled'

    def disable(self, reason='control disabled on request'):
        self.state = DISABLED
        self.reason = reason
        return True, reason

    def trip(self, reason):
        self.state = TRIPPED
        self.reason = reason

    def stale(self, now):
        return self.last_time is None or now - self.last_time > self.timeout

    def observe(self, now, measurement):
        """A new state message. Returns the trip reason if this trips the supervisor, else None."""
        self.last_time = now
        self.last_measurement = tuple(float(v) for v in measurement)
        if not all(math.isfinite(v) for v in self.last_measurement):
            return self._trip_if_running(f'non-finite state {self.last_measurement}')
        why = self.limits.violation(self.last_measurement[0], self.last_measurement[2])
        return self._trip_if_running(why) if why else None

    def check_timeout(self, now):
        """Call periodically: trips when the state messages stopped for longer than timeout."""
        if self.running and self.stale(now):
            age = math.inf if self.last_time is None else now - self.last_time
            return self._trip_if_running(f'no state message for {age:.3f} s '
                                         f'(timeout {self.timeout:.3f} s)')
        return None

    def _trip_if_running(self, reason):
        if self.running:
            self.trip(reason)
            return reason
        return None

    def command(self, u):
        """The command to send: u while running and finite, else 0 % PWM."""
        if not self.running or not math.isfinite(u):
            return 0.0
        return float(u)


class ArmLimits:
    """Operating range of the arm angle, rad (the rig's stops are at +-90 deg)."""

    def __init__(self, theta_min, theta_max):
        self.theta_min, self.theta_max = float(theta_min), float(theta_max)

    def violation(self, theta, _unused=None):
        if not self.theta_min <= theta <= self.theta_max:
            return (f'arm at {math.degrees(theta):.1f} deg left [{math.degrees(self.theta_min):.1f}, '
                    f'{math.degrees(self.theta_max):.1f}] deg')
        return None


class ArmSupervisor(Supervisor):
    """The cart-pole's supervisor on an arm measurement (theta, thetadot): its limit checks read
    entries 0 and 2 of a cart-pole measurement, so the arm's is presented as (theta, thetadot,
    theta, thetadot) and :class:`ArmLimits` checks the angle."""

    def observe(self, now, measurement):
        return super().observe(now, tuple(measurement) * 2)
