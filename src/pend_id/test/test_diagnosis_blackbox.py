"""The ARMAX black box beside the physical model (pend_id.diagnosis.blackbox).

Data: three closed-loop runs of the nominal plant (actuator gain 0.15 N/%) from
pend_id.diagnosis.synthetic, small swings about the upright (linear-ish); the session holds out the
third. Criteria fixed in advance: on such data the black box predicts the held-out run 0.25 s ahead
within 5 points of the TRUE physical model, on exactly the samples the physical model is scored on,
with the same fit % definition (windows as the session cuts them).
"""
from functools import lru_cache

import numpy as np
import pytest

from pend_plant.model import load_model

from pend_id.diagnosis import blackbox, synthetic
from pend_id.diagnosis.session import Session, prediction_summary

NOMINAL = load_model('utfpr2022')
TRUE = NOMINAL.with_params({'actuator.gain': 0.15})


@lru_cache(maxsize=None)
def runs():
    return tuple(synthetic.experiment(TRUE, 6.0, nominal=NOMINAL, seed=60 + i, dt=1e-3, name=f'r{i}')
                 for i in range(3))


@lru_cache(maxsize=None)
def result_and_session():
    """The black box scored on the windows of the true physics at its best: window states
    estimated from the 0.2 s before each origin (Session(states='estimated'))."""
    s = Session(list(runs()), states='estimated')
    grey = s.prediction(TRUE, 0.25)
    return blackbox.blackbox_prediction(s.est_runs, s.val_runs, 0.25, windows=grey['windows']), s, grey


def test_black_box_predicts_linear_data_as_well_as_the_true_physics():
    res, s, grey = result_and_session()
    assert res['n_samples'] == grey['n_samples'] and res['lookback_s'] == pytest.approx(0.2)
    for sig in ('x', 'theta'):
        assert res['fit_pct'][sig] == pytest.approx(grey['fit_pct'][sig], abs=5.0)
    assert set(res['fit_pct_by_run']) == {'r2'}
    assert res['models']['theta']['orders'][0] == 3 and res['models']['x']['orders'][0] == 4


def test_fit_definition_is_the_diagnosis_one():
    res, s, _ = result_and_session()
    W, yhat = res['_windows'], res['_yhat']
    ours = blackbox.window_fit(W, yhat)
    theirs = prediction_summary(W, np.nan_to_num(yhat), None, np.ones(2), 0.25)['fit_pct']
    assert ours == pytest.approx(theirs, abs=1e-9)
    assert ours == pytest.approx(res['fit_pct'], abs=1e-9)
    # each window is predicted from its origin: the 1-step samples beat the H-step ones
    L = W.lookback
    assert np.isnan(yhat[:, L, :]).all() and not np.isnan(yhat[:, L + 1, :]).any()
    e1 = np.abs(yhat[:, L + 1, 1] - W.y[:, L + 1, 1])
    eH = np.abs(yhat[:, -1, 1] - W.y[:, -1, 1])
    assert np.nanmean(e1) < np.nanmean(eH)
    # the default windows are the ones a default session scores its predictions on
    default = Session(list(runs()))
    assert (blackbox.held_out_windows(default.val_runs, 0.25).eval_mask
            == default._windows('val', 0.25).eval_mask).all()


def test_report_is_json_without_the_arrays():
    import json
    from pend_id.diagnosis.api import jsonable
    res = result_and_session()[0]
    d = json.loads(json.dumps(jsonable(res)))
    assert '_yhat' not in d and d['fit_pct'] == pytest.approx(res['fit_pct'])
    assert 'ARMAX(3, 3, 2, 1)' in d['method']


def test_needs_both_sets_of_runs():
    with pytest.raises(ValueError, match='estimation runs and held-out runs'):
        blackbox.blackbox_prediction(list(runs()), [], 0.25)


def test_cli_on_real_runs(tmp_path, capsys):
    import shutil
    from pathlib import Path
    data = Path(__file__).resolve().parents[3] / 'data' / 'tcc_identification'
    for name in ('exp07_Planilha7', 'exp08_Planilha8', 'exp13_Planilha13', 'exp18_Planilha18'):
        shutil.copy(data / f'{name}.csv', tmp_path)
    res = blackbox.main([str(tmp_path), '--exclude-inconsistent'])
    out = capsys.readouterr().out
    assert 'left out 1 inconsistent runs: exp18_Planilha18' in out
    assert '2 estimation runs, 1 held out' in out and 'held-out 0.25 s fit' in out
    assert set(res['fit_pct_by_run']) == {'exp13_Planilha13'}
