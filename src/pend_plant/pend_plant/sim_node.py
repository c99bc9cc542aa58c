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

The node maps topics, parameters and the service onto its ROS-free core, :mod:`pend_plant.sim_loop`.

The helicopter arm (``-p model:=cefetmg2024``, any model file with ``kind: arm``): one joint
``arm`` (position rad, velocity rad/s, effort = thrust torque about the pivot N*m), command topic
``voltage_cmd`` (std_msgs/Float64, V) and ``voltage_applied`` instead of pwm_cmd/pwm_applied;
``initial_state`` is (theta rad, thetadot rad/s, motor speed rad/s, current A), a negative first
entry (the cart default) meaning "at rest hanging"; ``noise_std[1]`` is the angle noise. Run it at
its sample time: ``-p rate_hz:=10.0 -p watchdog_timeout:=0.35``. See docs/helicopter.md.
"""
import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from . import ros_run
from .ros_params import declare, set_result
from .sim_loop import BUILD_PARAMS, PARAMS, TOPICS, SimLoop, joint_values

def _stamped(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return msg


class PlantSim(Node):
    def __init__(self):
        super().__init__('plant_sim')
        declare(self, PARAMS)
        self._loop = SimLoop(self._params(), self._now_ns(), lockstep=self._param('lockstep'),
                             keep_clock=self._param('publish_clock'))
        kind = self._loop.kind
        self._cmd_topic, applied = TOPICS[kind]
        self._applied_joint = 'arm' if kind == 'arm' else 'cart'
        self._pub = self.create_publisher(JointState, 'joint_states', 100)  # slow readers catch up
        self._pub_applied = self.create_publisher(Float64, applied, 100)
        self._pub_stamped = self.create_publisher(JointState, applied + '_stamped', 100)
        self._pub_clock = self.create_publisher(Clock, '/clock', 10) if self._param('publish_clock') else None
        self.create_subscription(Float64, self._cmd_topic, self._on_cmd, 10)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.add_on_set_parameters_callback(self._on_params)
        self._timer = self.create_timer(1.0 / self._param('rate_hz'), self._tick)
        model = self._loop.sim.model
        self.get_logger().info(f'plant_sim running model {model.name} with effects '
                               f'{[e.id for e in model.effects]}' + (' in lockstep' if self._loop.lockstep else ''))

    def _param(self, name):
        return self.get_parameter(name).value

    def _params(self, overrides=None):
        return {**{name: self._param(name) for name in BUILD_PARAMS}, **(overrides or {})}

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    def _on_params(self, params):
        overrides = {p.name: p.value for p in params}
        if set(overrides) & set(BUILD_PARAMS[:5]):
            try:
                self._loop.rebuild(self._params(overrides))
            except (ValueError, TypeError) as exc:
                return set_result(str(exc))
            m = self._loop.sim.model
            self.get_logger().info(f'rebuilt simulator: {m.name}, effects {[e.id for e in m.effects]}')
        if 'rate_hz' in overrides:
            self._timer.timer_period_ns = int(1e9 / overrides['rate_hz'])
            self._loop.set_rate(overrides['rate_hz'], self._now_ns())
        return set_result(None)

    def _on_cmd(self, msg):
        note = self._loop.command(msg.data, time.monotonic())
        if note:
            getattr(self.get_logger(), note[0])(note[1])

    def _on_reset(self, request, response):
        x0 = self._loop.reset(self._param('initial_state'), self._now_ns())
        response.success, response.message = True, f'plant reset to {x0}'
        return response

    def _tick(self):
        if self._param('paused'):
            return
        step, note = self._loop.tick(time.monotonic(), self._param('watchdog_timeout'))
        if note:
            self.get_logger().warn(note)
        if step is None:
            return                    # lockstep: the answer to the last state is not in yet
        # The command in force over the step, sent between the state before it and the state
        # after it (pwm_applied), and stamped with the state it starts from (pwm_applied_stamped):
        # what a recording pairs with each sample.
        self._pub_applied.publish(Float64(data=step.command))
        self._pub_stamped.publish(_stamped(JointState(name=[self._applied_joint], effort=[step.command]),
                                           step.from_stamp))
        msg = JointState()
        msg.name, msg.position, msg.velocity, msg.effort = joint_values(self._loop.sim, step.y)
        _stamped(msg, step.stamp)
        if self._pub_clock is not None:
            self._pub_clock.publish(Clock(clock=msg.header.stamp))
        self._pub.publish(msg)


def main(args=None):
    ros_run.run(PlantSim, args=args, name='plant_sim')


if __name__ == '__main__':
    main()
