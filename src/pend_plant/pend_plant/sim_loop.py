"""The simulator node's core, without ROS: what ``plant_sim`` does each tick, and why.

:class:`SimLoop` holds the plant (:class:`pend_plant.simulate.PlantSimulator` or the arm's
:class:`pend_plant.arm.ArmSimulator`), the command in force, the command watchdog, the lockstep
wait and the stamps of the states. The node only turns its outputs into messages and its inputs
into calls (``pend_plant.sim_node``); tests drive it with plain numbers (``test/test_sim_loop.py``).

Times: ``now`` is a monotonic wall time in s (the watchdog and the lockstep wait), stamps are
integer ns (the simulated sample times, anchored to the node's clock at start or reset).
"""
import math
from dataclasses import dataclass

import numpy as np

from .effect_spec import parse_effect
from .model import load_model
from .params import Param
from .simulate import PlantSimulator, upright

TOPICS = {'cartpole': ('pwm_cmd', 'pwm_applied'), 'arm': ('voltage_cmd', 'voltage_applied')}
"""Topics of each plant kind: (command, applied command)."""
KIND_NAMES = {'cartpole': 'a cart-pole', 'arm': 'an arm'}
PARAMS = {
    'model': Param('utfpr2022', 'shipped model name (utfpr2022, londrina2022:viscous, ...) or YAML path'),
    'effects': Param([''], 'extra effects, "id" or "id:param=value,...", added to the model'),
    'initial_state': Param([-1.0, 0.0, math.radians(2.0), 0.0],
                           'x m (negative: mid-rail), xdot m/s, theta rad, thetadot rad/s'),
    'noise_std': Param([0.0, 0.0], 'measurement noise std: cart m, pole rad'),
    'seed': Param(0, 'noise seed'),
    'rate_hz': Param(100.0, 'publish rate, Hz; each tick advances the plant 1/rate_hz s', lo=1.0, hi=1000.0),
    'watchdog_timeout': Param(0.1, 's without pwm_cmd before the command is zeroed', lo=0.001, hi=10.0),
    'lockstep': Param(False, 'each step waits for the pwm_cmd answering the last state '
                             '(at most watchdog_timeout s): deterministic closed loops', read_only=True),
    'publish_clock': Param(False, 'publish the simulated time on /clock (for use_sim_time nodes)',
                           read_only=True),
    'paused': Param(False, 'while true the plant neither steps nor publishes: simulated time stands still'),
}
"""The parameters of ``plant_sim`` (:mod:`pend_plant.ros_params` declares them)."""
BUILD_PARAMS = ('model', 'effects', 'initial_state', 'noise_std', 'seed', 'rate_hz')
"""The parameters the plant is built from; changing one of the first five rebuilds and resets it."""


def initial_state(model, values):
    """The start state from the initial_state parameter; a negative first entry: the default
    (the cart at mid-rail; the arm at rest, hanging, motor stopped)."""
    x0 = np.array(values, dtype=float)
    if x0[0] < 0:
        if model.kind == 'arm':
            x0 = np.zeros(4)
        else:
            x0[0] = upright(model)[0]
    return x0


def build_plant(p):
    """The simulator from the build parameters ``p`` (a dict of :data:`BUILD_PARAMS`); returns
    (simulator, substeps per tick). Raises ValueError with the reason for a value it cannot use."""
    model = load_model(p['model'])
    model = model.with_effects(*[parse_effect(s, model.make_effect) for s in p['effects'] if s.strip()])
    x0 = np.array(p['initial_state'], dtype=float)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise ValueError('initial_state must be 4 finite numbers')
    noise = tuple(float(v) for v in p['noise_std'])
    if len(noise) != 2 or min(noise) < 0 or not all(map(math.isfinite, noise)):
        raise ValueError('noise_std must be two finite, non-negative numbers')
    substeps = max(1, int(round(1.0 / p['rate_hz'] / model.plant.sample_time)))
    x0 = initial_state(model, x0)
    if model.kind == 'arm':
        from .arm import ArmSimulator
        return ArmSimulator(model, x0, noise=noise[1], seed=int(p['seed'])), substeps
    return PlantSimulator(model, x0, noise=noise, seed=int(p['seed'])), substeps


