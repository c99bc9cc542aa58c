"""The 1-DOF helicopter arm (seed 002, CEFET-MG 2024): model, effects, simulation, linear models.

A second plant type beside the cart-pole. A model file says ``kind: arm``; :func:`load_model`
then returns an :class:`ArmModel`, which composes effects and names its parameters exactly as the
cart-pole :class:`~pend_plant.model.Model` does (it is a subclass with its own key tables).

Conventions (SI, REP 103): theta = arm angle in rad, 0 hanging straight down, positive when the
propeller's thrust lifts the arm; joint ``arm`` on ``joint_states``. The input is the motor
voltage in V (the document's 0-8.5 V command; the ESC's supply allows up to ``actuator.v_max``).
The measurement is the potentiometer angle, clipped to its +-``sensor_range`` travel, through the
10-bit ADC (the ``adc_quantization`` effect of the shipped model), and its backward difference.

Functions, python-control style: :func:`trim` (operating point), :func:`linearize` (A, B, C, D
in the document's state order), :func:`transfer_function`, :func:`reduce_fast_pole` (G1(s)),
:func:`discretize` (G(z)), :func:`forced_response`, :func:`closed_loop`, :func:`relay_test`.
"""
from dataclasses import dataclass
import math

import numpy as np
from scipy import signal

from . import arm_kernel
from .effects import CATALOG, Effect, EffectError, Param
from .model import Model, ModelError, _check

PLANT_KEYS = {
    # name: (unit, lower, upper, meaning)
    'arm_mass': ('kg', 1e-6, 100.0, 'm, motor and propeller at the arm tip'),
    'arm_length': ('m', 1e-4, 10.0, 'r_p, pivot to the thrust line'),
    'arm_inertia': ('kg*m^2', 1e-8, 100.0, 'J_p, arm inertia about the pivot'),
    'gravity': ('m/s^2', 0.0, 100.0, 'g'),
    'arm_damping': ('N*m*s/rad', 0.0, 100.0, 'K_ap, air resistance torque per arm rate'),
    'motor_inertia': ('kg*m^2', 1e-9, 1.0, 'J_m, motor and propeller inertia'),
    'motor_damping': ('N*m*s/rad', 0.0, 10.0, 'K_visc, viscous friction of the motor'),
    'propeller_drag': ('N*m*s^2/rad^2', 0.0, 10.0, 'k_d, propeller drag torque per w|w|'),
    'thrust_coefficient': ('N*s^2/rad^2', 0.0, 100.0, 'k_f, thrust per w|w|'),
    'torque_constant': ('N*m/A', 1e-6, 10.0, 'K_t'),
    'back_emf_constant': ('V*s/rad', 0.0, 10.0, 'K_v'),
    'inductance': ('H', 1e-6, 100.0, 'L, armature inductance'),
    'resistance': ('ohm', 1e-4, 1e3, 'R_a, armature resistance'),
    'angle_limit': ('rad', 0.0, math.pi, 'end stops at +-angle_limit (0: none)'),
    'sensor_range': ('rad', 1e-3, math.pi, 'potentiometer travel +-sensor_range (reading clips)'),
    'sample_time': ('s', 1e-4, 10.0, 'Ts, command and measurement period'),
}
ACTUATOR_KEYS = {
    'v_min': ('V', -100.0, 100.0, 'lowest voltage the ESC applies'),
    'v_max': ('V', -100.0, 100.0, 'highest voltage the ESC applies'),
}


@dataclass(frozen=True)
class ArmParams:
    arm_mass: float
    arm_length: float
    arm_inertia: float
    gravity: float = 9.81
    arm_damping: float = 0.03
    motor_inertia: float = 1.25e-5
    motor_damping: float = 0.01
    propeller_drag: float = 0.03
    thrust_coefficient: float = 1.0
    torque_constant: float = 0.01
    back_emf_constant: float = 0.01
    inductance: float = 0.5
    resistance: float = 1.0
    angle_limit: float = math.pi / 2
    sensor_range: float = math.pi / 2
    sample_time: float = 0.1


@dataclass(frozen=True)
class ArmActuator:
    v_min: float = 0.0
    v_max: float = 12.0


# --- effects -------------------------------------------------------------------------------------
class VoltageDeadband(Effect):
    id = 'voltage_deadband'
    kind = 'input'
    code = arm_kernel.VOLTAGE_DEADBAND
    story = 'the ESC and motor ignore small voltages: the propeller only turns above a threshold'
    params = (Param('width', 'V', 0.5, 0.0, 10.0,
                    'half-width of the dead band; v -> sign(v)(|v| - width) outside it'),)


