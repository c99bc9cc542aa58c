"""The compiled integrator: cart-pole dynamics, composed effect laws, stick-slip friction.

Conventions (SI, REP 103): state s = (x, xdot, theta, thetadot); x is the cart position along the
rail in m (from the rail's left end, +x to the right), theta the pole angle in rad, 0 upright and
positive when the pole's top leans toward +x. Equations of motion (Lagrange; SPEC section 1,
eqs. 43-47, with the pole's centre of mass at distance l from the pivot and inertia I about it):

    (M + m) xdd + m l cos(theta) thdd = F + Qx + m l sin(theta) thd^2
    m l cos(theta) xdd + (I + m l^2) thdd = m g l sin(theta) + Qth

F is the actuator force on the cart, Qx and Qth the effects' force and torque. A tilted rail
(``rail_tilt``, alpha) turns gravity in the rail's frame, the frame theta is read in: Qx gains
-(M + m) g sin(alpha) and the gravity torque is m g l sin(theta - alpha).

Integration: classical Runge-Kutta 4 with a fixed step h (1 ms by default) inside each command
period Ts, the command held (zero-order hold). Dry friction (Coulomb and Stribeck effects) is run as
stick-slip, a Karnopp-type method resolved at the start of every step:

* a body (cart or pole) whose rate is exactly zero is *stuck* while the drive that would move it,
  computed with the stuck constraint in place, stays within the breakaway force (the sum of the dry
  friction magnitudes at zero rate); a stuck body keeps rate 0 for the whole step;
* otherwise it slides, and the direction of dry friction is frozen for the step (the sign of the
  rate, or of the drive when breaking loose), so the law is smooth within each step;
* a sliding rate that crosses zero inside a step is an event: the step is integrated to the
  reversal (located by interpolating the rate), the rate set to exactly zero, and the rest of the
  step starts from a new stick test there (see :func:`_step`).

No sign function is ever evaluated at zero, so there is no chattering and a cart pushed below its
breakaway force does not creep.

Plant vector (``plant`` arrays): M, m, l, I, g, rail length (m, 0 = no end stops), actuator gain
(N per % PWM), saturation (% PWM). Effects: ``codes[j]`` names the law of effect j (see
:mod:`pend_plant.effects`), ``P[j, :]`` its parameters in declaration order.
"""
import math

from numba import prange
import numpy as np

from .jit import compiled
from .effects.friction import coulomb_kinetic, quadratic_drag_law, spring_law, stribeck_kinetic, viscous_law

NPLANT = 8
NPAR = 4

# law codes, mirrored by the effect classes' ``code``
CART_VISCOUS, CART_COULOMB, CART_STRIBECK = 1, 2, 3
POLE_VISCOUS, POLE_COULOMB, POLE_STRIBECK, POLE_AIR_DRAG = 4, 5, 6, 7
CART_BIAS, MOTOR_BACK_EMF, CART_SPRING = 8, 9, 10
RAIL_TILT = 11
PWM_DEADBAND, ACTUATOR_LAG, INPUT_DELAY, ACTUATOR_ASYMMETRY = 20, 21, 22, 23


@compiled(inline='always')
def _smooth(codes, P, x, v, om):
    """Smooth generalised forces: (cart N, pole N*m) at cart position x, rates v and om."""
    qx = 0.0
    qt = 0.0
    for j in range(codes.shape[0]):
        c = codes[j]
        if c == CART_VISCOUS or c == MOTOR_BACK_EMF:
            qx -= viscous_law(v, P[j])
        elif c == CART_BIAS:
            qx += P[j, 0]
        elif c == CART_SPRING:
            qx -= spring_law(x, P[j])
        elif c == POLE_VISCOUS:
            qt -= viscous_law(om, P[j])
        elif c == POLE_AIR_DRAG:
            qt -= quadratic_drag_law(om, P[j])
    return qx, qt


