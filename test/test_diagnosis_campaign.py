"""A slice of the diagnosis campaign (issue 8) in the test suite: data from engines that share
nothing with the estimator (labsim: hybrid solve_ivp with exact stick-slip, PyBullet, and MuJoCo
with its default soft friction constraints, :data:`ENGINES`), judged with
criteria fixed before the first run (do not change them; a case that fails is listed as failing in
docs/diagnosis.md, or the method is fixed):

* the hidden effect is diagnosed as needed and named first, or its one-law twin
  (cart_viscous <-> motor_back_emf); for encoder_quantization (not a candidate: diagnose reads the
  resolution from the data) nothing is needed and both resolutions read within 25 %;
* its size (``fit`` with the named effect) is within 25 % of the truth;
* held-out error down >= 20 %: the held-out error of a fit is the mean over x and theta of
  (100 - held-out fit %) of the 0.25 s prediction (``fit``'s before/after), and
  after <= 0.8 * before;
* "none" realisations: diagnose says no effect is needed.

Two realisations per effect (and "none") from EACH generator, seeds fixed in advance (8000, 8001;
random draws, not picked to pass). Generated data are cached (``LABSIM_CACHE``, default
.labsim_cache/ in the repository root), so a re-run only re-diagnoses.
"""
import os

import pytest

from labsim import campaign, realise
from pend_id.data import THESIS_ANGLE_LIMIT_PCT, load_runs, select

SIZE_TOL = 0.25
HELDOUT_DROP = 0.20
SEEDS = (8000, 8001)
ENGINES = realise.GENERATORS + ('mujoco',)
"""The engines of the slice: the campaign's two, and MuJoCo (added with the same criteria and seeds
before any of its slice cases was run)."""
CASES = [(eff, gen, s) for eff in campaign.CASES for gen in ENGINES for s in SEEDS]
QUICK = [(eff, 'hybrid', 8000) for eff in ('none', 'cart_coulomb', 'pole_coulomb', 'cart_viscous')]
"""The cases ``make test`` runs (fixed before their first run): the dry-friction effects of issue 8,
their viscous look-alike and "none", first seed, hybrid engine. The whole slice (CASES: 114
realisations, 19 cases x 3 engines x 2 seeds, one to several minutes each on two cores) is marked ``campaign`` and run by
``make test-campaign``: it does not fit the suite's ten minutes."""


def _heldout_error(fit_pct):
    return 0.5 * ((100.0 - fit_pct['x']) + (100.0 - fit_pct['theta']))


@pytest.fixture(scope='module')
def cache():
    return os.environ.get('LABSIM_CACHE', str(campaign.DEFAULT_CACHE))


def _marked(case):
    return case if case in QUICK else pytest.param(*case, marks=pytest.mark.campaign)


@pytest.mark.timeout(3600)      # one diagnose + fit of 60 s of data: minutes on a loaded 2-core machine
@pytest.mark.parametrize('effect, generator, seed', [_marked(c) for c in CASES],
                         ids=[f'{e}-{g}-{s}' for e, g, s in CASES])
def test_campaign_slice(effect, generator, seed, cache):
    folder = campaign.folder_of(cache, effect, seed, generator)
    truth = realise.realise(effect, seed, folder, generator)
    rec = campaign.evaluate(folder, truth, do_fit=True)
    what = (f'hidden {effect} {truth["params"]} (gain {truth["gain"]:.3f} N/%): diagnose named '
            f'{rec["best"] if rec["needed"] else "nothing"}, ranking {rec["ranking"]}')
    if effect == 'none':
        assert not rec['needed'], what
        return
    assert rec['top1'], what
    if effect == 'encoder_quantization':
        return
    assert rec['size_err'] is not None and rec['size_err'] <= SIZE_TOL, \
        f'{what}; size {rec["est_params"]} vs {truth["params"]}: error {rec["size_err"]:.2f}'
    ho = rec['fit_heldout_fit_pct']
    before, after = _heldout_error(ho['before']), _heldout_error(ho['after'])
    assert after <= (1.0 - HELDOUT_DROP) * before, f'{what}; held-out error {before:.1f} -> {after:.1f}'


def test_with_refitted_prediction_origins_the_true_pivot_stribeck_law_predicts_better(cache):
    """Where a prediction window starts (``states='refitted'``, session.PREDICTION_ORIGIN_ITERS). The
    main campaign's realisation pole_stribeck / hybrid / 100010 (b_s 2.7 mN m, Stribeck speed 0.022
    rad/s, 0.71 mrad of angle noise): with the origins corrected only within the smoother's prior
    (the default), the true law at its true size and the true actuator gain predicts the held-out
    runs 21 % *worse* than the model without it, so no estimator can name it. Criterion fixed before
    the change: with the origins refitted on each lookback the true law removes some of the held-out
    error (visibility > 0)."""
    folder = campaign.folder_of(cache, 'pole_stribeck', 100010, 'hybrid')
    truth = realise.realise('pole_stribeck', 100010, folder, 'hybrid')
    gain = campaign.visibility(select(load_runs(folder), THESIS_ANGLE_LIMIT_PCT), truth, states='refitted')
    assert gain > 0.0, f'the true law changes the held-out error by {-100 * gain:+.0f} %'
