"""Runs the command does not explain: the cart's acceleration against the recorded PWM, per run.

Before any model is fitted, every run is asked one physical question: does the cart accelerate the
way the recorded command pushes it? The actuator force is ``gain * u`` with ``gain >= 0``
(:mod:`pend_plant.model`: a positive PWM pushes the cart toward +x), and about the upright the cart
obeys (:func:`pend_plant.linearize.linearize`)

    xddot = a u + b xdot + c theta + d thetadot (+ e, a constant force)

so, per run, the acceleration is regressed on the command at lags ``L`` (``u[k - L]``, L > 0: the
motion follows the command) together with the state terms. The state terms matter: the falling pole
pushes the cart back, and in closed loop the command itself follows the state, so the plain
correlation of acceleration and command mixes the drive with the pole's reaction. The *partial*
correlation ``rho(L)`` (acceleration and command, both with their least-squares parts on
``1, xdot, theta, thetadot`` removed) and the gain ``a(L)`` measure the drive alone.

Signals: cart acceleration and both velocities by Savitzky-Golay derivatives (cubic, ``SMOOTH_S``
window) of the measured positions; the command and the angle by the same smoother, so both sides of
the regression see the same bandwidth. Significance of a correlation of two smooth series:
Bartlett's formula, ``n_eff = n / (1 + 2 sum_k r_a(k) r_u(k))``, a correlation is significant when
above ``Z / sqrt(n_eff)``.

Verdicts (criteria fixed from the physics, not tuned on a list of runs):

* the **consensus** lag and gain: medians over the runs whose best positive correlation is
  significant, with the physical expectation (lag 0, or the model's input delay) as one more lag
  vote, so that two runs are decided by physics rather than accusing each other;
* ``consistent``: at the consensus lag the drive is significant, positive, with a gain within a
  factor ``GAIN_FACTOR`` of the consensus, and no other lag or sign explains the acceleration
  markedly better (the unexplained variance ``1 - rho^2`` smaller by ``BETTER_FACTOR``);
* otherwise, by the run's strongest significant explanation (or the markedly better one found
  elsewhere): ``not_driven`` when nothing is significant at any lag or the gain there is below
  1/``GAIN_FACTOR`` of the consensus (motor disconnected, another run's command);
  ``sign_flipped`` when it has the negative sign (the cart accelerates against the command), at
  whatever lag; ``shifted`` when it is positive at a lag more than ``LAG_TOL_S`` from the
  consensus (command and motion recorded on different clocks);
  ``gain_off`` when sign and timing agree but the gain is more than ``GAIN_FACTOR`` times the
  consensus; ``undetermined`` when nothing is significant and the run could not have shown even
  a drive as clear as the consensus runs' (its bound is above their median correlation): too short
  to check. :func:`inconsistent` lists it by default (it was not shown to be driven).

The **conventions** of the whole data set are asked two more questions, so that a recording whose
signs differ from the model's is named as such rather than fitted (every run would then agree with
every other, and the consensus above would settle on a spurious lag):

* does the cart accelerate *with* the command at the physical lag? In most runs significantly
  against it: the command's sign (or the cart's) is opposite the model's (a positive PWM pushes +x);
* does the pole's angular acceleration answer the cart's acceleration with the model's sign?
  The pole's own equation is ``thetaddot = ... + c cos(theta) xddot`` with ``c = B[3] / B[1] < 0``
  of the linearisation (upright, the cart accelerating toward +x tips the top toward -x): ``c`` is
  regressed per run on ``sin(theta), thetadot, 1`` (:func:`pole_coupling`); the equation holds in
  closed loop as in open loop, upright or hanging. In most runs significantly positive: the
  angle's sign (or the cart's) is opposite.

Both wrong is the cart's position measured the other way (x mirrored); neither, or all three signs
flipped (a mirror image of the same plant), is ``ok``. A run whose correlation is not significant
has no vote (``undetermined`` when none has).

The **angle's origin**: a recording whose angle is 0 with the pole hanging (many simulators'
convention; the model's 0 is upright) gives the gravity term the model's size with the opposite
sign (the pole "falls" toward the angle called 0): ``angle_origin``, with the fix (``theta - pi``,
or ``pi - theta`` when it also counts the other way, which the coupling's sign tells).

The **units** are asked the same equation's sizes (:func:`units_check`): the coupling's magnitude is
the pole's geometry, the angle's unit over the position's; the gravity term (``thetaddot`` per
``sin(theta)``) is the time's unit squared. A recording whose column holds another unit than its
name says (degrees in ``theta_rad``, millimetres in ``x_m``, milliseconds in ``t_s``) moves one of
them by a factor of 30 to 10^6, which geometry and friction never do: ``units``, with the slip
that would make it (:data:`UNIT_SLIPS`).

Units: s, m, rad, % PWM; gains in m/s^2 per % PWM (and N per % with a model). Plain numpy/scipy, no
ROS. ``python -m pend_id.diagnosis.consistency DATA`` prints the table (docs/diagnosis-consistency.md).
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from pend_plant.units import PCT_PER_RAD, RAIL_LENGTH_M
from scipy.signal import savgol_filter

SMOOTH_S = 0.09
"""Savitzky-Golay window, s (9 samples at 100 Hz): the PRMLS holds a level >= 0.08 s."""
POLYORDER = 3
"""Savitzky-Golay polynomial order."""
MAX_LAG_S = 0.35
"""Largest |lag| scanned, s (capped at a quarter of the run): a 0.3 s clock shift lands inside."""
Z = 3.0
"""Significance level of a correlation in Bartlett standard deviations (many lags are scanned)."""
LAG_TOL_S = 0.05
"""A best lag further than this from the consensus is a timing disagreement, s (5 samples at
100 Hz; the drive itself responds within a sample, an actuator lag of ~20 ms shifts all runs alike)."""
GAIN_FACTOR = 3.0
"""Gains of one plant's runs agree within this factor (supply voltage, temperature: tens of %)."""
BETTER_FACTOR = 2.0
"""Another lag or sign "explains markedly better" when it leaves this many times less variance."""
RHO_TYPICAL = 0.8
"""Partial correlation of a clearly driven run, used for the power check when no run of the set
shows a significant drive (19 consistent real runs: median 0.88; synthetic closed loop ~0.9)."""
COUPLING_FACTOR = 10.0
"""The pole's coupling to the cart (``thetaddot`` per ``cos(theta) xddot``, :func:`pole_coupling`) may
differ from the model's by this factor before the units are doubted: it is the pole's geometry
(``m l / (J + m l^2)``), which the thesis' real runs read 1.45 times the model's; on 725
realisations of three other engines it reads 0.46-4.7 times (the high end: free swings with the
cart at rest and pivot dry friction, ``bench/conventions_scan.py``); a unit read wrongly is a
factor 31.8 (the thesis' angle % read as radians) to 1000 (millimetres read as metres)."""
GRAVITY_FACTOR = 10.0
"""The pole's gravity term (``thetaddot`` per ``sin(theta)``, the same regression) may differ from the
model's by this factor before the time's unit is doubted: 0.40-1.65 times on those 745 realisations
(pivot dry friction that holds the pole reads as less gravity), 1.49 on the thesis' runs; a time
column in another unit squares its factor (10^-6 for milliseconds read as seconds)."""
RAIL_MARGIN = (0.02, 0.15)
"""How far (shares of the rail's length) the cart may read before the model's rail's left end (its
origin: noise only) and beyond its right end (a rail 10 % longer than the model's, the nominal
candidate's range, stays inside) before its origin is doubted."""
VERDICTS = ('consistent', 'sign_flipped', 'shifted', 'not_driven', 'gain_off', 'undetermined')
CONVENTIONS_OFF = ('command_sign', 'angle_sign', 'position_sign', 'angle_origin', 'position_origin', 'units')
"""The :func:`conventions` verdicts that say the data's signs (or units) differ from the model's."""

