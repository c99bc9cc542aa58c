"""Simulation: energy conservation, seed 003's friction, stick-slip, batched path, closed loop."""
import math

import numpy as np
import pytest

from pend_plant.effects import CartBiasForce, CartCoulombFriction
from pend_plant.model import load_model
from pend_plant.simulate import (PlantSimulator, closed_loop, energy, forced_response,
                                 simulate_batch, upright)


def test_frictionless_energy_is_conserved_over_a_10s_swing():
    """RK4 at the default 1 ms step: relative energy drift < 1e-6 over 10 s of large swings."""
    model = load_model('utfpr2022').with_params({'plant.rail_length': 0.0})
    x0 = [0.4, 0.0, math.radians(30.0), 0.0]
    r = forced_response(model, np.zeros(1000), x0, dt=1e-3)
    e = energy(model, r.states)
    scale = 2 * model.plant.pole_mass * model.plant.gravity * model.plant.pole_com_distance
    swing = np.degrees(np.ptp(r.states[:, 2]))
    assert swing > 200  # it really swings through the bottom
    assert np.max(np.abs(e - e[0])) / scale < 1e-6


def test_seed003_general_friction_pole_settles_hanging_down():
    """Seed 003 Figs. 3-4: released near the upright, the pole falls and settles at the bottom."""
    model = load_model('londrina2022:general')
    r = forced_response(model, np.zeros(3000), [0, 0, math.radians(5.0), 0])
    theta_end = r.states[-300:, 2]
    assert abs(abs(theta_end[-1]) - math.pi) < math.radians(3.0)
    assert np.ptp(theta_end) < math.radians(0.5)      # settled, not swinging
    assert abs(r.states[-1, 3]) < 1e-2


def _hanging(model):
    x = upright(model)
    x[2] = math.pi
    return x


def test_cart_pushed_below_breakaway_does_not_move():
    model = load_model('utfpr2022').with_effects(CartCoulombFriction(b_c=0.5))
    gain = model.actuator.gain
    below = forced_response(model, np.full(200, 0.45 / gain), _hanging(model))
    assert np.all(below.states[:, 0] == below.states[0, 0])
    assert np.all(below.states[:, 1] == 0.0)
    above = forced_response(model, np.full(200, 0.55 / gain), _hanging(model))
    assert above.states[-1, 0] - above.states[0, 0] > 1e-3


def test_bias_force_below_breakaway_holds_and_above_drags():
    base = load_model('utfpr2022').with_effects(CartCoulombFriction(b_c=0.3))
    still = forced_response(base.with_effects(CartBiasForce(f_b=0.25)), np.zeros(100), _hanging(base))
    assert np.ptp(still.states[:, 0]) == 0.0
    drift = forced_response(base.with_effects(CartBiasForce(f_b=0.35)), np.zeros(100), _hanging(base))
    assert drift.states[-1, 0] > drift.states[0, 0]


def test_no_chatter_when_a_slide_ends():
    """A coasting cart with Coulomb friction stops once and stays stopped (no sign flipping)."""
    model = load_model('utfpr2022').with_effects(CartCoulombFriction(b_c=0.5))
    x0 = _hanging(model)
    x0[1] = 0.3
    r = forced_response(model, np.zeros(200), x0)
    v = r.states[:, 1]
    stopped = np.flatnonzero(v == 0.0)
    assert len(stopped) > 0 and np.all(v[stopped[0]:] == 0.0)
    assert np.all(v[:stopped[0]] > 0.0)


def test_batched_path_matches_single_runs():
    model = load_model('londrina2022:general').with_params({'plant.rail_length': 0.0})
    rng = np.random.default_rng(1)
    x0 = np.column_stack([np.zeros(6), rng.normal(0, 0.1, 6), rng.normal(math.pi, 0.3, 6), np.zeros(6)])
    u = rng.normal(0, 2.0, (6, 150))
    gains = np.linspace(0.5, 1.5, 6)[:, None]
    X, _ = simulate_batch(model, x0, u, names=['actuator.gain'], values=gains)
    for n in range(6):
        single = forced_response(model.with_params({'actuator.gain': gains[n, 0]}), u[n], x0[n])
        np.testing.assert_allclose(X[n], single.states, rtol=0, atol=1e-12)


def test_stepwise_simulator_matches_forced_response():
    model = load_model('utfpr2022')
    u = np.sin(np.arange(80) * 0.2) * 20
    ref = forced_response(model, u, [0.4, 0, 0.05, 0])
    sim = PlantSimulator(model, [0.4, 0, 0.05, 0])
    for k, uk in enumerate(u):
        sim.step(uk)
    np.testing.assert_allclose(sim.state, ref.states[-1], atol=1e-12)


def test_rail_end_stops_hold_the_cart_on_the_rail():
    model = load_model('utfpr2022')
    r = forced_response(model, np.full(300, 100.0), _hanging(model))
    assert r.states[:, 0].max() == pytest.approx(model.plant.rail_length)


def test_closed_loop_with_state_feedback_balances():
    """A plain LQR-like state feedback keeps the white-box model upright (closed_loop plumbing)."""
    from scipy.linalg import solve_continuous_are
    from pend_plant.linearize import linearize
    model = load_model('utfpr2022')
    A, B = linearize(model, input='pwm')
    P = solve_continuous_are(A, B, np.diag([10, 1, 10, 1]), np.eye(1))
    K = (B.T @ P).ravel()

    class Feedback:
        def reset(self):
            pass

        def step(self, y, setpoint):
            return float(-K @ (y - [setpoint, 0, 0, 0]))

    r = closed_loop(model, Feedback(), 5.0, [0.433, 0, math.radians(5), 0])
    assert abs(r.states[-1, 2]) < math.radians(0.5) and len(r.u) == 500


def test_a_reversal_inside_a_step_is_located_so_vanishing_dry_friction_changes_nothing():
    """Pass criteria (written before the run): a pole swinging through many reversals with pivot
    and rail Coulomb friction of 1e-9 (N m, N) follows the frictionless swing at a coarse 5 ms step
    within 1e-6 rad, and its sensitivity to the initial pole rate (forward difference) stays within
    1 % of the frictionless one. Ending each slide at the end of its step (the old method) loses up
    to one step of motion per reversal: about 1e-2 rad here, and the sensitivity with it."""
    from pend_plant.effects import PoleCoulombFriction
    base = load_model('utfpr2022').with_params({'plant.rail_length': 0.0})
    tiny = base.with_effects(PoleCoulombFriction(b_c=1e-9), CartCoulombFriction(b_c=1e-9))
    x0 = np.array([0.4, 0.05, math.pi - 0.3, 0.0])
    u = 3.0 * np.sin(np.arange(1000) * 0.07)     # 10 s
    dw = 1e-5

    def run(m, s):
        return forced_response(m, u, s, dt=5e-3).states
    ref, got = run(base, x0), run(tiny, x0)
    assert np.sum(np.diff(np.sign(ref[:, 3])) != 0) > 10        # many pole reversals
    assert np.max(np.abs(got[:, 2] - ref[:, 2])) < 1e-6
    bump = x0 + [0, 0, 0, dw]
    s_ref = (run(base, bump)[:, 2] - ref[:, 2]) / dw
    s_got = (run(tiny, bump)[:, 2] - got[:, 2]) / dw
    assert np.max(np.abs(s_got - s_ref)) < 0.01 * np.max(np.abs(s_ref))
