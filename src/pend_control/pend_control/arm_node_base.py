"""What the helicopter-arm controller nodes share: the cart-pole nodes' conventions on the arm.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState, joint ``arm``: position rad, velocity
rad/s; sensor-data QoS, depth 1, as the cart-pole's: only the newest state counts) and ``setpoint``
(std_msgs/Float64, arm angle in rad); publishes ``voltage_cmd`` (std_msgs/Float64, V) once per
state message, and ``/diagnostics`` at 2 Hz and on every change.

Services: ``~/enable`` (std_srvs/SetBool), ``~/reset`` (std_srvs/Trigger), as for the cart-pole
(:mod:`pend_control.node_base`): the node starts disabled and sends 0 V; leaving
[``theta_min``, ``theta_max``] or ``state_timeout`` s without a state message stops control
(0 V), latched until ``~/reset``; without a setpoint message the arm holds the angle it had when
enabled. Parameters use the same :class:`~pend_control.control_loop.Spec` descriptors and checks:
the controller's own plus ``u_min``/``u_max`` (V, the document's 0-8.5 V), ``state_timeout``
(s), ``theta_min``/``theta_max`` (rad) and the read-only ``model`` (default cefetmg2024).

The node maps topics onto its ROS-free core, :class:`pend_control.control_loop.ArmLoop`, through
the mapping it shares with the cart-pole's nodes (:class:`pend_control.supervised_node.SupervisedNode`).
"""
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from .control_loop import ArmLoop, Spec
from .node_base import run
from .supervised_node import STATE_QOS, SupervisedNode
from .supervisor import ArmLimits, ArmSupervisor


class ArmControllerNode(SupervisedNode):
    """Subclasses set ``kind`` and define ``specs(model)``, ``build(model, values)`` and
    ``apply(controller, name, value)`` (raise ValueError to refuse), as for the cart-pole."""

    loop_class, hardware_id, watchdog_period = ArmLoop, 'helicopter_arm', 0.02
    model_default = 'cefetmg2024'
    model_text = 'arm model the controller is designed on (shipped name or YAML path)'

    def connect(self):
        self._pub = self.create_publisher(Float64, 'voltage_cmd', 10)
        self.create_subscription(JointState, 'joint_states', self._on_state, STATE_QOS)
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)

    def _on_state(self, msg):
        try:
            i = msg.name.index('arm')
            meas = (msg.position[i], msg.velocity[i])
        except (ValueError, IndexError):
            self.get_logger().warn('joint_states without the arm position and velocity',
                                   throttle_duration_sec=2.0)
            return
        u, why = self.loop.answer(self._now(), meas)
        if why:
            self._tripped(why)
        self._send(u)

    def _send(self, u):
        self._pub.publish(Float64(data=u))

    def stop_motor(self):
        try:
            self._pub.publish(Float64(data=0.0))
        except Exception:   # context already shut down
            pass


__all__ = ['ArmControllerNode', 'ArmLimits', 'ArmSupervisor', 'Spec', 'run']
