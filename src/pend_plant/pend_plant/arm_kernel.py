"""The compiled integrator of the helicopter arm (seed 002): pivot, motor and propeller.

State s = (theta, thetadot, omega, i): arm angle in rad (0 hanging straight down, positive when
the thrust lifts it), arm rate in rad/s, motor (propeller) speed in rad/s, armature current in A.
Equations (SPEC section 6, seed 002 eqs. 2-8, with the coefficients the document's linearisation
eq. 30 implies; see ``models/cefetmg2024.yaml``)::

    J_p thdd = k_f r_p w|w| - m g r_p sin(theta) - K_ap thd + Q(effects)
    J_m wd   = K_t i - b_m w - k_d w|w|
    L di/dt  = v - R i - K_v w

Q are the pivot torques of the composed effects (viscous, Coulomb, Stribeck, air drag), computed
by the cart-pole kernel's own law functions (:func:`pend_plant.kernel._smooth` and ``_dry``), so
each law has one implementation. Dry friction runs as stick-slip exactly as in
:mod:`pend_plant.kernel`: stuck at zero rate while the drive stays within the breakaway torque,
direction frozen over each step while sliding, a reversal inside a step located and the step
continued from a stick test there.

Integration: RK4 with a fixed step h (0.1 ms by default: the motor's mechanical pole is near
-7100 rad/s, so RK4 needs h < 0.39 ms) and the voltage held over each period Ts. End stops at
+-angle_limit are inelastic (0: none).

Plant vector (``pl``): see :data:`PLANT_COLUMNS`.
"""
import math

import numpy as np

from .jit import compiled

from .kernel import ACTUATOR_LAG, INPUT_DELAY, MAX_EVENTS, _dry, _sign, _smooth, delayed_switch

PLANT_COLUMNS = ('plant.arm_mass', 'plant.arm_length', 'plant.arm_inertia', 'plant.gravity',
                 'plant.arm_damping', 'plant.motor_inertia', 'plant.motor_damping',
                 'plant.propeller_drag', 'plant.thrust_coefficient', 'plant.torque_constant',
                 'plant.back_emf_constant', 'plant.inductance', 'plant.resistance',
                 'plant.angle_limit', 'actuator.v_min', 'actuator.v_max')
NPLANT = len(PLANT_COLUMNS)
VOLTAGE_DEADBAND = 23


@compiled()
def _drive(pl, codes, P, th, om, w, cur):
    """(arm torque without dry friction N*m, motor speed rate rad/s^2, current rate A/s) at v = 0."""
    m, r, g = pl[0], pl[1], pl[3]
    _, qt = _smooth(codes, P, 0.0, 0.0, om)
    tau = pl[8] * r * w * abs(w) - m * g * r * math.sin(th) - pl[4] * om + qt
    wd = (pl[9] * cur - pl[6] * w - pl[7] * w * abs(w)) / pl[5]
    di = (-pl[12] * cur - pl[10] * w) / pl[11]
    return tau, wd, di


@compiled()
def _deriv(pl, codes, P, th, om, w, cur, v, stuck, st):
    tau, wd, di = _drive(pl, codes, P, th, om, w, cur)
    di += v / pl[11]
    if stuck:
        return om, 0.0, wd, di
    _, kt = _dry(codes, P, 0.0, om)
    return om, (tau - st * kt) / pl[2], wd, di


@compiled()
def _rk4(pl, codes, P, s, v, h, stuck, st, out):
    """One RK4 step of length h from s into out, the stick mode and friction sign frozen."""
    th, om, w, cur = s[0], s[1], s[2], s[3]
    a1, b1, c1, d1 = _deriv(pl, codes, P, th, om, w, cur, v, stuck, st)
    a2, b2, c2, d2 = _deriv(pl, codes, P, th + 0.5 * h * a1, om + 0.5 * h * b1, w + 0.5 * h * c1,
                            cur + 0.5 * h * d1, v, stuck, st)
    a3, b3, c3, d3 = _deriv(pl, codes, P, th + 0.5 * h * a2, om + 0.5 * h * b2, w + 0.5 * h * c2,
                            cur + 0.5 * h * d2, v, stuck, st)
    a4, b4, c4, d4 = _deriv(pl, codes, P, th + h * a3, om + h * b3, w + h * c3, cur + h * d3, v,
                            stuck, st)
    out[0] = th + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    out[1] = om + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    out[2] = w + h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    out[3] = cur + h / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)


