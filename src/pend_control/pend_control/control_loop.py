"""The controller nodes' core, without ROS: parameters, set-point, enable, reset, and the command
that answers each state message.

The nodes (:mod:`pend_control.node_base` for the cart-pole, :mod:`pend_control.arm_node_base` for
the helicopter arm) map topics, parameters and services onto one of these loops; tests drive them
with plain numbers (``test/test_control_loop.py``).

:class:`Spec` is one floating-point parameter (default, range, unit, why the range) and its check.
:class:`ControlLoop` holds the controller, its :class:`~pend_control.supervisor.Supervisor`, the
set-point and the position held until one comes; :class:`CartPoleLoop` adds the cart-pole's
operating limits and the check of the states' stamps, :class:`ArmLoop` the arm's angle and
voltage limits.

Times are in s on the node's clock. Measurements: cart-pole (x m, xdot m/s, theta rad, thetadot
rad/s), set-point m; arm (theta rad, thetadot rad/s), set-point rad.
"""
import math

from pend_plant.limits import OperatingLimits

from .supervisor import TRIPPED, ArmLimits, ArmSupervisor, Supervisor


class Spec:
    """A floating-point parameter: name, default, [lo, hi], unit and meaning."""

    def __init__(self, name, default, lo, hi, doc, unit='', why=''):
        self.name, self.default, self.lo, self.hi, self.doc, self.unit = (
            name, float(default), float(lo), float(hi), doc, unit)
        self.why = why          # the reason of the range, said when a value is refused

    @property
    def description(self):
        """The text of its descriptor: the meaning, [the unit], (why the range)."""
        return ((f'{self.doc} [{self.unit}]' if self.unit else self.doc)
                + (f' ({self.why})' if self.why else ''))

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


class ControlLoop:
    """One controller behind its supervisor. ``specs``: {name: :class:`Spec`} of every live
    parameter; ``values``: their start values; ``apply(controller, name, value)``: the node's live
    change of one of the controller's own parameters (raises ValueError to refuse it).

    Subclasses give the plant's limits: ``_supervisor(values)``, ``limits()`` (the limit
    parameters in force, {name: value}), ``limits_refusal(new)``, ``set_limits(new)`` and
    ``setpoint_range()`` (lo, hi in ``unit``)."""

    ignored = ('model', 'use_sim_time')
    """Parameters the node declares that are not changed here (read-only, or rclpy's own)."""
    unit = ''

    def __init__(self, specs, values, controller, apply):
        self.specs, self.controller, self.apply = specs, controller, apply
        self.supervisor = self._supervisor(values)
        self.setpoint = None
        self.hold = None        # the position at enable: the set-point until a message brings one

    @classmethod
    def check_model(cls, model):
        """Raise ValueError if the loop cannot control ``model``'s plant."""

    def change(self, params, log):
        """Live parameter changes, ``params`` [(name, value)]: the refusal reason, or None once all
        are applied. Each is logged (``log(line)``) as it is applied; one the controller refuses
        ends the list there (those before it stay applied, the limits are left as they were)."""
        checked = []
        for name, value in params:
            spec = self.specs.get(name)
            if spec is None:
                if name in self.ignored:
                    continue
                return f'unknown parameter {name}'
            try:
                checked.append((name, spec.check(value)))
            except ValueError as exc:
                return str(exc)
        new = self.limits()
        new.update((n, v) for n, v in checked if n in new)
        reason = self.limits_refusal(new)
        if reason:
            return reason
        for name, value in checked:
            try:
                self._set(name, value, new)
            except ValueError as exc:
                return str(exc)
            log(f'{name} = {value}')
        self.set_limits(new)
        return None

    def _set(self, name, value, limits):
        if name == 'state_timeout':
            self.supervisor.set_timeout(value)
        elif name not in limits:            # the limits are set together, once all are checked
            self.apply(self.controller, name, value)

    def set_setpoint(self, x):
        """A set-point message: None if taken, else the line that refuses it (outside the limits)."""
        lo, hi = self.setpoint_range()
        if not (math.isfinite(x) and lo <= x <= hi):
            return f'refused setpoint {x} {self.unit}: outside [{lo:.4f}, {hi:.4f}] {self.unit}'
        self.setpoint = float(x)
        return None

    def enable(self, now):
        """Start control at ``now``: (success, message). Started, the controller's memory is
        cleared and it holds the position it was enabled at until a set-point comes."""
        ok, message = self.supervisor.enable(now)
        if ok:
            self.controller.reset()
            self.hold = self.supervisor.last_measurement[0]
        return ok, message

    def disable(self):
        return self.supervisor.disable()

    def reset(self):
        """``~/reset``: the controller's memory cleared and a trip cleared (to disabled); the
        reply's message."""
        self.controller.reset()
        if self.supervisor.state == TRIPPED:
            self.supervisor.disable('trip cleared by reset; control disabled (call enable)')
        return f'controller reset; {self.supervisor.reason}'

    def answer(self, now, measurement):
        """A state message received at ``now``: (the command to send, the trip reason if this
        state trips control, else None). The command is 0 unless running."""
        why = self.supervisor.observe(now, measurement)
        u = 0.0
        if self.supervisor.running:
            sp = self.setpoint if self.setpoint is not None else self.hold
            u = self.supervisor.command(self.controller.step(measurement, sp))
        return u, why

    def check_timeout(self, now):
        """The trip reason if the state messages stopped too long ago, else None."""
        return self.supervisor.check_timeout(now)

    def diagnostics(self):
        """(tripped, message, [(key, value)]) of the node's /diagnostics status; values are str."""
        sup = self.supervisor
        return sup.state == TRIPPED, sup.reason, [('state', sup.state)] + self._values()

    def _values(self):
        return []