@compiled(inline='always')
def _dry(codes, P, v, om):
    """Dry-friction magnitudes (cart N, pole N*m) at the given rates; at zero rate the breakaway."""
    kx = 0.0
    kt = 0.0
    for j in range(codes.shape[0]):
        c = codes[j]
        if c == CART_COULOMB:
            kx += coulomb_kinetic(v, P[j])
        elif c == CART_STRIBECK:
            kx += stribeck_kinetic(v, P[j])
        elif c == POLE_COULOMB:
            kt += coulomb_kinetic(om, P[j])
        elif c == POLE_STRIBECK:
            kt += stribeck_kinetic(om, P[j])
    return kx, kt


@compiled(inline='always')
def _tilt(codes, P):
    """The rail's rise toward +x, rad (``rail_tilt``; 0 on a level rail)."""
    a = 0.0
    for j in range(codes.shape[0]):
        if codes[j] == RAIL_TILT:
            a += P[j, 0]
    return a


@compiled(inline='always')
def _accel(pl, codes, P, x, v, th, om, F, cart_stuck, pole_stuck, sx, st):
    """Accelerations and the drives on stuck bodies: (xdd, thdd, cart drive N, pole drive N*m)."""
    M = pl[0]
    m = pl[1]
    l = pl[2]
    inertia = pl[3]
    g = pl[4]
    qx, qt = _smooth(codes, P, x, v, om)
    kx, kt = _dry(codes, P, v, om)
    sn = math.sin(th)
    cs = math.cos(th)
    ml = m * l
    r1 = F + qx + ml * sn * om * om
    r2 = ml * g * sn + qt
    tilt = _tilt(codes, P)
    if tilt != 0.0:
        # gravity turned by the tilt in the rail's frame (th is read from the rail's normal):
        # its pull along the rail on both bodies, and its torque about the true vertical
        r1 -= (M + m) * g * math.sin(tilt)
        r2 = ml * g * math.sin(th - tilt) + qt
    if not cart_stuck:
        r1 -= sx * kx
    if not pole_stuck:
        r2 -= st * kt
    a11 = M + m
    a22 = inertia + ml * l
    a12 = ml * cs
    if cart_stuck and pole_stuck:
        return 0.0, 0.0, r1, r2
    if cart_stuck:
        al = r2 / a22
        return 0.0, al, r1 - a12 * al, 0.0
    if pole_stuck:
        a = r1 / a11
        return a, 0.0, 0.0, r2 - a12 * a
    det = a11 * a22 - a12 * a12
    return (a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det, 0.0, 0.0


@compiled(inline='always')
def _sign(a):
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else 0.0)


@compiled(inline='always')
def _modes(pl, codes, P, s, F):
    """Stick test at state s: (cart stuck, pole stuck, cart friction sign, pole friction sign,
    cart breakaway N, pole breakaway N*m)."""
    x, v, th, om = s[0], s[1], s[2], s[3]
    bx, bt = _dry(codes, P, 0.0, 0.0)
    cs = v == 0.0 and bx > 0.0
    ps = om == 0.0 and bt > 0.0
    sx = _sign(v)
    st = _sign(om)
    if not (cs or ps):  # both sliding: nothing to resolve (the common case, kept cheap)
        return cs, ps, sx, st, bx, bt
    for _ in range(4):  # resolve which bodies stay stuck (at most one change per body)
        a, al, dc, dp = _accel(pl, codes, P, x, v, th, om, F, cs, ps, sx, st)
        changed = False
        if cs and abs(dc) > bx:
            cs = False
            sx = _sign(dc)
            changed = True
        if ps and abs(dp) > bt:
            ps = False
            st = _sign(dp)
            changed = True
        if not changed:
            break
    return cs, ps, sx, st, bx, bt


