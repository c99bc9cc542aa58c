"""Event-driven hybrid integration of the cart-pole with exact dry friction (scipy ``solve_ivp``).

Equations of motion (SPEC section 1, eqs. 43-47, generalised forces added): with
mu(theta) = m^2 l^2 sin^2(theta) + I (M + m) + M m l^2,

    xdd  = [(m l^2 + I) Fx - m l cos(theta) Tq] / mu
    thdd = [(M + m) Tq - m l cos(theta) Fx] / mu
    Fx = F + Qx + m l sin(theta) thd^2,   Tq = m g l sin(theta) + Qth

F the actuator force, Qx the rail forces on the cart, Qth the pivot torques on the pole.

Dry friction is a set-valued law, integrated as a hybrid system. Each body with dry friction (the
cart on the rail, the pole at its pivot) is in one of three modes: stuck, sliding +, sliding -.

* Stuck: its rate is held at exactly 0 and its acceleration is 0; the friction force is whatever
  the constraint needs, -D, where D is the drive on the body computed from the other body's motion
  (the constraint force). It slips (event ``|D| - breakaway`` crossing 0 upward) when |D| exceeds
  the breakaway level b_c + b_s, in the direction of D.
* Sliding in direction s: friction is -s (b_c + b_s exp(-(v/eta)^2)), a smooth law within the
  mode. When the rate crosses 0 (event ``s v`` crossing 0 downward) the body sticks if the drive
  at rest is within the breakaway level, else slides on the other way.

The command is held over each 10 ms sample (zero-order hold); the force within a sample is
piecewise constant (an input delay that is not a multiple of Ts splits it in two), and each piece
is integrated with events, restarting exactly at every mode change. An actuator lag adds the force
as a fifth state. Tolerances are tight (rtol 1e-9) so the data are the law's, not the integrator's.
"""
import math

import numpy as np
from scipy.integrate import solve_ivp

from . import lab

RTOL, ATOL = 1e-9, 1e-11
FINE = 1e-3
"""Belt play is tracked on this grid (s) within each sample, so reversals inside a sample count."""
MAX_EVENTS = 400
"""Mode changes allowed within one piece of a sample before the engine gives up (a Zeno trap)."""

STUCK = 0


