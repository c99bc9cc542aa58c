"""Simulated identification experiments: "measured" runs with known (hidden) effects.

An experiment as one would run it on the real plant: the pendulum balanced by a state-feedback
controller (LQR designed on the NOMINAL model, as a user would), a PRMLS excitation added to its
command, the cart set-point stepping between two positions, encoder noise and quantisation on.

What differs from the estimator, so that a successful diagnosis is not the model agreeing with
itself: the data is integrated with a 0.25 ms RK4 step (the estimator uses 5 ms, 20 times coarser,
and restarts from estimated states every window), with Gaussian position noise and encoder
quantisation applied to the measurements, and velocities for the controller by backward
differences of the quantised positions (the controller never sees the true state).
"""
import numpy as np
from scipy.linalg import solve_continuous_are

from pend_plant.effects import make_effect
from pend_plant.linearize import linearize
from pend_plant.model import load_model
from pend_plant.simulate import closed_loop, upright

from ..data import Run
from ..excitation import prmls

GEN_DT = 2.5e-4
"""Integration step of the generated data, s."""
NOISE = (2e-4, 1e-3)
"""Position noise before quantisation: cart m, pole rad."""


class StateFeedback:
    """u = -K (s - s_ref) in % PWM, K the LQR gain on the nominal model (pwm input), clamped."""

    def __init__(self, model, q=(200.0, 1.0, 100.0, 1.0), r=0.05, limit=70.0):
        A, B = linearize(load_model(model), input='pwm')
        Q = np.diag(q)
        P = solve_continuous_are(A, B, Q, np.array([[r]]))
        self.K = (B.T @ P / r).ravel()
        self.limit = limit

    def reset(self):
        pass

    def step(self, y, setpoint):
        e = np.asarray(y, float) - np.array([setpoint, 0.0, 0.0, 0.0])
        return float(np.clip(-self.K @ e, -self.limit, self.limit))


def experiment(true_model, duration=25.0, *, nominal=None, seed=0, excitation_pct=12.0,
               setpoints=(0.33, 0.53), step_period=5.0, dt=GEN_DT, noise=NOISE, name=None):
    """One closed-loop run of ``true_model`` (a Model, with its hidden effects), as a ``Run``.

    The controller is designed on ``nominal`` (default: ``true_model`` without its effects).
    Quantisation is added to the true model unless it already has it. Returns the Run with the
    recorded set-point.
    """
    true_model = load_model(true_model)
    nominal = true_model.without(*[e.id for e in true_model.effects]) if nominal is None else load_model(nominal)
    if not true_model.has('encoder_quantization'):
        true_model = true_model.with_effects(make_effect('encoder_quantization'))
    Ts = true_model.plant.sample_time
    ex = prmls(duration, Ts, 7, 0.08, excitation_pct, seed=seed)

    def setpoint(t):
        return setpoints[int(t // step_period) % len(setpoints)]

    ctrl = StateFeedback(nominal)
    x0 = upright(true_model, setpoints[0])
    resp = closed_loop(true_model, ctrl, duration, x0, setpoint=setpoint, dt=dt, noise=noise,
                       seed=seed, excitation=lambda t: ex[min(int(round(t / Ts)), len(ex) - 1)])
    n = len(resp.u)
    return Run(name or f'sim_{seed}', resp.t[:n], resp.u, resp.x[:n], resp.theta[:n], resp.setpoint,
               Ts, f'synthetic: {true_model.name} + {", ".join(e.id for e in true_model.effects)}')


def experiments(true_model, n_runs=2, duration=25.0, seed=0, **kw):
    """``n_runs`` independent experiments (different excitation and noise seeds)."""
    return [experiment(true_model, duration, seed=seed + i, name=f'sim_{seed + i}', **kw)
            for i in range(n_runs)]
