"""Controllers of the helicopter arm (seed 002 sections 2.5-2.6, 3.2-3.5): digital PID and state
feedback with integral action and a full-order observer, both by the document's methods.

Plain Python, no ROS. Every controller has ``reset()`` and ``step(measurement, setpoint) -> V``
with measurement = (theta rad, thetadot rad/s) and setpoint = arm angle in rad; the output is the
motor voltage in V, limited to [u_min, u_max] (the document: 0-8.5 V). They run in
:func:`pend_plant.arm.closed_loop` and in the ``arm_pid`` / ``arm_state_feedback`` nodes alike.
"""
from dataclasses import dataclass
import math

import numpy as np
from scipy import signal

from pend_plant.linearize import c2d


def _finite(name, value):
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value} is not finite')
    return value


def _limits(u_min, u_max):
    u_min, u_max = _finite('u_min', u_min), _finite('u_max', u_max)
    if not u_min < u_max:
        raise ValueError(f'u_min = {u_min} V must be below u_max = {u_max} V')
    return u_min, u_max


class ArmPID:
    """Seed 002's digital PID (Fig. 8), backward differences, error e = r - theta in rad::

        up = Kp e;  dui = Ki Ts e;  ud = (Kd/Ts)(e - e[k-1])
        u  = up + ud + ui + dui
        ui = ui + dui   only while u_min < u < u_max   (the document's anti-windup)

    and the output limited to [u_min, u_max] V. Its transfer function is eq. 36 (see
    :meth:`transfer_function`). Kp V/rad, Ki V/(rad s), Kd V s/rad, Ts s.
    """

    def __init__(self, Kp=1.15, Ki=5.07, Kd=0.06, Ts=0.1, u_min=0.0, u_max=8.5):
        self.Ts = _finite('Ts', Ts)
        if self.Ts <= 0:
            raise ValueError(f'Ts = {Ts} s must be positive')
        self.set_gains(Kp=Kp, Ki=Ki, Kd=Kd)
        self.set_limits(u_min, u_max)
        self.reset()

    def set_gains(self, **gains):
        for name, value in gains.items():
            if name not in ('Kp', 'Ki', 'Kd'):
                raise ValueError(f'unknown PID gain {name!r}')
            setattr(self, name, _finite(name, value))

    def set_limits(self, u_min=None, u_max=None):
        self.u_min, self.u_max = _limits(self.u_min if u_min is None else u_min,
                                         self.u_max if u_max is None else u_max)

    def reset(self):
        self.ui = 0.0
        self.e_prev = 0.0

    def step(self, measurement, setpoint):
        e = float(setpoint) - float(measurement[0])
        dui = self.Ki * self.Ts * e
        u = self.Kp * e + (self.Kd / self.Ts) * (e - self.e_prev) + self.ui + dui
        self.e_prev = e
        if self.u_min < u < self.u_max:
            self.ui += dui
        return min(max(u, self.u_min), self.u_max)

    def transfer_function(self):
        """C(z) = (num, den) in powers of z: Kp + Ki Ts z/(z-1) + (Kd/Ts)(z-1)/z (eq. 36)."""
        kd = self.Kd / self.Ts
        return (np.array([self.Kp + self.Ki * self.Ts + kd, -(self.Kp + 2 * kd), kd]),
                np.array([1.0, -1.0, 0.0]))


def design_poles(overshoot=0.02, settling=2.0, fast=(-20.0, -21.0)):
    """Seed 002 eqs. 41-43: dominant s-plane poles from the overshoot (fraction) and the 2 %
    settling time (s), plus the given fast poles. Returns (poles, zeta, wn)."""
    ln = math.log(overshoot)
    zeta = -ln / math.sqrt(math.pi ** 2 + ln ** 2)
    wn = 4.0 / (zeta * settling)
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    return np.array([complex(-zeta * wn, wd), complex(-zeta * wn, -wd)] + list(fast)), zeta, wn


