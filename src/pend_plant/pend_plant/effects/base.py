"""The effect interface: a small object with named parameters and one contribution to the plant.

An effect never edits the plant. It declares

* ``id``: a stable identifier used in model files and on the command line (``cart_coulomb``);
* ``story``: the physical story in one line, shown by ``pend-plant effects``;
* ``params``: its named parameters (:class:`Param`: SI unit, default, bounds, meaning);
* ``kind``: where it acts - ``cart_force`` (a force on the cart along the rail), ``pole_torque``
  (a torque about the pivot), ``gravity`` (it turns gravity in the rail's frame: forces on cart
  and pole together), ``input`` (it transforms the PWM command or the actuator force on
  its way to the cart) or ``output`` (it transforms what the encoders report).

Force, torque and input laws run inside the compiled integrator (:mod:`pend_plant.kernel`), which
calls the effect's law function by the effect's ``code``; output effects transform the sampled
measurement in :meth:`Effect.measure`. Sign conventions follow :mod:`pend_plant.model`.
"""
from dataclasses import dataclass
import math


@dataclass(frozen=True)
class Param:
    """One named parameter of an effect."""

    name: str
    unit: str
    default: float
    lower: float
    upper: float
    doc: str


class EffectError(ValueError):
    """An effect was given an unknown parameter or a value it cannot take."""


class Effect:
    """Base class of every physical effect. Subclasses set the class attributes below."""

    id = ''
    story = ''
    kind = ''          # 'cart_force' | 'pole_torque' | 'gravity' | 'input' | 'output'
    code = 0           # law number in pend_plant.kernel (0 for output effects)
    params = ()        # tuple of Param
    aliases = ()       # ids of effects the data can hardly tell apart from this one
    tell_apart = ''    # the experiment that separates it from its aliases

    def __init__(self, **values):
        known = {p.name: p for p in self.params}
        unknown = set(values) - set(known)
        if unknown:
            raise EffectError(
                f'{self.id}: unknown parameter(s) {sorted(unknown)}; it has {sorted(known)}')
        self.values = {}
        for p in self.params:
            self.values[p.name] = p.default
        for name, value in values.items():
            self.set(name, value)

    @classmethod
    def param(cls, name):
        """The declaration (:class:`Param`) of parameter ``name``, or None."""
        return next((p for p in cls.params if p.name == name), None)

    def set(self, name, value):
        """Set one parameter, refusing NaN, infinities and values outside the declared bounds."""
        spec = self.param(name)
        if spec is None:
            raise EffectError(f'{self.id}: unknown parameter {name!r}')
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise EffectError(f'{self.id}.{name}: {value!r} is not a number') from None
        if not math.isfinite(value):
            raise EffectError(f'{self.id}.{name}: {value!r} is not finite')
        if not spec.lower <= value <= spec.upper:
            raise EffectError(f'{self.id}.{name}: {value} {spec.unit} is outside '
                              f'[{spec.lower}, {spec.upper}]')
        self.values[name] = value

    def __getitem__(self, name):
        return self.values[name]

    def vector(self):
        """Parameter values in declaration order, as the kernel reads them."""
        return [self.values[p.name] for p in self.params]

    def copy(self, **values):
        merged = dict(self.values)
        merged.update(values)
        return type(self)(**merged)

    def linear_damping(self):
        """(cart N*s/m, pole N*m*s/rad) this effect adds to a linearisation about rest."""
        return 0.0, 0.0

    def linear_stiffness(self):
        """Cart stiffness (N/m) this effect adds to a linearisation about rest."""
        return 0.0

    def measure(self, t, x, theta, state):
        """Output effects: transform sampled cart position x (m) and angle theta (rad)."""
        return x, theta

    def describe(self):
        return {'id': self.id, 'kind': self.kind, 'story': self.story,
                'params': {p.name: {'value': self.values[p.name], 'unit': p.unit, 'doc': p.doc}
                           for p in self.params}}

    def __repr__(self):
        args = ', '.join(f'{k}={v:g}' for k, v in self.values.items())
        return f'{type(self).__name__}({args})'

    def __eq__(self, other):
        return type(self) is type(other) and self.values == other.values