class ADCQuantization(Effect):
    id = 'adc_quantization'
    kind = 'output'
    story = 'the potentiometer is read by an n-bit ADC: angles come in steps of span / 2^bits'
    params = (Param('bits', '1', 10.0, 1.0, 24.0, 'converter resolution'),
              Param('span', 'rad', math.pi, 1e-3, 2 * math.pi,
                    'angle range the converter covers (the pot travel, -90..90 deg)'))

    def measure(self, t, x, theta, state):
        q = self.values['span'] / 2.0 ** round(self.values['bits'])
        return x, np.round(theta / q) * q


ARM_CATALOG = {cls.id: cls for cls in (
    CATALOG['pole_viscous'], CATALOG['pole_coulomb'], CATALOG['pole_stribeck'],
    CATALOG['pole_air_drag'], CATALOG['input_delay'], CATALOG['actuator_lag'],
    VoltageDeadband, ADCQuantization)}
"""Effects that apply to the arm. The cart-pole's pivot torques (``pole_*``) act on the arm's pivot
(rate = arm rate); ``input_delay`` and ``actuator_lag`` act on the voltage; the dead band is in
volts and the quantisation is the ADC's. Cart effects and the encoders have no meaning here."""


def make_arm_effect(effect_id, **values):
    try:
        cls = ARM_CATALOG[effect_id]
    except KeyError:
        raise EffectError(f'effect {effect_id!r} does not apply to the arm; it takes: '
                          f'{", ".join(ARM_CATALOG)}') from None
    return cls(**values)


# --- the model -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmModel(Model):
    """The arm: :class:`ArmParams` in ``plant``, :class:`ArmActuator` in ``actuator``."""

    kind = 'arm'
    PLANT_KEYS = PLANT_KEYS
    ACTUATOR_KEYS = ACTUATOR_KEYS
    joints = ('arm',)
    make_effect = staticmethod(make_arm_effect)

    def with_effects(self, *effects):
        for e in effects:
            if e.id not in ARM_CATALOG or type(e) is not ARM_CATALOG[e.id]:
                raise ModelError(f'{self.name}: effect {e.id!r} does not apply to the arm; '
                                 f'it takes: {", ".join(ARM_CATALOG)}')
        return super().with_effects(*effects)

    def plant_vector(self):
        return np.array([self.get(name) for name in arm_kernel.PLANT_COLUMNS], dtype=float)


def arm_model_from_dict(d, where='<dict>', case=None):
    """Build an :class:`ArmModel` from a model file's dictionary (``kind: arm``)."""
    allowed = {'kind', 'name', 'description', 'source', 'plant', 'actuator', 'effects', 'free',
               'cases', 'fit', 'notes'}
    unknown = set(d) - allowed
    if unknown:
        raise ModelError(f'{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}')
    if case is not None:
        cases = d.get('cases') or {}
        if case not in cases:
            raise ModelError(f'{where}: no case {case!r}; cases: {", ".join(cases) or "none"}')
        d = dict(d)
        for key, value in cases[case].items():
            d[key] = dict(d.get(key) or {}, **value) if isinstance(value, dict) else value
    plant_in = d.get('plant') or {}
    for key in plant_in:
        if key not in PLANT_KEYS:
            raise ModelError(f'{where}: plant.{key}: unknown key; allowed: {", ".join(PLANT_KEYS)}')
    for key in ('arm_mass', 'arm_length', 'arm_inertia'):
        if key not in plant_in:
            raise ModelError(f'{where}: plant.{key} is missing')
    plant = ArmParams(**{k: _check(where, f'plant.{k}', v, *PLANT_KEYS[k][:3])
                         for k, v in plant_in.items()})
    act_in = d.get('actuator') or {}
    for key in act_in:
        if key not in ACTUATOR_KEYS:
            raise ModelError(f'{where}: actuator.{key}: unknown key; allowed: {", ".join(ACTUATOR_KEYS)}')
    actuator = ArmActuator(**{k: _check(where, f'actuator.{k}', v, *ACTUATOR_KEYS[k][:3])
                              for k, v in act_in.items()})
    if not actuator.v_min < actuator.v_max:
        raise ModelError(f'{where}: actuator.v_min = {actuator.v_min} V must be below v_max')
    effects = []
    for i, item in enumerate(d.get('effects') or []):
        item = {'id': item} if isinstance(item, str) else item
        if not isinstance(item, dict) or 'id' not in item:
            raise ModelError(f'{where}: effects[{i}] must be a mapping with an id')
        try:
            effects.append(make_arm_effect(item['id'], **{k: v for k, v in item.items() if k != 'id'}))
        except EffectError as exc:
            raise ModelError(f'{where}: effects[{i}]: {exc}') from None
    model = ArmModel(name=str(d.get('name', 'arm')) + (f':{case}' if case else ''), plant=plant,
                     actuator=actuator, effects=tuple(effects),
                     description=str(d.get('description', '')), source=str(d.get('source', '')),
                     meta={k: d[k] for k in ('fit', 'notes', 'cases') if k in d})
    try:
        return model.with_free(*(d.get('free') or []))
    except ModelError as exc:
        raise ModelError(f'{where}: free: {exc}') from None


