"""Every controller in closed loop with the simulator core (pend_plant.simulate.closed_loop)."""
import math

import numpy as np
import pytest

from pend_control import make_controller, tuning
from pend_control.lqr import design
from pend_plant.limits import OperatingLimits
from pend_plant.model import load_model
from pend_plant.simulate import closed_loop

SEED003_K = np.array([1.0, 11.4366, 43.2641, 7.5058])   # F = x + 11.4366 xd + 43.2641 th + 7.5058 thd, ours


def balanced(r, x0, tol_x=0.02, theta_max=math.radians(36)):
    """Upright and back at x0 at the end, |theta| below theta_max all along."""
    return (abs(r.states[-1, 2]) < math.radians(0.5) and abs(r.states[-1, 0] - x0) < tol_x
            and np.abs(r.states[:, 2]).max() < theta_max)


def scaled(model, s=2.45):
    """Masses and pole length times s, inertia consistently (m l^2: s^3)."""
    p = model.plant
    return model.with_params({'plant.cart_mass': p.cart_mass * s, 'plant.pole_mass': p.pole_mass * s,
                              'plant.pole_com_distance': p.pole_com_distance * s,
                              'plant.pole_inertia': p.pole_inertia * s ** 3})


@pytest.mark.parametrize('kind', ['cascade_pidf', 'lqr', 'smc'])
def test_every_controller_balances_from_5_degrees(kind):
    model = load_model('utfpr2022')
    x0 = 0.433
    r = closed_loop(model, make_controller(kind, model), 15.0, x0=[x0, 0, math.radians(5), 0])
    assert balanced(r, x0)
    lim = OperatingLimits.for_rail(model.plant.rail_length)
    assert all(lim.inside(s[0], s[2]) for s in r.states)


def test_whitebox_preset_balances_but_vibrates_as_on_the_real_plant():
    """Read in % units the white-box gains are 8.3x the designed loop gain: a 70 % limit cycle."""
    model = load_model('utfpr2022')
    ctrl = make_controller('cascade_pidf', model, preset='whitebox_rootlocus')
    r = closed_loop(model, ctrl, 10.0, x0=[0.433, 0, math.radians(5), 0])
    assert np.abs(r.states[:, 2]).max() < math.radians(15)
    tail = r.u[-300:]
    assert np.abs(tail).max() == pytest.approx(70.0)                 # hits the firmware's clamp
    assert np.mean(np.diff(np.sign(tail)) != 0) > 0.3                # fast sign changes
    armax = closed_loop(model, make_controller('cascade_pidf', model), 10.0,
                        x0=[0.433, 0, math.radians(5), 0])
    assert np.abs(armax.u[-300:]).max() < 1.0


def test_lqr_recovers_large_initial_angles():
    model = load_model('londrina2022:viscous')
    ctrl = make_controller('lqr', model, discrete=False)

    def recovers(deg):
        """Upright after 15 s without the pole ever passing the horizontal (the cart's slow
        return, time constant ~10 s with the heavy viscous friction, is not required)."""
        r = closed_loop(model, ctrl, 15.0, x0=[0, 0, math.radians(deg), 0],
                        stop=lambda t, s: abs(s[2]) > math.pi / 2)
        return r.t[-1] == pytest.approx(15.0) and abs(r.states[-1, 2]) < math.radians(0.5)
    assert recovers(66.0)                   # seed 003: 58 deg
    assert not recovers(68.0)               # a linear law is not global


def test_lqr_fails_and_boundary_layer_smc_survives_the_2_45x_plant():
    for case in ('frictionless', 'viscous', 'general'):
        nominal = load_model(f'londrina2022:{case}')
        plant = scaled(nominal)
        lqr = closed_loop(plant, make_controller('lqr', nominal, discrete=False), 10.0,
                          x0=[0, 0, math.radians(5), 0], stop=lambda t, s: abs(s[2]) > math.pi / 2)
        assert not balanced(lqr, 0.0, tol_x=0.05), case
        smc = closed_loop(plant, make_controller('smc', nominal), 20.0,
                          x0=[0, 0, math.radians(5), 0], stop=lambda t, s: abs(s[2]) > math.pi / 2)
        assert balanced(smc, 0.0, tol_x=0.05), case     # and the cart came back


def test_boundary_layer_ends_the_chattering():
    model = load_model('londrina2022:viscous')
    x0 = [0, 0, math.radians(5), 0]
    doc = dict(lambda1=1.0, lambda2=1.0, k_x=0.0, k_v=0.0)
    sgn = closed_loop(model, make_controller('smc', model, phi=0.0, **doc), 20.0, x0=x0)
    layer = closed_loop(model, make_controller('smc', model, phi=0.3, **doc), 20.0, x0=x0)
    assert abs(sgn.states[-1, 2]) < 0.01 and abs(layer.states[-1, 2]) < 0.01
    chatter = lambda r: np.mean(np.abs(np.diff(r.u[-500:])))     # noqa: E731
    assert chatter(layer) < 0.05 * chatter(sgn)
    # the document's law leaves the cart drifting, ours brings it back
    assert abs(sgn.states[-1, 1]) > 1e-3 or abs(sgn.states[-1, 0]) > 0.05
    ours = closed_loop(model, make_controller('smc', model), 20.0, x0=x0)
    assert abs(ours.states[-1, 0]) < 0.02


