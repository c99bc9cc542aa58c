"""Model files: shipped models load, bad files get errors naming the file, key and value."""
import math

import pytest
import yaml

from pend_plant.effects import CartCoulombFriction, make_effect
from pend_plant.model import ModelError, load_model, shipped_models


def test_shipped_models_load():
    assert {'utfpr2022', 'londrina2022'} <= set(shipped_models())
    m = load_model('utfpr2022')
    assert (m.plant.cart_mass, m.plant.pole_mass, m.plant.pole_com_distance) == (0.606, 0.105, 0.074)
    assert m.plant.pole_inertia == 1.8e-3 and m.plant.rail_length == 0.866
    assert m.plant.sample_time == 0.01 and 'actuator.gain' in m.free


def test_londrina_friction_cases():
    general = load_model('londrina2022:general')
    assert {e.id for e in general.effects} == {'cart_coulomb', 'cart_viscous', 'cart_stribeck',
                                               'pole_coulomb', 'pole_viscous', 'pole_stribeck'}
    assert general.get('cart_stribeck.eta_s') == 5e-2
    viscous = load_model('londrina2022', case='viscous')
    assert viscous.get('cart_viscous.b_v') == 5.4 and viscous.get('pole_viscous.b_v') == 2.4e-3
    assert load_model('londrina2022:frictionless').effects == ()
    with pytest.raises(ModelError, match='no case'):
        load_model('londrina2022:sticky')


def _write(tmp_path, d):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(d))
    return str(path)


def _base():
    return {'name': 'x', 'plant': {'cart_mass': 1.0, 'pole_mass': 0.1, 'pole_com_distance': 0.2,
                                   'pole_inertia': 1e-3}}


@pytest.mark.parametrize('change, words', [
    (lambda d: d.update(colour='red'), ['bad.yaml', 'colour']),
    (lambda d: d['plant'].update(wheel_count=4), ['bad.yaml', 'plant.wheel_count']),
    (lambda d: d['plant'].update(cart_mass=-1.0), ['bad.yaml', 'plant.cart_mass', '-1.0']),
    (lambda d: d['plant'].update(pole_mass=0.0), ['bad.yaml', 'plant.pole_mass', '0.0']),
    (lambda d: d['plant'].update(pole_inertia=float('nan')), ['bad.yaml', 'plant.pole_inertia', 'nan']),
    (lambda d: d.update(effects=[{'id': 'flux_capacitor'}]), ['bad.yaml', 'flux_capacitor']),
    (lambda d: d.update(effects=[{'id': 'cart_coulomb', 'mu': 1}]), ['bad.yaml', 'cart_coulomb', 'mu']),
    (lambda d: d.update(effects=[{'id': 'cart_coulomb', 'b_c': -2}]), ['bad.yaml', 'cart_coulomb.b_c', '-2']),
    (lambda d: d.update(effects=[{'id': 'cart_coulomb', 'b_c': 'lots'}]), ['bad.yaml', 'cart_coulomb.b_c', 'lots']),
    (lambda d: d['plant'].pop('cart_mass'), ['bad.yaml', 'plant.cart_mass', 'missing']),
    (lambda d: d.update(free=['actuator.torque']), ['bad.yaml', 'actuator.torque']),
])
def test_bad_model_files_say_file_key_and_value(tmp_path, change, words):
    d = _base()
    change(d)
    with pytest.raises(ModelError) as err:
        load_model(_write(tmp_path, d))
    for w in words:
        assert w in str(err.value)


def test_unknown_model_name_lists_the_shipped_ones():
    with pytest.raises(ModelError, match='utfpr2022'):
        load_model('no_such_model')


def test_composition_does_not_touch_the_plant_and_round_trips(tmp_path):
    base = load_model('utfpr2022')
    m = base.with_effects(CartCoulombFriction(b_c=0.4)).with_params({'actuator.gain': 0.3})
    assert base.effects == () and base.actuator.gain == 0.262
    assert m.get('cart_coulomb.b_c') == 0.4 and m.get('actuator.gain') == 0.3
    path = m.save(tmp_path / 'improved.yaml')
    again = load_model(str(path))
    assert again.effects == m.effects and again.actuator == m.actuator and again.free == m.free
    with pytest.raises(ModelError):
        m.with_params({'cart_coulomb.b_c': math.inf})


def test_a_model_without_an_effect_frees_none_of_its_parameters():
    m = load_model('utfpr2022').with_effects(make_effect('cart_coulomb', b_c=0.3)).with_free('cart_coulomb.b_c')
    assert 'cart_coulomb.b_c' in m.free
    w = m.without('cart_coulomb')
    assert not w.has('cart_coulomb') and 'cart_coulomb.b_c' not in w.free
    assert 'actuator.gain' in w.free                 # the others stay free
