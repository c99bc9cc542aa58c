"""The lab around an engine: nominal plant, LQR design, excitation, actuator chain, encoders.

Everything here is this package's own (no ``pend_plant`` kernel, model or effects): the nominal
numbers are those of SPEC.md section 1 / ``utfpr2022.yaml``, with the thesis' convention that the
pole inertia ``I`` is about the pole's centre of mass (the equations add ``m l^2``), which is how
``pend_plant.model`` reads ``plant.pole_inertia``.

Conventions: SI; x from the rail's left end (+x right), theta = 0 upright, positive when the pole's
top leans toward +x; the command u in % PWM, held over each sample period (zero-order hold) and
recorded as the command computed from that row's measurement (the thesis CSV convention).

An engine (:class:`labsim.hybrid.HybridEngine`, :class:`labsim.bullet.BulletEngine`) integrates the
mechanics with the hidden mechanical effects; this module applies the hidden actuator and sensor
effects around it, in the catalog's order: command -> input delay -> dead band -> saturation ->
gain (direction-dependent under an asymmetry) -> first-order lag -> force on the cart; cart
position -> belt play -> encoder counts.
"""
import math

import numpy as np
import scipy.linalg

# --- the nominal UTFPR 2022 plant (SPEC section 1, Table 3) ---------------------------------------
M = 0.606           # cart mass, kg
m = 0.105           # pole mass, kg
l = 0.074           # pivot to the pole's centre of mass, m
I = 1.80e-3         # pole inertia about its centre of mass, kg m^2 (thesis convention)
g = 9.81            # m/s^2
RAIL = 0.866        # usable rail, m (0-100 %)
TS = 0.01           # sample time, s
SATURATION = 100.0  # largest |PWM| the bridge applies, %
MODEL_GAIN = 0.262  # N per % PWM: the value the diagnosed model file carries (not the truth)

CART_COUNTS_PER_M = 11547.0     # nominal cart encoder: 0.01 % of the rail per count
POLE_COUNTS_PER_REV = 2400.0    # nominal pole encoder: 0.15 deg per count

RAIL_MIN, RAIL_MAX = 0.05 * RAIL, 0.95 * RAIL
"""The firmware's cart limits (5-95 % of the rail): the lab's run fails beyond them."""
ANGLE_LIMIT = math.acos(1.0 / 1.2)
"""The lab's run fails when |theta| exceeds the thesis' data cut, 33.6 deg (so no run is cut)."""


class LabFailure(RuntimeError):
    """The controller lost the pole, the cart reached a rail end, or the engine could not integrate
    the draw (the hybrid engine at a Zeno point of chattering stick-slip): the realisation is
    re-drawn, and the re-draws are counted in ``truth.json``."""


# --- linearisation and LQR -------------------------------------------------------------------------
def linearisation(gain=MODEL_GAIN):
    """Continuous (A, B) of the nominal plant at the upright, states (x, xdot, theta, thetadot),
    input in % PWM (force = gain * u). Derived from the SPEC's eqs. 43-47 at theta = 0."""
    mu0 = I * (M + m) + M * m * l ** 2
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, -m ** 2 * l ** 2 * g / mu0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, m * g * l * (M + m) / mu0, 0.0]])
    B = gain * np.array([[0.0], [(m * l ** 2 + I) / mu0], [0.0], [-m * l / mu0]])
    return A, B


def zoh(A, B, Ts=None):
    """Zero-order-hold discretisation (exact, via the matrix exponential)."""
    Ts = TS if Ts is None else Ts   # read at the call: a lab run at another rate sets lab.TS
    n, k = B.shape
    big = np.zeros((n + k, n + k))
    big[:n, :n] = A
    big[:n, n:] = B
    e = scipy.linalg.expm(big * Ts)
    return e[:n, :n], e[:n, n:]


def lqr_gain(q, r, gain=MODEL_GAIN, Ts=None):
    """Discrete LQR u[k] = -K s[k] on the nominal linearisation: weights q on (x m, xdot m/s,
    theta rad, thetadot rad/s), r on the command in % PWM. Returns K (1 x 4, % per SI unit)."""
    Ts = TS if Ts is None else Ts   # read at the call: a lab run at another rate sets lab.TS
    Ad, Bd = zoh(*linearisation(gain), Ts)
    Q = np.diag(np.asarray(q, float))
    R = np.array([[float(r)]])
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


