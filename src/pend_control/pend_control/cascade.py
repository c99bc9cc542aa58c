"""Cascade PI-DF (seed 000 section 2.1.4): the inner loop holds theta at 0, the outer loop turns the
cart set-point error into the inner loop's angle reference.

The gains are in the percent units the thesis designed them in (see :mod:`pend_control.presets`);
:meth:`CascadePIDF.step` takes SI (m, rad) and converts to percent here, in one place, through
:mod:`pend_plant.units`::

    r_theta[%] = sat(outer(y = x[%], r = x_sp[%]), +-theta_ref_max[%])
    u[%PWM]    = sat(inner(y = theta[%], r = r_theta[%]), +-u_max)
"""
import math

from pend_plant import units

from .pidf import PIDF
from .presets import preset as _preset

DEFAULT_PRESET = 'armax_rootlocus'


class CascadePIDF:
    """Two 2-DOF PI-DF loops in cascade; ``step(measurement, setpoint_m) -> PWM %``.

    inner, outer: dicts of Kp, Ki, Kd, Tf (percent units); Ts (s); b, c: set-point weights of both
    loops; u_max: PWM limit, % (<= 100; the thesis' firmware used 70); theta_ref_max: limit of the
    outer loop's output, rad; rail_length: m (to convert the cart position to %).
    """

    kind = 'cascade_pidf'

    def __init__(self, inner, outer, Ts=0.01, b=1.0, c=0.0, u_max=70.0,
                 theta_ref_max=math.radians(10.0), rail_length=units.RAIL_LENGTH_M):
        check_limit('u_max', u_max, 100.0)
        self.rail_length = float(rail_length) if rail_length > 0 else units.RAIL_LENGTH_M
        self.inner = PIDF(Ts=Ts, b=b, c=c, u_max=u_max, **inner)
        self.outer = PIDF(Ts=Ts, b=b, c=c, u_max=float(units.angle_rad_to_pct(theta_ref_max)),
                          **outer)
        self.Ts = Ts
        self.u_max = float(u_max)
        self.theta_ref_max = float(theta_ref_max)
        self.theta_ref = 0.0

    @classmethod
    def from_preset(cls, name=DEFAULT_PRESET, **kwargs):
        g = _preset(name)
        return cls(g['inner'], g['outer'], **kwargs)

    def set_params(self, **params):
        """Live changes: ``inner.Kp``, ``outer.Tf``, ``b``, ``c``, ``u_max``, ``theta_ref_max``."""
        for name, value in params.items():
            loop, _, gain = name.partition('.')
            if loop in ('inner', 'outer') and gain:
                getattr(self, loop).set_gains(**{gain: value})
            elif name in ('b', 'c'):
                self.inner.set_gains(**{name: value})
                self.outer.set_gains(**{name: value})
            elif name == 'u_max':
                check_limit('u_max', value, 100.0)
                self.inner.set_limit(value)
                self.u_max = float(value)
            elif name == 'theta_ref_max':
                check_limit('theta_ref_max', value, math.pi / 2)
                self.outer.set_limit(float(units.angle_rad_to_pct(value)))
                self.theta_ref_max = float(value)
            else:
                raise ValueError(f'unknown cascade parameter {name!r}')

    def reset(self):
        self.inner.reset()
        self.outer.reset()
        self.theta_ref = 0.0

    def step(self, measurement, setpoint):
        """measurement (x m, xdot m/s, theta rad, thetadot rad/s); setpoint: cart position, m."""
        x_pct = float(units.cart_m_to_pct(measurement[0], self.rail_length))
        th_pct = float(units.angle_rad_to_pct(measurement[2]))
        sp_pct = float(units.cart_m_to_pct(setpoint, self.rail_length))
        ref = self.outer.step(x_pct, sp_pct)
        self.theta_ref = float(units.angle_pct_to_rad(ref))
        return self.inner.step(th_pct, ref)


def check_limit(name, value, upper):
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value <= upper):
        raise ValueError(f'{name} = {value} must be in (0, {upper}]')
    return value