def _arm(model):
    from .model import load_model
    model = load_model(model)
    if not isinstance(model, ArmModel):
        raise ModelError(f'{model.name} is a {model.kind} model, not an arm')
    return model


# --- operating point and linear models -----------------------------------------------------------
@dataclass(frozen=True)
class OperatingPoint:
    """Equilibrium at angle ``theta`` (rad): motor speed ``omega`` (rad/s), current ``current`` (A),
    command ``voltage`` (V, including a dead band if the model has one)."""

    theta: float
    omega: float
    current: float
    voltage: float

    @property
    def state(self):
        return np.array([self.theta, 0.0, self.omega, self.current])


def trim(model, theta=math.pi / 4):
    """The voltage that holds the arm at rest at ``theta`` rad (seed 002: 45 deg -> 6.5326 V).

    Thrust balances gravity (k_f r_p w^2 = m g r_p sin theta), the motor torque balances its
    friction and propeller drag, and the voltage drives that current against the back-EMF.
    Dry pivot friction is left out (any voltage in its stick band holds the arm).
    """
    p = _arm(model).plant
    load = p.arm_mass * p.gravity * math.sin(theta) / p.thrust_coefficient
    if load < 0:
        raise ValueError(f'theta = {theta} rad: the propeller only pushes up (0 < theta < pi)')
    w = math.sqrt(load)
    cur = (p.motor_damping * w + p.propeller_drag * w * w) / p.torque_constant
    v = p.resistance * cur + p.back_emf_constant * w
    db = model.effect('voltage_deadband') if isinstance(model, ArmModel) else None
    return OperatingPoint(theta, w, cur, v + (db['width'] if db else 0.0))


def linearize(model, theta=math.pi / 4):
    """(A, B, C, D) about the equilibrium at ``theta`` in the document's state order (eq. 30):
    (theta rad, omega rad/s, lambda = L i in V*s, thetadot rad/s), input v (V), output theta.

    Pivot viscous friction effects add to K_ap; quadratic drag and dry friction have zero slope
    (or none) at rest and are left out, as for the cart-pole.
    """
    model = _arm(model)
    p = model.plant
    op = trim(model, theta)
    damping = p.arm_damping + sum(e.linear_damping()[1] for e in model.effects)
    w = op.omega
    A = np.zeros((4, 4))
    A[0, 3] = 1.0
    A[1, 1] = -(p.motor_damping + 2.0 * p.propeller_drag * w) / p.motor_inertia
    A[1, 2] = p.torque_constant / (p.motor_inertia * p.inductance)
    A[2, 1] = -p.back_emf_constant
    A[2, 2] = -p.resistance / p.inductance
    A[3, 0] = -p.arm_mass * p.gravity * p.arm_length * math.cos(theta) / p.arm_inertia
    A[3, 1] = 2.0 * p.thrust_coefficient * p.arm_length * w / p.arm_inertia
    A[3, 3] = -damping / p.arm_inertia
    B = np.array([[0.0], [0.0], [1.0], [0.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0]])
    return A, B, C, np.zeros((1, 1))


def transfer_function(model, theta=math.pi / 4):
    """(num, den) of theta(s)/v(s) about ``theta`` (rad/V), highest power first (eq. 31)."""
    num, den = signal.ss2tf(*linearize(model, theta))
    num = np.trim_zeros(np.where(np.abs(num[0]) < 1e-9 * np.abs(num[0]).max(), 0.0, num[0]), 'f')
    return num, den


def reduce_fast_pole(num, den):
    """Drop the fastest real pole p of num/den keeping the static gain (seed 002's G1(s), eq. 32):
    num/((s - p) D1(s)) -> (num/(-p)) / D1(s). Returns (num1, den1, p)."""
    poles = np.roots(den)
    real = poles[np.abs(poles.imag) < 1e-9 * np.abs(poles).max()].real
    p = real[np.argmin(real)]
    den1, rem = np.polydiv(den, [1.0, -p])
    return np.asarray(num, float) / (-p), den1 / den1[0], p


