"""Friction, drag, bias and cable pull: forces on the cart along the rail and torques about the pivot.

Friction laws follow seed 003 eq. 35 (Chaoui & Yadav 2016): a Coulomb term b_c sgn(v), a viscous
term b_v v and a Stribeck term b_s sgn(v) exp(-(v/eta_s)^2) that makes the breakaway force exceed
the sliding one. Each term is its own effect, so a model carries only what the data asks for.

The discontinuous terms (Coulomb, Stribeck) are not evaluated with sgn(0) = 0: the integrator runs
them as stick-slip friction (see :mod:`pend_plant.kernel`): at rest the body sticks while the
drive stays within the breakaway force ``breakaway(p)``, and while sliding the direction of
friction is frozen over each integration step, so there is no chattering around v = 0.
"""
import math

from ..jit import compiled

from .actuator import ActuatorAsymmetry
from .base import Effect, Param


@compiled(inline='always')
def viscous_law(rate, p):
    """Viscous resistance b*rate (p[0] = b)."""
    return p[0] * rate


@compiled(inline='always')
def coulomb_kinetic(rate, p):
    """Coulomb sliding resistance magnitude (p[0] = b_c): independent of speed."""
    return p[0]


@compiled(inline='always')
def stribeck_kinetic(rate, p):
    """Stribeck excess magnitude b_s exp(-(rate/eta_s)^2) (p[0] = b_s, p[1] = eta_s)."""
    r = rate / p[1]
    return p[0] * math.exp(-r * r)


@compiled(inline='always')
def spring_law(pos, p):
    """Restoring force k (pos - x0) of a spring (p[0] = k, p[1] = x0), to be subtracted."""
    return p[0] * (pos - p[1])


@compiled(inline='always')
def quadratic_drag_law(rate, p):
    """Quadratic drag c*rate*|rate| (p[0] = c)."""
    return p[0] * rate * abs(rate)


class _Viscous(Effect):
    def linear_damping(self):
        b = self.values['b_v']
        return (b, 0.0) if self.kind == 'cart_force' else (0.0, b)


class CartViscousFriction(_Viscous):
    id = 'cart_viscous'
    kind = 'cart_force'
    code = 1
    story = 'the rails and bearings resist the cart in proportion to its speed (lubricated sliding)'
    params = (Param('b_v', 'N*s/m', 0.5, 0.0, 1000.0, 'viscous friction coefficient'),)
    aliases = ('motor_back_emf',)
    tell_apart = ('coast-down with the H-bridge disabled (motor leads open): viscous friction stays, '
                  'back-EMF braking vanishes')


class CartCoulombFriction(Effect):
    id = 'cart_coulomb'
    kind = 'cart_force'
    code = 2
    story = 'the cart stays still until the drive exceeds a fixed force, then slides against it: dry friction on the rails'
    params = (Param('b_c', 'N', 0.3, 0.0, 100.0, 'Coulomb (sliding) friction force'),)
    aliases = ('pwm_deadband', 'cart_stribeck')
    tell_apart = ('against a dead band: slow PWM ramps from rest, and a hand push with the motor off '
                  '(a dead band hides small commands, friction also resists the push); against '
                  'Stribeck: slow constant-speed sweeps (Coulomb friction is the same at every speed)')


class CartStribeckFriction(Effect):
    id = 'cart_stribeck'
    kind = 'cart_force'
    code = 3
    story = 'breaking the cart loose takes more force than keeping it sliding: static friction falling off with speed (Stribeck)'
    params = (Param('b_s', 'N', 0.3, 0.0, 100.0, 'static excess over the Coulomb force'),
              Param('eta_s', 'm/s', 0.05, 1e-4, 10.0, 'Stribeck velocity'))
    aliases = ('cart_coulomb',)
    tell_apart = ('slow constant-speed sweeps: the Stribeck excess fades above eta_s, Coulomb '
                  'friction stays the same at every speed')