_DEG = 180.0 / math.pi
_M_PER_PCT = RAIL_LENGTH_M / 100.0     # the thesis' cart: % of the rail (its angle: PCT_PER_RAD)
UNIT_SLIPS = {
    # the ratio data / model each slip makes, and what it is; the coupling is (angle's factor) /
    # (position's factor), the gravity term 1 / (time's factor)^2
    'coupling': ((_DEG, 'the angle holds degrees in a column read as radians (theta_rad: name it theta_deg)'),
                 (1 / _DEG, 'the angle holds radians in a column read as degrees (theta_deg: name it theta_rad)'),
                 (PCT_PER_RAD, 'the angle holds % of 180 degrees in a column read as radians (theta_rad: '
                                'name it theta_pct)'),
                 (1 / PCT_PER_RAD, 'the angle holds radians in a column read as % (theta_pct: name it theta_rad)'),
                 (1e-3, 'the cart position holds millimetres in a column read as metres (x_m)'),
                 (1e-2, 'the cart position holds centimetres in a column read as metres (x_m)'),
                 (_M_PER_PCT, 'the cart position holds % of the rail in a column read as metres (x_m: name it x_pct)'),
                 (1 / _M_PER_PCT, 'the cart position holds metres in a column read as % (x_pct: name it x_m)')),
    'gravity': ((1e-6, 'the time holds milliseconds in a column read as seconds (t_s: name it t_ms)'),
                (1e6, 'the time holds seconds in a column read as milliseconds (t_ms: name it t_s)')),
}
"""The unit slips :func:`units_check` names, by the term that shows them."""


def _window(run, smooth_s):
    """The Savitzky-Golay window in samples (odd, at most the run's length)."""
    N = len(run.t)
    w = max(POLYORDER + 2, int(round(smooth_s / run.Ts)) | 1)
    w = min(w, N if N % 2 else N - 1)
    if w <= POLYORDER:
        raise ValueError(f'{run.name}: {N} samples are too few for a {smooth_s} s smoothing window')
    return w


def smoothed(run, smooth_s=SMOOTH_S):
    """Savitzky-Golay estimates of one run: dict of arrays (N,) ``acc`` (m/s^2), ``xdot`` (m/s),
    ``theta`` (rad), ``thetadot`` (rad/s), ``u`` (% PWM, smoothed alike)."""
    w = _window(run, smooth_s)

    def sg(y, d):
        return savgol_filter(np.asarray(y, float), w, POLYORDER, deriv=d, delta=run.Ts, mode='interp')

    return {'acc': sg(run.x, 2), 'xdot': sg(run.x, 1), 'theta': sg(run.theta, 0),
            'thetadot': sg(run.theta, 1), 'u': sg(run.u, 0)}


