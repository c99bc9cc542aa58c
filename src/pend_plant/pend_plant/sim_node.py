"""``plant_sim``: the cart-pole simulator as a ROS 2 node.

Publishes ``joint_states`` (sensor_msgs/JointState: ``cart`` position m / velocity m/s / effort N,
``pole`` position rad / velocity rad/s) every ``1/rate_hz`` s of wall time, advancing the plant
by the same simulated time. Subscribes ``pwm_cmd`` (std_msgs/Float64, % PWM). If no command
arrives for ``watchdog_timeout`` s the command is zeroed and a warning logged once per outage.

Stamped commands: before each step it publishes the command in force over that step twice, as
``pwm_applied`` (std_msgs/Float64, %, as the real firmware reports it) and as
``pwm_applied_stamped`` (sensor_msgs/JointState, joint ``cart``, effort = % PWM, header stamp = the
stamp of the state the step starts from): a recording pairs it with its state by stamp, whatever
the order the two topics arrive in.

Message stamps are the simulated sample times (start time + n * period), so recordings have uniform
samples. ``publish_clock``: the same simulated time on ``/clock`` (rosgraph_msgs/Clock), for nodes run
with ``use_sim_time``. ``lockstep``: each step waits for the pwm_cmd that answers the state just
published (at most ``watchdog_timeout`` s of wall time, then the step runs with 0 %): a closed loop
then has exactly one period of delay however loaded the machine is, and runs the same every time
(unless a wait times out: the late answer then acts over the next step, pwm_cmd carrying no stamp).

``paused`` (settable live): while true nothing steps or is published, so a script can reset the plant,
arm a controller and start an experiment at one simulated instant, then let the time run: with
``lockstep`` the run is then the same every time.

Service ``~/reset`` (std_srvs/Trigger) puts the plant back to ``initial_state``, its command to 0 %
until the first state after it is published (a command still on its way answers the plant before
the reset: dropped). Parameter changes
to the model, effects, noise or initial state rebuild the simulator and reset it.

The helicopter arm (``-p model:=cefetmg2024``, any model file with ``kind: arm``): one joint
``arm`` (position rad, velocity rad/s, effort = thrust torque about the pivot N*m), command topic
``voltage_cmd`` (std_msgs/Float64, V) and ``voltage_applied`` instead of pwm_cmd/pwm_applied;
``initial_state`` is (theta rad, thetadot rad/s, motor speed rad/s, current A), a negative first
entry (the cart default) meaning "at rest hanging"; ``noise_std[1]`` is the angle noise. Run it at
its sample time: ``-p rate_hz:=10.0 -p watchdog_timeout:=0.35``. See docs/helicopter.md.
"""
import math
import time

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from . import ros_run
from .effect_spec import parse_effect
from .model import load_model
from .ros_params import Param, declare, set_result
from .simulate import PlantSimulator, upright


# Topics of each plant kind: (command, applied command).
TOPICS = {'cartpole': ('pwm_cmd', 'pwm_applied'), 'arm': ('voltage_cmd', 'voltage_applied')}


def _initial_state(model, values):
    """The start state from the initial_state parameter; a negative first entry: the default."""
    x0 = np.array(values, dtype=float)
    if x0[0] < 0:
        if model.kind == 'arm':
            x0 = np.zeros(4)   # at rest, hanging, motor stopped
        else:
            x0[0] = upright(model)[0]   # mid-rail
    return x0


def _plant(model, x0, noise, seed):
    """The simulator of the model's plant kind."""
    if model.kind == 'arm':
        from .arm import ArmSimulator
        return ArmSimulator(model, x0, noise=noise[1], seed=seed)
    return PlantSimulator(model, x0, noise=noise, seed=seed)


def _joint_state(sim, y, msg):
    """Fill a JointState with the measurement y of the simulator's plant."""
    if sim.model.kind == 'arm':
        p, w = sim.model.plant, sim.state[2]
        msg.name = ['arm']
        msg.position, msg.velocity = [float(y[0])], [float(y[1])]
        msg.effort = [float(p.thrust_coefficient * p.arm_length * w * abs(w))]
        return msg
    msg.name = ['cart', 'pole']
    msg.position = [float(y[0]), float(y[2])]
    msg.velocity = [float(y[1]), float(y[3])]
    msg.effort = [float(sim.force), 0.0]
    return msg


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


