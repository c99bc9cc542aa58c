"""Offline tuning: discrete transfer functions, root-locus stable gain ranges, the thesis' cascade
closed loops, step/impulse metrics and Ziegler-Nichols (seed 000 sections 2.1, 3.5, 4).

Transfer functions are ``(num, den)`` pairs of coefficient arrays in descending powers of z, as
``scipy.signal`` and Matlab's ``tf`` use. Gains in whatever units the model has (see
:mod:`pend_control.presets`).
"""
import math

import numpy as np
from scipy import optimize

from .pidf import gains_to_tf
from .presets import MODELS, PRESETS, TS, ZPK


# --- transfer-function algebra ------------------------------------------------------------------
def zpk_tf(zeros, poles, k, poly=()):
    """(num, den) of k prod(z - zi) / (prod(z - pi) * poly(z)), ``poly`` an extra factor."""
    num = np.real(k * np.poly(np.asarray(zeros, dtype=complex))) if len(zeros) else np.array([k], float)
    den = np.real(np.poly(np.asarray(poles, dtype=complex))) if len(poles) else np.array([1.0])
    if len(poly):
        den = np.polymul(den, poly)
    return np.atleast_1d(num), np.atleast_1d(den)


def as_tf(spec):
    """A model entry of :data:`pend_control.presets.MODELS` (tuple or zpk dict) as (num, den)."""
    if isinstance(spec, dict):
        return zpk_tf(spec['zeros'], spec['poles'], spec['k'], spec.get('poly', ()))
    num, den = spec
    return np.asarray(num, float), np.asarray(den, float)


def series(*tfs):
    num, den = np.array([1.0]), np.array([1.0])
    for n, d in tfs:
        num, den = np.polymul(num, n), np.polymul(den, d)
    return num, den


def poles(den):
    return np.roots(den)


def is_stable(den, margin=0.0):
    """All roots strictly inside the circle of radius 1 - margin."""
    return bool(np.all(np.abs(np.roots(den)) < 1.0 - margin))


# --- root locus ---------------------------------------------------------------------------------
def crossing_gains(num, den, n=20000):
    """Real gains K at which a root of den + K num lies on the unit circle, sorted."""
    w = np.linspace(0.0, math.pi, n)
    z = np.exp(1j * w)

    def K(wi):
        zi = np.exp(1j * wi)
        return -np.polyval(den, zi) / np.polyval(num, zi)

    Kw = -np.polyval(den, z) / np.polyval(num, z)
    out = []
    for wi in (0.0, math.pi):           # z = 1 and z = -1 give real K directly
        k = K(wi)
        if np.isfinite(k) and abs(k.imag) < 1e-9 * max(1.0, abs(k)):
            out.append(k.real)
    im = Kw.imag
    for i in range(1, n - 2):
        if np.sign(im[i]) != np.sign(im[i + 1]) and np.isfinite(im[i]) and np.isfinite(im[i + 1]):
            wi = optimize.brentq(lambda x: K(x).imag, w[i], w[i + 1], xtol=1e-15)
            k = K(wi)
            if abs(k.imag) < 1e-6 * max(1.0, abs(k.real)):
                out.append(k.real)
    return np.array(sorted(set(np.round(out, 12))))


def stable_gain_ranges(num, den):
    """Intervals (lo, hi) of the loop gain K for which 1 + K num/den is stable (unity feedback).

    The boundaries are the gains where a closed-loop root crosses the unit circle, found on the
    circle z = e^{jw} where -den/num is real; each interval between them is tested at its middle.
    """
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    ks = crossing_gains(num, den)
    edges = np.concatenate(([-np.inf], ks, [np.inf]))
    ranges = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        if np.isinf(lo) and np.isinf(hi):
            mid = 0.0
        elif np.isinf(lo):
            mid = hi - max(1.0, abs(hi))
        elif np.isinf(hi):
            mid = lo + max(1.0, abs(lo))
        else:
            mid = 0.5 * (lo + hi)
        if is_stable(np.polyadd(den, mid * num)):
            if ranges and ranges[-1][1] == lo:
                ranges[-1] = (ranges[-1][0], hi)
            else:
                ranges.append((lo, hi))
    return ranges


