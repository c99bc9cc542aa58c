"""Arm recordings (CSV t_ms, voltage_v, theta_deg) and ARX/ARMAX identification of the arm from a
PRBS experiment about the 45 deg trim, compared with seed 002's G(z) (eq. 35).

Criteria: docs/helicopter.md, "Identification of the arm", fixed before the run.
"""
import csv
import math

import numpy as np
import pytest

from pend_id.identification.armax import armax
from pend_id.identification.arx import arx
from pend_id.data import DataError, Run, load_runs, select
from pend_id.identification.excitation import prmls
from pend_id.identification.metrics import fit_pct
from pend_id.identification.predict import simulate
from pend_plant import arm

DOC_DEN = [1, -2.397, 2.118, -0.6756]
DOC_NUM = [0.001412, 0.005055, 0.001161]


def _write_csv(path, t, u, theta, setpoint=None):
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['t_ms', 'voltage_v', 'theta_deg'] + (['theta_setpoint_deg'] if setpoint is not None else []))
        for k in range(len(u)):
            row = [f'{1000 * t[k]:.3f}', f'{u[k]:.6f}', f'{math.degrees(theta[k]):.6f}']
            if setpoint is not None:
                row.append(f'{math.degrees(setpoint[k]):.6f}')
            w.writerow(row)
    return path


def _experiment(tmp_path, seconds, seed):
    """The arm at its 45 deg trim, then a binary PRBS of +-0.5 V (hold >= 0.3 s); written as an arm
    CSV run of the measured (ADC) angle and the command in force over each sample."""
    op = arm.trim('cefetmg2024')
    u = op.voltage + prmls(seconds, 0.1, 2, 0.3, 0.5, seed=seed) * 1.0
    r = arm.forced_response('cefetmg2024', u, op.state)
    return _write_csv(tmp_path / f'arm_prbs_{seed}.csv', r.t[:-1], u, r.theta[:-1]), op


def test_arm_csv_runs_load_in_si(tmp_path):
    t = np.arange(50) * 0.05                 # any uniform sample time
    theta = np.radians(np.linspace(0, 45, 50))
    path = _write_csv(tmp_path / 'arm.csv', t, np.full(50, 6.0), theta, setpoint=np.full(50, math.pi / 4))
    (run,) = load_runs(path)
    assert isinstance(run, Run) and run.plant == 'arm' and run.x is None
    assert run.Ts == pytest.approx(0.05)
    np.testing.assert_allclose(run.theta, theta, atol=1e-7)
    np.testing.assert_allclose(run.u, 6.0)
    np.testing.assert_allclose(run.setpoint, math.pi / 4, atol=1e-7)
    assert len(run.head(10)) == 10 and run.head(10).x is None
    assert select([run])[0].theta[-1] == pytest.approx(math.pi / 4)   # no cart-pole angle cut
    with pytest.raises(KeyError, match='no x'):
        run.signal('x')


def test_bad_arm_csv_says_file_and_what(tmp_path):
    p = tmp_path / 'bad.csv'
    p.write_text('t_ms,voltage_v\n0,1\n100,1\n')
    with pytest.raises(DataError, match='bad.csv.*theta_deg'):
        load_runs(p)
    rows = ['t_ms,voltage_v,theta_deg'] + [f'{100 * k},6,{k}' for k in range(12)]
    rows[5] = '400,6,lots'
    p.write_text('\n'.join(rows) + '\n')
    with pytest.raises(DataError, match='theta_deg.*lots'):
        load_runs(p)


@pytest.fixture(scope='module')
def prbs_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp('arm')
    est, op = _experiment(d, 120.0, seed=1)
    val, _ = _experiment(d, 60.0, seed=2)
    (e,), (v,) = load_runs(est), load_runs(val)
    # deviations from the trim: the linear model's variables
    dev = [(r.theta - op.theta, r.u - op.voltage) for r in (e, v)]
    return dev