class PlantSim(Node):
    def __init__(self):
        super().__init__('plant_sim')
        declare(self, PARAMS)
        self._lockstep = self.get_parameter('lockstep').value
        self._sim = self._build()
        self._cmd = 0.0
        self._last_cmd_time = None
        self._starved = False
        self._answered = True         # lockstep: a pwm_cmd came after the last state
        self._waiting_since = None    # lockstep: wall time the wait for that command began
        self._reset_pending = False   # reset, no state published since: commands answer the old plant
        self._stamp = 0
        self._pub = self.create_publisher(JointState, 'joint_states', 100)  # slow readers catch up
        self._kind = self._sim.model.kind
        self._cmd_topic, applied = TOPICS[self._kind]
        self._pub_applied = self.create_publisher(Float64, applied, 100)
        self._pub_stamped = self.create_publisher(JointState, applied + '_stamped', 100)
        self._pub_clock = (self.create_publisher(Clock, '/clock', 10)
                           if self.get_parameter('publish_clock').value else None)
        self.create_subscription(Float64, self._cmd_topic, self._on_cmd, 10)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._on_params)
        self._restart_clock()
        self._timer = self.create_timer(1.0 / self.get_parameter('rate_hz').value, self._tick)
        self.get_logger().info(f'plant_sim running model {self._sim.model.name} '
                               f'with effects {[e.id for e in self._sim.model.effects]}'
                               + (' in lockstep' if self._lockstep else ''))

    def _build(self, overrides=None):
        p = {name: self.get_parameter(name).value
             for name in ('model', 'effects', 'initial_state', 'noise_std', 'seed', 'rate_hz')}
        p.update(overrides or {})
        model = load_model(p['model'])
        model = model.with_effects(*[parse_effect(s, model.make_effect) for s in p['effects'] if s.strip()])
        x0 = np.array(p['initial_state'], dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise ValueError('initial_state must be 4 finite numbers')
        noise = tuple(float(v) for v in p['noise_std'])
        if len(noise) != 2 or min(noise) < 0 or not all(map(math.isfinite, noise)):
            raise ValueError('noise_std must be two finite, non-negative numbers')
        if getattr(self, '_kind', model.kind) != model.kind:
            raise ValueError(f'model {model.name} is a {model.kind} plant; this node serves a '
                             f'{self._kind} plant (its topics are fixed at start)')
        period = 1.0 / p['rate_hz']
        self._substeps = max(1, int(round(period / model.plant.sample_time)))
        return _plant(model, _initial_state(model, x0), noise, int(p['seed']))

    def _on_params(self, params):
        overrides = {p.name: p.value for p in params}
        if set(overrides) & {'model', 'effects', 'initial_state', 'noise_std', 'seed'}:
            try:
                self._sim = self._build(overrides)
            except (ValueError, TypeError) as exc:
                return set_result(str(exc))
            self.get_logger().info(f'rebuilt simulator: {self._sim.model.name}, '
                                   f'effects {[e.id for e in self._sim.model.effects]}')
        if 'rate_hz' in overrides:
            self._timer.timer_period_ns = int(1e9 / overrides['rate_hz'])
            self._substeps = max(1, int(round(1.0 / overrides['rate_hz'] / self._sim.Ts)))
            self._restart_clock()
        return set_result(None)

    def _restart_clock(self):
        # Stamps are the simulated sample times, anchored to the clock at start or reset, so a
        # recording has exactly uniform samples whatever the timer's jitter on a loaded machine.
        # They never go back: in lockstep the simulated time may lag the wall clock. On /clock the
        # time goes on from the last state (a jump would trip every use_sim_time timeout at once).
        if self._pub_clock is not None and self._stamp:
            self._t0_ns = self._stamp
        else:
            self._t0_ns = max(self.get_clock().now().nanoseconds, self._stamp + 1)
        self._stamp = self._t0_ns     # the (unpublished) state the first step starts from
        self._ticks = 0

    def _on_cmd(self, msg):
        if not math.isfinite(msg.data):
            self.get_logger().warn(f'ignored non-finite {self._cmd_topic} {msg.data}')
            return
        if self._reset_pending:
            return                    # it answers a state from before the reset
        self._cmd = msg.data
        self._last_cmd_time = time.monotonic()
        self._answered = True
        if self._starved:
            self.get_logger().info(f'{self._cmd_topic} is back')
            self._starved = False

    def _on_reset(self, request, response):
        self._sim.reset(np.array(self._sim_x0()))
        # the first step starts from the reset state with 0 %; a command still on its way answers
        # the plant before the reset and is dropped (in lockstep the run is then the same whenever
        # it lands)
        self._cmd, self._answered, self._reset_pending = 0.0, True, True
        self._restart_clock()
        response.success = True
        response.message = f'plant reset to {self._sim_x0()}'
        return response

    def _sim_x0(self):
        return [float(v) for v in _initial_state(self._sim.model,
                                                 self.get_parameter('initial_state').value)]

    def _tick(self):
        if self.get_parameter('paused').value:
            return
        now = time.monotonic()
        timeout = self.get_parameter('watchdog_timeout').value
        if self._lockstep and not self._answered and now - self._waiting_since <= timeout:
            return                    # the answer to the last state is not in yet: wait for it
        if self._last_cmd_time is None or now - self._last_cmd_time > timeout:
            if not self._starved:
                self.get_logger().warn(f'no {self._cmd_topic} for {timeout} s: command zeroed')
                self._starved = True
            self._cmd = 0.0
        # The command in force over the coming period, sent between the state before it and the
        # state after it (pwm_applied), and stamped with the state it starts from
        # (pwm_applied_stamped): what a recording pairs with each sample.
        self._pub_applied.publish(Float64(data=float(self._cmd)))
        applied = JointState(name=['arm' if self._kind == 'arm' else 'cart'], effort=[float(self._cmd)])
        applied.header.stamp.sec, applied.header.stamp.nanosec = divmod(self._stamp, 1_000_000_000)
        self._pub_stamped.publish(applied)
        for _ in range(self._substeps):
            y = self._sim.step(self._cmd)
        self._ticks += 1
        self._stamp = self._t0_ns + int(round(self._ticks * self._sim.Ts * self._substeps * 1e9))
        msg = _joint_state(self._sim, y, JointState())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self._stamp, 1_000_000_000)
        if self._pub_clock is not None:
            self._pub_clock.publish(Clock(clock=msg.header.stamp))
        self._answered, self._waiting_since, self._reset_pending = False, time.monotonic(), False
        self._pub.publish(msg)


def main(args=None):
    ros_run.run(PlantSim, args=args, name='plant_sim')


if __name__ == '__main__':
    main()
