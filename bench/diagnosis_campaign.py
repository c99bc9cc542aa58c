"""Benchmark: the randomised diagnosis campaign on data from other engines (labsim).

For every catalog effect and for "no effect", N realisations (3 closed-loop runs of 20 s each,
hybrid solve_ivp or PyBullet, random size, gain, weights, excitation, noise) are diagnosed with
``pend-id diagnose DATA --model utfpr2022`` (the API), and the named effect fitted. Prints per
effect the top-1 rate, size and gain errors, the false-alarm rate on "none", the lab's re-draw rate,
its own run time and the ratio of the time per realisation to a baseline measured in the same
process (``compare`` of the nominal model on the first realisation). Goal (issue 8): top-1 >= 90 %
for every effect, sizes within 25 % in >= 90 % of those, "none" not needed in >= 90 %.

    python bench/diagnosis_campaign.py --n 10 --jobs 2 --out diagnosis_campaign.json
    python bench/diagnosis_campaign.py --n 3 --effects none cart_coulomb pole_coulomb

Generated data are cached in .labsim_cache/ (keyed by seed): re-runs only re-diagnose.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign  # noqa: E402


if __name__ == '__main__':
    sys.exit(campaign.bench(campaign.main, campaign.parser,
                            lambda a, res: campaign.plan(['none'], 1, res['config']['seed'])[0], sys.argv[1:],
                            amended=lambda a: a.redo_errors or a.add_visibility))