def discretize(num, den, Ts):
    """Zero-order-hold G(z) = (numd, dend), highest power of z first (MATLAB's c2d, eq. 35)."""
    numd, dend, _ = signal.cont2discrete((num, den), Ts, method='zoh')
    numd = np.trim_zeros(np.where(np.abs(numd[0]) < 1e-12, 0.0, numd[0]), 'f')
    return numd / dend[0], dend / dend[0]


def reduced_models(model, theta=math.pi / 4):
    """The document's chain in one call: {'G': (num, den), 'G1': ..., 'Gz': ..., 'fast_pole': p,
    'Ts': Ts, 'op': OperatingPoint}."""
    model = _arm(model)
    num, den = transfer_function(model, theta)
    n1, d1, p = reduce_fast_pole(num, den)
    Ts = model.plant.sample_time
    return {'G': (num, den), 'G1': (n1, d1), 'Gz': discretize(n1, d1, Ts), 'fast_pole': p,
            'Ts': Ts, 'op': trim(model, theta)}


# --- simulation ----------------------------------------------------------------------------------
@dataclass
class ArmResponse:
    """A simulated arm run sampled every Ts: t (K+1,) s; states (K+1, 4) true (theta, thetadot,
    omega, i); measured (K+1, 2) (theta rad through the sensor, thetadot by backward difference);
    u (K,) commanded V over [t_k, t_k+1); voltage (K,) mean voltage at the motor; setpoint (K,)
    rad for closed loops."""

    t: np.ndarray
    states: np.ndarray
    measured: np.ndarray
    u: np.ndarray
    voltage: np.ndarray
    setpoint: np.ndarray = None

    @property
    def theta(self):
        return self.measured[:, 0]


class _Sensor:
    def __init__(self, model, noise, rng):
        self.range = model.plant.sensor_range
        self.effects = model.output_effects
        self.noise = float(noise or 0.0)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.state = {}
        self.last = None

    def measure(self, t, states, Ts):
        th = np.clip(states[:, 0], -self.range, self.range)  # the pot's travel
        if self.noise > 0:
            th = th + self.rng.normal(0.0, self.noise, th.shape)
        for e in self.effects:
            _, th = e.measure(t, th, th, self.state)
        prev = np.concatenate(([th[0] if self.last is None else self.last], th[:-1]))
        self.last = th[-1]
        return np.column_stack((th, (th - prev) / Ts))


def _checked_dt(model, dt):
    Ts = model.plant.sample_time
    n = Ts / dt
    if dt <= 0 or abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise ValueError(f'dt = {dt} s must divide the sample time Ts = {Ts} s')
    return Ts


def rest_state(theta=0.0):
    """The arm at rest at ``theta`` rad with the motor stopped."""
    return np.array([float(theta), 0.0, 0.0, 0.0])


class ArmSimulator:
    """The arm advanced one sample period at a time (what ``plant_sim`` and closed loops drive).

    >>> sim = ArmSimulator('cefetmg2024')
    >>> y = sim.step(6.5)   # 6.5 V for one Ts; returns (theta rad, thetadot rad/s) measured
    """

    def __init__(self, model, x0=None, *, dt=1e-4, noise=None, seed=None):
        self.model = _arm(model)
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
        self.state = rest_state() if x0 is None else np.array(x0, dtype=float)
        if self.state.shape != (4,) or not np.all(np.isfinite(self.state)):
            raise ValueError('arm state must be 4 finite numbers (theta, thetadot, omega, i)')
        self.t = 0.0
        self._va = 0.0
        self._u = np.zeros(self._history)
        self._sensor = _Sensor(self.model, self._noise, np.random.default_rng(self._seed))
        self._X = np.empty((2, 4))
        self._V = np.empty(1)
        self.voltage = 0.0
        self.last_measurement = self._sensor.measure(np.array([0.0]), self.state[None, :], self.Ts)[0]
        return self.last_measurement

    def step(self, volts):
        """Apply ``volts`` for one sample period; return the measurement at its end."""
        self._u[:-1] = self._u[1:]
        self._u[-1] = float(volts)
        self._va = arm_kernel.run(self._plant, self._codes, self._P, self.state, self._va, self._u,
                                  self._history - 1, self.Ts, self.dt, self._X, self._V)
        self.state = self._X[1].copy()
        self.voltage = float(self._V[0])
        self.t += self.Ts
        self.last_measurement = self._sensor.measure(np.array([self.t]), self.state[None, :],
                                                     self.Ts)[0]
        return self.last_measurement


