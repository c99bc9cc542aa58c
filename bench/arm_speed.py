"""Helicopter-arm simulation speed: 60 s simulated, 0.1 ms RK4 steps (the motor's -7121 rad/s pole).

Prints the real-time factor of the compiled arm integrator with every applicable effect on, and
its ratio against scipy.integrate.solve_ivp (LSODA, a stiff solver, on the nominal smooth model,
same voltage sequence held over each Ts) measured in the same run.
"""
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from pend_plant import arm
from pend_plant.model import load_model

DURATION = 60.0


def main():
    base = load_model('cefetmg2024')
    full = base.with_effects(*[arm.make_arm_effect(i) for i in arm.ARM_CATALOG])
    op = arm.trim(base)
    Ts = base.plant.sample_time
    K = int(DURATION / Ts)
    rng = np.random.default_rng(0)
    u = op.voltage + np.repeat(rng.uniform(-0.5, 0.5, K // 5 + 1), 5)[:K]
    arm.forced_response(full, u[:5], op.state)            # compile (cached on disk)

    t0 = time.perf_counter()
    arm.forced_response(full, u, op.state)
    ours = time.perf_counter() - t0

    p = base.plant

    def rhs(t, s, v):
        th, om, w, i = s
        return [om, (p.thrust_coefficient * p.arm_length * w * abs(w) - p.arm_mass * p.gravity
                     * p.arm_length * math.sin(th) - p.arm_damping * om) / p.arm_inertia,
                (p.torque_constant * i - p.motor_damping * w - p.propeller_drag * w * abs(w)) / p.motor_inertia,
                (v - p.resistance * i - p.back_emf_constant * w) / p.inductance]
    s = op.state
    t0 = time.perf_counter()
    for k in range(K):
        s = solve_ivp(rhs, (0, Ts), s, method='LSODA', args=(u[k],), rtol=1e-8, atol=1e-10).y[:, -1]
    scipy_t = time.perf_counter() - t0
    print(f'arm, all effects, 60 s simulated: {ours:.3f} s wall = {DURATION / ours:.0f}x real time')
    print(f'solve_ivp LSODA on the nominal model: {scipy_t:.3f} s = {DURATION / scipy_t:.0f}x real time')
    print(f'ratio ours / baseline speed: {scipy_t / ours:.1f}x')


if __name__ == '__main__':
    main()
