"""An independent generator of helicopter-arm recordings (seed 002's rig) with hidden effects.

It shares no code with the estimator (``pend_plant``, ``pend_id`` are not imported; a test checks
it): its own equations written from the document (eqs. 2-8 with the coefficients of
``models/cefetmg2024.yaml``, copied here as numbers), its own integrator (scipy ``solve_ivp``,
LSODA, tolerances 1e-8), its own dry-friction law (a regularised Coulomb torque b_c tanh(w/eps)
with eps = 1e-4 rad/s, not the estimator's stick-slip), its own PID, ADC and noise::

    J_p thdd = k_f r w|w| - m g r sin(theta) - K_ap thd - b_c tanh(thd/eps) - c_d thd|thd|
    J_m wd   = K_t i - b_m w - k_d w|w|
    L di/dt  = v(t - delay) - R i - K_v w

A recording: ``runs`` closed-loop runs of ``duration`` s at Ts = 0.1 s under the document's PID
(Kp 1.15, Ki 5.07, Kd 0.06, backward differences, integral frozen in saturation, 0-8.5 V), set-
point steps drawn between 20 and 70 deg every 3-6 s, a random binary dither of +-``dither`` V
added to the command (it changes every 0.2-0.6 s), the potentiometer read through a 10-bit ADC
over 180 deg with Gaussian noise. Each run starts at rest at its first set-point (a 10 s warm-up
that is not recorded). The thrust coefficient is drawn within +-10 % of nominal in every
realisation (a real rig's is not the document's): the estimator must find it too.

CSV columns ``t_ms, voltage_v, theta_deg, theta_setpoint_deg`` (the project's arm format).
"""
import csv
import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

NOMINAL = dict(m=0.25, r=0.25, Jp=0.015625, g=9.81, Kap=0.03, Jm=1.25e-5, bm=0.01, kd=0.03, kf=1.0,
               Kt=0.01, Kv=0.01, L=0.5, R=1.0)
"""The arm's nominal coefficients (SI), the numbers of models/cefetmg2024.yaml."""
TS = 0.1
EPS = 1e-4
LIMIT = math.pi / 2
PID = dict(Kp=1.15, Ki=5.07, Kd=0.06, u_min=0.0, u_max=8.5)

SIZES = {
    'pole_coulomb': ('b_c', 0.004, 0.03),       # N*m (gravity torque m g r = 0.61 N*m)
    'pole_air_drag': ('c_d', 0.005, 0.05),      # N*m*s^2/rad^2
    'input_delay': ('delay', 0.03, 0.2),        # s
}
"""Hidden effect -> (parameter, lower, upper): sizes are drawn log-uniform between the bounds."""


class Arm:
    """The arm's continuous dynamics with hidden ``b_c`` (N*m), ``c_d`` (N*m*s^2/rad^2)."""

    def __init__(self, p, b_c=0.0, c_d=0.0):
        self.p, self.b_c, self.c_d = p, b_c, c_d

    def rhs(self, t, s, v):
        p = self.p
        th, om, w, i = s
        tq = (p['kf'] * p['r'] * w * abs(w) - p['m'] * p['g'] * p['r'] * math.sin(th) - p['Kap'] * om
              - self.b_c * math.tanh(om / EPS) - self.c_d * om * abs(om))
        return [om, tq / p['Jp'], (p['Kt'] * i - p['bm'] * w - p['kd'] * w * abs(w)) / p['Jm'],
                (v - p['R'] * i - p['Kv'] * w) / p['L']]

    def advance(self, s, pieces):
        """Integrate over consecutive (duration s, voltage V) pieces; end stops at +-90 deg."""
        for dur, v in pieces:
            if dur <= 0:
                continue
            sol = solve_ivp(self.rhs, (0.0, dur), s, method='LSODA', args=(v,), rtol=1e-8, atol=1e-10)
            s = sol.y[:, -1].copy()
            if abs(s[0]) > LIMIT:
                s[0] = math.copysign(LIMIT, s[0])
                s[1] = 0.0
        return s

    def rest(self, theta):
        """State at rest at ``theta`` rad and the voltage that holds it (friction left out)."""
        p = self.p
        w = math.sqrt(p['m'] * p['g'] * math.sin(theta) / p['kf'])
        i = (p['bm'] * w + p['kd'] * w * w) / p['Kt']
        return np.array([theta, 0.0, w, i]), p['R'] * i + p['Kv'] * w