class PoleViscousFriction(_Viscous):
    id = 'pole_viscous'
    kind = 'pole_torque'
    code = 4
    story = 'the pivot bearing resists the pole in proportion to its angular speed'
    params = (Param('b_v', 'N*m*s/rad', 1e-3, 0.0, 10.0, 'viscous bearing friction coefficient'),)
    aliases = ('pole_air_drag', 'pole_coulomb')
    tell_apart = ('free swings from several amplitudes: viscous friction takes a fixed fraction of '
                  'each swing, quadratic drag a larger fraction of large swings, Coulomb friction '
                  'the same angle from every swing')


class PoleCoulombFriction(Effect):
    id = 'pole_coulomb'
    kind = 'pole_torque'
    code = 5
    story = 'the pivot bearing has dry friction: small swings stop dead instead of decaying forever'
    params = (Param('b_c', 'N*m', 1e-3, 0.0, 10.0, 'Coulomb bearing friction torque'),)
    aliases = ('pole_viscous',)
    tell_apart = ('free swings from several amplitudes: Coulomb friction takes the same angle off '
                  'every swing and stops the pole dead, viscous friction takes a fixed fraction')


class PoleStribeckFriction(Effect):
    id = 'pole_stribeck'
    kind = 'pole_torque'
    code = 6
    story = 'the pivot sticks harder at rest than while turning: Stribeck bearing friction'
    params = (Param('b_s', 'N*m', 1e-3, 0.0, 10.0, 'static excess over the Coulomb torque'),
              Param('eta_s', 'rad/s', 0.04, 1e-4, 100.0, 'Stribeck angular velocity'))


class PoleAirDrag(Effect):
    id = 'pole_air_drag'
    kind = 'pole_torque'
    code = 7
    story = 'air resists the swinging pole with a torque growing with the square of its speed'
    params = (Param('c_d', 'N*m*s^2/rad^2', 1e-4, 0.0, 10.0, 'quadratic drag coefficient'),)
    aliases = ('pole_viscous',)
    tell_apart = PoleViscousFriction.tell_apart


class CartSpring(Effect):
    id = 'cart_spring'
    kind = 'cart_force'
    code = 10
    story = ('the cables (motor leads, encoder cable, a drag chain) pull the cart back toward where '
             'they hang slack: a force growing with its distance from there')
    params = (Param('k', 'N/m', 1.0, 0.0, 1000.0, 'stiffness: force -k (x - x0) on the cart'),
              Param('x0', 'm', 0.433, -2.0, 3.0, 'cart position where the pull is nil (from the rail\'s left end)'))
    aliases = ('cart_bias_force',)
    tell_apart = ('with the motor off, push the cart to a few places along the rail and let go (or '
                  'balance at several set-points): a spring pulls harder the farther from x0 the cart '
                  'is, a bias pushes the same everywhere')

    def linear_stiffness(self):
        return self.values['k']


class CartBiasForce(Effect):
    id = 'cart_bias_force'
    kind = 'cart_force'
    code = 8
    story = 'a constant push along the rail: a tilted rail or the pull of the cables drags the cart one way'
    params = (Param('f_b', 'N', 0.1, -50.0, 50.0, 'constant force on the cart, positive toward +x'),)
    aliases = ('actuator_asymmetry', 'cart_spring')
    tell_apart = ('from an asymmetric drive: ' + ActuatorAsymmetry.tell_apart + '; from a cable\'s pull: '
                  + CartSpring.tell_apart)


class MotorBackEMF(Effect):
    id = 'motor_back_emf'
    kind = 'cart_force'
    code = 9
    story = 'the spinning motor generates a voltage against its drive, braking the cart in proportion to speed'
    params = (Param('k_e', 'N*s/m', 0.5, 0.0, 1000.0,
                    'back-EMF braking coefficient k_t*k_e/(R r^2) seen at the cart'),)
    aliases = ('cart_viscous',)
    tell_apart = CartViscousFriction.tell_apart

    def linear_damping(self):
        return self.values['k_e'], 0.0
