"""Linearisation and discretisation of the thesis' white-box model against SPEC section 1."""
import numpy as np
import pytest

from pend_plant.linearize import c2d, discrete_model, linearize, ss2tf_z
from pend_plant.model import load_model


def test_utfpr2022_continuous_matrices_match_the_thesis():
    A, B = linearize('utfpr2022')
    assert A[1, 2] == pytest.approx(-0.364, abs=5e-4)
    assert A[3, 2] == pytest.approx(33.285, abs=5e-3)
    assert B[1, 0] == pytest.approx(1.459, abs=5e-4)
    assert B[3, 0] == pytest.approx(-4.772, abs=5e-4)
    assert A[0, 1] == A[2, 3] == 1.0


def test_utfpr2022_discrete_poles_and_transfer_functions():
    Ad, Bd, Ts = discrete_model('utfpr2022')
    assert Ts == 0.01
    poles = np.sort(np.linalg.eigvals(Ad).real)
    assert poles[-1] == pytest.approx(1.059, abs=5e-4)
    assert poles[0] == pytest.approx(0.944, abs=5e-4)
    num, den = ss2tf_z(Ad, Bd, 0)          # G_x/u
    assert num[0] == pytest.approx(7.293e-5, rel=1e-3)
    np.testing.assert_allclose(num / num[0], [1, -1.003, -1.003, 1.000], atol=6e-4)
    np.testing.assert_allclose(den, [1, -4.003, 6.007, -4.003, 1], atol=6e-4)


def test_pwm_input_scales_by_the_actuator_gain():
    model = load_model('utfpr2022')
    _, Bf = linearize(model)
    _, Bp = linearize(model, input='pwm')
    np.testing.assert_allclose(Bp, Bf * model.actuator.gain)


def test_viscous_effects_enter_the_linearisation_as_damping():
    A0, _ = linearize('londrina2022:frictionless')
    A1, _ = linearize('londrina2022:viscous')
    assert A0[1, 1] == 0.0 and A1[1, 1] < 0.0 and A1[3, 3] != 0.0


def test_c2d_of_a_double_integrator():
    Ad, Bd = c2d(np.array([[0, 1], [0, 0]]), np.array([[0], [1]]), 0.1)
    np.testing.assert_allclose(Ad, [[1, 0.1], [0, 1]])
    np.testing.assert_allclose(Bd.ravel(), [0.005, 0.1])