@compiled()
def _step(pl, codes, P, s, v, h, out):
    """One step of length h from s (modified in place) under constant voltage v; a reversal of a
    sliding arm inside the step is located and the rest of the step starts from a stick test
    there, as in :func:`pend_plant.kernel._step`. ``out``: a work array of 4."""
    rest = h
    for ev in range(MAX_EVENTS + 1):
        _, bt = _dry(codes, P, 0.0, 0.0)
        stuck = s[1] == 0.0 and bt > 0.0
        st = _sign(s[1])
        if stuck:
            tau, _, _ = _drive(pl, codes, P, s[0], s[1], s[2], s[3])
            if abs(tau) > bt:
                stuck = False
                st = _sign(tau)
        _rk4(pl, codes, P, s, v, rest, stuck, st, out)
        crossed = bt > 0.0 and not stuck and out[1] * st < 0.0
        if not crossed or s[1] * st <= 0.0 or ev == MAX_EVENTS:
            if crossed:
                out[1] = 0.0  # the slide ended inside this step
            for i in range(4):
                s[i] = out[i]
            break
        hc = rest * s[1] / (s[1] - out[1])
        _rk4(pl, codes, P, s, v, hc, stuck, st, out)
        for i in range(4):
            s[i] = out[i]
        s[1] = 0.0
        rest -= hc
        if rest <= 1e-9 * h:
            break
    lim = pl[13]
    if lim > 0.0:  # inelastic end stops of the arm
        if s[0] > lim:
            s[0] = lim
            s[1] = min(s[1], 0.0)
        elif s[0] < -lim:
            s[0] = -lim
            s[1] = max(s[1], 0.0)


@compiled()
def _input_params(codes, P):
    width = 0.0
    tau = 0.0
    delay = 0.0
    for j in range(codes.shape[0]):
        if codes[j] == VOLTAGE_DEADBAND:
            width += P[j, 0]
        elif codes[j] == ACTUATOR_LAG:
            tau = P[j, 0]
        elif codes[j] == INPUT_DELAY:
            delay += P[j, 0]
    return width, tau, delay


@compiled()
def _drive_voltage(pl, cmd, width):
    """Voltage (V) of one command through the dead band and the saturation [v_min, v_max]."""
    if width > 0.0:
        cmd = 0.0 if abs(cmd) <= width else cmd - width * _sign(cmd)
    return min(max(cmd, pl[14]), pl[15])


@compiled(nogil=True)      # without the GIL: the arm's diagnosis simulates its runs in threads
def run(pl, codes, P, s0, va0, u, k0, Ts, h, X, Vout):
    """Simulate voltage commands u[k0:] (V, one per period Ts) from state s0.

    ``u[:k0]`` are earlier commands, read only by an input delay. Writes the state at the start of
    each period into X (rows 0..K) and the mean voltage reaching the motor over each period into
    Vout (K rows). ``va0`` is the actuator-lag voltage at the start; returns the final one.
    Input chain: delay -> dead band -> saturation [v_min, v_max] -> first-order lag -> motor.
    """
    width, tau, delay = _input_params(codes, P)
    n_sub = int(round(Ts / h))
    s = s0.copy()
    work = np.empty(4)
    va = va0
    K = u.shape[0] - k0
    decay = math.exp(-h / tau) if tau > 0.0 else 0.0
    for i in range(4):
        X[0, i] = s[i]
    for k in range(K):
        vsum = 0.0
        for i in range(n_sub):
            if delay > 0.0:
                # as in the cart-pole kernel: the step in which the delayed command switches gets
                # the time-weighted voltage (the delay acts continuously, not rounded to h)
                ka, kb, phi = delayed_switch(k, i, Ts, h, delay)
                cmd = _drive_voltage(pl, u[k0 + ka] if k0 + ka >= 0 else 0.0, width)
                if phi > 0.0:
                    cmd = (1.0 - phi) * cmd + phi * _drive_voltage(pl, u[k0 + kb] if k0 + kb >= 0 else 0.0, width)
            else:
                cmd = _drive_voltage(pl, u[k0 + k], width)
            if tau > 0.0:  # exact first-order response to a constant target over the step
                v = cmd + (va - cmd) * (tau / h) * (1.0 - decay)
                va = cmd + (va - cmd) * decay
            else:
                v = cmd
                va = cmd
            _step(pl, codes, P, s, v, h, work)
            vsum += v
        Vout[k] = vsum / n_sub
        for i in range(4):
            X[k + 1, i] = s[i]
    return va


def empty_effects():
    return np.zeros(0, dtype=np.int64), np.zeros((0, 4))
