"""Two hidden effects at once (issue 8, ``labsim.combined``): the ladder on data from engines that
share nothing with the estimator. Criteria fixed before the first run (do not change them; a case
that fails is listed as failing in docs/diagnosis.md, or the method is fixed):

* the ladder adds both hidden effects (or a one-law twin: cart_viscous <-> motor_back_emf) and
  nothing else;
* each one's size (the ladder's final model) within 25 % of the truth;
* the held-out error down >= 20 % from the start (mean over x and theta of 100 - held-out fit % of
  the 0.25 s prediction).

One realisation per pair of ``labsim.combined.PAIRS`` from each engine, seed 8000 (a random draw,
not picked to pass): 12 cases, a minute or two each, marked ``campaign`` (``make test-campaign``).
The fast tests below check the draws themselves.
"""
import os

import pytest

from labsim import campaign, combined, realise

SIZE_TOL = 0.25
HELDOUT_DROP = 0.20
SEED = 8000
CASES = [(pair, gen) for pair in combined.PAIRS for gen in realise.GENERATORS]


def test_a_pair_draws_each_effect_over_its_own_range():
    for pair in combined.PAIRS:
        for seed in range(20):
            d = realise.draw(pair, seed)
            hidden = realise.hidden_of(d)
            assert list(hidden) == list(realise.parts(pair))
            for eff, params in hidden.items():
                for name, (law, lo, hi) in realise.RANGES[eff].items():
                    v = abs(params[name])
                    if law == 'Fdrive':     # a fraction of gain * rms(excitation)
                        lo, hi = (lo * d['gain'] * d['excitation_rms_pct'], hi * d['gain'] * d['excitation_rms_pct'])
                    assert lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12), (pair, seed, eff, name, v)


def test_single_effect_draws_do_not_depend_on_the_pairs():
    # the cached realisations of the single-effect campaign and slice are keyed by these draws
    a = realise.draw('cart_coulomb', SEED, 'hybrid')
    b = realise.draw('cart_coulomb+pwm_deadband', SEED, 'hybrid')
    assert set(a['params']) == {'b_c'} and set(b['params']) == {'cart_coulomb.b_c', 'pwm_deadband.width'}
    assert a == realise.draw('cart_coulomb', SEED, 'hybrid')
    assert a['params']['b_c'] != b['params']['cart_coulomb.b_c']      # a stream of its own


def test_a_bad_pair_says_which_effect():
    with pytest.raises(ValueError, match="unknown or repeated effect"):
        realise.parts('cart_coulomb+rail_magic')
    with pytest.raises(ValueError, match="unknown or repeated effect"):
        realise.parts('cart_coulomb+cart_coulomb')


def _heldout_error(fit_pct):
    return 0.5 * ((100.0 - fit_pct['x']) + (100.0 - fit_pct['theta']))


@pytest.mark.campaign
@pytest.mark.timeout(3600)
@pytest.mark.parametrize('pair, generator', CASES, ids=[f'{p}-{g}-{SEED}' for p, g in CASES])
def test_ladder_slice(pair, generator):
    cache = os.environ.get('LABSIM_CACHE', str(campaign.DEFAULT_CACHE))
    folder = campaign.folder_of(cache, pair, SEED, generator)
    truth = realise.realise(pair, SEED, folder, generator)
    rec = combined.evaluate(folder, truth)
    what = f'hidden {pair} {truth["params"]} (gain {truth["gain"]:.3f} N/%): the ladder added {rec["added"]}'
    assert rec['exact'], what
    assert all(v is not None and v <= SIZE_TOL for v in rec['size_err'].values()), \
        f'{what}; size errors {rec["size_err"]}, final {rec["final_params"]}'
    before, after = _heldout_error(rec['fit_pct']['start']), _heldout_error(rec['fit_pct']['end'])
    assert after <= (1.0 - HELDOUT_DROP) * before, f'{what}; held-out error {before:.1f} -> {after:.1f}'
