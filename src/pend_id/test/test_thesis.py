"""Pins our reproduction of the thesis' identification (SPEC section 3) on the real runs.

ARX: the thesis' numbers are reproduced to the digit (91.76 %, 37.53 %). ARMAX: our prediction-error
estimate differs from Matlab's (see docs/identification.md); the pins are OUR numbers, and the thesis'
own printed models are checked against the data with our compare.
"""
from pathlib import Path

import numpy as np
import pytest

from pend_id import thesis
from pend_id.data import load_runs
from pend_id.metrics import compare
from pend_id.polynomial import PolynomialModel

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
    ('armax_theta_u', 90.7927, 18), ('armax_x_theta', 95.3497, 19)])
def test_fits(results, key, fit, kept):
    r = results[key]
    assert r.fit_first == pytest.approx(fit, abs=TOL)
    assert len(r.kept) == kept
    names = [s.name for s in thesis.segments(load_runs(DATA))]
    assert r.kept == [n for n, f in zip(names, r.own_fits) if f > thesis.KEEP_FIT_PCT]


def test_arx_matches_spec_to_the_digit(results):
    assert results['arx_theta_u'].fit_first == pytest.approx(91.76, abs=0.005)
    assert results['arx_x_theta'].fit_first == pytest.approx(37.53, abs=0.005)


def test_armax_poles_zeros(results):
    m = results['armax_theta_u'].model
    p = sorted(m.poles(), key=lambda v: (v.real, v.imag))
    assert np.array(p) == pytest.approx([0.88321 - 0.07238j, 0.88321 + 0.07238j, 1.06637], abs=2e-4)
    assert sorted(m.zeros().real) == pytest.approx([-0.38270, 0.88236], abs=2e-4)
    assert m.zpk()[2] == pytest.approx(-0.0021451, rel=1e-3)
    x = results['armax_x_theta'].model
    assert sorted(x.poles().real) == pytest.approx([0.09458, 0.99999, 0.99999], abs=2e-4)
    assert sorted(x.zeros().real) == pytest.approx([0.0, 0.93468, 1.07236], abs=2e-4)
    # the unstable pole is the pendulum's, within 0.5 % of the thesis' 1.062
    assert max(m.poles().real) == pytest.approx(thesis.SPEC['armax_theta_u']['poles'][0], rel=5e-3)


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
