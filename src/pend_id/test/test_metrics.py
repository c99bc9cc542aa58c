"""nrmse / fit, compare (1-step, k-step, simulation, initial conditions) and resid."""
import numpy as np
import pytest
from scipy.signal import lfilter

from pend_id.identification.armax import armax
from pend_id.identification.arx import arx
from pend_id.identification.metrics import compare, fit_pct, nrmse, resid
from pend_id.identification.polynomial import PolynomialModel
from pend_id.identification.predict import predict


def test_nrmse_and_fit_definition():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert nrmse(y, y) == 0 and fit_pct(y, y) == 100
    assert nrmse(y, np.full(4, 2.5)) == pytest.approx(1.0)     # the mean predicts nothing
    yhat = y + np.array([0.5, -0.5, 0.5, -0.5])
    assert fit_pct(y, yhat) == pytest.approx((1 - 1 / np.sqrt(5)) * 100)


def test_compare_noise_free_with_unknown_initial_state():
    rng = np.random.default_rng(0)
    A, B = [1.0, -1.5, 0.7], [0.0, 1.0, 0.5]
    u = rng.choice([-1.0, 1.0], 200)
    y = lfilter(B, A, u, zi=[3.0, -2.0])[0]
    m = PolynomialModel(A, [B], [1.0], [1])
    for h in (1, 5, None):
        c = compare(m, (y, u), h)
        assert c.fits[0] == pytest.approx(100, abs=1e-6) and c.horizon == h
    zero = compare(m, (y, u), None, ic='zero')
    assert zero.fits[0] < 99                                  # the initial state matters


def test_k_step_prediction_of_ar1():
    """y = a y(t-1) + e: the k-step prediction is a^k y(t-k)."""
    a = 0.8
    rng = np.random.default_rng(1)
    y = lfilter([1], [1, -a], rng.normal(size=300))
    m = PolynomialModel([1, -a], [[0.0, 0.0]], [1.0], [1])
    u = np.zeros(300)
    for k in (1, 3):
        p = predict(m, y, u, k, ic='zero')
        assert p[k:] == pytest.approx(a ** k * y[:-k])
    # ARMAX one-step: C yhat = (C - A) y
    c1 = 0.5
    m2 = PolynomialModel([1, -a], [[0.0, 0.0]], [1.0, c1], [1])
    p = predict(m2, y, u, 1, ic='zero')
    ref = lfilter([0, c1 + a], [1, c1], y)
    assert p == pytest.approx(ref)


def test_pooled_and_per_run_fits():
    rng = np.random.default_rng(2)
    A, B = [1.0, -0.9], [0.0, 1.0]
    runs = []
    for s in (0.01, 1.0):
        u = rng.normal(size=300)
        runs.append((lfilter(B, A, u) + s * rng.normal(size=300), u))
    m = PolynomialModel(A, [B], [1.0], [1])
    c = compare(m, runs, 1)
    assert c.fits[0] > 99 and c.fits[1] < c.fits[0]
    y = np.concatenate([r[0] for r in runs])
    yh = np.concatenate(c.yhat)
    assert c.pooled_fit == pytest.approx(fit_pct(y, yh))
    assert c.to_dict()['runs'][1]['fit_pct'] == pytest.approx(c.fits[1])


def test_resid_white_for_true_model_not_for_arx_on_coloured_noise():
    rng = np.random.default_rng(3)
    A, B, C = [1.0, -1.5, 0.7], [0.0, 1.0, 0.5], [1.0, -0.7, 0.3]
    data = []
    for _ in range(4):
        u = rng.choice([-1.0, 1.0], 500)
        data.append((lfilter(B, A, u) + lfilter(C, A, 0.5 * rng.normal(size=500)), u))
    good = resid(armax(data, 2, 2, 2, 1), data)
    assert good.white and good.independent
    assert good.bound == pytest.approx(2.5758 / np.sqrt(2000), rel=1e-3)
    assert good.autocorr[0] == pytest.approx(1.0)
    bad = resid(arx(data, 2, 2, 1), data)
    assert not bad.white
    assert np.max(np.abs(bad.autocorr[1:])) > bad.bound
    d = bad.to_dict()
    assert d['white'] is False and len(d['crosscorr'][0]['values']) == 51


def test_resid_detects_feedback_but_not_dependence():
    """u(t) = -k y(t) + r(t): residuals of the true model are white, independent of past u, but
    correlated with later inputs (feedback)."""
    rng = np.random.default_rng(4)
    a, b, k = 0.9, 1.0, 0.5
    data = []
    for _ in range(4):
        n = 800
        y, u = np.zeros(n), np.zeros(n)
        e = 0.3 * rng.normal(size=n)
        r = rng.normal(size=n)
        for t in range(n):
            if t:
                y[t] = a * y[t - 1] + b * u[t - 1] + e[t]
            u[t] = -k * y[t] + r[t]
        data.append((y, u))
    m = PolynomialModel([1, -a], [[0, b]], [1.0], [1])
    res = resid(m, data)
    assert res.white and res.independent and res.feedback
