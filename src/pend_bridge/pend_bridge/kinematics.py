"""INFO frames (percent) to the SI joint state the ROS side publishes.

Positions go through :mod:`pend_plant.units` only: cart in m from the rail's left end, pole in rad
(0 upright, positive toward +x, wrapped to [-pi, pi) as the encoder reports it). Velocities are
backward differences of consecutive positions over the firmware time stamps ``t_ms`` (the pole
difference taken the short way round a +-100 % wrap), the same estimate the thesis firmware and
:class:`pend_plant.simulate.PlantSimulator` use. After a gap longer than ``max_gap`` s, or on the
first frame, velocities are 0. Missing ``seq`` numbers are counted as dropped frames.
"""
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