class HybridEngine:
    """Integrates the mechanics with hidden effects ``mech`` (:class:`labsim.lab.Mechanics`) from
    ``state`` (x, xdot, theta, thetadot) with an optional first-order actuator lag ``tau`` s."""

    def __init__(self, mech, state, tau=0.0, params=None):
        p = lab.plant_values(params)
        self.M, self.m, self.l, self.I, self.g = p['M'], p['m'], p['l'], p['I'], p['g']
        # a tilted rail (lab.plant_values): gravity's pull along it on cart and pole, and the
        # pole's gravity torque about the true vertical, theta - tilt from the rail's normal
        self.tilt = p['tilt']
        self.slope_force = (self.M + self.m) * self.g * math.sin(self.tilt)
        self.mech = mech
        self.tau = tau
        self.t = 0.0
        self.y = np.array(list(state) + [0.0])      # x, v, th, om, lagged force
        self.cart = (STUCK if state[1] == 0.0 else int(np.sign(state[1]))) if mech.cart_dry else None
        self.pole = (STUCK if state[3] == 0.0 else int(np.sign(state[3]))) if mech.pole_dry else None
        self.n_events = 0

    # --- the law in each mode -----------------------------------------------------------------
    def _accel(self, y, F, cart, pole):
        """(xdd, thdd, D_cart, D_pole): accelerations and the drives on stuck bodies."""
        v, th, om = y[1], y[2], y[3]
        M, m, l, I, g, mech = self.M, self.m, self.l, self.I, self.g, self.mech
        qx = mech.cart_smooth(v, y[0])
        qt = mech.pole_smooth(om)
        if cart is not None and cart != STUCK:
            qx -= cart * mech.cart_kinetic(v)
        if pole is not None and pole != STUCK:
            qt -= pole * mech.pole_kinetic(om)
        s, c = math.sin(th), math.cos(th)
        Fx = F + qx + m * l * s * om * om - self.slope_force
        Tq = m * g * l * (math.sin(th - self.tilt) if self.tilt else s) + qt
        cs = cart == STUCK
        ps = pole == STUCK
        if cs and ps:
            return 0.0, 0.0, Fx, Tq
        if cs:
            thdd = Tq / (I + m * l * l)
            return 0.0, thdd, Fx - m * l * c * thdd, 0.0
        if ps:
            xdd = Fx / (M + m)
            return xdd, 0.0, 0.0, Tq - m * l * c * xdd
        mu = m * m * l * l * s * s + I * (M + m) + M * m * l * l
        return ((m * l * l + I) * Fx - m * l * c * Tq) / mu, ((M + m) * Tq - m * l * c * Fx) / mu, 0.0, 0.0

    def _force(self, y, Fcmd):
        return y[4] if self.tau > 0 else Fcmd

    def _rhs(self, Fcmd):
        cart, pole = self.cart, self.pole

        def f(t, y):
            xdd, thdd, _, _ = self._accel(y, self._force(y, Fcmd), cart, pole)
            df = (Fcmd - y[4]) / self.tau if self.tau > 0 else 0.0
            return [0.0 if cart == STUCK else y[1], xdd, 0.0 if pole == STUCK else y[3], thdd, df]
        return f

    def _events(self, Fcmd):
        ev = []
        mech = self.mech
        for body, mode, idx, brk in (('cart', self.cart, 1, mech.cart_kinetic(0.0)),
                                     ('pole', self.pole, 3, mech.pole_kinetic(0.0))):
            if mode is None:
                continue
            if mode == STUCK:
                def slip(t, y, idx=idx, brk=brk):
                    d = self._accel(y, self._force(y, Fcmd), self.cart, self.pole)[2 if idx == 1 else 3]
                    return abs(d) - brk
                slip.terminal, slip.direction = True, 1
                slip.what = (body, 'slip')
                ev.append(slip)
            else:
                def stop(t, y, idx=idx, s=mode):
                    return s * y[idx]
                stop.terminal, stop.direction = True, -1
                stop.what = (body, 'stop')
                ev.append(stop)
        return ev

    def _resolve(self, Fcmd):
        """At a restart: stuck bodies whose drive exceeds the breakaway level slip (in the
        direction of the drive); repeated as one body's slip changes the other's drive."""
        for _ in range(3):
            changed = False
            _, _, dc, dp = self._accel(self.y, self._force(self.y, Fcmd), self.cart, self.pole)
            if self.cart == STUCK and abs(dc) > self.mech.cart_kinetic(0.0):
                self.cart, changed = (1 if dc > 0 else -1), True
            if self.pole == STUCK and abs(dp) > self.mech.pole_kinetic(0.0):
                self.pole, changed = (1 if dp > 0 else -1), True
            if not changed:
                return

    def _piece(self, duration, Fcmd, play):
        t_end = self.t + duration
        events = 0
        while self.t < t_end - 1e-13:
            self._resolve(Fcmd)
            evs = self._events(Fcmd)
            t_eval = None
            if play is not None:
                k0 = math.floor(self.t / FINE + 1e-9) + 1
                grid = np.arange(k0, math.floor(t_end / FINE + 1e-9) + 1) * FINE
                t_eval = np.r_[grid[grid < t_end - 1e-12], t_end]
            sol = solve_ivp(self._rhs(Fcmd), (self.t, t_end), self.y, method='RK45', rtol=RTOL,
                            atol=ATOL, events=evs or None, t_eval=t_eval)
            if not sol.success:
                raise RuntimeError(f'hybrid integration failed at t = {self.t:.4f} s: {sol.message}')
            if play is not None:
                for xi in sol.y[0]:
                    play(xi)
            if sol.status == 1:     # an event: apply the mode change at its exact time
                hit = [i for i, te in enumerate(sol.t_events) if len(te)]
                i = min(hit, key=lambda j: sol.t_events[j][0])
                self.t = float(sol.t_events[i][0])
                self.y = np.array(sol.y_events[i][0], float)
                body, what = evs[i].what
                if what == 'stop':
                    if body == 'cart':
                        self.y[1], self.cart = 0.0, STUCK
                    else:
                        self.y[3], self.pole = 0.0, STUCK
                else:
                    _, _, dc, dp = self._accel(self.y, self._force(self.y, Fcmd), self.cart, self.pole)
                    if body == 'cart':
                        self.cart = 1 if dc > 0 else -1
                    else:
                        self.pole = 1 if dp > 0 else -1
                events += 1
                self.n_events += 1
                if events > MAX_EVENTS:
                    # chattering stick-slip (a Zeno point) the event method cannot pass: this draw's
                    # experiment cannot be made, like a lost pole; the realisation is re-drawn
                    raise lab.LabFailure(f'hybrid integration: more than {MAX_EVENTS} mode changes in '
                                         f'one sample at t = {self.t:.4f} s')
                if play is not None:
                    play(self.y[0])
            else:
                self.t = t_end
                self.y = sol.y[:, -1].copy()
        self.t = t_end

    def advance(self, pieces, play=None):
        """Integrate over the pieces [(duration s, commanded force N)] of one sample; returns the
        state (x, xdot, theta, thetadot) at its end. ``play`` (a belt play operator) is fed the
        cart position on a 1 ms grid."""
        for d, F in pieces:
            self._piece(d, F, play)
        return self.y[:4].copy()

    def energy(self):
        """Mechanical energy, J (:func:`labsim.lab.energy`)."""
        return lab.energy(self.y[:4], self.M, self.m, self.l, self.I, self.g, self.tilt)


def factory(mech, state, tau):
    """The engine factory :func:`labsim.lab.run_experiment` takes."""
    return HybridEngine(mech, state, tau)
