"""Sliding-mode control of the pole angle (seed 003 section 3.4, eqs. 59-62), with a boundary layer
and an outer cart-position loop.

The angle dynamics of the model are written thdd = w(s) + g(s) F (last row of the equations of
motion, our convention: theta > 0 leaning toward +x)::

    det = (M + m)(I + m l^2) - m^2 l^2 cos^2(theta)
    w   = [(M + m)(m g l sin(theta) - b_th thd) - m l cos(theta)(m l sin(theta) thd^2 - b_x xd)] / det
    g   = -m l cos(theta) / det

(b_x, b_th: the model's viscous damping; dry friction is left to the robust term). With the
sliding variable s = lambda1 (theta - theta_ref) + thd the law is::

    F = [-lambda1 thd - w - lambda2 sat(s / phi)] / g        (seed 003 eq. 62 as in its code)

so that sdot = -lambda2 sat(s/phi): sgn() when phi = 0 (the document's law, which chatters), a
linear boundary layer of width phi otherwise. The document's law leaves the cart free; here an
outer loop leans the pole toward the set-point, theta_ref = sat(-k_x (x - x_sp) - k_v xd,
+-theta_ref_max): holding theta = theta_ref gives xdd = g tan(theta_ref), a stable PD motion of the
cart when the sliding dynamics (rate lambda1) are faster than the cart loop (rate sqrt(g k_x)).
lambda1 = lambda2 = 1, phi = 0, k_x = k_v = 0 is seed 003's controller. The force (N) is sent as
PWM % = F / actuator gain, saturated at +-u_max.
"""
import math

import numpy as np

from pend_plant.model import load_model


class SlidingModeController:
    kind = 'smc'

    PARAMS = ('lambda1', 'lambda2', 'phi', 'k_x', 'k_v', 'theta_ref_max', 'u_max')

    def __init__(self, model, lambda1=4.0, lambda2=30.0, phi=0.3, k_x=0.08, k_v=0.12,
                 theta_ref_max=math.radians(8.0), u_max=100.0):
        self.model = load_model(model)
        p = self.model.plant
        self.M, self.m, self.l, self.I, self.g0 = (p.cart_mass, p.pole_mass, p.pole_com_distance,
                                                   p.pole_inertia, p.gravity)
        self.b_x = sum(e.linear_damping()[0] for e in self.model.effects)
        self.b_th = sum(e.linear_damping()[1] for e in self.model.effects)
        self.gain = self.model.actuator.gain
        if not self.gain > 0:
            raise ValueError('the model needs a positive actuator gain (N per % PWM)')
        self.set_params(lambda1=lambda1, lambda2=lambda2, phi=phi, k_x=k_x, k_v=k_v,
                        theta_ref_max=theta_ref_max, u_max=u_max)
        self.reset()

    def set_params(self, **params):
        for name, value in params.items():
            if name not in self.PARAMS:
                raise ValueError(f'unknown sliding-mode parameter {name!r}')
            value = float(value)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f'{name} = {value} must be finite and >= 0')
            if name == 'u_max' and not 0 < value <= 100:
                raise ValueError(f'u_max = {value} must be in (0, 100] %')
            setattr(self, name, value)

    def reset(self):
        self.theta_ref = 0.0
        self.s = 0.0

    def dynamics(self, xd, theta, thd):
        """(w, g) of thdd = w + g F at the given state (SI)."""
        M, m, l, inertia, grav = self.M, self.m, self.l, self.I, self.g0
        c, sn = math.cos(theta), math.sin(theta)
        det = (M + m) * (inertia + m * l * l) - (m * l * c) ** 2
        w = ((M + m) * (m * grav * l * sn - self.b_th * thd)
             - m * l * c * (m * l * sn * thd * thd - self.b_x * xd)) / det
        g = -m * l * c / det
        return w, g

    def step(self, measurement, setpoint):
        x, xd, theta, thd = (float(v) for v in measurement[:4])
        ref = -self.k_x * (x - float(setpoint)) - self.k_v * xd
        self.theta_ref = min(max(ref, -self.theta_ref_max), self.theta_ref_max)
        s = self.lambda1 * (theta - self.theta_ref) + thd
        self.s = s
        switch = np.sign(s) if self.phi == 0 else min(max(s / self.phi, -1.0), 1.0)
        w, g = self.dynamics(xd, theta, thd)
        if abs(g) < 1e-9:   # pole horizontal: no authority over theta
            return 0.0
        F = (-self.lambda1 * thd - w - self.lambda2 * switch) / g
        u = F / self.gain
        return float(min(max(u, -self.u_max), self.u_max))