def root_locus(num, den, gains):
    """Closed-loop roots of den + K num for each K: (len(gains), order) complex array."""
    order = len(den) - 1
    out = np.empty((len(gains), order), complex)
    for i, k in enumerate(gains):
        r = np.roots(np.polyadd(den, k * np.asarray(num, float)))
        out[i, :len(r)] = np.sort_complex(r)
        out[i, len(r):] = np.nan
    return out


# --- the thesis' cascade ------------------------------------------------------------------------
def pidf_tfs(gains, Ts=TS, b=1.0, c=0.0):
    """(C, Cr): the feedback part and the reference part of a 2-DOF PI-DF, u = Cr r - C y."""
    C = gains_to_tf(gains['Kp'], gains['Ki'], gains['Kd'], gains['Tf'], Ts)
    Cr = gains_to_tf(b * gains['Kp'], gains['Ki'], c * gains['Kd'], gains['Tf'], Ts)
    return C, Cr


def unit_gain_zpk(zpk):
    """The controller shape k = 1 (poles 1 and ``pole``, its two zeros) used for the root locus."""
    return zpk_tf(zpk['zeros'], [1.0, zpk['pole']], 1.0)


def model_tfs(model):
    """(G_theta/u, G_x/theta) of a model: a name of :data:`MODELS` (the thesis' printed
    transfer functions), a :mod:`pend_plant` model or model name (computed, force input), or a
    pair of (num, den)."""
    if isinstance(model, str) and model in MODELS:
        return as_tf(MODELS[model]['G_theta_u']), as_tf(MODELS[model]['G_x_theta'])
    if isinstance(model, (tuple, list)):
        return tuple(as_tf(g) for g in model)
    return plant_tfs(model)


def _two_dof_loop(C, Cr, P):
    """y/r of u = Cr r - C y, y = P u, when C and Cr share their denominator:
    nCr nP / (dC dP + nC nP), built without cancelling anything numerically."""
    (nC, dC), (nCr, _), (nP, dP) = C, Cr, P
    return np.polymul(nCr, nP), np.polyadd(np.polymul(dC, dP), np.polymul(nC, nP))


def cancel(num, den, tol=1e-6):
    """Remove the common factors of num and den: (z - 1) factors exactly, other shared roots
    within ``tol``. For transfer functions from ``ss2tf`` of a cart-pole (double poles at 1)."""
    num = np.trim_zeros(np.asarray(num, float), 'f')
    den = np.trim_zeros(np.asarray(den, float), 'f')
    while len(num) > 1 and len(den) > 1 and abs(np.polyval(num, 1.0)) < tol * np.abs(num).sum() \
            and abs(np.polyval(den, 1.0)) < tol * np.abs(den).sum():
        num, den = np.polydiv(num, [1.0, -1.0])[0], np.polydiv(den, [1.0, -1.0])[0]
    for r in (np.roots(num) if len(num) > 1 else []):
        if abs(r.imag) < tol and abs(np.polyval(den, r.real)) < tol * np.abs(den).sum():
            num, den = np.polydiv(num, [1.0, -r.real])[0], np.polydiv(den, [1.0, -r.real])[0]
    return num / den[0], den / den[0]


def plant_tfs(model, input='force'):
    """(G_theta/u, G_x/theta) of a :mod:`pend_plant` model's ZOH discretisation at its Ts, SI
    (rad per N or per % PWM, m per rad): the thesis' eqs. 87-88 recomputed without rounding."""
    from pend_plant.linearize import discrete_model, ss2tf_z
    Ad, Bd, _ = discrete_model(model, input)
    n_th, den = ss2tf_z(Ad, Bd, 2)
    n_x, _ = ss2tf_z(Ad, Bd, 0)
    return cancel(n_th, den), cancel(n_x, n_th)


