"""The catalog of physical effects that can be composed onto the cart-pole plant.

``CATALOG`` maps each stable identifier to its class; ``make_effect('cart_coulomb', b_c=0.4)``
builds one. ``pend-plant effects`` prints the catalog.
"""
from .actuator import ActuatorAsymmetry, ActuatorLag, InputDelay, PWMDeadband
from .base import Effect, EffectError, Param
from .friction import (CartBiasForce, CartCoulombFriction, CartSpring, CartStribeckFriction,
                       CartViscousFriction, MotorBackEMF, PoleAirDrag, PoleCoulombFriction,
                       PoleStribeckFriction, PoleViscousFriction)
from .sensor import BeltBacklash, EncoderQuantization, PoleAngleOffset
from .stand import RailTilt

CATALOG = {cls.id: cls for cls in (
    CartViscousFriction, CartCoulombFriction, CartStribeckFriction,
    PoleViscousFriction, PoleCoulombFriction, PoleStribeckFriction, PoleAirDrag,
    CartBiasForce, MotorBackEMF, CartSpring,
    PWMDeadband, ActuatorLag, InputDelay, ActuatorAsymmetry,
    BeltBacklash, PoleAngleOffset, EncoderQuantization,
    RailTilt,
)}


def make_effect(effect_id, **values):
    """Build the effect called ``effect_id`` with the given parameter values (others default)."""
    try:
        cls = CATALOG[effect_id]
    except KeyError:
        raise EffectError(f'unknown effect {effect_id!r}; known: {", ".join(CATALOG)}') from None
    return cls(**values)


__all__ = ['CATALOG', 'Effect', 'EffectError', 'Param', 'make_effect',
           'ActuatorAsymmetry', 'ActuatorLag', 'InputDelay', 'PWMDeadband', 'CartBiasForce',
           'CartCoulombFriction', 'CartSpring',
           'CartStribeckFriction', 'CartViscousFriction', 'MotorBackEMF', 'PoleAirDrag',
           'PoleCoulombFriction', 'PoleStribeckFriction', 'PoleViscousFriction', 'BeltBacklash',
           'PoleAngleOffset', 'EncoderQuantization', 'RailTilt']