@compiled()
def _rk4(pl, codes, P, s, F, h, cs, ps, sx, st, out):
    """One classical RK4 step of length h from s into out, the stick modes and friction signs
    frozen."""
    x, v, th, om = s[0], s[1], s[2], s[3]
    a, al, _, _ = _accel(pl, codes, P, x, v, th, om, F, cs, ps, sx, st)
    k1x, k1v, k1t, k1o = v, a, om, al
    a, al, _, _ = _accel(pl, codes, P, x + 0.5 * h * k1x, v + 0.5 * h * k1v,
                         th + 0.5 * h * k1t, om + 0.5 * h * k1o, F, cs, ps, sx, st)
    k2x, k2v, k2t, k2o = v + 0.5 * h * k1v, a, om + 0.5 * h * k1o, al
    a, al, _, _ = _accel(pl, codes, P, x + 0.5 * h * k2x, v + 0.5 * h * k2v,
                         th + 0.5 * h * k2t, om + 0.5 * h * k2o, F, cs, ps, sx, st)
    k3x, k3v, k3t, k3o = v + 0.5 * h * k2v, a, om + 0.5 * h * k2o, al
    a, al, _, _ = _accel(pl, codes, P, x + h * k3x, v + h * k3v,
                         th + h * k3t, om + h * k3o, F, cs, ps, sx, st)
    k4x, k4v, k4t, k4o = v + h * k3v, a, om + h * k3o, al
    out[0] = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    out[1] = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    out[2] = th + h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
    out[3] = om + h / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)


MAX_EVENTS = 3
"""Rate reversals located inside one step (more are ended at the step's end)."""


@compiled()
def _step(pl, codes, P, s, F, h, out):
    """One step of length h from state s (modified in place) under constant force F.

    A sliding rate that crosses zero inside the step is an event: it is located (linear
    interpolation of the rate over the step), the step is integrated to it, the rate set to exactly
    zero, and the rest of the step starts with a fresh stick test there. Ending the slide at the
    step's end instead would lose up to one step of motion at every reversal, and with it the
    sensitivity of the trajectory to its initial rate (a perturbed rate reverses a bit earlier or
    later, and that time shift is what the truncation throws away): the estimator's Jacobians
    would see dry friction, even a vanishing one, as a loss of memory. ``out``: a work array of 4."""
    rest = h
    for ev in range(MAX_EVENTS + 1):
        cs, ps, sx, st, bx, bt = _modes(pl, codes, P, s, F)
        _rk4(pl, codes, P, s, F, rest, cs, ps, sx, st, out)
        fx = 2.0
        ft = 2.0
        if bx > 0.0 and not cs and out[1] * sx < 0.0 and s[1] * sx > 0.0:
            fx = s[1] / (s[1] - out[1])
        if bt > 0.0 and not ps and out[3] * st < 0.0 and s[3] * st > 0.0:
            ft = s[3] / (s[3] - out[3])
        f = min(fx, ft)
        if f > 1.0 or ev == MAX_EVENTS:
            if bx > 0.0 and not cs and out[1] * sx < 0.0:
                out[1] = 0.0  # the slide ended inside this step
            if bt > 0.0 and not ps and out[3] * st < 0.0:
                out[3] = 0.0
            for i in range(4):
                s[i] = out[i]
            break
        hc = f * rest
        _rk4(pl, codes, P, s, F, hc, cs, ps, sx, st, out)
        for i in range(4):
            s[i] = out[i]
        if fx <= ft or (bx > 0.0 and s[1] * sx < 0.0):
            s[1] = 0.0
        if ft <= fx or (bt > 0.0 and s[3] * st < 0.0):
            s[3] = 0.0
        rest -= hc
        if rest <= 1e-9 * h:
            break
    rail = pl[5]
    if rail > 0.0:  # inelastic end stops
        if s[0] < 0.0:
            s[0] = 0.0
            s[1] = 0.0
        elif s[0] > rail:
            s[0] = rail
            s[1] = 0.0


@compiled()
def _input_params(codes, P):
    width = 0.0
    tau = 0.0
    delay = 0.0
    asym = 0.0
    for j in range(codes.shape[0]):
        if codes[j] == PWM_DEADBAND:
            width += P[j, 0]
        elif codes[j] == ACTUATOR_LAG:
            tau = P[j, 0]
        elif codes[j] == INPUT_DELAY:
            delay += P[j, 0]
        elif codes[j] == ACTUATOR_ASYMMETRY:
            asym += P[j, 0]
    return width, tau, delay, asym


