"""The stand the rig is built on: laws of where gravity points.

``rail_tilt`` acts on cart and pole at once (``kind = 'gravity'``): it turns gravity in the rail's
frame, which is the frame every encoder reads in.
"""
from .base import Effect, Param
from .friction import CartBiasForce
from .sensor import PoleAngleOffset


class RailTilt(Effect):
    id = 'rail_tilt'
    kind = 'gravity'
    code = 11
    story = ('the rail is not level (the table, the stand): gravity pulls cart and pole toward the '
             'lower end with (M + m) g sin(alpha), and the pole balances vertical, where its encoder, '
             'fixed to the tilted cart, reads alpha')
    params = (Param('alpha', 'rad', 0.01, -0.35, 0.35,
                    "the rail's rise toward +x from level; the angle reads from the rail's normal"),)
    # To first order a tilt is two laws at once in a fixed ratio: an angle offset of alpha and a
    # bias of -(M + m) g sin(alpha). Each alone can make the prediction worse (the tilt's pull on
    # the cart and its lean of the pole cancel in the pole's equation), so the pair is not found
    # one law at a time (labsim.tilt): the tilt is a law of its own.
    aliases = ('pole_angle_offset', 'cart_bias_force')
    tell_apart = ('lay a spirit level on the rail (or measure the height of both ends) and level the '
                  'stand: a tilt takes the mean angle reading and the mean PWM that holds the cart with '
                  'it; an encoder zero off upright keeps the angle reading (' + PoleAngleOffset.id + '), a '
                  'bias of its own keeps the PWM (' + CartBiasForce.id + ')')
