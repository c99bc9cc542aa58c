"""Effects on what the encoders report: belt backlash, the pole angle's zero, quantisation."""
import math

import numpy as np

from .base import Effect, Param


class BeltBacklash(Effect):
    id = 'belt_backlash'
    kind = 'output'
    story = ('the cart is read through the belt and its pulley: after a direction reversal the reading '
             'stands still until the belt slack is taken up')
    params = (Param('gap', 'm', 1e-3, 0.0, 0.05, 'total play between cart and encoder pulley'),)

    def measure(self, t, x, theta, state):
        """Play (backlash) operator on the cart position; ``state`` keeps the pulley reading."""
        half = 0.5 * self.values['gap']
        y = np.empty_like(x)
        last = state.get('belt_backlash', x[0] if len(x) else 0.0)
        for i, xi in enumerate(x):
            if xi - last > half:
                last = xi - half
            elif last - xi > half:
                last = xi + half
            y[i] = last
        state['belt_backlash'] = last
        return y, theta


class PoleAngleOffset(Effect):
    id = 'pole_angle_offset'
    kind = 'output'
    story = ('the pole angle reads a constant amount off: the encoder\'s zero was set with the pole not '
             'exactly upright, or the pole\'s centre of mass is not on the line the zero was set by')
    params = (Param('offset', 'rad', 0.01, -0.35, 0.35,
                    'measured minus true angle (the true upright reads this much); positive as theta'),)
    # To the data a bent pole (its centre of mass off the encoder's line by this angle) and an
    # encoder zero set off upright are one law: every term of the pole's equation sees the
    # angle of the centre of mass, and the encoder reads it shifted by the same constant.
    tell_apart = ('against a bias force on the cart (cart_bias_force), which also keeps a balanced '
                  'cart off its set-point: let the pole hang at rest with the motor off and read the '
                  'angle; it reads pi (180 deg) plus the offset, a bias force leaves it at pi. Balancing, '
                  'an offset shows as a mean angle reading other than 0 at a mean PWM of 0')

    def measure(self, t, x, theta, state):
        return x, theta + self.values['offset']


class EncoderQuantization(Effect):
    id = 'encoder_quantization'
    kind = 'output'
    story = 'the encoders count whole steps: positions come in multiples of one count'
    params = (Param('cart_counts_per_m', '1/m', 11547.0, 1.0, 1e8,
                    'cart encoder counts per metre of travel (0.01 % of the 0.866 m rail by default)'),
              Param('pole_counts_per_rev', '1/rev', 2400.0, 4.0, 1e8,
                    'pole encoder counts per revolution (0.15 deg steps on the real plant)'))

    def measure(self, t, x, theta, state):
        qx = 1.0 / self.values['cart_counts_per_m']
        qt = 2.0 * math.pi / self.values['pole_counts_per_rev']
        return np.round(x / qx) * qx, np.round(theta / qt) * qt