@compiled()
def delayed_switch(k, i, Ts, h, delay):
    """The commands in force over integration step i of period k under an input delay: (index at
    the step's start, index at its end, fraction of the step after the switch: 0 when none), the
    indices counted in periods from the first simulated one."""
    pos = (k * Ts + i * h - delay) / Ts
    ka = int(math.floor(pos + 1e-9))
    end = pos + h / Ts
    kb = int(math.floor(end - 1e-9))
    if kb > ka:
        return ka, kb, (end - kb) * Ts / h
    return ka, ka, 0.0


@compiled()
def _drive_force(pl, cmd, width, asym):
    """Force (N) of one command (% PWM) through the dead band, the saturation and the gain, which
    is (1 + asym) times the nominal pushing toward +x and (1 - asym) times it toward -x."""
    if width > 0.0:
        cmd = 0.0 if abs(cmd) <= width else cmd - width * _sign(cmd)
    sat = pl[7]
    if cmd > sat:
        cmd = sat
    elif cmd < -sat:
        cmd = -sat
    if asym != 0.0:
        cmd = cmd * (1.0 + asym * _sign(cmd))
    return pl[6] * cmd


@compiled()
def run(pl, codes, P, s0, fa0, u, k0, Ts, h, X, Fout):
    """Simulate commands u[k0:] (% PWM, one per period Ts) from state s0.

    ``u[:k0]`` are earlier commands, read only by an input delay. Writes the state at the start of
    each period into X (rows 0..K, K = len(u) - k0) and the mean actuator force over each period
    into Fout (K rows). ``fa0`` is the actuator-lag force at the start. Returns the final lag force.
    """
    width, tau, delay, asym = _input_params(codes, P)
    n_sub = int(round(Ts / h))
    s = s0.copy()
    work = np.empty(4)
    fa = fa0
    K = u.shape[0] - k0
    decay = math.exp(-h / tau) if tau > 0.0 else 0.0
    for i in range(4):
        X[0, i] = s[i]
    for k in range(K):
        fsum = 0.0
        for i in range(n_sub):
            if delay > 0.0:
                # the delayed command may switch inside this step: the time-weighted mean force
                # (exact in impulse; the delay acts continuously, not rounded to the step h)
                ka, kb, phi = delayed_switch(k, i, Ts, h, delay)
                fc = _drive_force(pl, u[k0 + ka] if k0 + ka >= 0 else 0.0, width, asym)
                if phi > 0.0:
                    fc = (1.0 - phi) * fc + phi * _drive_force(pl, u[k0 + kb] if k0 + kb >= 0 else 0.0, width, asym)
            else:
                fc = _drive_force(pl, u[k0 + k], width, asym)
            if tau > 0.0:  # exact first-order response to a constant target over the step
                f = fc + (fa - fc) * (tau / h) * (1.0 - decay)
                fa = fc + (fa - fc) * decay
            else:
                f = fc
                fa = fc
            _step(pl, codes, P, s, f, h, work)
            fsum += f
        Fout[k] = fsum / n_sub
        for i in range(4):
            X[k + 1, i] = s[i]
    return fa


@compiled(parallel=True)
def run_batch(pl, codes, P, s0, fa0, u, k0, Ts, h, X, Fout):
    """Simulate N runs at once: plant rows pl[n], effect parameters P[n], states s0[n], initial
    actuator-lag forces fa0[n], commands u[n].

    Every run starts at command index k0 (earlier commands feed an input delay only).
    """
    for n in prange(s0.shape[0]):
        run(pl[n], codes, P[n], s0[n], fa0[n], u[n], k0, Ts, h, X[n], Fout[n])


def empty_effects():
    return np.zeros(0, dtype=np.int64), np.zeros((0, NPAR))