def inner_closed_loop(model, inner):
    """theta/r_theta of the inner 2-DOF loop (Cr G / (1 + C G)), (num, den)."""
    G, _ = model_tfs(model)
    return _two_dof_loop(*pidf_tfs(inner), G)


def inner_loop_gain(model, zpk_inner):
    """(num, den) of C1(z) G_theta/u(z): the inner loop for a unit controller gain."""
    return series(unit_gain_zpk(zpk_inner), model_tfs(model)[0])


def outer_plant(model, inner):
    """x/r_theta: the inner closed loop in series with G_x/theta."""
    return series(inner_closed_loop(model, inner), model_tfs(model)[1])


def outer_loop_gain(model, inner, zpk_outer):
    """(num, den) of C2(z) T_inner(z) G_x/theta(z): the outer loop for a unit controller gain."""
    return series(unit_gain_zpk(zpk_outer), outer_plant(model, inner))


def cascade_closed_loop(model, inner, outer, c_outer=0.0):
    """x/r_x of the whole cascade (both 2-DOF loops, b = 1), (num, den).

    ``c_outer``: derivative set-point weight of the outer loop (0: SPEC's PI-D; 1: derivative on
    the error, the 1-DOF controller).
    """
    return _two_dof_loop(*pidf_tfs(outer, c=c_outer), outer_plant(model, inner))


def preset_ranges(name, model=None):
    """Stable ranges of the inner and outer controller gains of a root-locus preset, on the model
    it was designed on (default) or on ``model`` (see :func:`model_tfs`)."""
    model = PRESETS[name]['model'] if model is None else model
    z = ZPK[name]
    inner = stable_gain_ranges(*inner_loop_gain(model, z['inner']))
    outer = stable_gain_ranges(*outer_loop_gain(model, PRESETS[name]['inner'], z['outer']))
    return inner, outer


# --- time responses and metrics -----------------------------------------------------------------
def dlsim(num, den, u):
    """Output of the discrete TF for the input sequence u (zero initial state)."""
    from scipy import signal
    num = np.asarray(num, float)
    num = np.concatenate((np.zeros(len(den) - len(num)), num))
    return signal.lfilter(num, den, u)


def step_response(num, den, duration, Ts=TS):
    K = int(round(duration / Ts)) + 1
    t = np.arange(K) * Ts
    return t, dlsim(num, den, np.ones(K))


def impulse_response(num, den, duration, Ts=TS):
    K = int(round(duration / Ts)) + 1
    t = np.arange(K) * Ts
    u = np.zeros(K)
    u[0] = 1.0
    return t, dlsim(num, den, u)


def step_info(t, y, final=None, settling=0.02):
    """Peak time (s), settling time (s, last exit from +-settling of the final value), overshoot (%).

    As Matlab's ``stepinfo``: ``final`` defaults to the last sample.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    yf = y[-1] if final is None else float(final)
    k = int(np.argmax(np.abs(y)))
    outside = np.nonzero(np.abs(y - yf) > settling * abs(yf))[0]
    ts = t[outside[-1] + 1] if len(outside) and outside[-1] + 1 < len(t) else (
        t[-1] if len(outside) else t[0])
    overshoot = max(0.0, (y[k] - yf) / abs(yf) * 100.0) if yf != 0 else math.nan
    return {'peak_time': float(t[k]), 'settling_time': float(ts), 'overshoot': float(overshoot),
            'peak': float(y[k]), 'final': float(yf)}


def impulse_info(t, y, settling=0.02):
    """Peak time (s), peak and settling time (s) to within +-settling of the peak, of an impulse."""
    y = np.asarray(y, float)
    k = int(np.argmax(np.abs(y)))
    outside = np.nonzero(np.abs(y) > settling * abs(y[k]))[0]
    ts = t[outside[-1] + 1] if len(outside) and outside[-1] + 1 < len(t) else t[-1]
    return {'peak_time': float(t[k]), 'peak': float(y[k]), 'settling_time': float(ts)}


def dcgain(num, den):
    return float(np.polyval(num, 1.0) / np.polyval(den, 1.0))


def preset_step(name, duration=40.0, c_outer=0.0, model=None):
    """(t, x) unit step response of a preset's cascade on the model it was designed on (or
    ``model``)."""
    p = PRESETS[name]
    model = p['model'] if model is None else model
    num, den = cascade_closed_loop(model, p['inner'], p['outer'], c_outer)
    return step_response(num, den, duration)


def preset_step_info(name, duration=40.0, c_outer=0.0, model=None):
    """Table 20 metrics (peak time, 2 % settling time, overshoot) of a preset's cascade step,
    final value the DC gain (1: the loops have integrators), as Matlab's ``stepinfo``."""
    t, y = preset_step(name, duration, c_outer, model)
    return step_info(t, y, final=1.0)


