"""ARX and ARMAX estimators on simulated systems with known parameters."""
import numpy as np
import pytest
from scipy.signal import lfilter

from pend_id.identification.armax import armax
from pend_id.identification.arx import arx
from pend_id.identification.polynomial import IdentificationError, PolynomialModel

A = [1.0, -1.5, 0.7]
B = [0.0, 1.0, 0.5]          # nk = 1, nb = 2
C = [1.0, -0.7, 0.3]


def prbs(rng, n):
    return rng.choice([-1.0, 1.0], n) * rng.uniform(0.5, 1.5)


def test_arx_exact_recovery_noise_free():
    rng = np.random.default_rng(1)
    u = prbs(rng, 300)
    y = lfilter(B, A, u)
    m = arx((y, u), 2, 2, 1)
    assert m.A == pytest.approx(A, abs=1e-10)
    assert m.B[0] == pytest.approx(B, abs=1e-10)
    assert m.C == pytest.approx([1.0])
    assert m.info['n_samples'] == 298


def test_arx_multi_run_no_regressor_across_boundaries():
    """Runs with unrelated initial states: exact only if no regressor spans two runs."""
    rng = np.random.default_rng(2)
    runs = []
    for k in range(4):
        u = prbs(rng, 60)
        zi = rng.normal(0, 5, 2)                          # each run starts somewhere else
        runs.append((lfilter(B, A, u, zi=zi)[0], u))
    m = arx(runs, 2, 2, 1)
    assert m.A == pytest.approx(A, abs=1e-10) and m.B[0] == pytest.approx(B, abs=1e-10)
    y = np.concatenate([r[0] for r in runs])
    u = np.concatenate([r[1] for r in runs])
    merged = arx((y, u), 2, 2, 1)                         # a naive concatenation is wrong
    assert np.max(np.abs(merged.A - A)) > 1e-3


def test_arx_two_inputs_with_own_delays():
    rng = np.random.default_rng(3)
    u1, u2 = prbs(rng, 400), rng.normal(size=400)
    B2 = [0.3, -0.2, 0.1]                                 # nk = 0, nb = 3
    y = lfilter(B, A, u1) + lfilter(B2, A, u2)
    m = arx((y, np.column_stack([u1, u2])), 2, [2, 3], [1, 0])
    assert m.B[0] == pytest.approx(B, abs=1e-10) and m.B[1] == pytest.approx(B2, abs=1e-10)
    assert m.orders == (2, [2, 3], 0, [1, 0])


def coloured_data(seed, runs=6, n=500, sigma=0.5):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(runs):
        u = prbs(rng, n)
        e = sigma * rng.normal(size=n)
        out.append((lfilter(B, A, u) + lfilter(C, A, e), u))
    return out


def test_armax_recovers_coloured_noise_system_where_arx_is_biased():
    data = coloured_data(4)
    m_arx = arx(data, 2, 2, 1)
    m = armax(data, 2, 2, 2, 1)
    err_arx = np.max(np.abs(m_arx.A - A))
    err_armax = np.max(np.abs(m.A - A))
    assert err_arx > 0.05                                 # equation-error bias with coloured noise
    assert err_armax < 0.02
    assert m.B[0] == pytest.approx(B, abs=0.03)
    assert m.C == pytest.approx(C, abs=0.05)
    assert m.noise_variance == pytest.approx(0.25, rel=0.1)
    assert m.info['converged'] and 0 < m.info['iterations'] < 50
    assert m.info['cost'] <= m.info['initial_cost']


def test_armax_progress_callback_and_init():
    data = coloured_data(5, runs=3)
    seen = []
    m = armax(data, 2, 2, 2, 1, progress=lambda *a: seen.append(a))
    assert seen and seen[-1][0] == m.info['iterations']
    again = armax(data, 2, 2, 2, 1, init=m)
    assert again.A == pytest.approx(m.A, abs=1e-4)


def test_too_few_samples_message():
    rng = np.random.default_rng(6)
    u = prbs(rng, 8)
    with pytest.raises(IdentificationError, match=r'5 usable samples .* for 9 parameters; at least 10 needed'):
        armax((lfilter(B, A, u), u), 3, 3, 3, 1)


def test_constant_input_rejected():
    u = np.ones(200)
    with pytest.raises(IdentificationError, match='constant'):
        arx((lfilter(B, A, u), u), 2, 2, 1)


def test_input_not_persistently_exciting():
    k = np.arange(400)
    u = np.sin(0.3 * k)                                   # a sinusoid: PE of order 2 only
    y = lfilter(B, A, u)
    arx((y, u), 2, 2, 1)                                  # nb = 2 is fine
    with pytest.raises(IdentificationError, match='not persistently exciting of order 3.*supports order 2'):
        arx((y, u), 2, 3, 1)


def test_model_transfer_functions():
    m = PolynomialModel([1, -1.5, 0.7], [[0, 2.0, 1.0]], [1], [1], Ts=0.01)
    num, den = m.tf()
    assert num == pytest.approx([0, 2, 1]) and den == pytest.approx([1, -1.5, 0.7])
    z, p, k = m.zpk()
    assert z == pytest.approx([-0.5]) and k == pytest.approx(2.0)
    assert sorted(np.abs(p)) == pytest.approx([np.sqrt(0.7)] * 2)
    assert m.dcgain() == pytest.approx(3 / 0.2)
    # nk = 0 and nb < na + 1 (as the thesis' x/theta): B/A has a zero at z = 0, no pole there
    m0 = PolynomialModel([1, -0.5, 0.1], [[1.0, 0.2]], [1], [0])
    assert sorted(m0.zeros().real) == pytest.approx([-0.2, 0.0])
    back = PolynomialModel.from_dict(m.to_dict())
    assert back.orders == m.orders and back.A == pytest.approx(m.A)


def test_compiled_and_numpy_paths_agree(monkeypatch):
    import pend_id.identification.armax as armax_mod
    data = coloured_data(7, runs=3, n=120)
    fast = armax(data, 2, 2, 2, 1)
    traced = armax(data, 2, 2, 2, 1, progress=lambda *a: None)     # the Python loop, same kernels
    monkeypatch.setattr(armax_mod, 'USE_KERNELS', False)
    ref = armax(data, 2, 2, 2, 1)                                    # numpy reference, Python loop
    for m in (traced, ref):
        assert m.A == pytest.approx(fast.A, abs=1e-8) and m.C == pytest.approx(fast.C, abs=1e-8)
        assert m.info['cost'] == pytest.approx(fast.info['cost'], rel=1e-9)


def test_estimated_initial_conditions_help_short_runs():
    """Short runs started away from rest: the estimated pre-sample errors lower the criterion."""
    rng = np.random.default_rng(8)
    data = []
    for _ in range(8):
        u = prbs(rng, 40)
        e = 0.3 * rng.normal(size=240)
        y = lfilter(B, A, np.r_[prbs(rng, 200), u]) + lfilter(C, A, e)
        data.append((y[200:], u))
    est = armax(data, 2, 2, 2, 1)
    zero = armax(data, 2, 2, 2, 1, ic='zero')
    assert est.info['ic'] == 'estimate' and zero.info['ic'] == 'zero'
    assert est.info['cost'] < zero.info['cost']
    with pytest.raises(ValueError, match='ic must be'):
        armax(data, 2, 2, 2, 1, ic='backcast')
