"""Pins our reproduction of the thesis' identification (SPEC section 3) on the real runs.

ARX: the thesis' numbers are reproduced to the digit (91.76 %, 37.53 %). ARMAX: our prediction-error
estimate is close to but not Matlab's (94.32 % vs 94.26 %, 95.57 % vs 95.94 %; see
docs/identification.md); the pins are OUR numbers, and the thesis' own printed models are checked
against the data with our compare.
"""
from pathlib import Path

import numpy as np
import pytest

from pend_id.identification import thesis
from pend_id.data import load_runs
from pend_id.identification.metrics import compare
from pend_id.identification.polynomial import PolynomialModel

REPO = Path(__file__).resolve().parents[3]
DATA = REPO / 'data' / 'tcc_identification'
TOL = 0.05   # % of fit


@pytest.fixture(scope='module')
def results():
    return thesis.reproduce(DATA)


def test_matlab_data_selection_quirks():
    segs = thesis.segments(load_runs(DATA))
    lengths = [len(s.data) for s in segs]
    # run 1: 200 samples, first dropped, cut before sample 60 (|theta| > 18.64 %)
    assert lengths[:8] == [59, 46, 25, 47, 63, 72, 198, 197]
    run8 = load_runs(DATA / 'exp08_Planilha8.csv')[0]
    assert len(run8) == 168                       # 167 own rows + 30 carried over from run 7
    clean = thesis.segments(load_runs(DATA), matlab_quirks=False)
    assert len(clean[7].data) == 168


@pytest.mark.parametrize('key, fit, kept', [
    ('arx_theta_u', 91.7603, 16), ('arx_x_theta', 37.5265, 19),
    ('armax_theta_u', 94.3166, 21), ('armax_x_theta', 95.5692, 19)])
def test_fits(results, key, fit, kept):
    r = results[key]
    assert r.fit_first == pytest.approx(fit, abs=TOL)
    assert len(r.kept) == kept
    names = [s.name for s in thesis.segments(load_runs(DATA))]
    assert r.kept == [n for n, f in zip(names, r.own_fits) if f > thesis.KEEP_FIT_PCT]


def test_arx_matches_spec_to_the_digit(results):
    assert results['arx_theta_u'].fit_first == pytest.approx(91.76, abs=0.005)
    assert results['arx_x_theta'].fit_first == pytest.approx(37.53, abs=0.005)


def test_arx_polynomials(results):
    assert results['arx_theta_u'].model.A == pytest.approx([1, -1.586694, 0.553236], abs=2e-6)
    assert results['arx_theta_u'].model.B[0] == pytest.approx([0, -0.0023696, -0.0042393], abs=2e-7)
    assert results['arx_x_theta'].model.A == pytest.approx([1, -1.961609, 0.961568], abs=2e-6)


def test_armax_polynomials_poles_zeros(results):
    m = results['armax_theta_u'].model
    assert m.A == pytest.approx([1, -2.930878, 2.856913, -0.926237], abs=1e-4)
    assert m.B[0] == pytest.approx([0, -0.001986, 0.0010633, 0.0009151], abs=2e-6)
    assert sorted(m.poles().real) == pytest.approx([0.90248, 0.96651, 1.06189], abs=2e-3)
    assert sorted(m.zeros().real) == pytest.approx([-0.46197, 0.99736], abs=2e-3)
    assert m.zpk()[2] == pytest.approx(-0.0019860, rel=2e-3)
    # the thesis' poles: 1.062 and the pair of z^2 - 1.87 z + 0.8747; ours: 1.0619 and a pair with the
    # same sum and product to 0.3 % (a near-double root: real here, complex there)
    stable_pair = [p for p in m.poles() if abs(p) < 1]
    assert max(m.poles().real) == pytest.approx(1.062, abs=5e-4)
    assert sum(stable_pair).real == pytest.approx(1.87, abs=3e-3)
    assert np.prod(stable_pair).real == pytest.approx(0.8747, abs=3e-3)
    x = results['armax_x_theta'].model
    assert x.A == pytest.approx([1, -2.083298, 1.166618, -0.08332], abs=1e-4)
    assert sorted(x.zeros().real) == pytest.approx([0.0, 0.93444, 1.07207], abs=1e-3)
    assert x.zpk()[2] == pytest.approx(-0.71834, rel=2e-3)
    assert sorted(x.poles().real) == pytest.approx([0.08332, 0.99943, 1.00055], abs=1e-3)


@pytest.mark.parametrize('key, nk, col_in, col_out, reported', [
    ('armax_theta_u', 1, 0, 2, 94.26), ('armax_x_theta', 0, 2, 1, 95.94)])
def test_thesis_printed_models_score_their_reported_fit(results, key, nk, col_in, col_out, reported):
    """The printed eqs. 95-96, on our first kept segment, score within 0.1 % of the printed fit."""
    spec = thesis.SPEC[key]
    A = np.real(np.poly(spec['poles']))
    B = np.concatenate([np.zeros(nk), spec['gain'] * np.real(np.poly(spec['zeros']))])
    printed = PolynomialModel(A, [B], [1.0], [nk])
    segs = {s.name: s for s in thesis.segments(load_runs(DATA))}
    first = segs[results[key].kept[0]].data
    fit = compare(printed, (first[:, col_out], first[:, col_in]), None).fits[0]
    assert fit == pytest.approx(reported, abs=0.1)


def test_si_model_is_the_percent_model_rescaled(results):
    r = results['armax_theta_u']
    si = r.model_si
    assert si.poles() == pytest.approx(r.model.poles())
    assert si.dcgain() == pytest.approx(r.model.dcgain() * np.pi / 100)
    assert si.output_name == 'theta' and si.input_names == ['u']
