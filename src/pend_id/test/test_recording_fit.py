"""The identifier's fit on a recorded experiment (pend_id.identifier.fit): simulate a conditioned
PRMLS run of the utfpr2022 plant, record it as the identifier does, fit, check against the linear model."""
import json

import numpy as np
import pytest

from pend_id.data.bagfile import BagRecorder, serialize, typestore
from pend_id.cli import load_model
from pend_id.identification.excitation import Experiment, prmls
from pend_id.identifier.fit import fit_recording, summary, write_model
from pend_plant.limits import OperatingLimits
from pend_plant.linearize import discrete_model
from pend_plant.model import load_model as load_plant
from pend_plant.simulate import PlantSimulator

TS = typestore()


def joint_states(t_ns, y):
    T = TS.types
    stamp = T['builtin_interfaces/msg/Time'](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    msg = T['sensor_msgs/msg/JointState'](
        header=T['std_msgs/msg/Header'](stamp=stamp, frame_id=''), name=['cart', 'pole'],
        position=np.array([y[0], y[2]]), velocity=np.array([y[1], y[3]]), effort=np.zeros(2))
    return serialize(msg, 'sensor_msgs/msg/JointState')


def float64(v):
    return serialize(TS.types['std_msgs/msg/Float64'](data=float(v)), 'std_msgs/msg/Float64')


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    """A conditioned-PRMLS experiment on the simulated plant, recorded like the identifier records it."""
    path = tmp_path_factory.mktemp('fit') / 'id_sim'
    sim = PlantSimulator('utfpr2022', x0=[0.433, 0.0, 0.02, 0.0], noise=(1e-4, 1e-3), seed=1)
    exp = Experiment(prmls(3.0, 0.01, 8, 0.05, 60.0, seed=0), 0.01, limits=OperatingLimits.for_rail(0.866))
    y, t0 = sim.last_measurement, 10**15
    with BagRecorder(path, 'mcap') as bag:
        for k in range(400):
            t = t0 + k * 10**7
            bag.write('/joint_states', 'sensor_msgs/msg/JointState', joint_states(t, y), t + 100_000)
            if exp.stop_reason(k * 0.01, y[0], y[2]):
                break
            u, _ = exp.command(k * 0.01, y[2])
            bag.write('/pwm_cmd', 'std_msgs/msg/Float64', float64(u), t + 300_000)
            y = sim.step(u)
    assert k > 100      # the conditioned excitation kept the pole up for over a second
    return path


def test_fit_recovers_the_plant_poles(recording):
    result = fit_recording(recording, angle_limit_pct=18.64)
    m = result['models']['theta_u']
    fits = {c['horizon']: c['pooled_fit_pct'] for c in m['compare']}
    assert fits[1] > 95 and fits[None] > 80
    # the linearised plant's pendulum poles at 10 ms (1.059 unstable, 0.944; SPEC section 1)
    Ad, _, _ = discrete_model(load_plant('utfpr2022'), 'pwm')
    lin = np.linalg.eigvals(Ad)
    lin = lin[np.abs(lin - 1.0) > 0.01]
    poles = np.array([complex(*p) for p in m['model']['tf'][0]['poles']])
    for p in lin:
        assert np.min(np.abs(poles - p)) < 0.03, (poles, lin)
    assert result['models']['x_theta']['orders'] == [3, 3, 2, 0]
    assert result['selection']['n_samples'] <= result['selection']['n_samples_recorded']


def test_model_json_is_readable_by_pend_id(recording, tmp_path):
    result = fit_recording(recording)
    path = write_model(result, recording)
    assert path == recording / 'model.json'
    d = json.loads(path.read_text())
    assert set(d['models']) == {'theta_u', 'x_theta'}
    model = load_model(path)                       # pend-id compare --load model.json
    assert model.orders == (3, [3], 2, [1]) and model.output_name == 'theta'
    s = summary(result)
    assert float(s['theta_u.fit_1step_pct']) == pytest.approx(
        d['models']['theta_u']['compare'][0]['pooled_fit_pct'], abs=0.01)
    assert len(s['theta_u.poles'].split()) == 3


def test_bad_orders_and_empty_selection_are_refused(recording):
    with pytest.raises(ValueError, match='orders_theta_u'):
        fit_recording(recording, orders_theta_u=(0, 3, 2, 1))
    with pytest.raises(ValueError, match='no run keeps'):
        fit_recording(recording, angle_limit_pct=1e-4)
