"""Linearisation about the upright equilibrium and zero-order-hold discretisation.

``linearize(model)`` returns (A, B) of xdot = A x + B u for the state (x, xdot, theta, thetadot)
about rest upright. Smooth effects (viscous friction, back-EMF) enter as damping, a cable's pull
(``cart_spring``) as stiffness; dry friction,
dead band, bias and quadratic drag have no derivative (or a zero one) at rest and are left out, as
seed 003 does for its LQR design; a rail tilt (``rail_tilt``) moves the rest itself (the pole
balances at its tilt, the cart held by the slope's pull) and is left out too, like the bias. ``input='force'`` (default) takes u in N, as the documents'
A, B; ``input='pwm'`` takes u in % PWM through the actuator gain.
"""
import numpy as np
from scipy.linalg import expm
from scipy import signal

from .model import load_model


def linearize(model, input='force'):
    model = load_model(model)
    p = model.plant
    M, m, l, inertia, g = p.cart_mass, p.pole_mass, p.pole_com_distance, p.pole_inertia, p.gravity
    bx = bt = kx = 0.0
    for e in model.effects:
        dx, dt = e.linear_damping()
        bx += dx
        bt += dt
        kx += e.linear_stiffness()
    mass = np.array([[M + m, m * l], [m * l, inertia + m * l * l]])
    inv = np.linalg.inv(mass)
    # generalised forces linearised: Q = [F - kx x - bx xdot, m g l theta - bt thetadot]
    dq_dstate = np.array([[-kx, -bx, 0.0, 0.0], [0.0, 0.0, m * g * l, -bt]])
    acc = inv @ dq_dstate
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[1] = acc[0]
    A[3] = acc[1]
    B = np.zeros((4, 1))
    B[1, 0], B[3, 0] = inv[:, 0]
    if input == 'pwm':
        B = B * model.actuator.gain
    elif input != 'force':
        raise ValueError(f"input must be 'force' or 'pwm', not {input!r}")
    return A, B


def c2d(A, B, Ts):
    """Zero-order-hold discretisation: (Ad, Bd) with x[k+1] = Ad x[k] + Bd u[k]."""
    A = np.atleast_2d(A)
    B = np.atleast_2d(B)
    n, r = A.shape[0], B.shape[1]
    block = np.zeros((n + r, n + r))
    block[:n, :n] = A
    block[:n, n:] = B
    E = expm(block * Ts)
    return E[:n, :n], E[:n, n:]


def ss2tf_z(Ad, Bd, output, Ts=None):
    """Discrete transfer function (num, den in powers of z) from input 0 to state ``output``."""
    C = np.zeros((1, Ad.shape[0]))
    C[0, output] = 1.0
    num, den = signal.ss2tf(Ad, Bd, C, np.zeros((1, Bd.shape[1])))
    num = np.trim_zeros(np.where(np.abs(num[0]) < 1e-14 * np.abs(num[0]).max(), 0.0, num[0]), 'f')
    return num, den


def discrete_model(model, input='force'):
    """(Ad, Bd, Ts): the model's ZOH discretisation at its sample time."""
    model = load_model(model)
    A, B = linearize(model, input)
    Ts = model.plant.sample_time
    Ad, Bd = c2d(A, B, Ts)
    return Ad, Bd, Ts