@dataclass
class StateFeedbackDesign:
    """The document's design (section 3.4-3.5), all discrete at Ts:

    Ad, Bd, Cd: ZOH of the controllable canonical form of G1(s) (eqs. 37-38);
    K (3,) state gain, Ka integral gain (u = -K x + Ka v, v[k] = v[k-1] + r[k] - y[k]), from
    pole placement on the augmented pair (eq. 39) at ``poles`` (z-plane, eq. 44);
    Ke (3,) observer gain, eigenvalues of Ad - Ke Cd at ``observer_poles`` (eq. 49-50).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    K: np.ndarray
    Ka: float
    Ke: np.ndarray
    poles: np.ndarray
    observer_poles: np.ndarray
    Ts: float


def design_state_feedback(num, den, Ts, poles=None, observer_poles=(0.2, 0.21, 0.22)):
    """Pole placement with integral action and a full-order prediction observer on G1 = num/den.

    ``poles``: z-plane closed-loop poles (default: seed 002's s-plane poles of :func:`design_poles`
    mapped by z = exp(s Ts)). MATLAB's ``tf2ss`` / ``c2d`` / ``place`` are scipy's ``tf2ss``,
    a ZOH matrix exponential and ``place_poles`` (single input: the gain is unique).
    """
    A, B, C, _ = signal.tf2ss(num, den)
    Ad, Bd = c2d(A, B, Ts)
    Cd = C
    if poles is None:
        poles = np.exp(design_poles()[0] * Ts)
    n = Ad.shape[0]
    Aa = np.block([[Ad, np.zeros((n, 1))], [-Cd @ Ad, np.ones((1, 1))]])
    Ba = np.vstack((Bd, -Cd @ Bd))
    Kaug = signal.place_poles(Aa, Ba, np.asarray(poles)).gain_matrix.ravel()
    Ke = signal.place_poles(Ad.T, Cd.T, np.asarray(observer_poles)).gain_matrix.ravel()
    return StateFeedbackDesign(Ad, Bd, Cd, Kaug[:n], float(-Kaug[n]), Ke, np.asarray(poles),
                               np.asarray(observer_poles), float(Ts))


class ArmStateFeedback:
    """State feedback with integral action and a full-order observer (seed 002 Fig. 10).

    Works in deviations from the operating point (theta_op rad, u_op V) the design linearised
    about: y = theta - theta_op, r = setpoint - theta_op, then each period::

        v  = v + r - y                      (integral of the error; frozen while saturated)
        u  = sat(u_op - K xh + Ka v, [u_min, u_max])
        xh = Ad xh + Bd (u - u_op) + Ke (y - Cd xh)     (prediction observer)

    The document does not state an anti-windup for this loop; we freeze the integral while the
    output is saturated, as its PID does, and feed the observer the voltage actually sent.
    """

    def __init__(self, design, theta_op, u_op, u_min=0.0, u_max=8.5):
        self.design = design
        self.theta_op = _finite('theta_op', theta_op)
        self.u_op = _finite('u_op', u_op)
        self.set_limits(u_min, u_max)
        self.reset()

    def set_limits(self, u_min=None, u_max=None):
        self.u_min, self.u_max = _limits(getattr(self, 'u_min', 0.0) if u_min is None else u_min,
                                         getattr(self, 'u_max', 8.5) if u_max is None else u_max)

    def reset(self):
        self.xh = np.zeros(self.design.Ad.shape[0])
        self.v = 0.0

    def step(self, measurement, setpoint):
        d = self.design
        y = float(measurement[0]) - self.theta_op
        v = self.v + (float(setpoint) - self.theta_op) - y
        u = self.u_op - float(d.K @ self.xh) + d.Ka * v
        if self.u_min < u < self.u_max:
            self.v = v
        u = min(max(u, self.u_min), self.u_max)
        self.xh = d.Ad @ self.xh + d.Bd.ravel() * (u - self.u_op) + d.Ke * (y - float((d.Cd @ self.xh)[0]))
        return u


def arm_state_feedback(model='cefetmg2024', theta_op=math.pi / 4, poles=None,
                       observer_poles=(0.2, 0.21, 0.22), u_min=0.0, u_max=8.5):
    """The document's whole chain on a model: trim, linearise, G1(s), design, controller."""
    from pend_plant import arm
    r = arm.reduced_models(model, theta_op)
    design = design_state_feedback(*r['G1'], r['Ts'], poles, observer_poles)
    return ArmStateFeedback(design, theta_op, r['op'].voltage, u_min, u_max)


# --- the document's validation run and its indices ---------------------------------------------
def validation_setpoint(t):
    """Seed 002 section 4.1: 45 deg from t = 0, plus a 3.7 deg step at t = 10 s (rad)."""
    return math.radians(45.0 + (3.7 if t >= 10.0 - 1e-9 else 0.0))


def step_metrics(t, theta, start, stop, before, after, band=0.02):
    """Overshoot (% of the step) and settling time (s, to within ``band`` of the step) of a set-point
    step from ``before`` to ``after`` (rad) at ``start``, judged until ``stop`` (s)."""
    sel = (t >= start - 1e-9) & (t < stop - 1e-9)
    ts, th = t[sel], theta[sel]
    step = after - before
    over = max(0.0, float(np.max((th - after) / step))) * 100.0
    out = np.abs(th - after) > band * abs(step)
    settle = 0.0 if not out.any() else float(ts[np.nonzero(out)[0][-1]] + (ts[1] - ts[0]) - start)
    return over, settle


def error_indices(t, error, start=10.0, stop=20.0):
    """IAE (integral of |e| dt, rad*s) and RMSE (rad) of the error samples in [start, stop)."""
    sel = (t >= start - 1e-9) & (t < stop - 1e-9)
    e = error[sel]
    Ts = t[1] - t[0]
    return float(np.sum(np.abs(e)) * Ts), float(np.sqrt(np.mean(e ** 2)))


__all__ = ['ArmPID', 'ArmStateFeedback', 'StateFeedbackDesign', 'arm_state_feedback',
           'design_poles', 'design_state_feedback', 'error_indices', 'step_metrics',
           'validation_setpoint']
