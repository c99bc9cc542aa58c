"""Simulation speed: 60 s of simulated time, all effects on, 1 ms steps.

Prints the real-time factor of the compiled fixed-step integrator, the ratio against
scipy.integrate.solve_ivp on the same model (same effects as smooth right-hand side, same
command sequence, RK45 with max_step = 1 ms) in the same run, and the batched path's aggregate
real-time factor over many initial states and parameter sets. Goal: >= 100x real time on one core.
"""
import math
import os
import time

os.environ.setdefault('NUMBA_NUM_THREADS', '2')

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from pend_plant.effects import CATALOG, make_effect  # noqa: E402
from pend_plant.model import load_model  # noqa: E402
from pend_plant.simulate import forced_response, simulate_batch  # noqa: E402
from pend_plant import kernel  # noqa: E402

DURATION = 60.0


def all_effects_model():
    model = load_model('utfpr2022').with_params({'plant.rail_length': 0.0})
    return model.with_effects(*[make_effect(i) for i in CATALOG])


def scipy_rhs(model):
    """The same dynamics as a right-hand side for solve_ivp: dry friction as plain sgn(), the
    dead band and saturation applied to the command beforehand; lag and delay left out (they
    only make the baseline's job easier)."""
    codes, P = model.effect_arrays()
    pl = model.plant_vector()

    def rhs(t, s, force):
        x, v, th, om = s
        a, al, _, _ = kernel._accel.py_func(pl, codes, P, x, v, th, om, force, False, False,
                                            np.sign(v), np.sign(om))
        return [v, a, om, al]
    return rhs


def main():
    model = all_effects_model()
    Ts = model.plant.sample_time
    K = int(DURATION / Ts)
    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(-30, 30, K // 20 + 1), 20)[:K]
    x0 = [0.0, 0.0, math.pi - 0.3, 0.0]
    forced_response(model, u[:10], x0)  # compile (cached on disk after the first run)

    t0 = time.perf_counter()
    forced_response(model, u, x0, dt=1e-3)
    ours = time.perf_counter() - t0

    rhs = scipy_rhs(model)
    gain = model.actuator.gain
    t0 = time.perf_counter()
    s = np.array(x0)
    n_scipy = K // 10  # scipy is slow: time 1/10 of the run and scale
    for k in range(n_scipy):
        width = model.effect('pwm_deadband')['width']
        cmd = np.clip(np.sign(u[k]) * max(abs(u[k]) - width, 0.0), -100, 100)
        sol = solve_ivp(rhs, (0, Ts), s, args=(gain * cmd,), max_step=1e-3, rtol=1e-8, atol=1e-10)
        s = sol.y[:, -1]
    scipy_t = (time.perf_counter() - t0) * K / n_scipy

    N = 256
    x0s = np.column_stack([np.zeros(N), np.zeros(N), rng.normal(math.pi, 0.3, N), np.zeros(N)])
    gains = rng.uniform(0.2, 0.3, (N, 1))
    ub = np.broadcast_to(u[:1000], (N, 1000))
    simulate_batch(model, x0s[:2], ub[:2], names=['actuator.gain'], values=gains[:2])
    t0 = time.perf_counter()
    simulate_batch(model, x0s, ub, names=['actuator.gain'], values=gains)
    batch = time.perf_counter() - t0

    print(f'effects: {", ".join(e.id for e in model.effects)}')
    print(f'single run, {DURATION:.0f} s simulated at 1 ms: {ours:.3f} s wall -> '
          f'{DURATION / ours:.0f}x real time (goal >= 100x)')
    print(f'solve_ivp (RK45, max_step 1 ms) same model: {scipy_t:.1f} s wall (extrapolated from '
          f'{n_scipy} periods) -> ours is {scipy_t / ours:.0f}x faster')
    print(f'batched: {N} runs x {1000 * Ts:.0f} s in {batch:.3f} s -> aggregate '
          f'{N * 1000 * Ts / batch:.0f}x real time ({N * 1000 * Ts / batch / (DURATION / ours):.1f}x the single-run rate)')


if __name__ == '__main__':
    main()