# --- excitation --------------------------------------------------------------------------------------
def multisine(n, rms, rng, Ts=None, n_freq=12, band=(0.15, 4.0)):
    """Random-level multi-sine: ``n_freq`` random frequencies (log-uniform in ``band`` Hz), random
    phases and random component levels, scaled to ``rms`` % PWM."""
    Ts = TS if Ts is None else Ts   # read at the call: a lab run at another rate sets lab.TS
    t = np.arange(n) * Ts
    f = np.exp(rng.uniform(math.log(band[0]), math.log(band[1]), n_freq))
    a = rng.uniform(0.2, 1.0, n_freq)
    ph = rng.uniform(0, 2 * math.pi, n_freq)
    s = (a[:, None] * np.sin(2 * math.pi * f[:, None] * t[None, :] + ph[:, None])).sum(0)
    return s * (rms / max(np.sqrt(np.mean(s ** 2)), 1e-12))


def prmls(n, rms, rng, n_levels=7, min_hold=3, p_switch=0.15):
    """Pseudo-random multi-level sequence: levels drawn from ``n_levels`` equally spaced values in
    [-1, 1], each held at least ``min_hold`` samples and then switched with probability
    ``p_switch`` per sample; scaled to ``rms`` % PWM."""
    levels = np.linspace(-1.0, 1.0, n_levels)
    out = np.empty(n)
    cur, held = rng.choice(levels), 0
    for k in range(n):
        if held >= min_hold and rng.random() < p_switch:
            cur, held = rng.choice(levels), 0
        out[k] = cur
        held += 1
    out -= out.mean()
    return out * (rms / max(np.sqrt(np.mean(out ** 2)), 1e-12))


# --- actuator and sensors ----------------------------------------------------------------------------
def deadband(u, width):
    """u -> sign(u)(|u| - width) outside the band, 0 inside (% PWM)."""
    return math.copysign(max(abs(u) - width, 0.0), u) if width > 0 else u


def delayed_pieces(u_hist, k, delay, Ts=None):
    """The command in force at the motor over [k Ts, (k+1) Ts) when it arrives ``delay`` s late (any
    value, not only multiples of Ts): [(duration s, u %)], one or two pieces."""
    Ts = TS if Ts is None else Ts   # read at the call: a lab run at another rate sets lab.TS
    n = int(math.floor(delay / Ts + 1e-12))
    frac = delay - n * Ts
    cur = u_hist[k - n] if k - n >= 0 else 0.0
    if frac <= 1e-12:
        return [(Ts, cur)]
    prev = u_hist[k - n - 1] if k - n - 1 >= 0 else 0.0
    return [(frac, prev), (Ts - frac, cur)]


def plant_values(params=None):
    """The mechanical values an engine builds the plant from: the nominal ones (M, m, l, I, g)
    with ``params`` over them (:mod:`labsim.offnominal`), and ``tilt``, rad: how far the rail
    rises toward +x from level (0; a rig on a table that is not level, :mod:`labsim.tilt`). The
    angle is read, as on the rig, from the rail's normal: a tilted rail's pole balances at
    theta = tilt, and the cart needs (M + m) g sin(tilt) toward +x to stay put."""
    p = dict(M=M, m=m, l=l, I=I, g=g, tilt=0.0)
    p.update(params or {})
    return p


def energy(state, M, m, l, I, g, tilt=0.0):
    """Mechanical energy of the cart-pole, J: kinetic plus gravity's potential (pivot at height 0
    at x = 0; I about the pole's centre of mass), at state (x, xdot, theta, thetadot), on a rail
    rising by ``tilt`` rad toward +x."""
    x, v, th, om = state
    kin = 0.5 * (M + m) * v * v + m * l * math.cos(th) * v * om + 0.5 * (I + m * l * l) * om * om
    return kin + m * g * l * math.cos(th - tilt) + (M + m) * g * math.sin(tilt) * x


class Lag:
    """A first-order actuator lag of ``tau`` s (0: none) for engines that step at a fixed dt: the
    force is advanced exactly (exponentially) under a constant command, and the mean over the
    step is what the step applies."""

    def __init__(self, tau):
        self.tau = tau
        self.f = 0.0            # lagged force, N

    def mean(self, Fcmd, h):
        """Advance the lag over h s under constant command ``Fcmd`` N; its mean force over h."""
        if self.tau <= 0:
            return Fcmd
        a = math.exp(-h / self.tau)
        mean = Fcmd + (self.f - Fcmd) * self.tau / h * (1.0 - a)
        self.f = Fcmd + (self.f - Fcmd) * a
        return mean