def preset_impulse_info(name, duration=5.0):
    """Impulse metrics of the inner closed loop theta/r_theta (the thesis' Figures 32 and 46)."""
    p = PRESETS[name]
    t, y = impulse_response(*inner_closed_loop(p['model'], p['inner']), duration)
    return impulse_info(t, y)


TABLE20 = {'whitebox_rootlocus': {'peak_time': 1.23, 'settling_time': 4.38, 'overshoot': 39.0},
           'armax_rootlocus': {'peak_time': 4.03, 'settling_time': 14.4, 'overshoot': 6.0}}
"""The thesis' predicted step metrics of the whole cascade (seed 000 Table 20, Figures 35, 49)."""

RANGES = {'whitebox_rootlocus': {'inner': (-8290.0, -308.0), 'outer': (3.59, 25.6)},
          'armax_rootlocus': {'inner': (-1100.0, -6.42), 'outer': (0.064, 0.888)}}
"""The thesis' stable gain ranges read on its root-locus plots (seed 000 sections 4.1.1-4.3.2)."""


def actuator_gain_from_armax(model='utfpr2022'):
    """N per % PWM that makes the white-box model's first theta Markov parameter (rad/N, ZOH)
    equal the ARMAX model's (-0.0019922 % of 180 deg per % PWM, identified from real data)."""
    from pend_plant.linearize import discrete_model
    from pend_plant import units
    Ad, Bd, Ts = discrete_model(model, 'force')
    num, den = as_tf(MODELS['armax']['G_theta_u'])
    h1_pct = num[0] / den[0]                       # relative degree 1: first Markov parameter
    h1_rad = float(units.angle_pct_to_rad(h1_pct))
    return h1_rad / float(Bd[2, 0])


# --- Ziegler-Nichols ----------------------------------------------------------------------------
def ziegler_nichols(Kcr, Pcr, kind='PID', Ts=TS):
    """Sustained-oscillation rules (seed 000 Table 2, eqs. 29-31).

    Returns Kp, Ti (s), Td (s), the PI-DF gains Ki = Kp/Ti, Kd = Kp Td, and the discrete
    firmware gains Kpd = Kp, Kid = Kp Ts/Ti, Kdd = Kp Td/Ts.
    """
    rules = {'P': (0.5, math.inf, 0.0), 'PI': (0.45, 1 / 1.2, 0.0), 'PID': (0.6, 0.5, 0.125)}
    if kind not in rules:
        raise ValueError(f'kind must be one of {", ".join(rules)}')
    a, ti, td = rules[kind]
    Kp = a * Kcr
    Ti = ti * Pcr
    Td = td * Pcr
    Ki = Kp / Ti if math.isfinite(Ti) else 0.0
    return {'Kp': Kp, 'Ti': Ti, 'Td': Td, 'Ki': Ki, 'Kd': Kp * Td,
            'Kpd': Kp, 'Kid': Ki * Ts, 'Kdd': Kp * Td / Ts}
