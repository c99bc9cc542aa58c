"""The "nominal value is wrong" candidates (pend_id.diagnosis.nominal)."""
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from pend_plant.effects import CATALOG
from pend_plant.model import load_model

from pend_id.diagnosis import nominal, synthetic
from pend_id.diagnosis.session import Session

NOMINAL = load_model('utfpr2022')


def test_catalog_entries_name_real_parameters_priors_and_look_alikes():
    names = {c.name for c in nominal.NOMINAL_CANDIDATES}
    assert {'cart_mass', 'pole_mass', 'pole_inertia', 'pole_com_distance', 'rail_length',
            'cart_encoder_scale', 'pole_encoder_scale', 'actuator_gain'} <= names
    for c in nominal.NOMINAL_CANDIDATES:
        assert c.story and c.tell_apart and c.source and c.look_alikes
        assert all(a in CATALOG or a in names for a in c.look_alikes), c.name
        if c.param is None:
            assert 'output effect' in c.how or 'same output effect' in c.how
            continue
        value = NOMINAL.get(c.param)
        if c.document_value is not None:      # the shipped model carries the documents' number
            assert value == pytest.approx(c.document_value, rel=1e-9), c.name
        m = nominal.nominal_candidate(NOMINAL, c.name)
        assert c.param in m.free and 'actuator.gain' in m.free
        lo, hi = m.meta['bounds'][c.param]
        assert lo < value < hi
        if c.document_sigma:                   # the search reaches well past the stated uncertainty
            assert hi - value > 3 * c.document_sigma and value - lo > 3 * c.document_sigma


def test_pole_inertia_candidate_spans_the_pivot_and_centre_of_mass_readings():
    m = nominal.nominal_candidate('utfpr2022', 'pole_inertia')
    lo, hi = m.meta['bounds']['plant.pole_inertia']
    centre = 1.80e-3 - 0.105 * 0.074 ** 2
    assert lo < centre < 1.80e-3 < hi
    assert m.meta['starts']['plant.pole_inertia'] == [pytest.approx(centre)]
    assert 'PIVOT' in m.meta['nominal_candidate']['source']


def test_unknown_and_non_parameter_candidates_are_refused_with_the_reason():
    with pytest.raises(ValueError, match='unknown nominal candidate'):
        nominal.nominal_candidate(NOMINAL, 'pole_colour')
    with pytest.raises(ValueError, match='not a parameter of the model.*output effect'):
        nominal.nominal_candidate(NOMINAL, 'cart_encoder_scale')
    assert 'cart_encoder_scale' not in nominal.fittable() and 'pole_inertia' in nominal.fittable()


def test_rescaled_undoes_an_encoder_scale():
    run = synthetic.experiment(NOMINAL, 2.0, seed=3, dt=1e-3)
    bad = replace(run, x=1.05 * run.x, theta=0.5 * run.theta, setpoint=1.05 * run.setpoint)
    back = nominal.rescaled([bad], 1.05, 0.5)[0]
    assert np.allclose(back.x, run.x) and np.allclose(back.theta, run.theta)
    assert np.allclose(back.setpoint, run.setpoint)
    with pytest.raises(ValueError):
        nominal.rescaled([run], 0.0)


def test_the_pole_inertia_candidate_recovers_a_wrong_nominal():
    """Data with I = 1.35e-3 (neither documented reading, no start there), fitted from the
    nominal 1.80e-3 with the actuator gain: within 10 % (criterion fixed before the run).
    Window states estimated with the parameters (Session(states='estimated')): with the smoothed
    states of the estimator in progress on main the same fit returns 1.64e-3 (reported)."""
    true = NOMINAL.with_params({'actuator.gain': 0.15, 'plant.pole_inertia': 1.35e-3})
    runs = [synthetic.experiment(true, 6.0, nominal=NOMINAL, seed=80 + i, dt=1e-3) for i in range(2)]
    m = nominal.nominal_candidate(NOMINAL, 'pole_inertia')
    fit = Session(runs, holdout=False, states='estimated').fit(m, bounds=m.meta['bounds'])
    lo, hi = m.meta['bounds']['plant.pole_inertia']
    assert lo < fit.params['plant.pole_inertia'] < hi           # not stopped on a bound
    assert fit.params['plant.pole_inertia'] == pytest.approx(1.35e-3, rel=0.1)
    assert fit.params['actuator.gain'] == pytest.approx(0.15, rel=0.1)


@lru_cache(maxsize=None)
def _inertia_runs():
    true = NOMINAL.with_params({'actuator.gain': 0.15, 'plant.pole_inertia': 1.35e-3})
    return tuple(synthetic.experiment(true, 6.0, nominal=NOMINAL, seed=90 + i, dt=1e-3) for i in range(3))


def test_a_freed_value_the_data_do_not_see_is_reported_unmoved():
    """The rail length only places the end stops, which these runs never reach: the optimiser
    leaves it where it started, and ``fit`` says so instead of printing it as an estimate; the
    inertia it moves is not flagged."""
    from pend_id.diagnosis import api
    runs = _inertia_runs()
    res = api.fit(runs, NOMINAL, free=['rail_length', 'pole_inertia'])
    assert res['unmoved'] == ['plant.rail_length']
    assert res['params']['plant.rail_length'] == NOMINAL.get('plant.rail_length')


def test_fit_frees_a_nominal_value_within_its_prior_and_records_it(tmp_path):
    """``fit --free pole_inertia`` on data with I = 1.35e-3 (neither documented reading): the
    estimate within 15 % of the truth, the held-out theta fit better than the nominal model's, the
    parameter free in the written model and listed under ``freed`` (criterion fixed before the
    run). An unknown name is refused with the known ones."""
    from pend_id.diagnosis import api
    runs = _inertia_runs()
    out = tmp_path / 'fitted.yaml'
    res = api.fit(runs, NOMINAL, free=['pole_inertia'], out=str(out))
    assert res['freed'] == ['pole_inertia']
    assert res['params']['plant.pole_inertia'] == pytest.approx(1.35e-3, rel=0.15)
    assert res['after']['fit_pct']['theta'] > res['before']['fit_pct']['theta']
    saved = load_model(str(out))
    assert 'plant.pole_inertia' in saved.free
    assert saved.get('plant.pole_inertia') == pytest.approx(res['params']['plant.pole_inertia'])
    assert saved.meta['fit']['freed'] == ['pole_inertia']
    with pytest.raises(ValueError, match="unknown nominal value.*known: cart_mass"):
        api.fit(runs[:2], NOMINAL, free=['pole_colour'])


def test_the_ladder_frees_a_nominal_value_as_a_step_of_its_own():
    """``ladder --free pole_inertia``: the value is re-estimated first, as a step (``~pole_inertia``)
    whose held-out theta fit is above the start's; the effects' steps follow (criterion fixed
    before the run)."""
    from pend_id.diagnosis import api
    lad = api.ladder(list(_inertia_runs()), NOMINAL, free=['pole_inertia'], max_steps=1,
                     include=['pole_viscous', 'cart_viscous'])
    start, freed = lad['steps'][:2]
    assert freed['freed'] == 'pole_inertia' and api.step_label(freed) == '~pole_inertia'
    assert freed['fit_pct']['theta'] > start['fit_pct']['theta']
    assert freed['params']['plant.pole_inertia'] == pytest.approx(1.35e-3, rel=0.15)
    assert lad['freed'] == ['pole_inertia'] and None not in lad['added']