def joint_values(sim, y):
    """(names, positions, velocities, efforts) of the JointState for the measurement ``y``:
    ``cart`` m, m/s, N and ``pole`` rad, rad/s; or ``arm`` rad, rad/s and the thrust torque N m."""
    if sim.model.kind == 'arm':
        p, w = sim.model.plant, sim.state[2]
        return (['arm'], [float(y[0])], [float(y[1])],
                [float(p.thrust_coefficient * p.arm_length * w * abs(w))])
    return ['cart', 'pole'], [float(y[0]), float(y[2])], [float(y[1]), float(y[3])], [float(sim.force), 0.0]


@dataclass
class Step:
    """One tick's outputs: the command applied over the step and the stamp of the state it
    starts from (``pwm_applied`` / ``pwm_applied_stamped``), the measurement at its end and
    that state's stamp (``joint_states``, ``/clock``)."""
    command: float
    from_stamp: int
    y: np.ndarray
    stamp: int


class SimLoop:
    """The plant stepped once per tick, with the command watchdog and the lockstep wait.

    ``lockstep``: a tick waits (returns None) until a command has answered the last state, at most
    ``timeout`` s, then steps with 0 %. A reset drops commands until the first state after it
    (a command on its way answers the plant before the reset).
    """

    def __init__(self, params, now_ns, lockstep=False, keep_clock=False):
        self.sim, self.substeps = build_plant(params)
        self.kind = self.sim.model.kind
        self.topic = TOPICS[self.kind][0]     # named in the log lines
        self.lockstep, self.keep_clock = lockstep, keep_clock
        self.cmd = 0.0
        self.last_cmd_time = None
        self.starved = False
        self.answered = True          # lockstep: a command came after the last state
        self.waiting_since = None     # lockstep: when the wait for that command began
        self.reset_pending = False    # reset, no state published since
        self.stamp = 0
        self.restart_clock(now_ns)

    def rebuild(self, params):
        """A new plant from changed build parameters (raises ValueError, the old plant kept)."""
        sim, substeps = build_plant(params)
        if sim.model.kind != self.kind:
            raise ValueError(f'model {sim.model.name} is {KIND_NAMES[sim.model.kind]} plant; this node serves '
                             f'{KIND_NAMES[self.kind]} plant (its topics are fixed at start)')
        self.sim, self.substeps = sim, substeps

    def set_rate(self, rate_hz, now_ns):
        self.substeps = max(1, int(round(1.0 / rate_hz / self.sim.Ts)))
        self.restart_clock(now_ns)

    def restart_clock(self, now_ns):
        # Stamps are the simulated sample times, anchored to the clock at start or reset, so a
        # recording has exactly uniform samples whatever the timer's jitter on a loaded machine.
        # They never go back: in lockstep the simulated time may lag the wall clock. On /clock
        # (keep_clock) the time goes on from the last state: a jump would trip every
        # use_sim_time timeout at once.
        self.t0_ns = self.stamp if (self.keep_clock and self.stamp) else max(now_ns, self.stamp + 1)
        self.stamp = self.t0_ns       # the (unpublished) state the first step starts from
        self.ticks = 0

    def command(self, value, now):
        """A command arrives (% or V). Returns (log level, line) or None; a refused one changes
        nothing."""
        if not math.isfinite(value):
            return 'warn', f'ignored non-finite {self.topic} {value}'
        if self.reset_pending:
            return None               # it answers a state from before the reset
        self.cmd, self.last_cmd_time, self.answered = float(value), now, True
        if self.starved:
            self.starved = False
            return 'info', f'{self.topic} is back'
        return None

    def reset(self, x0_values, now_ns):
        """Back to the initial state; 0 % until the first state after it. Returns that state."""
        x0 = initial_state(self.sim.model, x0_values)
        self.sim.reset(x0)
        self.cmd, self.answered, self.reset_pending = 0.0, True, True
        self.restart_clock(now_ns)
        return [float(v) for v in x0]

    def tick(self, now, timeout):
        """Step the plant one tick; returns (Step, log line or None), or (None, None) while a
        lockstep tick waits for its command."""
        if self.lockstep and not self.answered and now - self.waiting_since <= timeout:
            return None, None
        note = None
        if self.last_cmd_time is None or now - self.last_cmd_time > timeout:
            if not self.starved:
                note = f'no {self.topic} for {timeout} s: command zeroed'
                self.starved = True
            self.cmd = 0.0
        start = self.stamp
        for _ in range(self.substeps):
            y = self.sim.step(self.cmd)
        self.ticks += 1
        self.stamp = self.t0_ns + int(round(self.ticks * self.sim.Ts * self.substeps * 1e9))
        self.answered, self.waiting_since, self.reset_pending = False, now, False
        return Step(self.cmd, start, y, self.stamp), note