def step_forces(pieces, dt, lag):
    """The mean force over each fixed step of ``dt`` s of a sample given as pieces [(duration s,
    commanded force N)] through ``lag`` (:class:`Lag`): an input delay that is not a multiple of
    the step is applied exactly in impulse (the step in which the command switches gets the
    time-weighted mean)."""
    bounds = np.cumsum([d for d, _ in pieces])
    n = int(round(bounds[-1] / dt))
    for i in range(n):
        a, b = i * dt, (i + 1) * dt
        imp, t0 = 0.0, a
        for (d, F), end in zip(pieces, bounds):
            lo, hi = max(t0, end - d), min(b, end)
            if hi > lo + 1e-15:
                imp += lag.mean(F, hi - lo) * (hi - lo)
                t0 = hi
        yield imp / dt


class Encoder:
    """Incremental encoder: counts = floor(position / step + phase) (phase: where the index sits
    between two counts), read back as counts * step."""

    def __init__(self, step, phase):
        self.step = step
        self.phase = phase

    def read(self, pos):
        return (math.floor(pos / self.step + self.phase) - self.phase + 0.5) * self.step


class Play:
    """Belt backlash between the cart and its encoder pulley: a play operator of total width
    ``gap`` m (the pulley reading stands still until the slack is taken up)."""

    def __init__(self, gap, x0):
        self.half = 0.5 * gap
        self.y = x0

    def __call__(self, x):
        if x - self.y > self.half:
            self.y = x - self.half
        elif self.y - x > self.half:
            self.y = x + self.half
        return self.y


# --- the hidden effects, split by where they act -------------------------------------------------------
MECHANICAL = ('cart_viscous', 'cart_coulomb', 'cart_stribeck', 'pole_viscous', 'pole_coulomb',
              'pole_stribeck', 'pole_air_drag', 'cart_bias_force', 'motor_back_emf', 'cart_spring')
ACTUATOR = ('pwm_deadband', 'actuator_lag', 'input_delay', 'actuator_asymmetry')
SENSOR = ('belt_backlash', 'pole_angle_offset', 'encoder_quantization')
STAND = ('rail_tilt',)
"""Effects of the stand: the engines build them into their plant (``tilt`` of :func:`plant_values`,
set by :func:`labsim.realise.experiment`), not into the mechanics."""


class Mechanics:
    """The hidden mechanical effects as the engines read them (SI), from ``{effect: {param: v}}``
    in the catalog's names: cart viscous + back-EMF braking (N s/m), bias (N), cable pull (N/m
    toward x0 m), cart dry friction
    (Coulomb level b_c N plus Stribeck excess b_s N fading as exp(-(v/eta)^2)); pole viscous
    (N m s/rad), quadratic drag (N m s^2/rad^2), pole dry friction likewise (N m, rad/s)."""

    def __init__(self, hidden):
        h = {k: dict(v) for k, v in (hidden or {}).items()}
        unknown = set(h) - set(MECHANICAL + ACTUATOR + SENSOR + STAND)
        if unknown:
            raise ValueError(f'unknown hidden effect(s) {sorted(unknown)}')
        self.cart_b = h.get('cart_viscous', {}).get('b_v', 0.0)
        self.back_emf = h.get('motor_back_emf', {}).get('k_e', 0.0)
        self.bias = h.get('cart_bias_force', {}).get('f_b', 0.0)
        self.spring_k = h.get('cart_spring', {}).get('k', 0.0)
        self.spring_x0 = h.get('cart_spring', {}).get('x0', 0.0)
        self.cart_bc = h.get('cart_coulomb', {}).get('b_c', 0.0)
        self.cart_bs = h.get('cart_stribeck', {}).get('b_s', 0.0)
        self.cart_eta = h.get('cart_stribeck', {}).get('eta_s', 1.0)
        self.pole_b = h.get('pole_viscous', {}).get('b_v', 0.0)
        self.drag = h.get('pole_air_drag', {}).get('c_d', 0.0)
        self.pole_bc = h.get('pole_coulomb', {}).get('b_c', 0.0)
        self.pole_bs = h.get('pole_stribeck', {}).get('b_s', 0.0)
        self.pole_eta = h.get('pole_stribeck', {}).get('eta_s', 1.0)

    @property
    def cart_dry(self):
        return self.cart_bc + self.cart_bs > 0.0

    @property
    def pole_dry(self):
        return self.pole_bc + self.pole_bs > 0.0

    def cart_kinetic(self, v):
        """Dry friction magnitude on the sliding cart, N (at v = 0: the breakaway force)."""
        return self.cart_bc + self.cart_bs * math.exp(-(v / self.cart_eta) ** 2)

    def pole_kinetic(self, w):
        """Dry friction magnitude on the turning pole, N m (at w = 0: the breakaway torque)."""
        return self.pole_bc + self.pole_bs * math.exp(-(w / self.pole_eta) ** 2)

    def cart_smooth(self, v, x):
        """Smooth forces on the cart along the rail at speed v and position x, N: viscous rails,
        motor back-EMF, bias, the cables' pull toward x0."""
        f = -self.cart_b * v - self.back_emf * v + self.bias
        if self.spring_k:
            f -= self.spring_k * (x - self.spring_x0)
        return f

    def pole_smooth(self, w):
        """Smooth torques at the pivot, N m: viscous bearing, quadratic air drag."""
        return -self.pole_b * w - self.drag * w * abs(w)


