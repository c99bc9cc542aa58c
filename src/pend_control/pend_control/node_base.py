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
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_plant.limits import OperatingLimits
from pend_plant import ros_run
from pend_plant.model import load_model
from pend_plant.ros_params import describe

from .supervisor import TRIPPED, Supervisor


class Spec:
    """A floating-point parameter: name, default, [lo, hi], unit and meaning."""

    def __init__(self, name, default, lo, hi, doc, unit='', why=''):
        self.name, self.default, self.lo, self.hi, self.doc, self.unit = (
            name, float(default), float(lo), float(hi), doc, unit)
        self.why = why          # the reason of the range, said when a value is refused

    def descriptor(self):
        d = describe((f'{self.doc} [{self.unit}]' if self.unit else self.doc)
                     + (f' ({self.why})' if self.why else ''), lo=self.lo, hi=self.hi)
        d.name, d.type = self.name, ParameterType.PARAMETER_DOUBLE
        return d

    def check(self, value):
        """The value as float, or raise ValueError with the reason."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{self.name} must be a double, got {type(value).__name__} {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f'{self.name} = {value} is not finite')
        if not self.lo <= value <= self.hi:
            raise ValueError(f'{self.name} = {value} is outside [{self.lo}, {self.hi}] {self.unit}'
                             + (f': {self.why}' if self.why else ''))
        return value


class ControllerNode(Node):
    """Subclasses set ``kind`` and define ``specs(model)`` -> list of :class:`Spec` (the
    controller's parameters), ``build(model, values)`` -> the controller, and
    ``apply(controller, name, value)`` for a live change (raise ValueError to refuse it)."""

    kind = None

    def __init__(self, name):
        super().__init__(name)
        self.declare_parameter('model', 'utfpr2022', describe(
            'model the controller is designed on (shipped name or YAML path)',
            read_only=True))
        self.model = load_model(self.get_parameter('model').value)
        self.declare_startup_parameters()
        rail = self.model.plant.rail_length
        limits = OperatingLimits.for_rail(rail if rail > 0 else 0.866)
        self._specs = {s.name: s for s in self.specs(self.model) + [
            Spec('u_max', 70.0, 1.0, 100.0, 'output limit (the thesis firmware used 70)', '% PWM'),
            Spec('state_timeout', 0.1, 0.005, 10.0, 'joint_states silence that stops control', 's'),
            Spec('max_state_age', 0.5, 0.01, 10.0, 'while running, a state stamped this much '
                 'further from the clock than the last one trips control (replayed data)', 's'),
            Spec('cart_min', limits.cart_min, 0.0, max(rail, 0.866), 'lowest cart position', 'm'),
            Spec('cart_max', limits.cart_max, 0.0, max(rail, 0.866), 'highest cart position', 'm'),
            Spec('theta_max', limits.theta_max, 0.01, limits.theta_max, 'largest |theta|', 'rad',
                 why='beyond the firmware\'s +-36 deg checkLimits() the pole cannot be caught')]}
        values = {}
        for spec in self._specs.values():
            values[spec.name] = spec.check(self.declare_parameter(
                spec.name, spec.default, spec.descriptor()).value)
        self.controller = self.build(self.model, values)
        self.supervisor = Supervisor(OperatingLimits(values['cart_min'], values['cart_max'],
                                                     values['theta_max']), values['state_timeout'])
        self.setpoint = None
        self._enable_x = None
        self._last_state = None
        self.max_state_age = values['max_state_age']
        self._lag = 0.0          # clock minus stamp of the last accepted state, s
        self.rejected_states = 0
        self.add_on_set_parameters_callback(self._on_params)
        self._pub = self.create_publisher(Float64, 'pwm_cmd', 10)
        self._pub_stamped = self.create_publisher(JointState, 'pwm_cmd_stamped', 10)
        self._stamp = None       # header stamp of the last state received
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Created first: when a set-point and a state wait together, the executor takes them in
        # this order, so the state is answered with the set-point sent before it (the identifier
        # sends each one a sample ahead): the same command every run.
        self.create_subscription(Float64, 'setpoint', self._on_setpoint, 10)
        # only the newest state matters to a controller: a queue would feed it old states late
        self.create_subscription(JointState, 'joint_states', self._on_state,
                                 QoSProfile(**{**_qos_fields(qos_profile_sensor_data), 'depth': 1}))
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(0.01, self._watchdog)
        self.create_timer(0.5, self._publish_diagnostics)
        self.get_logger().info(f'{self.kind} on model {self.model.name}: disabled, '
                               f'call {self.get_fully_qualified_name()}/enable')

    # --- for subclasses ----------------------------------------------------------------------
    def declare_startup_parameters(self):
        """Declare read-only parameters needed before the gains (e.g. a preset)."""

    # --- callbacks ---------------------------------------------------------------------------
    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_params(self, params):
        checked = []
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                if p.name in ('model', 'preset', 'use_sim_time'):
                    continue
                return SetParametersResult(successful=False, reason=f'unknown parameter {p.name}')
            try:
                checked.append((p.name, spec.check(p.value)))
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        limits = self.supervisor.limits
        new = {'cart_min': limits.cart_min, 'cart_max': limits.cart_max,
               'theta_max': limits.theta_max}
        new.update({n: v for n, v in checked if n in new})
        if new['cart_min'] >= new['cart_max']:
            return SetParametersResult(successful=False, reason='cart_min must be below cart_max')
        for name, value in checked:
            try:
                if name == 'state_timeout':
                    self.supervisor.set_timeout(value)
                elif name == 'max_state_age':
                    self.max_state_age = value
                elif name not in new:
                    self.apply(self.controller, name, value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self.get_logger().info(f'{name} = {value}')
        self.supervisor.limits = OperatingLimits(new['cart_min'], new['cart_max'], new['theta_max'])
        return SetParametersResult(successful=True)

    def _on_state(self, msg):
        try:
            i, j = msg.name.index('cart'), msg.name.index('pole')
            meas = (msg.position[i], msg.velocity[i], msg.position[j], msg.velocity[j])
        except (ValueError, IndexError):
            self.get_logger().warn('joint_states without cart and pole positions and velocities',
                                   throttle_duration_sec=2.0)
            return
        now = self._now()
        self._stamp = msg.header.stamp
        lag = now - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        if self.supervisor.running and not abs(lag - self._lag) <= self.max_state_age:
            # A state whose stamp jumps away from the stream's: a replayed bag or a second
            # publisher mixed into the live one. Acting on it would steer the real plant with the
            # past. (The lag itself is learned while disabled: plant_sim's simulated stamps fall
            # behind the clock on a loaded machine, by a slowly growing amount.)
            self.rejected_states += 1
            why = (f'state stamped {lag - self._lag:+.3f} s away from the stream (max_state_age '
                   f'{self.max_state_age} s): replayed or stale data')
            self.supervisor.trip(why)
            self._tripped(why)
            return
        self._lag = lag
        self._last_state = meas
        why = self.supervisor.observe(now, meas)
        if why:
            self._tripped(why)
        u = 0.0
        if self.supervisor.running:
            sp = self.setpoint if self.setpoint is not None else self._enable_x
            u = self.supervisor.command(self.controller.step(meas, sp))
        self._send(u)

    def _send(self, u):
        self._pub.publish(Float64(data=u))
        if not self._pub_stamped.get_subscription_count():
            return               # nobody listens (e.g. on the real plant): no second message per cycle
        cmd = JointState(name=['cart'], effort=[float(u)])
        cmd.header.stamp = self._stamp if self._stamp is not None else self.get_clock().now().to_msg()
        self._pub_stamped.publish(cmd)

    def _on_setpoint(self, msg):
        x = msg.data
        lim = self.supervisor.limits
        if not (math.isfinite(x) and lim.cart_min <= x <= lim.cart_max):
            self.get_logger().warn(f'refused setpoint {x} m: outside [{lim.cart_min:.4f}, '
                                   f'{lim.cart_max:.4f}] m')
            return
        self.setpoint = float(x)

    def _on_enable(self, request, response):
        if request.data:
            ok, message = self.supervisor.enable(self._now())
            if ok:
                self.controller.reset()
                self._enable_x = self.supervisor.last_measurement[0]
        else:
            ok, message = self.supervisor.disable()
            self._send(0.0)
        if ok:
            self.get_logger().info(message)
        else:
            self.get_logger().warn(message)
        self._publish_diagnostics()
        response.success, response.message = ok, message
        return response

    def _on_reset(self, request, response):
        self.controller.reset()
        if self.supervisor.state == TRIPPED:
            self.supervisor.disable('trip cleared by reset; control disabled (call enable)')
        response.success = True
        response.message = f'controller reset; {self.supervisor.reason}'
        self._publish_diagnostics()
        return response

    def _watchdog(self):
        why = self.supervisor.check_timeout(self._now())
        if why:
            self._tripped(why)

    def _tripped(self, why):
        self._send(0.0)
        self.get_logger().error(f'control stopped: {why}')
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        sup = self.supervisor
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: {self.kind}'
        status.hardware_id = 'cartpole'
        status.level = DiagnosticStatus.ERROR if sup.state == TRIPPED else DiagnosticStatus.OK
        status.message = sup.reason
        status.values = [KeyValue(key='state', value=sup.state),
                         KeyValue(key='setpoint_m', value=str(self.setpoint)),
                         KeyValue(key='rejected_states', value=str(self.rejected_states)),
                         KeyValue(key='last_state', value=str(self._last_state))]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag.publish(msg)

    def stop_motor(self):
        """Publish 0 % and wait (briefly) until the subscribers have it: the last word to the
        motor must not be lost in the shutdown."""
        self.supervisor.disable('node shutting down')
        try:
            self._send(0.0)
            self._pub.wait_for_all_acked(Duration(seconds=0.5))
            self.get_logger().info('shutting down: published pwm_cmd 0 %')
        except Exception as exc:   # never hide it: the bridge's command_timeout is the fallback
            print(f'{self.get_name()}: could not publish the final 0 %: {exc}', flush=True)


def _qos_fields(profile):
    return {k: getattr(profile, k) for k in ('history', 'reliability', 'durability')}


def run(node_class, args=None):
    """Spin a controller node; SIGINT/SIGTERM end it with a final 0 % on ``pwm_cmd``
    (:func:`pend_plant.ros_run.run`: the context stays valid until ``stop_motor`` ran)."""
    ros_run.run(node_class, lambda node: node.stop_motor(), args=args, name=node_class.__name__)


__all__ = ['ControllerNode', 'Spec', 'run']
