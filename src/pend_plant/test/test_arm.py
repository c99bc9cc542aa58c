"""The helicopter arm (seed 002): model file, trim, linear models, relay test, effects, sensor.

Tolerances are the ones in docs/helicopter.md ("Pass criteria"), fixed before the runs.
"""
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from pend_plant import arm
from pend_plant.effects import make_effect
from pend_plant.model import ModelError, load_model, shipped_models

DOC_A = np.array([[0, 0, 0, 1], [0, -7121, 1600, 0], [0, -0.01, -2, 0], [-27.75, 42.14, 0, -1.92]])


def test_the_arm_model_file_loads_as_a_second_plant_kind():
    m = load_model('cefetmg2024')
    assert 'cefetmg2024' in shipped_models()
    assert m.kind == 'arm' and isinstance(m, arm.ArmModel) and m.joints == ('arm',)
    assert (m.plant.arm_mass, m.plant.arm_length, m.plant.sample_time) == (0.25, 0.25, 0.1)
    assert m.plant.angle_limit == pytest.approx(math.pi / 2)
    assert [e.id for e in m.effects] == ['adc_quantization']
    assert load_model('utfpr2022').kind == 'cartpole'
    # the named-parameter machinery is the cart-pole's
    m2 = m.with_params({'plant.arm_damping': 0.05, 'adc_quantization.bits': 12})
    assert m2.get('plant.arm_damping') == 0.05 and m2.get('adc_quantization.bits') == 12
    assert 'plant.thrust_coefficient' in m.param_names()


def test_cart_effects_do_not_apply_to_the_arm(tmp_path):
    m = load_model('cefetmg2024')
    with pytest.raises(ModelError, match='cart_coulomb.*does not apply to the arm'):
        m.with_effects(make_effect('cart_coulomb'))
    from pend_plant.model import _find
    d = yaml.safe_load(open(_find('cefetmg2024')))
    d['effects'] = [{'id': 'encoder_quantization'}]
    path = tmp_path / 'bad_arm.yaml'
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(ModelError, match='bad_arm.yaml.*encoder_quantization'):
        load_model(str(path))
    d['effects'] = []
    d['plant']['wing_span'] = 1.0
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(ModelError, match='plant.wing_span'):
        load_model(str(path))


def test_trim_at_45_degrees_reproduces_the_operating_voltage():
    op = arm.trim('cefetmg2024', math.radians(45))
    assert op.voltage == pytest.approx(6.5326, rel=1e-3)
    # and the simulated plant holds 45 deg at that voltage
    r = arm.forced_response('cefetmg2024', np.full(5, op.voltage), op.state)
    assert np.degrees(r.states[-1, 0]) == pytest.approx(45.0, abs=1e-3)


def test_linearisation_reproduces_eq_30():
    A, B, C, D = arm.linearize('cefetmg2024')
    nz = DOC_A != 0
    np.testing.assert_allclose(A[nz], DOC_A[nz], rtol=1e-2)
    assert np.all(A[~nz] == 0)
    np.testing.assert_array_equal(B.ravel(), [0, 0, 1, 0])
    np.testing.assert_array_equal(C.ravel(), [1, 0, 0, 0])


def test_reduced_and_discrete_transfer_functions_reproduce_eqs_32_and_35():
    r = arm.reduced_models('cefetmg2024')
    num, den = r['G']
    # eq. 31 as printed has exponent signs lost (2.796e-4 for 2.796e4 ...); its poles are exact:
    np.testing.assert_allclose(np.sort_complex(np.roots(den)),
                               np.sort_complex([-7121.08, -2.0023, -0.95982 + 5.17915j,
                                                -0.95982 - 5.17915j]), rtol=1e-3)
    n1, d1 = r['G1']
    np.testing.assert_allclose(n1, [9.468], rtol=1e-2)
    np.testing.assert_allclose(d1, [1, 3.922, 31.59, 55.56], rtol=1e-2)
    nz, dz = r['Gz']
    np.testing.assert_allclose(nz, [0.001412, 0.005055, 0.001161], rtol=1e-2)
    np.testing.assert_allclose(dz, [1, -2.397, 2.118, -0.6756], rtol=1e-2)


def test_relay_experiment_oscillates_with_the_documents_period():
    period, amplitude, _ = arm.relay_test('cefetmg2024', math.radians(45), 3.0, 9.0)
    assert period == pytest.approx(1.12, rel=0.10)
    assert amplitude > math.radians(5)


