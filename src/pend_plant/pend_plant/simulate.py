"""Simulation of a :class:`~pend_plant.model.Model`: open loop, closed loop, stepwise and batched.

Fixed-step RK4 (``dt``, 1 ms by default) with the PWM command held over each sample period
``Ts`` (zero-order hold), and stick-slip dry friction: see :mod:`pend_plant.kernel`. Outputs are
sampled every ``Ts``: the true state, and the measurement (what the encoders report: output
effects such as backlash, then optional Gaussian noise, then quantisation). Measured velocities are
backward differences of the measured positions over ``Ts``, as the real bridge computes them.

Functions follow python-control's names: :func:`forced_response` for a given input sequence,
:func:`closed_loop` for a controller in the loop.
"""
from dataclasses import dataclass
import math

import numpy as np

from . import kernel
from .model import load_model


def upright(model, x=None):
    """The upright state at rest, the cart at ``x`` (default: mid-rail, or 0 without a rail)."""
    if x is None:
        x = 0.5 * model.plant.rail_length
    return np.array([x, 0.0, 0.0, 0.0])


@dataclass
class Response:
    """A simulated run sampled every Ts.

    t: (K+1,) s; states: (K+1, 4) true (x, xdot, theta, thetadot); measured: (K+1, 4) what the
    sensors give (positions through the output effects, velocities by backward difference);
    u: (K,) PWM command in % applied over [t[k], t[k+1]); force: (K,) mean actuator force, N;
    setpoint: (K,) cart set-point in m for closed-loop runs, else None.
    """

    t: np.ndarray
    states: np.ndarray
    measured: np.ndarray
    u: np.ndarray
    force: np.ndarray
    setpoint: np.ndarray = None

    @property
    def x(self):
        return self.measured[:, 0]

    @property
    def theta(self):
        return self.measured[:, 2]


class _Sensors:
    """Output effects + noise + quantisation, with the state they keep between samples."""

    def __init__(self, model, noise, rng):
        effects = model.output_effects
        self.before = [e for e in effects if e.id != 'encoder_quantization']
        self.quant = [e for e in effects if e.id == 'encoder_quantization']
        self.noise = (0.0, 0.0) if noise is None else (float(noise[0]), float(noise[1]))
        self.rng = rng if rng is not None else np.random.default_rng()
        self.state = {}
        self.last = None

    def positions(self, t, x, theta):
        x = np.atleast_1d(np.asarray(x, dtype=float))
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        for e in self.before:
            x, theta = e.measure(t, x, theta, self.state)
        if self.noise[0] > 0:
            x = x + self.rng.normal(0.0, self.noise[0], x.shape)
        if self.noise[1] > 0:
            theta = theta + self.rng.normal(0.0, self.noise[1], theta.shape)
        for e in self.quant:
            x, theta = e.measure(t, x, theta, self.state)
        return x, theta

    def measure(self, t, states, Ts):
        """Measured (x, xdot, theta, thetadot) rows for sampled true states."""
        x, th = self.positions(t, states[:, 0], states[:, 2])
        out = np.empty((len(x), 4))
        out[:, 0] = x
        out[:, 2] = th
        prev_x = np.concatenate(([x[0] if self.last is None else self.last[0]], x[:-1]))
        prev_t = np.concatenate(([th[0] if self.last is None else self.last[1]], th[:-1]))
        out[:, 1] = (x - prev_x) / Ts
        out[:, 3] = (th - prev_t) / Ts
        self.last = (x[-1], th[-1])
        return out


def _checked_dt(model, dt):
    Ts = model.plant.sample_time
    n = Ts / dt
    if dt <= 0 or abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise ValueError(f'dt = {dt} s must divide the sample time Ts = {Ts} s')
    return Ts


