"""``arm_pid`` and ``arm_state_feedback``: the helicopter arm's controllers as ROS 2 nodes.

Topics, services and safety: :mod:`pend_control.arm_node_base` (joint ``arm`` in, ``voltage_cmd``
in V out, ``~/enable``, ``~/reset``). Parameters besides the shared ones:

* ``arm_pid``: ``Kp`` (V/rad), ``Ki`` (V/(rad s)), ``Kd`` (V s/rad); seed 002's 1.15, 5.07, 0.06.
  Live changes keep the integral.
* ``arm_state_feedback``: ``overshoot`` (fraction) and ``settling_time`` (s) of the dominant
  closed-loop poles (seed 002: 0.02, 2 s), ``fast_pole_1``/``fast_pole_2`` (rad/s, -20, -21),
  ``observer_pole_1..3`` (z-plane, 0.2, 0.21, 0.22) and ``theta_op`` (rad, operating point, 45 deg).
  A change redesigns K, Ka and Ke at once (:func:`pend_control.arm_control.design_state_feedback`).
"""
import math

import numpy as np

from pend_plant import arm

from .arm_control import ArmPID, ArmStateFeedback, design_poles, design_state_feedback
from .arm_node_base import ArmControllerNode, Spec, run


class ArmPIDNode(ArmControllerNode):
    kind = 'arm_pid'

    def __init__(self):
        super().__init__('arm_pid')

    def specs(self, model):
        return [Spec('Kp', 1.15, 0.0, 1e3, 'proportional gain', 'V/rad'),
                Spec('Ki', 5.07, 0.0, 1e3, 'integral gain', 'V/(rad s)'),
                Spec('Kd', 0.06, 0.0, 1e3, 'derivative gain', 'V s/rad')]

    def build(self, model, v):
        return ArmPID(v['Kp'], v['Ki'], v['Kd'], model.plant.sample_time, v['u_min'], v['u_max'])

    def apply(self, controller, name, value):
        controller.set_gains(**{name: value})


SF_PARAMS = ('overshoot', 'settling_time', 'fast_pole_1', 'fast_pole_2', 'observer_pole_1',
             'observer_pole_2', 'observer_pole_3', 'theta_op')


class ArmStateFeedbackNode(ArmControllerNode):
    kind = 'arm_state_feedback'

    def __init__(self):
        super().__init__('arm_state_feedback')

    def specs(self, model):
        return [Spec('overshoot', 0.02, 1e-4, 0.5, 'overshoot of the dominant poles', 'fraction'),
                Spec('settling_time', 2.0, 0.05, 100.0, '2 % settling time of the dominant poles', 's'),
                Spec('fast_pole_1', -20.0, -1e3, -0.01, 'third closed-loop pole', 'rad/s'),
                Spec('fast_pole_2', -21.0, -1e3, -0.01, 'fourth closed-loop pole (integrator)', 'rad/s'),
                Spec('observer_pole_1', 0.2, -0.99, 0.99, 'observer eigenvalue (z-plane)'),
                Spec('observer_pole_2', 0.21, -0.99, 0.99, 'observer eigenvalue (z-plane)'),
                Spec('observer_pole_3', 0.22, -0.99, 0.99, 'observer eigenvalue (z-plane)'),
                Spec('theta_op', math.pi / 4, 0.05, 1.5, 'operating point of the design', 'rad')]

    def build(self, model, v):
        self._design_values = {k: v[k] for k in SF_PARAMS}
        return self._controller(model, self._design_values, v['u_min'], v['u_max'])

    @staticmethod
    def _controller(model, d, u_min, u_max):
        r = arm.reduced_models(model, d['theta_op'])
        poles = design_poles(d['overshoot'], d['settling_time'], (d['fast_pole_1'], d['fast_pole_2']))[0]
        obs = [d[f'observer_pole_{i}'] for i in (1, 2, 3)]
        if len(set(obs)) < 3:
            raise ValueError('observer poles must be distinct')
        design = design_state_feedback(*r['G1'], r['Ts'], np.exp(poles * r['Ts']), obs)
        return ArmStateFeedback(design, d['theta_op'], r['op'].voltage, u_min, u_max)

    def apply(self, controller, name, value):
        values = dict(self._design_values, **{name: value})
        new = self._controller(self.model, values, controller.u_min, controller.u_max)
        # keep the running loop's memory: integral and estimate (same dimensions)
        new.v, new.xh = controller.v, controller.xh
        self.controller = new
        self._design_values = values
        self.get_logger().info(f'redesigned: K = {np.round(new.design.K, 4).tolist()}, '
                               f'Ka = {new.design.Ka:.4f}, Ke = {np.round(new.design.Ke, 4).tolist()}')


def main_pid(args=None):
    run(ArmPIDNode, args)


def main_state_feedback(args=None):
    run(ArmStateFeedbackNode, args)
