"""Check, offline, what the rule "worth adding = cross-validated held-out gain over the 20 % margin"
(``pend_id.diagnosis.candidates.worth``; before: the BIC had to fall by 10 as well) changes on the
diagnoses the campaigns stored: for every stored diagnosis whose first candidate has a ``cv_gain``,
is an effect needed under the new rule where it was not (or the reverse)? Prints the count per
results file and each change. Reads only ``bench/results/``; runs in a second.

    python bench/worth_rule.py
"""
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', 'src', 'pend_id'))
sys.path.insert(0, os.path.join(HERE, '..', 'src', 'pend_plant'))

from pend_id.diagnosis.candidates import HELDOUT_MARGIN  # noqa: E402

RESULTS = os.path.join(HERE, 'results')


def campaign_diagnoses(path):
    """(name, needed, best, first, first cv_gain) of a campaign results file's records."""
    for r in json.load(open(path))['records']:
        if 'error' not in r and r.get('first_cv_gain') is not None:
            yield f'{r["effect"]} {r["generator"]} {r["seed"]}', r['needed'], r['best'], r['first'], r['first_cv_gain']


def ranking_diagnoses(path):
    for line in open(path):
        r = json.loads(line)
        if r['cands'] and r['cands'][0].get('cv_gain') is not None:
            c = r['cands'][0]
            yield r['realisation'], r['needed'], r['best'], c['effect'], c['cv_gain']


def main():
    total = changed = 0
    for name in sorted(os.listdir(RESULTS)):
        path = os.path.join(RESULTS, name)
        if name.startswith('diagnosis_campaign') and name.endswith('.json'):
            rows = list(campaign_diagnoses(path))
        elif name == 'ranking_rules.jsonl':
            rows = list(ranking_diagnoses(path))
        else:
            continue
        n = 0
        for what, needed, best, first, g in rows:
            new = g > HELDOUT_MARGIN
            if new != needed or (new and first != best):
                n += 1
                print(f'  {name}: {what}: needed {needed} ({best}) -> {new} ({first}, cv_gain {g:.3f})')
        print(f'{name}: {len(rows)} diagnoses with a cross-validated first candidate, {n} changed')
        total += len(rows)
        changed += n
    print(f'all: {total} stored diagnoses, {changed} changed by the rule')
    return 0


if __name__ == '__main__':
    sys.exit(main())
