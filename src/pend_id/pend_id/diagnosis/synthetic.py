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
from pend_plant.effects import make_effect
from pend_plant.model import load_model
from pend_plant.simulate import closed_loop, upright

from ..data import Run
from ..identification.excitation import prmls

GEN_DT = 2.5e-4
"""Integration step of the generated data, s."""
NOISE = (2e-4, 1e-3)
"""Position noise before quantisation: cart m, pole rad."""


def state_feedback(model, q=(200.0, 1.0, 100.0, 1.0), r=0.05, limit=70.0):
    """The LQR of :mod:`pend_control` (the one the ``lqr`` node runs), continuous design on
    ``model``: weights ``q`` on (x, xdot, theta, thetadot), ``r`` on the command in % PWM, output
    clamped at +-``limit`` %."""
    from pend_control import make_controller
    model = load_model(model)
    return make_controller('lqr', model, Q=q, R=r / model.actuator.gain ** 2, discrete=False,
                           u_max=limit)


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

    ctrl = state_feedback(nominal)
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