def _n_eff(a, b, support):
    """Bartlett's effective number of samples for the correlation of two autocorrelated series,
    the sum over lags truncated at ``support`` (the correlation support of the smoothed signals:
    beyond it the sample autocorrelations are noise, and summing them only adds noise)."""
    n = len(a)
    M = int(max(1, min(support, n // 4)))
    ra = np.correlate(a, a, 'full')[n - 1:n + M]
    rb = np.correlate(b, b, 'full')[n - 1:n + M]
    if ra[0] <= 0 or rb[0] <= 0:
        return 1.0
    s = 1.0 + 2.0 * float(np.sum((ra[1:] / ra[0]) * (rb[1:] / rb[0])))
    return float(np.clip(n / max(s, 1.0), 1.0, n))


def lag_scan(run, max_lag_s=MAX_LAG_S, smooth_s=SMOOTH_S):
    """Regression of the cart acceleration on the command at each lag, given the state terms.

    Returns a dict of arrays over lags: ``lags`` (samples; L > 0: the motion follows the command),
    ``rho`` (partial correlation), ``gain`` (m/s^2 per % PWM), ``r`` (plain correlation of
    acceleration and command), ``sd`` (Bartlett standard deviation of rho), ``coef`` (L, 5) the
    regression ``[a, b (1/s), c (m/s^2/rad), d (m/s/rad), e (m/s^2)]``, ``n`` (samples of each
    lag: all pairs ``(acc[k], u[k - L])`` inside the run). The lag range is capped at a quarter of
    the run so that every lag uses at least three quarters of it.
    """
    s = smoothed(run, smooth_s)
    N = len(run.t)
    w = _window(run, smooth_s)
    Lmax = int(min(round(max_lag_s / run.Ts), N // 4))
    out = {key: [] for key in ('lags', 'rho', 'gain', 'r', 'sd', 'coef', 'n')}
    for L in range(-Lmax, Lmax + 1):
        k = np.arange(max(0, L), N + min(0, L))
        S = np.column_stack([s['xdot'][k], s['theta'][k], s['thetadot'][k], np.ones(len(k))])
        Q, _ = np.linalg.qr(S)
        acc, uu = s['acc'][k], s['u'][k - L]
        ra = acc - Q @ (Q.T @ acc)
        ru = uu - Q @ (Q.T @ uu)
        den = math.sqrt(float(ra @ ra) * float(ru @ ru))
        uu2 = float(ru @ ru)
        # Frisch-Waugh: the command's coefficient of the full regression, from the residuals
        g = float(ra @ ru) / uu2 if uu2 > 0 else 0.0
        coef, *_ = np.linalg.lstsq(S, acc - g * uu, rcond=None)
        out['lags'].append(L)
        out['rho'].append(float(ra @ ru) / den if den > 0 else 0.0)
        out['gain'].append(g)
        out['r'].append(float(np.corrcoef(acc, uu)[0, 1]) if np.std(uu) > 0 and np.std(acc) > 0 else 0.0)
        out['sd'].append(1.0 / math.sqrt(_n_eff(ra, ru, 2 * w)))
        out['coef'].append(np.concatenate([[g], coef]))
        out['n'].append(len(k))
    return {key: np.array(v) for key, v in out.items()}


def _pole_regression(thdd, acc, rest, w):
    """``thdd`` regressed on ``acc`` given the columns ``rest`` (the first of which is the gravity
    regressor): {rho, sd, coef, gravity, rss}."""
    Q, _ = np.linalg.qr(rest)
    a = thdd - Q @ (Q.T @ thdd)
    b = acc - Q @ (Q.T @ acc)
    den = math.sqrt(float(a @ a) * float(b @ b))
    coef = float(a @ b) / float(b @ b) if float(b @ b) > 0 else 0.0
    # the rest of the same regression (Frisch-Waugh): the gravity term is its first column's coefficient
    others, *_ = np.linalg.lstsq(rest, thdd - coef * acc, rcond=None)
    res = a - coef * b
    # the gravity term's standard error: least squares' with the residual's variance, inflated by
    # the smoothing window (neighbouring samples of smoothed signals are not independent)
    X = np.column_stack([acc, rest])
    n, p = X.shape
    cov = np.linalg.pinv(X.T @ X) * float(res @ res) / max(n - p, 1) * w
    return {'rho': float(a @ b) / den if den > 0 else 0.0, 'sd': 1.0 / math.sqrt(_n_eff(a, b, 2 * w)),
            'coef': coef, 'gravity': float(others[0]), 'gravity_sd': math.sqrt(max(float(cov[1, 1]), 0.0)),
            'rss': float(res @ res)}


def pole_coupling(run, smooth_s=SMOOTH_S):
    """The pole's answer to the cart's acceleration in one run: ``thetaddot`` regressed on
    ``cos(theta) xddot`` given ``sin(theta), thetadot, 1`` (Savitzky-Golay derivatives, as
    :func:`smoothed`), the pole's own equation at any angle (a free swing of the hanging pole too).
    Returns {``rho`` (partial correlation), ``sd`` (Bartlett), ``coef`` (rad/s^2 per m/s^2, i.e.
    1/m), ``gravity`` (the coefficient of ``sin(theta)``, 1/s^2) and ``gravity_sd`` (its standard
    error), ``form``}; about the upright the
    model's ``coef`` is ``B[3] / B[1]`` of its linearisation, negative, its ``gravity``
    ``A[3, 2] - coef A[1, 2]``.

    ``form``: ``full`` (that equation) or ``small_angle`` (``thetaddot`` on ``xddot`` given
    ``theta, thetadot, 1``, the upright's: chosen only for a run whose median angle reads within
    90 deg of 0 and with its gravity term positive), whichever fits the run better, is the one
    returned. An angle read in
    a unit 30-57 times too small (degrees as radians) makes ``sin`` and ``cos`` of it meaningless,
    and the votes and sizes from it noise, while the small-angle form scales with the unit exactly;
    a swing of the hanging pole is fitted better by the full form; near the upright the two agree."""
    s = smoothed(run, smooth_s)
    w = _window(run, smooth_s)
    thdd = savgol_filter(np.asarray(run.theta, float), w, POLYORDER, deriv=2, delta=run.Ts, mode='interp')
    # the pole's equation at any angle: J thetaddot = m g l sin(theta) - m l cos(theta) xddot - ...,
    # so the coupling's regressor is cos(theta) xddot (a hanging pole answers the other way round)
    one = np.ones(len(run.t))
    full = _pole_regression(thdd, np.cos(s['theta']) * s['acc'],
                            np.column_stack([np.sin(s['theta']), s['thetadot'], one]), w)
    small = _pole_regression(thdd, s['acc'], np.column_stack([s['theta'], s['thetadot'], one]), w)
    # the small-angle form is the upright's: a run that reads near 0 (its median within 90 deg: the
    # intercept would absorb an origin at the hanging pole, pi, which the full form shows) with a
    # destabilising gravity term (> 0; about the hanging pole it fits as well with the coupling's
    # sign the other way round, which only the cosine carries)
    upright = abs(float(np.median(run.theta))) < np.pi / 2
    sizes = small if upright and small['rss'] < full['rss'] and small['gravity'] > 0 else full
    return {'rho': sizes['rho'], 'sd': sizes['sd'], 'coef': sizes['coef'], 'gravity': sizes['gravity'],
            'gravity_sd': sizes['gravity_sd'], 'form': 'small_angle' if sizes is small else 'full'}


def _vote(rho, sd, sign=1.0):
    """'with', 'against' or 'no_vote': a correlation of the model's ``sign`` (+1 or -1) beyond the
    significance bound, of the other sign, or within it."""
    bound = Z * sd
    return 'with' if sign * rho > bound else 'against' if sign * rho < -bound else 'no_vote'


def _at_lag(sc, Ts, lag_s):
    """Index of a :func:`lag_scan` nearest lag ``lag_s`` (s)."""
    return int(np.argmin(np.abs(sc['lags'] * Ts - lag_s)))


def conventions(runs, scans, prior_lag_s, terms=None, smooth_s=SMOOTH_S):
    """The data set's sign conventions against the model's (module docstring): {``verdict`` (one
    of ``ok``, ``command_sign``, ``angle_sign``, ``position_sign``, ``angle_origin``,
    ``position_origin``, ``units``, ``undetermined``), ``reason``, ``command`` and ``pole`` vote
    counts {``with``, ``against``, ``no_vote``} and the median partial correlations, ``pole_coef``
    (median, 1/m), ``pole_coef_model`` (or None) and ``units`` (:func:`units_check`)}.
    ``angle_origin``: the pole's gravity term has the model's size and the opposite sign, the
    angle counted from the hanging position (it overrides the angle's sign, which the origin flips
    with it). ``position_origin``: the cart reads well off the model's rail
    (:func:`position_origin`). ``units`` (and ``position_origin``) is the verdict when the signs
    agree; with a sign off too, the sign is the verdict and the rest is added to its reason."""
    Ts = float(runs[0].Ts)
    cmd = {'with': 0, 'against': 0, 'no_vote': 0}
    pole = {'with': 0, 'against': 0, 'no_vote': 0}
    rho_u, rho_p, coefs, seen, gravity = [], [], [], [], []
    for r, sc in zip(runs, scans):
        i = _at_lag(sc, Ts, prior_lag_s)
        cmd[_vote(sc['rho'][i], sc['sd'][i])] += 1
        rho_u.append(float(sc['rho'][i]))
        pc = pole_coupling(r, smooth_s)
        vote = _vote(pc['rho'], pc['sd'], sign=-1.0)       # the model's coupling is negative
        pole[vote] += 1
        rho_p.append(pc['rho'])
        coefs.append(pc['coef'])
        if abs(pc['gravity']) > Z * pc['gravity_sd']:
            gravity.append(pc['gravity'])
        if vote != 'no_vote':
            seen.append(abs(pc['coef']))
    cmd_off = cmd['against'] > cmd['with']
    pole_off = pole['against'] > pole['with']
    expected = terms.get('pole_coupling') if terms else None
    out = {'command': dict(cmd, rho_median=_median(rho_u)), 'pole': dict(pole, rho_median=_median(rho_p)),
           'pole_coef': _median(coefs), 'pole_coef_model': expected,
           'units': units_check(_median(seen) if seen else None, _median(gravity) if gravity else None, terms)}
    n = len(runs)
    said_u = (f'in {cmd["against"]} of {n} runs the cart accelerates against the command at lag '
              f'{prior_lag_s * 1e3:+.0f} ms (median partial correlation {_median(rho_u):+.2f})')
    said_p = (f'in {pole["against"]} of {n} runs the pole tips toward the side the cart accelerates to '
              f'(thetaddot per xddot {_median(coefs):+.2f} 1/m'
              + (f', the model {expected:+.2f}' if expected is not None else ', the model\'s is negative') + ')')
    if cmd['with'] + cmd['against'] == 0 and pole['with'] + pole['against'] == 0:
        out.update(verdict='undetermined', reason='no run shows the drive or the pole coupling significantly')
    elif cmd_off and pole_off:
        out.update(verdict='position_sign', reason=(
            f'{said_u}, and {said_p}: the cart position is measured the other way (x mirrored: from the '
            f'rail\'s other end or +x reversed); the model\'s x is from the left end, +x toward where a '
            f'positive PWM pushes, theta positive with the top toward +x'))
    elif cmd_off:
        out.update(verdict='command_sign', reason=(
            f'{said_u}: the command\'s sign is opposite the model\'s (a positive PWM pushes +x): the motor '
            f'wired reversed or the command logged negated; flip pwm_pct in the recording'))
    elif pole_off:
        out.update(verdict='angle_sign', reason=(
            f'{said_p}: the pole angle\'s sign is opposite the model\'s (theta positive with the top '
            f'toward +x); flip theta in the recording'))
    else:
        out.update(verdict='ok', reason='the command pushes the cart and the cart tips the pole with the model\'s signs')
    rg = out['units']['gravity_ratio']
    if rg is not None and rg < -1 / GRAVITY_FACTOR and not out['units']['notes']:
        # theta + pi flips both sin and cos of the pole's equation (the coupling then votes against),
        # pi - theta flips sin and thetaddot (the coupling keeps its sign)
        fix = ('counting the same way: use theta - 180 deg' if pole_off else
               'counting the other way: use 180 deg - theta')
        said_g = (f'the pole\'s gravity term has the opposite sign of the model\'s (thetaddot per sin(theta) '
                  f'{out["units"]["gravity_ratio"] * terms["pole_gravity"]:.3g} 1/s^2, the model '
                  f'{terms["pole_gravity"]:.3g}): the pole falls toward the angle the recording calls 0')
        out.update(verdict='angle_origin', reason=(
            f'{said_g}: the angle is measured from the hanging position (0 = down; the model\'s 0 is '
            f'upright), {fix}' + (f'; and {said_u}: flip pwm_pct too' if cmd_off else '')))
    slips = out['units']['notes']
    if slips and out['verdict'] in ('ok', 'undetermined'):
        out.update(verdict='units', reason='; '.join(slips))
    elif slips:
        out['reason'] += '; and ' + '; '.join(slips)
    off_rail = None if slips else position_origin(runs, terms)
    if off_rail and out['verdict'] in ('ok', 'undetermined'):
        out.update(verdict='position_origin', reason=off_rail)
    elif off_rail:
        out['reason'] += '; and ' + off_rail
    return out


def position_origin(runs, terms):
    """Does the cart stay on the model's rail (``x`` from 0 at its left end to ``rail_length``)?
    A recording whose cart reads outside it (by more than :data:`RAIL_MARGIN` of the rail)
    counts x from another origin, most often the rail's centre; the model's end stops would then
    act in mid-rail. Returns what is off, or None (also without a rail: ``rail_length`` 0)."""
    L = (terms or {}).get('rail_length') or 0.0
    x = [np.asarray(r.x, float) for r in runs if r.x is not None and len(r.x)]
    if L <= 0 or not x:
        return None
    lo, hi = min(float(v.min()) for v in x), max(float(v.max()) for v in x)
    if lo >= -RAIL_MARGIN[0] * L and hi <= (1 + RAIL_MARGIN[1]) * L:
        return None
    centred = lo < 0 < hi and abs(lo + hi) / 2 < L / 4
    return (f'the cart reads x from {lo:.3g} to {hi:.3g} m, off the model\'s rail (0 at its left end to '
            f'{L:.3g} m), where its end stops would act in mid-motion: '
            + (f'x is measured from the rail\'s centre; add {L / 2:.3g} m' if centred else
               'x is measured from another origin than the rail\'s left end'))


def _slip(ratio, kind, power=1):
    """The unit slips of :data:`UNIT_SLIPS` within a factor 2 of ``ratio`` (data / model), the
    factor taken on the unit itself (``power``: the ratio is the unit's factor to that power; the
    slips are factors of 30 and more apart, the estimates scatter by tens of %)."""
    off = sorted((abs(math.log(ratio / factor)), what) for factor, what in UNIT_SLIPS[kind])
    near = [what for d, what in off if d < power * math.log(2.0)]       # the nearest first
    return ' or '.join(near)


def units_check(coupling, gravity, terms):
    """Are the recording's units the ones its columns say? Two terms of the pole's own equation
    (:func:`pole_coupling`) against the model's: the coupling's magnitude ``coupling`` (median
    over the runs that show it significantly, 1/m, or None) is the angle's unit over the
    position's, the gravity term ``gravity`` (median over the runs that show it significantly,
    1/s^2, or None) the time's unit squared; geometry and
    friction move them by less than :data:`COUPLING_FACTOR` and :data:`GRAVITY_FACTOR`.
    Returns {``coupling_ratio``, ``gravity_ratio`` (data / model, or None), ``notes`` (what is
    off and the slips that would make it, empty when nothing is)}."""
    out = {'coupling_ratio': None, 'gravity_ratio': None, 'notes': []}
    if not terms or not terms.get('pole_coupling') or not terms.get('pole_gravity'):
        return out
    if coupling is not None and coupling > 0:
        rc = coupling / abs(terms['pole_coupling'])
        out['coupling_ratio'] = rc
        if not 1 / COUPLING_FACTOR <= rc <= COUPLING_FACTOR:
            slip = _slip(rc, 'coupling')
            out['notes'].append(
                f'the pole answers the cart\'s acceleration {rc:.3g} times as strongly as the model\'s pole '
                f'(|thetaddot per xddot| {coupling:.3g} 1/m, the model {abs(terms["pole_coupling"]):.3g}; '
                f'its geometry alone moves it by less than {COUPLING_FACTOR:g} times): '
                + (slip if slip else 'the angle or the cart position is not in the unit its column says'))
    if gravity is not None and math.isfinite(gravity):
        rg = gravity / terms['pole_gravity']
        out['gravity_ratio'] = rg
        # an angle in another unit makes sin(theta) meaningless: then the coupling has said it; a
        # negative term is the angle's origin (conventions' angle_origin), not a unit
        if not out['notes'] and 0 < rg and not 1 / GRAVITY_FACTOR <= rg <= GRAVITY_FACTOR:
            slip = _slip(rg, 'gravity', power=2)
            out['notes'].append(
                f'the pole\'s gravity term reads {rg:.3g} times the model\'s on this time axis '
                f'(thetaddot per sin(theta) {gravity:.3g} 1/s^2, the model {terms["pole_gravity"]:.3g}; '
                f'geometry and friction move it by less than {GRAVITY_FACTOR:g} times): '
                + (slip if slip else 'the time is not in the unit its column says'))
    return out


def _median(values):
    return float(np.median(values)) if len(values) else float('nan')


def _mad(values):
    return float(1.4826 * np.median(np.abs(np.asarray(values) - np.median(values)))) if len(values) else float('nan')


def _model_terms(model):
    """The model's linear acceleration terms and its input delay (s), or (None, 0)."""
    if model is None:
        return None, 0.0
    from pend_plant.linearize import linearize
    from pend_plant.model import load_model
    model = load_model(model)
    A, B = linearize(model, input='pwm')
    delay = model.effect('input_delay')
    terms = {'gain': float(B[1, 0]), 'xdot': float(A[1, 1]), 'theta': float(A[1, 2]),
             'thetadot': float(A[1, 3]), 'newton_per_pct': float(model.actuator.gain),
             'acc_per_newton': float(B[1, 0] / model.actuator.gain) if model.actuator.gain > 0 else None,
             'pole_coupling': float(B[3, 0] / B[1, 0]) if B[1, 0] else None}
    terms['rail_length'] = float(model.plant.rail_length)
    if terms['pole_coupling'] is not None:      # the pole's own equation's sin(theta) term
        terms['pole_gravity'] = float(A[3, 2] - terms['pole_coupling'] * A[1, 2])
    return terms, float(delay['delay']) if delay else 0.0


def check_conventions(runs, model=None, *, max_lag_s=MAX_LAG_S, smooth_s=SMOOTH_S):
    """The data set's conventions alone (:func:`conventions`, with ``model``'s terms), for any
    number of runs: one run too, which :func:`check_runs` cannot judge against the others."""
    terms, prior_lag_s = _model_terms(model)
    scans = [lag_scan(r, max_lag_s, smooth_s) for r in runs]
    return conventions(runs, scans, prior_lag_s, terms, smooth_s)


def check_runs(runs, model=None, *, max_lag_s=MAX_LAG_S, smooth_s=SMOOTH_S):
    """Which of ``runs`` (list of :class:`pend_id.data.Run`) the command does not explain.

    ``model`` (optional, a Model or shipped name): its linearisation gives the expected
    acceleration terms, its input delay the expected lag, and per run the actuator gain in N/%.
    Returns a JSON-able dict: ``consensus`` {lag_s, gain, gain_mad, n_runs, rho (their median
    partial correlation), lag_prior_s}, ``model`` (or None),
    ``criteria`` (the constants), ``runs`` [{name, verdict, reasons, evidence}] in input order.
    """
    runs = list(runs)
    if len(runs) < 2:
        raise ValueError(f'need at least 2 runs to compare, got {len(runs)}')
    terms, prior_lag_s = _model_terms(model)
    scans = [lag_scan(r, max_lag_s, smooth_s) for r in runs]
    Ts = float(runs[0].Ts)
    # consensus of the runs whose best positive drive is significant
    lags, gains, rhos = [], [], []
    for sc in scans:
        i = int(np.argmax(sc['rho']))
        if sc['rho'][i] > Z * sc['sd'][i]:
            lags.append(sc['lags'][i] * Ts)
            gains.append(sc['gain'][i])
            rhos.append(sc['rho'][i])
    lag_c = _median(lags + [prior_lag_s])
    gain_c = _median(gains)
    rho_c = _median(rhos) if rhos else RHO_TYPICAL
    out_runs = [_judge(r, sc, lag_c, gain_c, rho_c, terms) for r, sc in zip(runs, scans)]
    conv = conventions(runs, scans, prior_lag_s, terms, smooth_s)
    if conv['verdict'] in ('command_sign', 'position_sign'):
        # against the model, not against each other: every run driven against the command is flipped
        for r, sc, o in zip(runs, scans, out_runs):
            i = _at_lag(sc, Ts, prior_lag_s)
            if _vote(sc['rho'][i], sc['sd'][i]) == 'against':
                o['verdict'] = 'sign_flipped'
                o['reasons'] = [f'the cart accelerates against the recorded command (partial correlation '
                                f'{sc["rho"][i]:+.2f} at lag {sc["lags"][i] * Ts * 1e3:+.0f} ms); a positive PWM '
                                f'pushes +x; the whole data set: {conv["reason"]}'] + o['reasons'][1:]
    for r, o in zip(runs, out_runs):
        jumps = getattr(r, 'sensor_jumps', ())
        if jumps and o['verdict'] != 'consistent':
            # a reading that jumps in one sample has an acceleration no command explains
            o['reasons'].insert(1, f'the run holds a jump of its sensor reading ({", ".join(jumps)}): split it '
                                   'there with --split-jumps')
    return {'consensus': {'lag_s': lag_c, 'gain': gain_c, 'gain_mad': _mad(gains), 'n_runs': len(gains),
                          'rho': rho_c,
                          'lag_prior_s': prior_lag_s},
            'model': terms,
            'conventions': conv,
            'criteria': {'smooth_s': smooth_s, 'max_lag_s': max_lag_s, 'z': Z, 'lag_tol_s': LAG_TOL_S,
                         'gain_factor': GAIN_FACTOR, 'better_factor': BETTER_FACTOR,
                         'rho_typical': RHO_TYPICAL},
            'runs': out_runs}


def _judge(run, sc, lag_c, gain_c, rho_typ, terms):
    Ts = float(run.Ts)
    lags_s = sc['lags'] * Ts
    rho, gain, sd = sc['rho'], sc['gain'], sc['sd']
    sig = np.abs(rho) > Z * sd
    ratio = gain / gain_c if gain_c and math.isfinite(gain_c) else np.full(len(gain), np.nan)
    ic = int(np.argmin(np.abs(lags_s - lag_c)))           # the consensus lag on this run's grid
    far = np.abs(lags_s - lag_c) > LAG_TOL_S + 1e-9
    # the strongest significant explanation (either sign, any lag), and the strongest elsewhere:
    # at a lag far from the consensus, or with the sign the physics forbids
    ib = int(np.argmax(np.where(sig, np.abs(rho), -1.0))) if sig.any() else int(np.argmax(np.abs(rho)))
    other = sig & (far | (rho < 0))
    ia = int(np.argmax(np.where(other, np.abs(rho), -1.0))) if other.any() else None
    alt_better = ia is not None and (1.0 - rho[ia] ** 2) * BETTER_FACTOR < (1.0 - max(rho[ic], 0.0) ** 2)
    ir = int(np.argmax(np.abs(sc['r'])))
    ev = {'n_samples': int(len(run.t)), 'n_used': int(sc['n'][ic]),
          'r_lag0': float(sc['r'][sc['lags'] == 0][0]), 'r_peak': float(sc['r'][ir]),
          'r_peak_lag_s': float(lags_s[ir]),
          'rho_consensus_lag': float(rho[ic]), 'gain_consensus_lag': float(gain[ic]), 'sd': float(sd[ic]),
          'gain_ratio': float(ratio[ic]),
          'best_lag_s': float(lags_s[ib]), 'rho_best': float(rho[ib]), 'gain_best': float(gain[ib]),
          'gain_ratio_best': float(ratio[ib]),
          'coef_consensus_lag': {n: float(v) for n, v in zip(('gain', 'xdot', 'theta', 'thetadot', 'const'),
                                                              sc['coef'][ic])}}
    if terms and terms.get('acc_per_newton'):
        ev['actuator_gain_N_per_pct'] = float(gain[ic] / terms['acc_per_newton'])
    reasons = [f'at the consensus lag {lag_c * 1e3:+.0f} ms: partial correlation {rho[ic]:+.2f} '
               f'(significance bound {Z * sd[ic]:.2f}), gain {gain[ic]:+.3g} m/s^2/% = '
               f'{ratio[ic]:.2f} x consensus',
               f'strongest: {rho[ib]:+.2f} at lag {lags_s[ib] * 1e3:+.0f} ms (gain {gain[ib]:+.3g} m/s^2/%)']
    if sig[ic] and rho[ic] > 0 and 1 / GAIN_FACTOR <= ratio[ic] <= GAIN_FACTOR and not alt_better:
        return {'name': run.name, 'verdict': 'consistent', 'reasons': reasons, 'evidence': ev}
    j = ia if alt_better else ib
    if np.ptp(run.u) == 0:
        verdict, why = 'undetermined', f'the command is constant ({run.u[0]:g} %): nothing to check it by'
    elif not sig.any() and Z * sd[ic] >= rho_typ:
        # no power: even a drive as clear as the consensus runs' would not be significant here
        verdict, why = 'undetermined', (f'too little data to tell: the significance bound {Z * sd[ic]:.2f} '
                                        f'exceeds the consensus runs\' correlation {rho_typ:.2f} '
                                        f'(n_eff {1 / sd[ic] ** 2:.1f} of {len(run.t)} samples)')
    elif not sig.any():
        verdict, why = 'not_driven', 'the command explains no significant part of the cart acceleration at any lag'
    elif abs(ratio[j]) < 1 / GAIN_FACTOR:
        verdict, why = 'not_driven', (f'the cart follows the command only weakly: gain {ratio[j]:+.2f} x '
                                      f'consensus at lag {lags_s[j] * 1e3:+.0f} ms')
    elif rho[j] < 0:
        verdict, why = 'sign_flipped', (f'the cart accelerates against the recorded command (partial '
                                        f'correlation {rho[j]:+.2f} at lag {lags_s[j] * 1e3:+.0f} ms); '
                                        f'a positive PWM pushes +x')
    elif far[j]:
        verdict, why = 'shifted', (f'the motion follows the command by {lags_s[j] * 1e3:+.0f} ms, the other '
                                   f'runs by {lag_c * 1e3:+.0f} ms: command and motion disagree in time')
    elif ratio[j] > GAIN_FACTOR:
        verdict, why = 'gain_off', f'sign and timing agree but the gain is {ratio[j]:.1f} x the consensus'
    else:
        verdict, why = 'not_driven', (f'the drive at the consensus lag is not significant (partial '
                                      f'correlation {rho[ic]:+.2f}, bound {Z * sd[ic]:.2f})')
    return {'name': run.name, 'verdict': verdict, 'reasons': [why] + reasons, 'evidence': ev}


def inconsistent(report, undetermined=True):
    """Names of the runs of a :func:`check_runs` report whose verdict is not ``consistent``;
    ``undetermined=False`` keeps the runs too short to be checked out of the list."""
    skip = {'consistent'} if undetermined else {'consistent', 'undetermined'}
    return [r['name'] for r in report['runs'] if r['verdict'] not in skip]


def consistent_runs(runs, report, undetermined=False):
    """The runs of ``runs`` a :func:`check_runs` report calls consistent (for
    ``--exclude-inconsistent``; the names left out are :func:`inconsistent`'s);
    ``undetermined=True`` keeps the runs too short to be checked as well."""
    bad = set(inconsistent(report, undetermined=not undetermined))
    return [r for r in runs if r.name not in bad]


def table(report):
    """Plain-text table of a :func:`check_runs` report, one run per line."""
    c = report['consensus']
    lines = [f'consensus: lag {c["lag_s"] * 1e3:+.0f} ms, gain {c["gain"]:.3g} m/s^2 per % '
             f'(MAD {c["gain_mad"]:.2g}, {c["n_runs"]} runs)',
             f'{"run":18s} {"N":>4s} {"r(0)":>6s} {"rho_c":>6s} {"bound":>6s} {"gain/c":>7s} '
             f'{"best":>6s} {"lag ms":>7s}  verdict']
    for r in report['runs']:
        e = r['evidence']
        lines.append(f'{r["name"][:18]:18s} {e["n_samples"]:4d} {e["r_lag0"]:+6.2f} '
                     f'{e["rho_consensus_lag"]:+6.2f} {3 * e["sd"]:6.2f} {e["gain_ratio"]:7.2f} '
                     f'{e["rho_best"]:+6.2f} {e["best_lag_s"] * 1e3:+7.0f}  {r["verdict"]}')
    bad = inconsistent(report)
    lines.append(f'{len(report["runs"]) - len(bad)} consistent, {len(bad)} not: {", ".join(bad) or "-"}')
    conv = report.get('conventions')
    if conv:
        lines.append(f'conventions: {conv["verdict"]} - {conv["reason"]}')
    return '\n'.join(lines)


def main(argv=None):
    """``python -m pend_id.diagnosis.consistency DATA [--model M] [--angle-limit PCT] [--split-jumps]``."""
    from ..data import THESIS_ANGLE_LIMIT_PCT, load_runs, loading_notes, select
    p = argparse.ArgumentParser(prog='python -m pend_id.diagnosis.consistency',
                                description='Runs whose cart motion the recorded command does not explain.')
    p.add_argument('data', help='CSV file/folder or rosbag2 bag(s)')
    p.add_argument('--model', default=None, help='physical model for the expected terms (e.g. utfpr2022)')
    p.add_argument('--angle-limit', type=float, default=THESIS_ANGLE_LIMIT_PCT, metavar='PCT',
                   help='cut runs before |theta| > PCT %% of 180 deg (default 18.64, 0 = no cut)')
    p.add_argument('--split-jumps', action='store_true',
                   help='split a run at a jump of its sensor reading in one sample (named in the loading note either way)')
    p.add_argument('--json', metavar='FILE', help='write the report as JSON')
    args = p.parse_args(argv)
    runs = load_runs(args.data, split_jumps=args.split_jumps)
    for note in loading_notes(runs):
        print(f'loading {note}', file=sys.stderr)
    if args.angle_limit > 0:
        runs = select(runs, args.angle_limit)
    report = check_runs(runs, args.model)
    print(table(report))
    if args.json:
        import json
        with open(args.json, 'w') as f:
            json.dump(report, f, indent=1)
    return report


if __name__ == '__main__':
    main()