def forced_response(model, u, x0=None, *, dt=1e-3, noise=None, rng=None, u_before=()):
    """Simulate the PWM sequence ``u`` (%, one value per Ts) from state ``x0``.

    ``u_before`` are commands sent before the run starts (read only by an input delay).
    """
    model = load_model(model)
    Ts = _checked_dt(model, dt)
    x0 = upright(model) if x0 is None else np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float).ravel()
    u_all = np.concatenate((np.asarray(u_before, dtype=float), u))
    K = len(u)
    X = np.empty((K + 1, 4))
    F = np.empty(K)
    codes, P = model.effect_arrays()
    kernel.run(model.plant_vector(), codes, P, x0, 0.0, u_all, len(u_all) - K, Ts, dt, X, F)
    t = np.arange(K + 1) * Ts
    sensors = _Sensors(model, noise, rng)
    return Response(t, X, sensors.measure(t, X, Ts), u, F)


class PlantSimulator:
    """The plant advanced one sample period at a time: what ``plant_sim`` and closed loops drive.

    >>> sim = PlantSimulator('utfpr2022', x0=[0.433, 0, 0.05, 0])
    >>> y = sim.step(10.0)   # apply 10 % PWM for one Ts, returns the measurement at the new time
    """

    def __init__(self, model, x0=None, *, dt=1e-3, noise=None, seed=None):
        self.model = load_model(model)
        self.Ts = _checked_dt(self.model, dt)
        self.dt = dt
        self._noise = noise
        self._seed = seed
        self._codes, self._P = self.model.effect_arrays()
        self._plant = self.model.plant_vector()
        delay = self.model.effect('input_delay')
        self._history = int(math.ceil((delay['delay'] if delay else 0.0) / self.Ts)) + 2
        self.reset(x0)

    def reset(self, x0=None):
        self.state = upright(self.model) if x0 is None else np.array(x0, dtype=float)
        self.t = 0.0
        self._fa = 0.0
        self._u = np.zeros(self._history)
        self._sensors = _Sensors(self.model, self._noise, np.random.default_rng(self._seed))
        self._X = np.empty((2, 4))
        self._F = np.empty(1)
        self.force = 0.0
        self.last_measurement = self._sensors.measure(np.array([0.0]), self.state[None, :], self.Ts)[0]
        return self.last_measurement

    def step(self, u_pct):
        """Apply ``u_pct`` (% PWM) for one sample period; return the measurement at its end."""
        self._u[:-1] = self._u[1:]
        self._u[-1] = float(u_pct)
        self._fa = kernel.run(self._plant, self._codes, self._P, self.state, self._fa, self._u,
                              self._history - 1, self.Ts, self.dt, self._X, self._F)
        self.state = self._X[1].copy()
        self.force = float(self._F[0])
        self.t += self.Ts
        self.last_measurement = self._sensors.measure(np.array([self.t]), self.state[None, :],
                                                      self.Ts)[0]
        return self.last_measurement


def closed_loop(model, controller, duration, x0=None, *, setpoint=None, dt=1e-3, noise=None,
                seed=None, excitation=None, stop=None):
    """Simulate ``controller`` (an object with ``reset()`` and ``step(measurement, setpoint)``
    returning % PWM) on the plant for ``duration`` s.

    ``setpoint``: a constant cart position (m), a function of time, or an array with one value
    per Ts; default: the initial cart position. ``excitation(t)`` (% PWM) is added to the
    controller's output, as an identification experiment on top of a running controller does.
    ``stop(t, state)`` returning True ends the run early (e.g. leaving the operating limits).
    """
    sim = PlantSimulator(model, x0, dt=dt, noise=noise, seed=seed)
    K = int(round(duration / sim.Ts))
    if setpoint is None:
        setpoint = float(sim.state[0])
    if callable(setpoint):
        sp = np.array([setpoint(k * sim.Ts) for k in range(K)], dtype=float)
    else:
        sp = np.broadcast_to(np.asarray(setpoint, dtype=float), (K,)).copy()
    controller.reset()
    states = [sim.state.copy()]
    meas = [sim.last_measurement]
    u = []
    force = []
    for k in range(K):
        cmd = float(controller.step(meas[-1], sp[k]))
        if excitation is not None:
            cmd += float(excitation(k * sim.Ts))
        u.append(cmd)
        meas.append(sim.step(cmd))
        states.append(sim.state.copy())
        force.append(sim.force)
        if stop is not None and stop((k + 1) * sim.Ts, sim.state):
            break
    n = len(u)
    return Response(np.arange(n + 1) * sim.Ts, np.array(states), np.array(meas), np.array(u),
                    np.array(force), sp[:n])


