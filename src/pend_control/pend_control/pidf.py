"""Two-degree-of-freedom PI-DF controller (SPEC section 2, seed 000 eqs. 8-27).

Continuous law, set-point weights ``b`` (proportional) and ``c`` (derivative)::

    u = Kp (b r - y) + Ki/s (r - y) + Kd s / (Tf s + 1) (c r - y)

discretised with explicit (forward) Euler, s = (z - 1)/Ts, exactly as the thesis' firmware::

    p[k] = Kp (b r[k] - y[k])
    i[k] = i[k-1] + Ki Ts e[k-1]                       e = r - y
    D[k] = D[k-1] (1 - Ts/Tf) + (Kd/Tf) (v[k] - v[k-1])  v = c r - y
    u[k] = sat(p[k] + i[k] + D[k], +-u_max)

With the default b = 1, c = 0, D = -d of eq. 24: the derivative acts on the measurement only.
The transfer function of the feedback part is Matlab's ``pid(Kp, Ki, Kd, Tf, Ts)`` with
``IFormula = DFormula = 'ForwardEuler'``::

    C(z) = Kp + Ki Ts/(z - 1) + Kd / (Tf + Ts/(z - 1))

so its poles are 1 and 1 - Ts/Tf (stable filter only for Tf > Ts/2).

Anti-windup: conditional integration (clamping). The integrator is frozen for a sample when the
output is saturated and the error would drive it further into saturation; the integral term itself
is also clamped to +-u_max. Units are whatever the gains were designed in (the thesis' presets:
percent in, percent PWM out).
"""
import math

import numpy as np


def _finite(name, value):
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value} is not finite')
    return value


class PIDF:
    """Discrete 2-DOF PI-DF: ``step(y, r) -> u``; ``reset()`` clears its memory.

    Kp (u/y), Ki (u/(y s)), Kd (u s/y), Tf (s, derivative filter time constant, > Ts/2),
    Ts (s), b, c (set-point weights), u_max (output limit, > 0).
    """

    def __init__(self, Kp, Ki, Kd, Tf, Ts, b=1.0, c=0.0, u_max=math.inf):
        self.Ts = _finite('Ts', Ts)
        if self.Ts <= 0:
            raise ValueError(f'Ts = {Ts} s must be positive')
        self.set_gains(Kp=Kp, Ki=Ki, Kd=Kd, Tf=Tf, b=b, c=c)
        self.set_limit(u_max)
        self.reset()

    def set_gains(self, **gains):
        """Change gains live (``Kp``, ``Ki``, ``Kd``, ``Tf``, ``b``, ``c``) keeping the memory."""
        for name, value in gains.items():
            if name not in ('Kp', 'Ki', 'Kd', 'Tf', 'b', 'c'):
                raise ValueError(f'unknown PI-DF gain {name!r}')
            value = _finite(name, value)
            if name == 'Tf' and not value > self.Ts / 2:
                raise ValueError(f'Tf = {value} s must exceed Ts/2 = {self.Ts / 2} s '
                                 '(else the explicit-Euler derivative filter is unstable)')
            setattr(self, name, value)

    def set_limit(self, u_max):
        u_max = float(u_max)
        if math.isnan(u_max) or u_max <= 0:
            raise ValueError(f'u_max = {u_max} must be positive')
        self.u_max = u_max

    def reset(self):
        self.i = 0.0
        self.D = 0.0
        self.e_prev = None
        self.v_prev = None
        self.saturated = 0      # sign of the saturation at the last step (0: not saturated)

    def step(self, y, r):
        y = float(y)
        r = float(r)
        e = r - y
        v = self.c * r - y
        if self.e_prev is not None:
            di = self.Ki * self.Ts * self.e_prev
            # conditional integration: do not integrate further into the saturation
            if not (self.saturated and np.sign(di) == self.saturated):
                self.i = min(max(self.i + di, -self.u_max), self.u_max)
            self.D = self.D * (1.0 - self.Ts / self.Tf) + (self.Kd / self.Tf) * (v - self.v_prev)
        self.e_prev = e
        self.v_prev = v
        p = self.Kp * (self.b * r - y)
        u = p + self.i + self.D
        if u > self.u_max:
            self.saturated = 1
            return self.u_max
        if u < -self.u_max:
            self.saturated = -1
            return -self.u_max
        self.saturated = 0
        return u

    # --- transfer functions -------------------------------------------------------------------
    def tf(self):
        """Feedback part C(z) (u = Cr r - C y): (num, den) in descending powers of z."""
        return gains_to_tf(self.Kp, self.Ki, self.Kd, self.Tf, self.Ts)

    def tf_reference(self):
        """Reference part Cr(z) = b Kp + Ki Ts/(z-1) + c D(z): (num, den)."""
        return gains_to_tf(self.b * self.Kp, self.Ki, self.c * self.Kd, self.Tf, self.Ts)


def gains_to_tf(Kp, Ki, Kd, Tf, Ts):
    """C(z) = Kp + Ki Ts/(z-1) + (Kd/Tf)(z-1)/(z-p), p = 1 - Ts/Tf, as (num, den) in z.

    Denominator (z - 1)(z - p); the numerator is Kp (z-1)(z-p) + Ki Ts (z-p) + (Kd/Tf)(z-1)^2.
    """
    p = 1.0 - Ts / Tf
    zm1 = np.array([1.0, -1.0])
    zmp = np.array([1.0, -p])
    num = (Kp * np.polymul(zm1, zmp) + np.concatenate(([0.0], Ki * Ts * zmp))
           + (Kd / Tf) * np.polymul(zm1, zm1))
    den = np.polymul(zm1, zmp)
    return num, den


def gains_to_zpk(Kp, Ki, Kd, Tf, Ts):
    """(zeros, poles, k) of the PI-DF: the form the thesis designed on the root locus."""
    num, den = gains_to_tf(Kp, Ki, Kd, Tf, Ts)
    return np.roots(num), np.roots(den), num[0]


def zpk_to_gains(zeros, pole, k, Ts):
    """Kp, Ki, Kd, Tf of ``k (z - z1)(z - z2) / ((z - 1)(z - pole))`` (Matlab ``pid(C)``).

    ``pole`` is the controller's second pole, 1 - Ts/Tf (any value < 1: Tf = Ts/(1 - pole)).
    Solves k (z-z1)(z-z2) = Kp (z-1)(z-p) + Ki Ts (z-p) + (Kd/Tf)(z-1)^2 coefficient by coefficient.
    """
    zeros = np.asarray(zeros, dtype=complex)
    if zeros.shape != (2,):
        raise ValueError('a PI-DF has exactly two zeros')
    pole = float(pole)
    if not pole < 1.0:
        raise ValueError(f'the derivative-filter pole {pole} must be < 1')
    Tf = Ts / (1.0 - pole)
    target = np.real(k * np.poly(zeros))
    # columns: Kp, Ki, Kd as coefficients of z^2, z, 1
    M = np.column_stack((np.polymul([1, -1], [1, -pole]),
                         [0.0, Ts, -Ts * pole],
                         np.polymul([1, -1], [1, -1]) / Tf))
    Kp, Ki, Kd = np.linalg.solve(M, target)
    return float(Kp), float(Ki), float(Kd), float(Tf)
