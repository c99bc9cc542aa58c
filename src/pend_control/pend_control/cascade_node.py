"""``cascade_pidf``: the thesis' cascade PI-DF as a ROS 2 node (see :mod:`pend_control.node_base`).

Parameters: ``preset`` (read-only: whitebox_rootlocus, armax_rootlocus, ziegler_nichols; sets the
defaults), ``inner.Kp|Ki|Kd|Tf`` and ``outer.Kp|Ki|Kd|Tf`` in the thesis' percent units (inner gains <= 0,
outer gains >= 0: the other sign is positive feedback and is refused), the
set-point weights ``b`` and ``c``, ``theta_ref_max`` (rad, limit of the outer loop's output),
``u_max`` (% PWM).
"""
import math

from pend_plant.ros_params import describe

from .cascade import DEFAULT_PRESET, CascadePIDF
from .node_base import ControllerNode, Spec, run
from .presets import PRESETS, preset

UNITS = {'Kp': '%PWM/%', 'Ki': '%PWM/(% s)', 'Kd': '%PWM s/%', 'Tf': 's'}
# The plant's signs (thesis presets): the inner loop pushes the cart under the pole (u = -Kp theta
# with Kp < 0), the outer loop leans the pole toward the set-point (Kp > 0). A flipped sign is
# positive feedback, so it is refused rather than run.
SIGNS = {'inner': (-1e5, 0.0, 'inner-loop gains are <= 0 on this plant (a positive one is '
                              'positive feedback)'),
         'outer': (0.0, 1e5, 'outer-loop gains are >= 0 on this plant (a negative one is '
                             'positive feedback)')}


class CascadeNode(ControllerNode):
    kind = 'cascade_pidf'

    def __init__(self):
        super().__init__('cascade_pidf')

    def declare_startup_parameters(self):
        name = self.declare_parameter('preset', DEFAULT_PRESET, describe(
            f'gain preset: {", ".join(PRESETS)}', read_only=True)).value
        self.gains = preset(name)

    def specs(self, model):
        Ts = model.plant.sample_time
        out = []
        for loop, what in (('inner', 'theta loop (% of 180 deg in)'),
                           ('outer', 'cart loop (% of rail in, % of 180 deg out)')):
            for gain, value in self.gains[loop].items():
                lo, hi, why = SIGNS[loop] if gain != 'Tf' else (
                    Ts / 2 + 1e-9, 100.0, 'the explicit-Euler derivative filter needs Tf > Ts/2')
                out.append(Spec(f'{loop}.{gain}', value, lo, hi, f'{gain} of the {what}',
                                UNITS[gain], why=why))
        return out + [Spec('b', 1.0, 0.0, 1.0, 'proportional set-point weight'),
                      Spec('c', 0.0, 0.0, 1.0, 'derivative set-point weight'),
                      Spec('theta_ref_max', math.radians(10.0), 0.001, 0.6,
                           'limit of the angle reference from the outer loop', 'rad')]

    def build(self, model, v):
        gains = {loop: {g: v[f'{loop}.{g}'] for g in ('Kp', 'Ki', 'Kd', 'Tf')}
                 for loop in ('inner', 'outer')}
        return CascadePIDF(gains['inner'], gains['outer'], Ts=model.plant.sample_time,
                           b=v['b'], c=v['c'], u_max=v['u_max'], theta_ref_max=v['theta_ref_max'],
                           rail_length=model.plant.rail_length)

    def apply(self, controller, name, value):
        controller.set_params(**{name: value})


def main(args=None):
    run(CascadeNode, args)


if __name__ == '__main__':
    main()
