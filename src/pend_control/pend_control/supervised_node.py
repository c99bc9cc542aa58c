"""What every controller node shares, whatever the plant: parameters, services, watchdog, diagnostics.

:class:`SupervisedNode` maps the read-only ``model``, the controller's parameters and the shared
ones (``loop_class.shared_specs``, declared with descriptors and ranges, changed live), the
services ``~/enable`` (std_srvs/SetBool) and ``~/reset`` (std_srvs/Trigger), the state watchdog and
``/diagnostics`` (diagnostic_msgs/DiagnosticArray, at 2 Hz and on every change of state) onto a
ROS-free loop (:mod:`pend_control.control_loop`). The plant's topics are its subclasses':
:class:`pend_control.node_base.ControllerNode` (cart-pole, % PWM) and
:class:`pend_control.arm_node_base.ArmControllerNode` (helicopter arm, V).
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from std_srvs.srv import SetBool, Trigger

from pend_plant.model import load_model
from pend_plant.ros_params import describe, set_result


STATE_QOS = QoSProfile(**{k: getattr(qos_profile_sensor_data, k) for k in ('history', 'reliability', 'durability')},
                       depth=1)
"""The ``joint_states`` subscription of every controller: sensor-data QoS, depth 1. Only the newest
state matters to a controller: a queue would feed a stalled one old states late, and it would answer
each with a stale command."""


def descriptor(spec):
    """The ParameterDescriptor of a :class:`~pend_control.control_loop.Spec` (a double in its range)."""
    d = describe(spec.description, lo=spec.lo, hi=spec.hi)
    d.name, d.type = spec.name, ParameterType.PARAMETER_DOUBLE
    return d


class SupervisedNode(Node):
    """A controller node on a ``loop_class`` (:mod:`pend_control.control_loop`).

    Subclasses set ``kind`` and define ``specs(model)`` -> list of
    :class:`~pend_control.control_loop.Spec` (the controller's parameters), ``build(model,
    values)`` -> the controller, ``apply(controller, name, value)`` for a live change (raise
    ValueError to refuse it); the plant's subclass defines ``connect()`` (its command publisher and
    subscriptions, in the order the executor should take them), ``_on_state`` and ``_send(u)``,
    and sets ``loop_class``, ``hardware_id``, ``watchdog_period`` (s) and the ``model``
    parameter's default and description."""

    kind = None
    loop_class = model_default = model_text = hardware_id = watchdog_period = None

    def __init__(self, name):
        super().__init__(name)
        self.declare_parameter('model', self.model_default, describe(self.model_text, read_only=True))
        self.model = load_model(self.get_parameter('model').value)
        self.loop_class.check_model(self.model)
        self.declare_startup_parameters()
        specs = {s.name: s for s in self.specs(self.model) + self.loop_class.shared_specs(self.model)}
        values = {s.name: s.check(self.declare_parameter(s.name, s.default, descriptor(s)).value)
                  for s in specs.values()}
        self.loop = self.loop_class(specs, values, self.build(self.model, values), self.apply)
        self.add_on_set_parameters_callback(self._on_params)
        self.connect()
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(self.watchdog_period, self._watchdog)
        self.create_timer(0.5, self._publish_diagnostics)
        self.get_logger().info(f'{self.kind} on model {self.model.name}: disabled, '
                               f'call {self.get_fully_qualified_name()}/enable')

    @property
    def controller(self):
        return self.loop.controller

    @controller.setter
    def controller(self, controller):       # a redesign may replace it (arm_state_feedback)
        self.loop.controller = controller

    def declare_startup_parameters(self):
        """Declare read-only parameters needed before the gains (e.g. a preset)."""

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_params(self, params):
        return set_result(self.loop.change([(p.name, p.value) for p in params], self.get_logger().info))

    def _on_setpoint(self, msg):
        refused = self.loop.set_setpoint(msg.data)
        if refused:
            self.get_logger().warn(refused)

    def _on_enable(self, request, response):
        if request.data:
            ok, message = self.loop.enable(self._now())
        else:
            ok, message = self.loop.disable()
            self._send(0.0)
        if ok:
            self.get_logger().info(message)
        else:
            self.get_logger().warn(message)
        self._publish_diagnostics()
        response.success, response.message = ok, message
        return response

    def _on_reset(self, request, response):
        response.success, response.message = True, self.loop.reset()
        self._publish_diagnostics()
        return response

    def _watchdog(self):
        why = self.loop.check_timeout(self._now())
        if why:
            self._tripped(why)

    def _tripped(self, why):
        self._send(0.0)
        self.get_logger().error(f'control stopped: {why}')
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        tripped, message, values = self.loop.diagnostics()
        status = DiagnosticStatus(name=f'{self.get_name()}: {self.kind}', hardware_id=self.hardware_id,
                                  message=message, values=[KeyValue(key=k, value=v) for k, v in values])
        status.level = DiagnosticStatus.ERROR if tripped else DiagnosticStatus.OK
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)


__all__ = ['SupervisedNode', 'descriptor']