# --- the experiment ------------------------------------------------------------------------------------
def run_experiment(engine_factory, hidden, *, gain, K, excitation, setpoints, x0, theta0=0.0,
                   duration=20.0, lowpass=0.0, noise=(0.0, 0.0), rng=None, limit=SATURATION,
                   encoder_phase=(0.5, 0.5)):
    """One closed-loop run. ``engine_factory(mechanics, state0, lag_tau)`` builds the engine;
    ``K`` the LQR gain (% per SI), ``excitation`` (% per sample, added to the command),
    ``setpoints`` (m per sample), ``lowpass`` the pole of the first-order filter on the
    backward-difference velocities (0 = none), ``noise`` the std of position noise before
    quantisation (m, rad). Returns dict of arrays t, u (%), x (m, read), theta (rad, read),
    setpoint (m), and the true states; raises :class:`LabFailure` when the pole is lost or the
    cart leaves the rail limits."""
    rng = rng or np.random.default_rng(0)
    h = {k: dict(v) for k, v in (hidden or {}).items()}
    mech = Mechanics(h)
    width = h.get('pwm_deadband', {}).get('width', 0.0)
    tau = h.get('actuator_lag', {}).get('tau', 0.0)
    delay = h.get('input_delay', {}).get('delay', 0.0)
    # a drive stronger one way: the gain times (1 + asym) pushing toward +x, (1 - asym) toward -x
    asym = h.get('actuator_asymmetry', {}).get('asym', 0.0)
    q = h.get('encoder_quantization', {})
    cart_enc = Encoder(1.0 / q.get('cart_counts_per_m', CART_COUNTS_PER_M), encoder_phase[0])
    pole_enc = Encoder(2 * math.pi / q.get('pole_counts_per_rev', POLE_COUNTS_PER_REV), encoder_phase[1])
    gap = h.get('belt_backlash', {}).get('gap', 0.0)
    play = Play(gap, x0) if gap > 0 else None
    # the pole encoder's zero set off the true upright: every reading (the controller's too) is
    # this much off; the lab balances on what it reads
    zero = h.get('pole_angle_offset', {}).get('offset', 0.0)

    n = int(round(duration / TS))
    state = np.array([x0, 0.0, theta0, 0.0])
    eng = engine_factory(mech, state.copy(), tau)
    u_hist = np.zeros(n)
    xs, ths, true = np.zeros(n), np.zeros(n), np.zeros((n, 4))
    prev = None
    vel = np.zeros(2)
    for k in range(n):
        if not (RAIL_MIN <= state[0] <= RAIL_MAX):
            raise LabFailure(f'cart at {state[0]:.3f} m left the rail limits at t = {k * TS:.2f} s')
        if abs(state[2]) > ANGLE_LIMIT:
            raise LabFailure(f'pole lost (theta = {math.degrees(state[2]):.1f} deg) at t = {k * TS:.2f} s')
        true[k] = state
        xr = play.y if play is not None else state[0]
        xm = cart_enc.read(xr + noise[0] * rng.standard_normal())
        thm = pole_enc.read(state[2] + zero + noise[1] * rng.standard_normal())
        xs[k], ths[k] = xm, thm
        pos = np.array([xm, thm])
        raw = np.zeros(2) if prev is None else (pos - prev) / TS
        vel = lowpass * vel + (1.0 - lowpass) * raw
        prev = pos
        err = np.array([xm - setpoints[k], vel[0], thm, vel[1]])
        u = float(-(K @ err)[0]) + excitation[k]
        u = min(max(u, -limit), limit)
        u_hist[k] = u
        pieces = []
        for d, uu in delayed_pieces(u_hist, k, delay):
            sat = min(max(deadband(uu, width), -SATURATION), SATURATION)
            if asym and sat:
                sat *= 1.0 + (asym if sat > 0 else -asym)
            pieces.append((d, gain * sat))
        state = eng.advance(pieces, play)
    return {'t': np.arange(n) * TS, 'u': u_hist, 'x': xs, 'theta': ths, 'setpoint': np.asarray(setpoints[:n]),
            'true': true}