def test_open_loop_steps_of_section_4():
    # Fig. 11: 6 V -> about 0.7 rad = 40.1 deg (tolerance set after a first run, see the docs)
    r = arm.forced_response('cefetmg2024', np.full(150, 6.0))
    assert np.degrees(r.states[-1, 0]) == pytest.approx(40.1, rel=1e-2)
    # Fig. 12: 9 V lifts the arm past 90 deg near t = 3 s; the rig's end stop holds it at 90 deg
    r = arm.forced_response('cefetmg2024', np.full(60, 9.0))
    assert r.states[-1, 0] == pytest.approx(math.pi / 2)
    free = load_model('cefetmg2024').with_params({'plant.angle_limit': 0.0})
    r = arm.forced_response(free, np.full(60, 9.0))
    k90 = np.argmax(r.states[:, 0] > math.pi / 2)
    assert 2.0 < r.t[k90] < 4.0 and r.states[-1, 0] > math.pi
    assert np.max(r.theta) == pytest.approx(math.pi / 2, abs=2e-3)   # the pot's reading saturates


def test_the_adc_quantises_the_reading_to_10_bits():
    r = arm.forced_response('cefetmg2024', np.full(30, 6.3))
    q = math.pi / 1024
    np.testing.assert_allclose(r.theta / q, np.round(r.theta / q), atol=1e-9)
    assert np.max(np.abs(r.theta - r.states[:, 0])) <= q / 2 + 1e-12
    ideal = load_model('cefetmg2024').without('adc_quantization')
    r = arm.forced_response(ideal, np.full(30, 6.3))
    np.testing.assert_allclose(r.theta, r.states[:, 0])


@pytest.mark.parametrize('effect', [
    'pole_viscous:b_v=0.02', 'pole_air_drag:c_d=0.05', 'pole_coulomb:b_c=0.02',
    'pole_stribeck:b_s=0.02,eta_s=0.05', 'input_delay:delay=0.2', 'actuator_lag:tau=0.3',
    'voltage_deadband:width=1.0'])
def test_each_applicable_effect_composes_and_changes_the_response(effect):
    from pend_plant.effect_spec import parse_effect
    eid, _, rest = effect.partition(':')
    values = dict((k, float(v)) for k, v in (kv.split('=') for kv in rest.split(',')))
    nominal = load_model('cefetmg2024').without('adc_quantization')
    m = nominal.with_effects(arm.make_arm_effect(eid, **values))
    assert m.has(eid) and parse_effect(effect, m.make_effect).id == eid
    u = np.concatenate((np.full(20, 6.0), np.full(20, 7.0)))
    r0 = arm.forced_response(nominal, u)
    r1 = arm.forced_response(m, u)
    assert np.max(np.abs(r1.states[:, 0] - r0.states[:, 0])) > 1e-3


def test_dry_pivot_friction_sticks_without_creep():
    op = arm.trim('cefetmg2024')
    m = load_model('cefetmg2024').with_effects(make_effect('pole_coulomb', b_c=0.05))
    # a voltage step of 0.05 V changes the thrust torque by well under 0.05 N*m: the arm stays put
    r = arm.forced_response(m, np.full(30, op.voltage + 0.05), op.state)
    assert np.all(r.states[:, 1] == 0.0) and np.all(r.states[:, 0] == op.theta)
    r = arm.forced_response(m, np.full(30, op.voltage + 1.0), op.state)
    assert r.states[-1, 0] > op.theta + 0.05


def test_effects_cli_lists_what_applies_to_the_arm():
    out = subprocess.run([sys.executable, '-m', 'pend_plant.cli', 'effects', '--model', 'cefetmg2024'],
                         capture_output=True, text=True, check=True).stdout
    listed = {line.split()[0] for line in out.splitlines() if line and not line.startswith((' ', '(', 'effects'))}
    assert listed == set(arm.ARM_CATALOG)
    assert 'cart_coulomb' not in listed and 'voltage_deadband' in listed
    out = subprocess.run([sys.executable, '-m', 'pend_plant.cli', 'linearize', 'cefetmg2024'],
                         capture_output=True, text=True, check=True).stdout
    assert '6.5326 V' in out and 'G1(s)' in out


def test_a_delay_between_two_integration_steps_acts_continuously_on_the_arm():
    """As in the cart-pole kernel: the voltage reaching the motor over a period falls linearly with
    a delay that switches inside an integration step (1 ms here), not in stairs of that step."""
    m0 = load_model('cefetmg2024').without('adc_quantization')
    u = np.concatenate((np.full(5, 0.0), np.full(5, 6.0)))
    delays = np.linspace(0.2, 0.201, 11)
    v = []
    for d in delays:
        r = arm.forced_response(m0.with_effects(arm.make_arm_effect('input_delay', delay=d)), u, dt=1e-3)
        v.append(r.voltage[7])          # the period in which the delayed step arrives
    v = np.array(v)
    assert np.all(np.diff(v) < 0)
    np.testing.assert_allclose(v, np.polyval(np.polyfit(delays, v, 1), delays), atol=1e-9)