def pack(model, names=(), values=None):
    """Kernel arrays for N parameter vectors: (plant (N, 8), codes, P (N, n, 4)).

    ``values`` is (N, len(names)); each row sets the named parameters of ``model``.
    """
    model = load_model(model)
    codes, P0 = model.effect_arrays()
    pl0 = model.plant_vector()
    values = np.zeros((1, 0)) if values is None else np.atleast_2d(np.asarray(values, dtype=float))
    N = values.shape[0]
    plant = np.repeat(pl0[None, :], N, axis=0)
    P = np.repeat(P0[None, :, :], N, axis=0)
    plant_cols = ['plant.cart_mass', 'plant.pole_mass', 'plant.pole_com_distance',
                  'plant.pole_inertia', 'plant.gravity', 'plant.rail_length', 'actuator.gain',
                  'actuator.saturation']
    dyn = model.dynamic_effects
    for c, name in enumerate(names):
        if name in plant_cols:
            plant[:, plant_cols.index(name)] = values[:, c]
            continue
        group, _, key = name.partition('.')
        for j, e in enumerate(dyn):
            if e.id == group:
                P[:, j, [p.name for p in e.params].index(key)] = values[:, c]
                break
        else:
            raise KeyError(f'{name}: not a dynamic parameter of {model.name}')
    return plant, codes, P


def simulate_batch(model, x0, u, *, names=(), values=None, dt=1e-3, k0=0, fa0=None):
    """Simulate N runs at once, on both cores: true states (N, K+1, 4) and forces (N, K).

    ``x0``: (N, 4) initial states; ``u``: (N, k0 + K) commands (% PWM per Ts, the first k0 only
    feed an input delay); ``names``/``values``: per-run parameter overrides (see :func:`pack`);
    ``fa0``: (N,) actuator-lag force at the start of each run, N (default 0).
    Output effects are not applied (see :func:`measure_batch`).
    """
    model = load_model(model)
    Ts = _checked_dt(model, dt)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    u = np.atleast_2d(np.asarray(u, dtype=float))
    N = x0.shape[0]
    if u.shape[0] != N:
        u = np.broadcast_to(u, (N, u.shape[1]))
    u = np.ascontiguousarray(u)
    plant, codes, P = pack(model, names, values)
    if plant.shape[0] != N:
        plant = np.repeat(plant[:1], N, axis=0)
        P = np.repeat(P[:1], N, axis=0)
    K = u.shape[1] - k0
    X = np.empty((N, K + 1, 4))
    F = np.empty((N, K))
    fa0 = np.zeros(N) if fa0 is None else np.ascontiguousarray(np.broadcast_to(fa0, (N,)), dtype=float)
    kernel.run_batch(plant, codes, P, np.ascontiguousarray(x0), fa0, u, k0, Ts, dt, X, F)
    return X, F


def energy(model, states):
    """Total mechanical energy (J) of frictionless motion, zero at rest upright."""
    model = load_model(model)
    p = model.plant
    s = np.atleast_2d(states)
    v, th, om = s[:, 1], s[:, 2], s[:, 3]
    M, m, l, inertia = p.cart_mass, p.pole_mass, p.pole_com_distance, p.pole_inertia
    kinetic = 0.5 * (M + m) * v ** 2 + m * l * v * om * np.cos(th) + 0.5 * (inertia + m * l ** 2) * om ** 2
    return kinetic + m * p.gravity * l * (np.cos(th) - 1.0)
