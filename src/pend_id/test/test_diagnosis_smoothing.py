"""The window origins' drive timing (diagnosis/smoothing.py, input_shape) on data this file makes
itself: a cart on a rail as a double integrator, x'' = a f(t), f the command held over each period,
delayed or passed through a first-order lag, integrated exactly on a 0.1 ms grid, read through a
0.01 %-of-rail encoder. Shares no code with the estimator.

Criteria (written before the first run): a delay or a lag is recovered within 1 ms or 15 %, of the
right kind (delay, not lag, and the reverse); a command acting at once reads as no timing at all; and
the rates smoothed with the timing read are at least three times closer to the truth than those
smoothed as if the command acted at once."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from pend_id.diagnosis.smoothing import input_shape, smoothed_states

TS = 0.01
FINE = 100          # integration points per period
STEP = 0.866e-4     # encoder step, m


def _cart(delay=0.0, tau=0.0, seed=0, n=2000):
    rng = np.random.default_rng(seed)
    # a random staircase command (PRBS-like) plus slow feedback toward the middle keeps it bounded
    u = np.zeros(n)
    x, v, f = 0.4, 0.0, 0.0
    h = TS / FINE
    xs, vs = np.zeros(n), np.zeros(n)
    hist = []
    level = 0.0
    for k in range(n):
        xs[k], vs[k] = x, v
        if k % 7 == 0:
            level = rng.choice([-1.0, 1.0]) * rng.uniform(5, 15)
        u[k] = level - 20.0 * (x - 0.4) - 4.0 * v
        hist.append(u[k])
        for i in range(FINE):
            t = k * TS + (i + 0.5) * h - delay
            j = int(math.floor(t / TS))
            c = hist[j] if j >= 0 else 0.0
            if tau > 0:
                f += (c - f) * (1.0 - math.exp(-h / tau))
            else:
                f = c
            acc = 0.25 * f      # m/s^2 per % PWM: the UTFPR cart at a mid-range gain (0.17 N/%)
            x += v * h + 0.5 * acc * h * h
            v += acc * h
    phase = rng.random()
    xm = (np.floor(xs / STEP + phase) - phase + 0.5) * STEP
    return SimpleNamespace(name=f'cart{seed}', t=np.arange(n) * TS, Ts=TS, u=u, x=xm,
                           theta=np.zeros(n)), vs


@pytest.mark.parametrize('delay, tau', [(4.3e-3, 0.0), (12.7e-3, 0.0), (0.0, 6.0e-3), (0.0, 20.0e-3)])
def test_the_drive_timing_is_read_off_the_data(delay, tau):
    run, v = _cart(delay, tau, seed=int(1e4 * (delay + tau)))
    sh = input_shape(run)
    for want, got in ((delay, sh['delay']), (tau, sh['tau'])):
        if want == 0:
            assert got == 0.0, sh
        else:
            assert abs(got - want) <= max(1e-3, 0.15 * want), sh
    plain = smoothed_states(run, shape=None)[:, 1]
    timed = smoothed_states(run)[:, 1]
    inner = slice(50, -50)
    err = lambda s: float(np.sqrt(np.mean((s[inner] - v[inner]) ** 2)))  # noqa: E731
    assert err(timed) * 3 <= err(plain), (err(timed), err(plain))


def test_a_command_acting_at_once_reads_as_no_timing():
    run, _ = _cart(seed=5)
    assert input_shape(run) == {'delay': 0.0, 'tau': 0.0, 'ratio': 1.0}


def test_a_command_chattering_between_the_limits_is_smoothed():
    # a bang-bang loop on a coarse encoder (a campaign draw beyond the ranges, 745 counts/m:
    # +-100 % every sample) made the drive column one with the polynomial's, and the local fit
    # raised "Singular matrix" out of diagnose
    run, _ = _cart(seed=7)
    run.u[600:700] = 100.0 * (-1.0) ** np.arange(100)
    states = smoothed_states(run)
    assert np.all(np.isfinite(states))
    assert input_shape(run)['ratio'] > 0


def test_a_run_without_a_cart_has_no_drive_timing():
    run = SimpleNamespace(name='arm', t=np.arange(100) * 0.1, Ts=0.1, u=np.full(100, 6.0), x=None,
                          theta=np.zeros(100))
    assert input_shape(run) == {'delay': 0.0, 'tau': 0.0, 'ratio': 1.0}