def forced_response(model, u, x0=None, *, dt=1e-4, noise=None, seed=None, u_before=()):
    """Simulate the voltage sequence ``u`` (V, one value per Ts) from ``x0`` (default: at rest,
    hanging, motor stopped)."""
    model = _arm(model)
    Ts = _checked_dt(model, dt)
    x0 = rest_state() if x0 is None else np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float).ravel()
    u_all = np.concatenate((np.asarray(u_before, dtype=float), u))
    K = len(u)
    X = np.empty((K + 1, 4))
    V = np.empty(K)
    codes, P = model.effect_arrays()
    arm_kernel.run(model.plant_vector(), codes, P, x0, 0.0, u_all, len(u_all) - K, Ts, dt, X, V)
    t = np.arange(K + 1) * Ts
    sensor = _Sensor(model, noise, np.random.default_rng(seed))
    return ArmResponse(t, X, sensor.measure(t, X, Ts), u, V)


def closed_loop(model, controller, duration, x0=None, *, setpoint=math.pi / 4, disturbance=None,
                dt=1e-4, noise=None, seed=None):
    """Run ``controller`` (``reset()``, ``step((theta, thetadot), setpoint_rad) -> V``) on the arm.

    ``setpoint``: rad, a constant, a function of t or one value per Ts. ``disturbance(t)`` (V) is
    added to the controller's output before the plant (an input disturbance): the command the
    controller sent is ``u``, what reached the ESC is ``u + disturbance``.
    """
    sim = ArmSimulator(model, x0, dt=dt, noise=noise, seed=seed)
    K = int(round(duration / sim.Ts))
    if callable(setpoint):
        sp = np.array([setpoint(k * sim.Ts) for k in range(K)], dtype=float)
    else:
        sp = np.broadcast_to(np.asarray(setpoint, dtype=float), (K,)).copy()
    controller.reset()
    states, meas, u, volts = [sim.state.copy()], [sim.last_measurement], [], []
    for k in range(K):
        cmd = float(controller.step(tuple(meas[-1]), sp[k]))
        u.append(cmd)
        d = float(disturbance(k * sim.Ts)) if disturbance is not None else 0.0
        meas.append(sim.step(cmd + d))
        states.append(sim.state.copy())
        volts.append(sim.voltage)
    return ArmResponse(np.arange(K + 1) * sim.Ts, np.array(states), np.array(meas), np.array(u),
                       np.array(volts), sp)


def relay_test(model, theta=math.pi / 4, low=3.0, high=9.0, duration=12.0, period=1e-3):
    """Seed 002's relay experiment: ``high`` V while the arm is below ``theta``, ``low`` V above it,
    switched every ``period`` s (1 ms: a continuous relay, as in the document's Simulink).

    Returns (oscillation period s, peak-to-peak amplitude rad, ArmResponse), measured on the
    second half of the run (the limit cycle) from the upward crossings of ``theta``. The relay
    reads the true angle (the model's output effects are left out), so ``measured`` is the
    true (theta, thetadot).
    """
    fast = _arm(model).with_params({'plant.sample_time': period})
    fast = fast.without(*[e.id for e in fast.output_effects])
    sim = ArmSimulator(fast, dt=min(1e-4, period))
    K = int(round(duration / period))
    X = np.empty((K + 1, 4))
    X[0] = sim.state
    u = np.empty(K)
    for k in range(K):
        u[k] = high if X[k, 0] < theta else low
        sim.step(u[k])
        X[k + 1] = sim.state
    th = X[:, 0]
    t = np.arange(K + 1) * period
    half = t >= duration / 2
    up = np.nonzero((th[:-1] < theta) & (th[1:] >= theta) & half[1:])[0]
    # linear interpolation of each crossing instant
    tc = t[up] + period * (theta - th[up]) / (th[up + 1] - th[up])
    if len(tc) < 3:
        raise ValueError('the relay produced no sustained oscillation')
    resp = ArmResponse(t, X, X[:, :2].copy(), u, u.copy())
    return float(np.mean(np.diff(tc))), float(np.ptp(th[half])), resp


__all__ = ['ADCQuantization', 'ARM_CATALOG', 'ArmActuator', 'ArmModel', 'ArmParams', 'ArmResponse',
           'ArmSimulator', 'OperatingPoint', 'VoltageDeadband', 'arm_model_from_dict', 'closed_loop',
           'discretize', 'forced_response', 'linearize', 'make_arm_effect', 'reduce_fast_pole',
           'reduced_models', 'relay_test', 'rest_state', 'transfer_function', 'trim']
