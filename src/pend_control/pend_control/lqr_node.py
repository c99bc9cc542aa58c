"""``lqr``: the linear-quadratic regulator as a ROS 2 node (see :mod:`pend_control.node_base`).

Parameters: the state weights ``q_x``, ``q_xdot``, ``q_theta``, ``q_thetadot`` (Q diagonal, SI),
``r`` (R, per N^2), ``q_int`` (weight of the cart-position integral, 0 = none), ``discrete``
(1: dlqr on the ZOH model, 0: continuous lqr), ``u_max`` (% PWM). A change redesigns K at once.
"""
from .lqr import LQRController
from .node_base import ControllerNode, Spec, run

WEIGHTS = ('q_x', 'q_xdot', 'q_theta', 'q_thetadot')


class LQRNode(ControllerNode):
    kind = 'lqr'

    def __init__(self):
        super().__init__('lqr')

    def specs(self, model):
        return [Spec(n, 1.0, 0.0, 1e6, f'Q weight of {n[2:]}', 'SI^-2') for n in WEIGHTS] + [
            Spec('r', 1.0, 1e-6, 1e6, 'R weight of the cart force', '1/N^2'),
            Spec('q_int', 0.0, 0.0, 1e6, 'weight of the integral of the cart error', '1/(m s)^2'),
            Spec('discrete', 1.0, 0.0, 1.0, '1: discrete design at Ts, 0: continuous')]

    def build(self, model, v):
        return LQRController(model, Q=[v[n] for n in WEIGHTS], R=v['r'], q_int=v['q_int'],
                             discrete=v['discrete'] >= 0.5, u_max=v['u_max'])

    def apply(self, controller, name, value):
        if name in WEIGHTS:
            Q = [float(q) for q in controller.Q.diagonal()] if controller.Q.ndim == 2 else list(controller.Q)
            Q[WEIGHTS.index(name)] = value
            controller.redesign(Q=Q)
        elif name == 'r':
            controller.redesign(R=value)
        elif name == 'discrete':
            controller.redesign(discrete=value >= 0.5)
        else:
            controller.redesign(**{name: value})


def main(args=None):
    run(LQRNode, args)


if __name__ == '__main__':
    main()
