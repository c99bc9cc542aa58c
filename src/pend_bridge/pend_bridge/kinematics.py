"""INFO frames (percent) to the SI joint state the ROS side publishes.

Positions go through :mod:`pend_plant.units` only: cart in m from the rail's left end, pole in rad
(0 upright, positive toward +x, wrapped to [-pi, pi) as the encoder reports it). Velocities are
backward differences of consecutive positions over the firmware time stamps ``t_ms`` (the pole
difference taken the short way round a +-100 % wrap), the same estimate the thesis firmware and
:class:`pend_plant.simulate.PlantSimulator` use. After a gap longer than ``max_gap`` s, or on the
first frame, velocities are 0. Missing ``seq`` numbers are counted as dropped frames.
"""
from collections import deque
from dataclasses import dataclass
import math

from pend_plant import units

from .protocol import SEQ_MODULUS


@dataclass(frozen=True)
class JointReading:
    """One sample in SI: x m, xdot m/s, theta rad, thetadot rad/s, pwm %, t s (firmware)."""

    x: float
    xdot: float
    theta: float
    thetadot: float
    pwm_pct: float
    setpoint: float
    t: float
    dropped: int


def wrap_pct(theta_pct):
    """Pole angle in % wrapped to [-100, 100)."""
    return (theta_pct + 100.0) % 200.0 - 100.0


class InfoToJoint:
    """Stateful converter; ``update(info)`` -> :class:`JointReading`."""

    def __init__(self, rail_length=units.RAIL_LENGTH_M, max_gap=0.2):
        self.rail_length = float(rail_length)
        self.max_gap = float(max_gap)
        self.reset()

    def reset(self):
        self._last = None
        self.dropped = 0

    def update(self, info):
        theta_pct = wrap_pct(info.theta_pct)
        dropped = 0
        xdot = thetadot = 0.0
        if self._last is not None:
            seq0, t0, x0, th0 = self._last
            gap = (info.seq - seq0) % SEQ_MODULUS
            dropped = gap - 1 if 0 < gap < 1000 else 0
            dt = ((info.t_ms - t0) % SEQ_MODULUS) * 1e-3
            if 0.0 < dt <= self.max_gap:
                xdot = float(units.cart_pct_to_m(info.x_pct - x0, self.rail_length)) / dt
                thetadot = float(units.angle_pct_to_rad(wrap_pct(theta_pct - th0))) / dt
        self.dropped += dropped
        self._last = (info.seq, info.t_ms, info.x_pct, theta_pct)
        return JointReading(
            x=float(units.cart_pct_to_m(info.x_pct, self.rail_length)), xdot=xdot,
            theta=float(units.angle_pct_to_rad(theta_pct)), thetadot=thetadot,
            pwm_pct=float(info.pwm_pct),
            setpoint=float(units.cart_pct_to_m(info.setpoint_pct, self.rail_length)),
            t=info.t_ms * 1e-3, dropped=dropped)


def cart_m_to_pct(x_m, rail_length):
    """Set-points and positions sent to the firmware: m -> % of the rail (via units)."""
    return float(units.cart_m_to_pct(x_m, rail_length))


def angle_to_unit_range(theta):
    """Radians wrapped to [-pi, pi)."""
    return (theta + math.pi) % (2 * math.pi) - math.pi


class FirmwareClock:
    """Host time of each firmware sample, from the firmware's own ``t_ms``.

    ``stamp = t_fw + offset``: ``t_fw`` the firmware time (unwrapped across the 2^32 ms wrap),
    ``offset`` follows the smallest ``host_receive - t_fw`` over the last ``window`` s of firmware
    time. The smallest delay is the one with the least queueing, so stamps keep the firmware's
    uniform sample spacing (host scheduling jitter does not enter them) while following a firmware
    clock that drifts from the host's. ``latency = host_receive - (t_fw + that smallest delay)``
    (>= 0) is what the host added: USB, the OS, the reader thread.

    The offset is slewed toward that smallest delay, at most ``slew`` s per s (2000 ppm, ten times
    a crystal's drift), not stepped: on a loaded host the first second of frames may all queue for
    several ms, and stepping the offset back when a fast frame finally arrives put one sample
    0.66 Ts after the one before it (seen through the emulator), which no loader can place on the
    grid. Slewed, successive stamps stay within 0.2 % of Ts of the grid spacing; meanwhile a stamp
    may lie a few ms after its receipt.

    ``follow=False``: the firmware's time from the first frame on, the offset fixed then (and at a
    firmware restart), never slewed or re-anchored: for an emulator in lockstep, whose time runs
    slower than the host's whenever the host cannot keep up, so that a recording stays on the
    firmware's grid. (On a real board the stamps would drift from the host clock with its crystal.)

    If even the smallest latency over the last ``recent`` s exceeds ``max_latency``, the firmware's
    clock has slipped behind the host's (a board reset without a link loss, an emulator that
    stalled): the offset is re-anchored there, so stamps never lag the receipt for long. A host
    stall does not trigger it: the frames queued meanwhile arrive in a burst whose last ones have
    small latencies again.
    """

    def __init__(self, window=5.0, recent=0.5, max_latency=0.05, slew=2e-3, follow=True):
        self.window, self.recent, self.max_latency = float(window), float(recent), float(max_latency)
        self.slew, self.follow = float(slew), bool(follow)
        self.reanchors = 0
        self.reset()

    def reset(self):
        self._t_ms = None
        self._base = 0          # ms added to t_ms for the wraps seen
        self._long = deque()    # (t_fw s, offset s), increasing offsets: sliding minimum
        self._short = deque()   # the same over the last `recent` s
        self._offset = None     # applied offset (slewed), s
        self._last_fw = None

    @staticmethod
    def _push(mins, t_fw, offset, span):
        while mins and mins[-1][1] >= offset:
            mins.pop()
        mins.append((t_fw, offset))
        while mins[0][0] < t_fw - span:
            mins.popleft()

    def update(self, t_ms, host_now):
        """(stamp s, latency s) of a sample taken at firmware ``t_ms`` and received at
        ``host_now`` (s on the host clock the stamps are meant for)."""
        if self._t_ms is not None and t_ms < self._t_ms:
            if self._t_ms - t_ms > SEQ_MODULUS // 2:
                self._base += SEQ_MODULUS
            else:                    # the firmware restarted its clock: start over
                self._long.clear()
                self._short.clear()
                self._offset = None
        first = self._t_ms is None
        self._t_ms = t_ms
        t_fw = (self._base + t_ms) * 1e-3
        offset = host_now - t_fw
        self._push(self._long, t_fw, offset, self.window)
        self._push(self._short, t_fw, offset, self.recent)
        if first:
            self._since = t_fw
        if (self.follow and self._short[0][1] - self._long[0][1] > self.max_latency
                and t_fw - self._since >= self.recent):
            self._long = deque(self._short)
            self._since = t_fw
            self.reanchors += 1
            self._offset = None      # a slipped firmware clock: stepped, not slewed
        best = self._long[0][1]
        if self._offset is None:
            self._offset = best
        elif self.follow:
            room = self.slew * max(t_fw - self._last_fw, 0.0)
            self._offset = min(max(best, self._offset - room), self._offset + room)
        self._last_fw = t_fw
        return t_fw + self._offset, host_now - (t_fw + best)