class PIDController:
    """u_k = Kp e_k + I_k + Kd (e_k - e_{k-1}) / Ts, I_k = I_{k-1} + Ki Ts e_k unless saturated."""

    def __init__(self, u0=0.0):
        self.i, self.e1 = u0, 0.0

    def step(self, sp, th):
        e = sp - th
        i = self.i + PID['Ki'] * TS * e
        raw = PID['Kp'] * e + i + PID['Kd'] * (e - self.e1) / TS
        u = min(max(raw, PID['u_min']), PID['u_max'])
        if u == raw:
            self.i = i
        self.e1 = e
        return u


def adc(theta, rng, noise):
    q = math.pi / 1024
    return np.round((np.clip(theta, -LIMIT, LIMIT) + rng.normal(0.0, noise)) / q) * q


def run(rng, params, *, b_c=0.0, c_d=0.0, delay=0.0, duration=20.0, dither=0.4, noise=math.radians(0.05)):
    """One closed-loop run: (t s, u V, theta rad measured, setpoint rad)."""
    arm = Arm(params, b_c, c_d)
    n = int(round(duration / TS))
    sp = np.empty(n)
    k = 0
    level = math.radians(rng.uniform(20, 70))
    while k < n:
        hold = int(round(rng.uniform(3.0, 6.0) / TS))
        sp[k:k + hold] = level
        k += hold
        level = math.radians(rng.uniform(20, 70))
    dith = np.empty(n)
    k, sign = 0, 1.0
    while k < n:
        hold = max(1, int(round(rng.uniform(0.2, 0.6) / TS)))
        dith[k:k + hold] = sign * dither
        k += hold
        sign = -sign if rng.random() < 0.7 else sign
    s, v0 = arm.rest(sp[0])
    pid = PIDController(v0)
    # warm-up at the first set-point (not recorded): friction and delay settle into the state
    hist = [v0] * (int(math.ceil(delay / TS)) + 2)
    th_meas = adc(s[0], rng, noise)
    for _ in range(int(round(10.0 / TS))):
        u = pid.step(sp[0], th_meas)
        hist.append(u)
        s = arm.advance(s, _pieces(hist, delay))
        th_meas = adc(s[0], rng, noise)
    t = np.arange(n) * TS
    us, ths = np.empty(n), np.empty(n)
    for k in range(n):
        ths[k] = th_meas
        u = min(max(pid.step(sp[k], th_meas) + dith[k], 0.0), 12.0)
        us[k] = u
        hist.append(u)
        s = arm.advance(s, _pieces(hist, delay))
        th_meas = adc(s[0], rng, noise)
    return t, us, ths, sp


def _pieces(hist, delay):
    """The voltage over the next period: hist[-1] is the command just sent; a delay d = (j + f) Ts
    applies hist[-2-j] for the first f Ts and hist[-1-j] for the rest."""
    j = int(math.floor(delay / TS + 1e-12))
    f = delay / TS - j
    return [(f * TS, hist[-2 - j]), ((1.0 - f) * TS, hist[-1 - j])]


def draw(effect, seed):
    """The hidden truth of one realisation: {'effect', 'seed', 'params' {id.param: value},
    'thrust_coefficient'}."""
    rng = np.random.default_rng(seed)
    out = {'effect': effect, 'seed': int(seed), 'params': {},
           'thrust_coefficient': NOMINAL['kf'] * rng.uniform(0.9, 1.1)}
    if effect != 'none':
        name, lo, hi = SIZES[effect]
        out['params'][f'{effect}.{name}'] = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return out


def generate(folder, effect, seed, *, runs=4, duration=20.0):
    """Write one realisation's runs as CSV files into ``folder``; returns its truth (``draw``)."""
    truth = draw(effect, seed)
    p = dict(NOMINAL, kf=truth['thrust_coefficient'])
    kw = {k.split('.')[1]: v for k, v in truth['params'].items()}
    rng = np.random.default_rng(seed + 7919)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(runs):
        t, u, th, sp = run(rng, p, duration=duration, **kw)
        with open(folder / f'arm_run{i + 1:02d}.csv', 'w', newline='') as fh:
            w = csv.writer(fh)
            w.writerow(['t_ms', 'voltage_v', 'theta_deg', 'theta_setpoint_deg'])
            for row in zip(t, u, th, sp):
                w.writerow([f'{1e3 * row[0]:.0f}', f'{row[1]:.4f}', f'{math.degrees(row[2]):.4f}',
                            f'{math.degrees(row[3]):.4f}'])
    return truth
