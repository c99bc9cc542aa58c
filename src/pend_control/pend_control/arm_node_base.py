"""What the helicopter-arm controller nodes share: the cart-pole nodes' conventions on the arm.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState, joint ``arm``: position rad, velocity
rad/s) and ``setpoint`` (std_msgs/Float64, arm angle in rad); publishes ``voltage_cmd``
(std_msgs/Float64, V) once per state message, and ``/diagnostics`` at 2 Hz and on every change.

Services: ``~/enable`` (std_srvs/SetBool), ``~/reset`` (std_srvs/Trigger), as for the cart-pole
(:mod:`pend_control.node_base`): the node starts disabled and sends 0 V; leaving
[``theta_min``, ``theta_max``] or ``state_timeout`` s without a state message stops control
(0 V), latched until ``~/reset``; without a setpoint message the arm holds the angle it had when
enabled. Parameters use the same :class:`~pend_control.node_base.Spec` descriptors and checks:
the controller's own plus ``u_min``/``u_max`` (V, the document's 0-8.5 V), ``state_timeout``
(s), ``theta_min``/``theta_max`` (rad) and the read-only ``model`` (default cefetmg2024).
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_plant.model import load_model
from pend_plant.ros_params import describe

from .node_base import Spec, run
from .supervisor import TRIPPED, Supervisor


LIMITS = ('theta_min', 'theta_max', 'u_min', 'u_max')


class ArmLimits:
    """Operating range of the arm angle, rad (the rig's stops are at +-90 deg)."""

    def __init__(self, theta_min, theta_max):
        self.theta_min, self.theta_max = float(theta_min), float(theta_max)

    def violation(self, theta, _unused=None):
        if not self.theta_min <= theta <= self.theta_max:
            return (f'arm at {math.degrees(theta):.1f} deg left [{math.degrees(self.theta_min):.1f}, '
                    f'{math.degrees(self.theta_max):.1f}] deg')
        return None


class ArmSupervisor(Supervisor):
    """The cart-pole's supervisor on an arm measurement (theta, thetadot): its limit checks read
    entries 0 and 2 of a cart-pole measurement, so the arm's is presented as (theta, thetadot,
    theta, thetadot) and :class:`ArmLimits` checks the angle."""

    def observe(self, now, measurement):
        return super().observe(now, tuple(measurement) * 2)


class ArmControllerNode(Node):
    """Subclasses set ``kind`` and define ``specs(model)``, ``build(model, values)`` and
    ``apply(controller, name, value)`` (raise ValueError to refuse), as for the cart-pole."""

    kind = None

    def __init__(self, name):
        super().__init__(name)
        self.declare_parameter('model', 'cefetmg2024', describe(
            'arm model the controller is designed on (shipped name or YAML path)',
            read_only=True))
        self.model = load_model(self.get_parameter('model').value)
        if self.model.kind != 'arm':
            raise ValueError(f'{self.model.name} is a {self.model.kind} model, not an arm')
        self._specs = {s.name: s for s in self.specs(self.model) + [
            Spec('u_min', 0.0, -12.0, 12.0, 'lowest voltage sent (the document: 0)', 'V'),
            Spec('u_max', 8.5, 0.0, 12.0, 'highest voltage sent (the document: 8.5)', 'V'),
            Spec('state_timeout', 0.35, 0.005, 10.0, 'joint_states silence that stops control', 's'),
            Spec('theta_min', math.radians(-10.0), -math.pi / 2, math.pi / 2, 'lowest arm angle', 'rad'),
            Spec('theta_max', math.radians(85.0), -math.pi / 2, math.pi / 2, 'highest arm angle', 'rad')]}
        values = {s.name: s.check(self.declare_parameter(s.name, s.default, s.descriptor()).value)
                  for s in self._specs.values()}
        self.controller = self.build(self.model, values)
        self.supervisor = ArmSupervisor(ArmLimits(values['theta_min'], values['theta_max']),
                                        values['state_timeout'])
        self.setpoint = None
        self._enable_theta = None
        self.add_on_set_parameters_callback(self._on_params)
        self._pub = self.create_publisher(Float64, 'voltage_cmd', 10)
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(JointState, 'joint_states', self._on_state, 10)
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(0.02, self._watchdog)
        self.create_timer(0.5, self._publish_diagnostics)
        self.get_logger().info(f'{self.kind} on model {self.model.name}: disabled, '
                               f'call {self.get_fully_qualified_name()}/enable')

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_params(self, params):
        checked = []
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                if p.name in ('model', 'use_sim_time'):
                    continue
                return SetParametersResult(successful=False, reason=f'unknown parameter {p.name}')
            try:
                checked.append((p.name, spec.check(p.value)))
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        lim = self.supervisor.limits
        new = {'theta_min': lim.theta_min, 'theta_max': lim.theta_max,
               'u_min': self.controller.u_min, 'u_max': self.controller.u_max}
        new.update((n, v) for n, v in checked if n in LIMITS)
        if new['theta_min'] >= new['theta_max'] or new['u_min'] >= new['u_max']:
            return SetParametersResult(successful=False, reason='a lower limit must be below its upper one')
        for name, value in checked:
            try:
                if name == 'state_timeout':
                    self.supervisor.set_timeout(value)
                elif name not in LIMITS:
                    self.apply(self.controller, name, value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.get_logger().info(f'{name} = {value}')
        self.controller.set_limits(new['u_min'], new['u_max'])
        self.supervisor.limits = ArmLimits(new['theta_min'], new['theta_max'])
        return SetParametersResult(successful=True)

    def _on_state(self, msg):
        try:
            i = msg.name.index('arm')
            meas = (msg.position[i], msg.velocity[i])
        except (ValueError, IndexError):
            self.get_logger().warn('joint_states without the arm position and velocity',
                                   throttle_duration_sec=2.0)
            return
        why = self.supervisor.observe(self._now(), meas)
        if why:
            self._tripped(why)
        u = 0.0
        if self.supervisor.running:
            sp = self.setpoint if self.setpoint is not None else self._enable_theta
            u = self.supervisor.command(self.controller.step(meas, sp))
        self._pub.publish(Float64(data=u))

    def _on_setpoint(self, msg):
        lim = self.supervisor.limits
        if not (math.isfinite(msg.data) and lim.theta_min <= msg.data <= lim.theta_max):
            self.get_logger().warn(f'refused setpoint {msg.data} rad: outside '
                                   f'[{lim.theta_min:.4f}, {lim.theta_max:.4f}] rad')
            return
        self.setpoint = float(msg.data)

    def _on_enable(self, request, response):
        if request.data:
            ok, message = self.supervisor.enable(self._now())
            if ok:
                self.controller.reset()
                self._enable_theta = self.supervisor.last_measurement[0]
        else:
            ok, message = self.supervisor.disable()
            self._pub.publish(Float64(data=0.0))
        (self.get_logger().info if ok else self.get_logger().warn)(message)
        self._publish_diagnostics()
        response.success, response.message = ok, message
        return response

    def _on_reset(self, request, response):
        self.controller.reset()
        if self.supervisor.state == TRIPPED:
            self.supervisor.disable('trip cleared by reset; control disabled (call enable)')
        response.success, response.message = True, f'controller reset; {self.supervisor.reason}'
        self._publish_diagnostics()
        return response

    def _watchdog(self):
        why = self.supervisor.check_timeout(self._now())
        if why:
            self._tripped(why)

    def _tripped(self, why):
        self._pub.publish(Float64(data=0.0))
        self.get_logger().error(f'control stopped: {why}')
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        sup = self.supervisor
        status = DiagnosticStatus(name=f'{self.get_name()}: {self.kind}', hardware_id='helicopter_arm',
                                  message=sup.reason)
        status.level = DiagnosticStatus.ERROR if sup.state == TRIPPED else DiagnosticStatus.OK
        status.values = [KeyValue(key='state', value=sup.state),
                         KeyValue(key='setpoint_rad', value=str(self.setpoint))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    def stop_motor(self):
        try:
            self._pub.publish(Float64(data=0.0))
        except Exception:   # context already shut down
            pass


__all__ = ['ArmControllerNode', 'ArmLimits', 'ArmSupervisor', 'run']