def test_cascade_armax_follows_the_thesis_setpoint_sequence():
    """20 % -> 35 % -> 20 % -> 80 % of the rail (seed 000 section 4.3.3), actuator gain from the
    ARMAX model identified on the real plant."""
    gain = tuning.actuator_gain_from_armax('utfpr2022')
    model = load_model('utfpr2022').with_params({'actuator.gain': gain})
    lim = OperatingLimits.for_rail(model.plant.rail_length)
    pct = lambda t: 20.0 if t < 3 else 35.0 if t < 8 else 20.0 if t < 12 else 80.0   # noqa: E731
    r = closed_loop(model, make_controller('cascade_pidf', model, preset='armax_rootlocus'), 32.0,
                    x0=[0.2 * 0.866, 0, 0, 0], setpoint=lambda t: pct(t) * 0.00866,
                    stop=lambda t, s: not lim.inside(s[0], s[2]))
    assert r.t[-1] == pytest.approx(32.0)                   # never left the operating limits
    x_pct = r.states[:, 0] / 0.00866
    assert x_pct[int(7.9 / 0.01)] == pytest.approx(35.0, abs=2.0)
    assert x_pct[int(11.9 / 0.01)] == pytest.approx(20.0, abs=2.0)
    assert x_pct[-1] == pytest.approx(80.0, abs=1.0)
    assert x_pct[int(12 / 0.01):int(14 / 0.01)].min() < 19.0     # non-minimum phase: backs up first


def test_lqr_gain_against_seed003():
    """Q = I, R = 1, viscous case: the position entry is exactly 1; J = 0.0129 is the closest."""
    viscous = load_model('londrina2022:viscous')
    k_code = -design(viscous, discrete=False)[0]                            # J = m l^2 / 12
    k_table = -design(viscous.with_params({'plant.pole_inertia': 0.0129}), discrete=False)[0]
    assert k_code[0] == pytest.approx(1.0, abs=1e-9) and k_table[0] == pytest.approx(1.0, abs=1e-9)
    assert np.linalg.norm(k_table - SEED003_K) < np.linalg.norm(k_code - SEED003_K)
    assert k_table[1:3] == pytest.approx(SEED003_K[1:3], rel=0.04)           # xd and theta entries
    assert k_table[3] == pytest.approx(SEED003_K[3], rel=0.3)


def test_whitebox_gains_in_the_units_they_were_designed_in():
    """Converted from rad/N to % (x 0.12 inner), the white-box tuning balances without the limit
    cycle, and its 39 % overshoot takes the cart past 95 % on the 20 % -> 80 % step, as the thesis
    saw on the real plant."""
    from pend_control.presets import si_design_to_percent
    model = load_model('utfpr2022')
    g = si_design_to_percent('whitebox_rootlocus', model.actuator.gain, model.plant.rail_length)
    assert g['inner']['Kp'] == pytest.approx(-92.2 * 0.1199, rel=1e-3)
    ctrl = make_controller('cascade_pidf', model, inner=g['inner'], outer=g['outer'])
    r = closed_loop(model, ctrl, 10.0, x0=[0.433, 0, math.radians(5), 0])
    assert balanced(r, 0.433) and np.abs(r.u[-300:]).max() < 0.1
    step = closed_loop(model, ctrl, 15.0, x0=[0.2 * 0.866, 0, 0, 0], setpoint=0.8 * 0.866)
    lim = OperatingLimits.for_rail(model.plant.rail_length)
    assert step.states[:, 0].max() > lim.cart_max


def test_lqr_integral_action_removes_the_offset_of_a_constant_force():
    from pend_plant.effects import make_effect
    model = load_model('utfpr2022').with_effects(make_effect('cart_bias_force', f_b=0.1))
    x0 = [0.433, 0, 0, 0]
    plain = closed_loop(model, make_controller('lqr', model), 30.0, x0=x0)
    K = design(model)[0]
    # without integral action the cart settles where the position gain balances the bias
    assert plain.states[-1, 0] - 0.433 == pytest.approx(0.1 / K[0], rel=0.05)
    integral = closed_loop(model, make_controller('lqr', model, q_int=1.0), 30.0, x0=x0)
    assert abs(integral.states[-1, 0] - 0.433) < 1e-3


def test_every_controller_balances_with_quantised_noisy_sensors():
    """Encoders (11547 counts/m, 2400 counts/rev), noise, velocities by backward difference."""
    from pend_plant.effects import make_effect
    model = load_model('utfpr2022').with_effects(make_effect('encoder_quantization'))
    for kind in ('cascade_pidf', 'lqr', 'smc'):
        r = closed_loop(model, make_controller(kind, model), 10.0, x0=[0.433, 0, math.radians(5), 0],
                        noise=(0.0005, 0.002), seed=1)
        assert np.abs(r.states[-300:, 2]).max() < math.radians(1.5), kind
        assert np.abs(r.states[-300:, 0] - 0.433).max() < 0.06, kind