def _check_against_document(model, val):
    den = np.asarray(model.A, float)
    num = np.asarray(model.B[0], float)
    poles = np.roots(den)
    doc = np.roots(DOC_DEN)
    for p in poles:
        assert np.min(np.abs(doc - p)) < 0.03, (poles, doc)
    gain = num.sum() / den.sum()
    assert gain == pytest.approx(sum(DOC_NUM) / sum(DOC_DEN), rel=0.05)
    y, u = val
    yhat = simulate(model, u, ic='estimate', y=y)
    assert fit_pct(y, yhat) >= 90.0


@pytest.mark.xfail(strict=True, reason='ARX poles 0.765+-0.393j, 0.651 vs 0.790+-0.451j, 0.816: the '
                   'ADC quantisation is output noise, which biases the equation-error ARX estimate '
                   '(see test_arx_bias_comes_from_the_adc); ARMAX models it and passes')
def test_arx_of_the_arm_matches_the_documents_gz(prbs_runs):
    model = arx(prbs_runs[0], 3, 3, 1)
    _check_against_document(model, prbs_runs[1])


def test_arx_bias_comes_from_the_adc():
    """The explanation of the ARX miss: the same experiment read by an ideal sensor meets the
    criterion (poles within 0.03 of the document's)."""
    from pend_plant.model import load_model
    ideal = load_model('cefetmg2024').without('adc_quantization')
    op = arm.trim(ideal)
    u = op.voltage + prmls(120.0, 0.1, 2, 0.3, 0.5, seed=1)
    r = arm.forced_response(ideal, u, op.state)
    model = arx((r.theta[:-1] - op.theta, u - op.voltage), 3, 3, 1)
    doc = np.roots(DOC_DEN)
    assert all(np.min(np.abs(doc - p)) < 0.03 for p in np.roots(model.A))


def test_armax_of_the_arm_matches_the_documents_gz(prbs_runs):
    model = armax(prbs_runs[0], 3, 3, 1, 1)
    _check_against_document(model, prbs_runs[1])


def test_arm_bags_load_as_arm_runs(tmp_path):
    """A bag as plant_sim + recorder write it for the arm: joint ``arm``, ``voltage_cmd`` (V)."""
    from pend_id.data.bagfile import BagRecorder, serialize, typestore
    ts = typestore()
    Time, Header = ts.types['builtin_interfaces/msg/Time'], ts.types['std_msgs/msg/Header']
    t0 = 1_700_000_000 * 10**9
    path = tmp_path / 'arm_bag'
    with BagRecorder(path) as bag:
        for k in range(40):                          # Ts = 0.1 s
            t = t0 + k * 10**8
            js = ts.types['sensor_msgs/msg/JointState'](
                header=Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=''),
                name=['arm'], position=np.array([0.01 * k]), velocity=np.array([0.1]),
                effort=np.array([0.0]))
            bag.write('/joint_states', 'sensor_msgs/msg/JointState',
                      serialize(js, 'sensor_msgs/msg/JointState'), t)
            bag.write('/voltage_cmd', 'std_msgs/msg/Float64',
                      serialize(ts.types['std_msgs/msg/Float64'](data=6.0 + 0.01 * k),
                                'std_msgs/msg/Float64'), t + 10**6)
    (run,) = load_runs(path)
    assert run.plant == 'arm' and run.x is None and run.Ts == pytest.approx(0.1)
    np.testing.assert_allclose(run.theta, 0.01 * np.arange(40))
    np.testing.assert_allclose(run.u, 6.0 + 0.01 * np.arange(40))   # u[k] answers state k


def test_model_based_commands_say_why_an_arm_run_is_too_short(tmp_path, capsys):
    from pend_id.cli import main
    t = np.arange(30) * 0.1
    path = _write_csv(tmp_path / 'arm.csv', t, np.full(30, 6.0), np.full(30, 0.5))
    assert main(['compare', str(path), '--model', 'cefetmg2024']) == 2
    assert 'too short' in capsys.readouterr().err
