"""Benchmark: two hidden effects at once, the whole loop (``pend-id ladder``) on data from other
engines (labsim: hybrid solve_ivp or PyBullet, 3 closed-loop runs of 20 s each, random sizes,
gain, weights, excitation, noise). Prints per pair how often the ladder added both hidden effects
and nothing else, the size errors, the effects it added wrongly, and its own run time as a ratio
to a baseline measured in the same process (``compare`` of the nominal model on the first
realisation). Goal (written before the first run): per pair, both added and nothing else in
>= 90 % of realisations, every hidden effect sized within 25 % in >= 90 % of those.

    python bench/ladder_campaign.py --n 6 --jobs 2 --out ladder_campaign.json
    python bench/ladder_campaign.py --n 2 --pairs cart_coulomb+pwm_deadband

Generated data are cached in .labsim_cache/ (keyed by seed): re-runs only re-run the ladder.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..'))
for pkg in ('pend_plant', 'pend_id', 'pend_control'):
    sys.path.insert(0, os.path.join(HERE, '..', 'src', pkg))

from labsim import campaign, combined  # noqa: E402


if __name__ == '__main__':
    sys.exit(campaign.bench(combined.main, combined.parser, lambda a, res: campaign.plan(a.pairs, 1, a.seed)[0],
                            sys.argv[1:]))