def cartpole_specs(model):
    """The parameters every cart-pole controller has besides its own: output limit, watchdog,
    stamp check and operating limits (defaults from the model's rail; 0.866 m if it has none)."""
    rail = model.plant.rail_length
    limits = OperatingLimits.for_rail(rail if rail > 0 else 0.866)
    return [Spec('u_max', 70.0, 1.0, 100.0, 'output limit (the thesis firmware used 70)', '% PWM'),
            Spec('state_timeout', 0.1, 0.005, 10.0, 'joint_states silence that stops control', 's'),
            Spec('max_state_age', 0.5, 0.01, 10.0, 'while running, a state stamped this much '
                 'further from the clock than the last one trips control (replayed data)', 's'),
            Spec('cart_min', limits.cart_min, 0.0, max(rail, 0.866), 'lowest cart position', 'm'),
            Spec('cart_max', limits.cart_max, 0.0, max(rail, 0.866), 'highest cart position', 'm'),
            Spec('theta_max', limits.theta_max, 0.01, limits.theta_max, 'largest |theta|', 'rad',
                 why='beyond the firmware\'s +-36 deg checkLimits() the pole cannot be caught')]


class CartPoleLoop(ControlLoop):
    """The cart-pole: :class:`pend_plant.limits.OperatingLimits` and, while running, a state
    whose stamp jumps more than ``max_state_age`` s away from the stream's trips control."""

    ignored = ('model', 'preset', 'use_sim_time')
    unit = 'm'
    shared_specs = staticmethod(cartpole_specs)

    def __init__(self, specs, values, controller, apply):
        super().__init__(specs, values, controller, apply)
        self.max_state_age = values['max_state_age']
        self.lag = 0.0              # clock minus stamp of the last accepted state, s
        self.last_state = None
        self.rejected_states = 0

    def _supervisor(self, values):
        return Supervisor(OperatingLimits(values['cart_min'], values['cart_max'], values['theta_max']),
                          values['state_timeout'])

    def limits(self):
        lim = self.supervisor.limits
        return {'cart_min': lim.cart_min, 'cart_max': lim.cart_max, 'theta_max': lim.theta_max}

    def limits_refusal(self, new):
        return 'cart_min must be below cart_max' if new['cart_min'] >= new['cart_max'] else None

    def set_limits(self, new):
        self.supervisor.limits = OperatingLimits(new['cart_min'], new['cart_max'], new['theta_max'])

    def setpoint_range(self):
        return self.supervisor.limits.cart_min, self.supervisor.limits.cart_max

    def _set(self, name, value, limits):
        if name == 'max_state_age':
            self.max_state_age = value
        else:
            super()._set(name, value, limits)

    def answer(self, now, measurement, stamp):
        """As :meth:`ControlLoop.answer`, ``stamp`` the state's header stamp in s. A state
        rejected for its stamp trips control and is not answered: (None, the reason)."""
        lag = now - stamp
        if self.supervisor.running and not abs(lag - self.lag) <= self.max_state_age:
            # A state whose stamp jumps away from the stream's: a replayed bag or a second
            # publisher mixed into the live one. Acting on it would steer the real plant with the
            # past. (The lag itself is learned while disabled: plant_sim's simulated stamps fall
            # behind the clock on a loaded machine, by a slowly growing amount.)
            self.rejected_states += 1
            why = (f'state stamped {lag - self.lag:+.3f} s away from the stream (max_state_age '
                   f'{self.max_state_age} s): replayed or stale data')
            self.supervisor.trip(why)
            return None, why
        self.lag = lag
        self.last_state = measurement
        return super().answer(now, measurement)

    def _values(self):
        return [('setpoint_m', str(self.setpoint)), ('rejected_states', str(self.rejected_states)),
                ('last_state', str(self.last_state))]


