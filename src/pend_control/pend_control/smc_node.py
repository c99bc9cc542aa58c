"""``smc``: sliding-mode control with a boundary layer and a cart loop, as a ROS 2 node.

Parameters (see :mod:`pend_control.smc`): ``lambda1`` (1/s), ``lambda2`` (rad/s^2), ``phi``
(boundary layer, rad/s; 0 = sgn, the document's chattering law), ``k_x`` (rad/m), ``k_v``
(rad s/m), ``theta_ref_max`` (rad), ``u_max`` (% PWM).
"""
import math

from .node_base import ControllerNode, Spec, run
from .smc import SlidingModeController


class SMCNode(ControllerNode):
    kind = 'smc'

    def __init__(self):
        super().__init__('smc')

    def specs(self, model):
        return [Spec('lambda1', 4.0, 0.0, 100.0, 'sliding surface slope', '1/s'),
                Spec('lambda2', 30.0, 0.0, 1e4, 'reaching gain', 'rad/s^2'),
                Spec('phi', 0.3, 0.0, 100.0, 'boundary layer width (0: sign function)', 'rad/s'),
                Spec('k_x', 0.08, 0.0, 10.0, 'cart position gain of the outer loop', 'rad/m'),
                Spec('k_v', 0.12, 0.0, 10.0, 'cart velocity gain of the outer loop', 'rad s/m'),
                Spec('theta_ref_max', math.radians(8.0), 0.0, 0.6, 'largest lean asked for', 'rad')]

    def build(self, model, v):
        return SlidingModeController(model, **{k: v[k] for k in SlidingModeController.PARAMS})

    def apply(self, controller, name, value):
        controller.set_params(**{name: value})


def main(args=None):
    run(SMCNode, args)


if __name__ == '__main__':
    main()
