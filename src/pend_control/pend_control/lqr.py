"""Linear-quadratic regulator on the model's upright linearisation (seed 003 section on LQR).

Design: ``lqr(A, B, Q, R)`` (continuous, as Matlab's ``lqr``) and ``dlqr(Ad, Bd, Q, R)`` (discrete,
on the ZOH model at Ts) return K for u = -K s, state s = (x, xdot, theta, thetadot) in SI and u the
cart force in N. Dry friction is left out of the linearisation (not differentiable at rest);
viscous friction enters as damping (:func:`pend_plant.linearize.linearize`).

Optional integral action on the cart position: the augmented state (s, xi), xi' = x - x_sp,
weighted by ``q_int``.

Sign convention: ours (theta > 0 leaning toward +x). Seed 003's theta is positive toward -x (its
cart equation has -m (l/2) cos(theta) thdd), so its gains on theta and thetadot change sign when
mapped to ours: F = x + 11.4366 xdot - 43.2641 th - 7.5058 thd (seed 003) is
F = x + 11.4366 xdot + 43.2641 theta + 7.5058 thetadot here, i.e. K = -(1, 11.4366, 43.2641, 7.5058).
"""
import math

import numpy as np
from scipy import linalg

from pend_plant.linearize import c2d, linearize
from pend_plant.model import load_model


def lqr(A, B, Q, R):
    """Continuous LQR: K (m, n) minimising int(s'Qs + u'Ru) dt; u = -K s."""
    A, B, Q, R = (np.atleast_2d(np.asarray(a, float)) for a in (A, B, Q, R))
    P = linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def dlqr(Ad, Bd, Q, R):
    """Discrete LQR: K minimising sum(s'Qs + u'Ru); u[k] = -K s[k]."""
    Ad, Bd, Q, R = (np.atleast_2d(np.asarray(a, float)) for a in (Ad, Bd, Q, R))
    P = linalg.solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def _weights(Q, n):
    Q = np.asarray(Q, float)
    if Q.ndim == 1:
        Q = np.diag(Q)
    if Q.shape != (n, n):
        raise ValueError(f'Q must be {n} weights or a {n}x{n} matrix, got shape {Q.shape}')
    if not np.all(np.isfinite(Q)) or np.any(np.linalg.eigvalsh(0.5 * (Q + Q.T)) < -1e-12):
        raise ValueError('Q must be finite and positive semidefinite')
    return Q


def design(model, Q=(1, 1, 1, 1), R=1.0, discrete=True, q_int=0.0):
    """K for the model (force input, N). With ``q_int`` > 0 a fifth column acts on xi = int(x - x_sp).

    Returns K of shape (1, 4) or (1, 5).
    """
    model = load_model(model)
    A, B = linearize(model, 'force')
    Q = _weights(Q, 4)
    R = np.atleast_2d(float(R))
    if not (np.isfinite(R).all() and R[0, 0] > 0):
        raise ValueError(f'R = {R[0, 0]} must be positive')
    if q_int > 0:
        A = np.block([[A, np.zeros((4, 1))], [np.array([[1.0, 0, 0, 0, 0]])]])
        B = np.vstack((B, [[0.0]]))
        Q = linalg.block_diag(Q, [[float(q_int)]])
    if discrete:
        Ad, Bd = c2d(A, B, model.plant.sample_time)
        return dlqr(Ad, Bd, Q, R)
    return lqr(A, B, Q, R)


class LQRController:
    """u = -K (s - s_ref) [- k_i xi], s_ref = (x_sp, 0, 0, 0); force converted to % PWM.

    ``step(measurement, setpoint_m) -> PWM %``, saturated at +-u_max; the integrator (if any) is
    frozen while saturated (anti-windup).
    """

    kind = 'lqr'

    def __init__(self, model, Q=(1, 1, 1, 1), R=1.0, discrete=True, q_int=0.0, u_max=100.0):
        self.model = load_model(model)
        self.Ts = self.model.plant.sample_time
        self.gain = self.model.actuator.gain
        if not self.gain > 0:
            raise ValueError('the model needs a positive actuator gain (N per % PWM)')
        self.Q = np.diag(_weights(Q, 4)) if np.ndim(Q) == 1 else _weights(Q, 4)
        self.R = float(R)
        self.discrete = bool(discrete)
        self.q_int = float(q_int)
        self.u_max = float(u_max)
        self.redesign()
        self.reset()

    def redesign(self, **params):
        """Recompute K after changing Q (4 weights), R, discrete, q_int; u_max needs no redesign."""
        Q = params.get('Q', self.Q)
        R = params.get('R', self.R)
        discrete = params.get('discrete', self.discrete)
        q_int = float(params.get('q_int', self.q_int))
        if 'u_max' in params:
            u = float(params['u_max'])
            if not (math.isfinite(u) and 0 < u <= 100):
                raise ValueError(f'u_max = {u} must be in (0, 100] %')
            self.u_max = u
        K = design(self.model, Q, R, discrete, q_int)
        self.K = K[0]
        self.Q, self.R, self.discrete, self.q_int = Q, float(R), bool(discrete), q_int
        return self.K

    def reset(self):
        self.xi = 0.0
        self._saturated = 0

    def step(self, measurement, setpoint):
        s = np.asarray(measurement, float)[:4].copy()
        s[0] -= float(setpoint)
        F = -float(self.K[:4] @ s)
        if len(self.K) == 5:
            if not (self._saturated and np.sign(s[0]) == -self._saturated * np.sign(self.K[4])):
                self.xi += self.Ts * s[0]
            F -= float(self.K[4]) * self.xi
        u = F / self.gain
        self._saturated = int(np.sign(u)) if abs(u) > self.u_max else 0
        return float(np.clip(u, -self.u_max, self.u_max))