def arm_specs(model=None):
    """The parameters every arm controller has besides its own: voltage range, watchdog and the
    arm's operating range (the rig's stops are at +-90 deg)."""
    return [Spec('u_min', 0.0, -12.0, 12.0, 'lowest voltage sent (the document: 0)', 'V'),
            Spec('u_max', 8.5, 0.0, 12.0, 'highest voltage sent (the document: 8.5)', 'V'),
            Spec('state_timeout', 0.35, 0.005, 10.0, 'joint_states silence that stops control', 's'),
            Spec('theta_min', math.radians(-10.0), -math.pi / 2, math.pi / 2, 'lowest arm angle', 'rad'),
            Spec('theta_max', math.radians(85.0), -math.pi / 2, math.pi / 2, 'highest arm angle', 'rad')]


class ArmLoop(ControlLoop):
    """The helicopter arm: :class:`~pend_control.supervisor.ArmLimits` on the angle, and the
    controller's output range [u_min, u_max] V, both changed together once checked."""

    unit = 'rad'
    shared_specs = staticmethod(arm_specs)

    @classmethod
    def check_model(cls, model):
        if model.kind != 'arm':
            raise ValueError(f'{model.name} is a {model.kind} model, not an arm')

    def _supervisor(self, values):
        return ArmSupervisor(ArmLimits(values['theta_min'], values['theta_max']), values['state_timeout'])

    def limits(self):
        lim = self.supervisor.limits
        return {'theta_min': lim.theta_min, 'theta_max': lim.theta_max,
                'u_min': self.controller.u_min, 'u_max': self.controller.u_max}

    def limits_refusal(self, new):
        if new['theta_min'] >= new['theta_max'] or new['u_min'] >= new['u_max']:
            return 'a lower limit must be below its upper one'
        return None

    def set_limits(self, new):
        self.controller.set_limits(new['u_min'], new['u_max'])
        self.supervisor.limits = ArmLimits(new['theta_min'], new['theta_max'])

    def setpoint_range(self):
        return self.supervisor.limits.theta_min, self.supervisor.limits.theta_max

    def _values(self):
        return [('setpoint_rad', str(self.setpoint))]


__all__ = ['ArmLoop', 'CartPoleLoop', 'ControlLoop', 'Spec', 'arm_specs', 'cartpole_specs']
