"""Excitation signals for identification experiments: the PRMLS and its conditioned variant (SPEC §3).

PRMLS (pseudo-random multi-level sequence): a piecewise-constant PWM command that jumps between
``levels`` values evenly spaced over ``[-amplitude, +amplitude]`` %. Time is cut into slots of
``min_hold`` s; at the start of every slot a level is drawn uniformly at random (seeded), so each
level is held for a whole number of slots, at least ``min_hold`` s (longer when the same level is drawn
again). The thesis' unconditioned runs used 8 levels 13 % apart held 0.11 s (``data/tcc_identification``).

Conditioned PRMLS: the sign of the command follows the sign of the pole angle θ (positive θ = pole top
toward +x, pushed back by a positive command), its magnitude is the PRMLS magnitude (0-100 %). The pole
then oscillates near the upright for seconds instead of falling within one (:func:`condition_on_angle`).

Units: time in s, command in % of PWM duty, angle in rad. Plain numpy functions, no ROS.
"""
from __future__ import annotations

import math

import numpy as np

from pend_plant.units import PWM_LIMIT_PCT


def _check_positive(name, value, unit):
    if not (isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value) and value > 0):
        raise ValueError(f'{name} must be a finite number > 0 {unit}, got {value!r}')


def prmls_levels(levels, amplitude):
    """The ``levels`` command values of a PRMLS, evenly spaced over ``[-amplitude, amplitude]`` %."""
    if isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 2:
        raise ValueError(f'levels must be an integer >= 2, got {levels!r}')
    if not (math.isfinite(amplitude) and 0 < amplitude <= PWM_LIMIT_PCT):
        raise ValueError(f'amplitude must be in (0, {PWM_LIMIT_PCT:g}] % PWM, got {amplitude!r}')
    return np.linspace(-amplitude, amplitude, int(levels))


def prmls(duration, Ts, levels, min_hold, amplitude, seed=0):
    """A PRMLS command sequence, % PWM, one value per sample period.

    Parameters
    ----------
    duration : length of the sequence, s; ``N = round(duration / Ts)`` samples.
    Ts : sample time, s (the plant's 0.01 s).
    levels : number of distinct levels (int >= 2), evenly spaced over ``[-amplitude, amplitude]``.
    min_hold : minimum hold time of a level, s; rounded to a whole number of samples (at least 1).
    amplitude : largest magnitude, % PWM (0 < amplitude <= 100).
    seed : random seed; the same arguments and seed give the same sequence.

    Returns ``u`` (N,) in %: ``u[k]`` is held over ``[k Ts, (k + 1) Ts)``.
    """
    _check_positive('duration', duration, 's')
    _check_positive('Ts', Ts, 's')
    _check_positive('min_hold', min_hold, 's')
    values = prmls_levels(levels, amplitude)
    n = int(round(duration / Ts))
    if n < 1:
        raise ValueError(f'duration {duration} s is shorter than one sample of {Ts} s')
    hold = max(1, int(round(min_hold / Ts)))
    slots = -(-n // hold)
    rng = np.random.default_rng(seed)
    draws = values[rng.integers(0, len(values), size=slots)]
    return np.repeat(draws, hold)[:n]


def hold_lengths(u):
    """Lengths in samples of the runs of equal consecutive values of ``u`` (the holds of a PRMLS)."""
    u = np.asarray(u, dtype=float).ravel()
    if u.size == 0:
        return np.array([], dtype=int)
    edges = np.flatnonzero(np.diff(u) != 0) + 1
    bounds = np.concatenate([[0], edges, [u.size]])
    return np.diff(bounds)


def condition_on_angle(value, theta, deadband=0.0):
    """Conditioned PRMLS: ``|value|`` with the sign of the pole angle ``theta``.

    ``value`` in % PWM, ``theta`` in rad (0 upright, positive = pole top toward +x); scalars or arrays
    (broadcast). Where ``|theta| <= deadband`` (rad) the angle carries no sign information (the pole
    resting exactly upright at the start of a run) and ``value`` keeps its own sign, so the experiment
    still starts moving. Returns a float for scalar inputs, else an array, in %.
    """
    if not (math.isfinite(deadband) and deadband >= 0):
        raise ValueError(f'deadband must be a finite angle >= 0 rad, got {deadband!r}')
    v = np.asarray(value, dtype=float)
    th = np.asarray(theta, dtype=float)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(th))):
        raise ValueError('condition_on_angle: value and theta must be finite')
    out = np.where(np.abs(th) > deadband, np.abs(v) * np.sign(th), v)
    return float(out) if out.ndim == 0 else out


class Experiment:
    """One excitation run, sample by sample: the command to send and when to stop. No ROS.

    ``sequence`` (% PWM, one value per ``Ts`` s, e.g. from :func:`prmls`) is indexed by the time since
    the run started, ``k = round(t / Ts)`` (robust to jitter below Ts/2 in the state stamps). With
    ``conditioned`` the sign follows the measured angle (:func:`condition_on_angle`). ``base`` is what a
    running controller commands (0 in open loop); the total is clipped to ``+-pwm_limit`` %.
    ``limits``: a :class:`pend_plant.limits.OperatingLimits` (or None: no check).
    """

    def __init__(self, sequence, Ts, *, conditioned=True, deadband=0.0, limits=None,
                 pwm_limit=PWM_LIMIT_PCT):
        self.sequence = np.asarray(sequence, dtype=float).ravel()
        if self.sequence.size == 0 or not np.all(np.isfinite(self.sequence)):
            raise ValueError('sequence must be a non-empty array of finite % PWM values')
        _check_positive('Ts', Ts, 's')
        if not (math.isfinite(pwm_limit) and 0 < pwm_limit <= PWM_LIMIT_PCT):
            raise ValueError(f'pwm_limit must be in (0, {PWM_LIMIT_PCT:g}] %, got {pwm_limit!r}')
        self.Ts = float(Ts)
        self.conditioned = bool(conditioned)
        self.deadband = float(deadband)
        self.limits = limits
        self.pwm_limit = float(pwm_limit)

    @property
    def duration(self):
        """Length of the excitation, s."""
        return self.sequence.size * self.Ts

    def index(self, t):
        """Sample of the sequence in force at ``t`` s after the start (clamped to the sequence)."""
        return int(min(max(round(t / self.Ts), 0), self.sequence.size - 1))

    def excitation(self, t, theta):
        """The excitation alone at ``t`` s for the angle ``theta`` rad, % PWM."""
        v = float(self.sequence[self.index(t)])
        return condition_on_angle(v, theta, self.deadband) if self.conditioned else v

    def command(self, t, theta, base=0.0):
        """``(total, excitation)`` in % PWM: ``clip(base + excitation, +-pwm_limit)`` and the excitation."""
        e = self.excitation(t, theta)
        return float(np.clip(base + e, -self.pwm_limit, self.pwm_limit)), e

    def finished(self, t):
        """True once ``t`` s is past the last sample of the sequence."""
        return round(t / self.Ts) >= self.sequence.size

    def stop_reason(self, t, x, theta):
        """Why the run must stop at ``t`` s in state (x m, theta rad), or None to go on."""
        if self.limits is not None:
            reason = self.limits.violation(x, theta)
            if reason:
                return reason
        if self.finished(t):
            return f'duration of {self.duration:g} s reached'
        return None
