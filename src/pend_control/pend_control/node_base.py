"""What every controller node shares: topics, parameters, services, safety and diagnostics.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState, joints ``cart`` m and ``pole`` rad,
velocities from ``velocity``; sensor-data QoS, depth 1: only the newest state counts) and ``setpoint`` (std_msgs/Float64, cart position in m); publishes
``pwm_cmd`` (std_msgs/Float64, % PWM) once per state message, the same command as
``pwm_cmd_stamped`` (sensor_msgs/JointState, joint ``cart``, effort = % PWM, header stamp = the stamp of
the state it answers; the last state's for a 0 % sent on a trip or disable: what the identifier
pairs it with), and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 2 Hz and on every change of
state.

Services: ``~/enable`` (std_srvs/SetBool) starts or stops control; ``~/reset`` (std_srvs/Trigger)
clears the controller's memory and a trip. The node starts disabled and publishes 0 % until
enabled. Leaving the operating limits, ``state_timeout`` s without a state message, a non-finite
state or, while running, a state whose header stamp jumps more than ``max_state_age`` s away from
the stream's (a replayed bag or a second publisher mixed into the live one) trips control (0 % PWM at once), logs the reason and
reports it as ERROR on /diagnostics (:class:`pend_control.supervisor.Supervisor`). A trip latches:
``~/enable`` is refused until ``~/reset``. SIGINT and SIGTERM publish a final 0 % before the node
exits (:func:`run`).

Parameters (all declared with descriptors and ranges; changes apply live, without resetting the
controller or the plant; NaN, inf, wrong types and out-of-range values are refused with a reason):
the controller's own (see each node) plus ``u_max`` (% PWM), ``state_timeout`` (s),
``max_state_age`` (s), ``cart_min``/``cart_max`` (m), ``theta_max`` (rad, at most the 36 deg of
the firmware's checkLimits()), and the read-only ``model``.

The node maps topics, parameters and services onto its ROS-free core,
:class:`pend_control.control_loop.CartPoleLoop`, through the mapping it shares with the helicopter
arm's nodes (:class:`pend_control.supervised_node.SupervisedNode`).
"""
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pend_plant import ros_run

from .control_loop import CartPoleLoop, Spec
from .supervised_node import STATE_QOS, SupervisedNode


class ControllerNode(SupervisedNode):
    """A cart-pole controller node (see the module's docstring); subclasses as for
    :class:`SupervisedNode`."""

    loop_class, hardware_id, watchdog_period = CartPoleLoop, 'cartpole', 0.01
    model_default, model_text = 'utfpr2022', 'model the controller is designed on (shipped name or YAML path)'

    def connect(self):
        self._pub = self.create_publisher(Float64, 'pwm_cmd', 10)
        self._pub_stamped = self.create_publisher(JointState, 'pwm_cmd_stamped', 10)
        self._stamp = None       # header stamp of the last state received
        # Created first: when a set-point and a state wait together, the executor takes them in
        # this order, so the state is answered with the set-point sent before it (the identifier
        # sends each one a sample ahead): the same command every run.
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)
        self.create_subscription(JointState, 'joint_states', self._on_state, STATE_QOS)

    def _on_state(self, msg):
        try:
            i, j = msg.name.index('cart'), msg.name.index('pole')
            meas = (msg.position[i], msg.velocity[i], msg.position[j], msg.velocity[j])
        except (ValueError, IndexError):
            self.get_logger().warn('joint_states without cart and pole positions and velocities',
                                   throttle_duration_sec=2.0)
            return
        self._stamp = msg.header.stamp
        u, why = self.loop.answer(self._now(), meas, msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        if why:
            self._tripped(why)
        if u is not None:
            self._send(u)

    def _send(self, u):
        self._pub.publish(Float64(data=u))
        if not self._pub_stamped.get_subscription_count():
            return               # nobody listens (e.g. on the real plant): no second message per cycle
        cmd = JointState(name=['cart'], effort=[float(u)])
        cmd.header.stamp = self._stamp if self._stamp is not None else self.get_clock().now().to_msg()
        self._pub_stamped.publish(cmd)

    def stop_motor(self):
        """Publish 0 % and wait (briefly) until the subscribers have it: the last word to the
        motor must not be lost in the shutdown."""
        self.loop.supervisor.disable('node shutting down')
        try:
            self._send(0.0)
            self._pub.wait_for_all_acked(Duration(seconds=0.5))
            self.get_logger().info('shutting down: published pwm_cmd 0 %')
        except Exception as exc:   # never hide it: the bridge's command_timeout is the fallback
            print(f'{self.get_name()}: could not publish the final 0 %: {exc}', flush=True)


def run(node_class, args=None):
    """Spin a controller node; SIGINT/SIGTERM end it with a final 0 % on ``pwm_cmd``
    (:func:`pend_plant.ros_run.run`: the context stays valid until ``stop_motor`` ran)."""
    ros_run.run(node_class, lambda node: node.stop_motor(), args=args, name=node_class.__name__)


__all__ = ['ControllerNode', 'Spec', 'run']
