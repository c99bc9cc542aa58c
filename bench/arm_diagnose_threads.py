"""The arm's diagnosis with its runs simulated side by side (``pend_id.diagnosis.arm.simulate_runs``:
the arm kernel runs without the GIL, one thread per core) against the same diagnosis one run after
another, measured in the same process on one recording of ``labsim/arm.py`` (hidden pivot Coulomb
friction, seed 101, 4 runs of 20 s; the candidates of the suite's quick case).

    python bench/arm_diagnose_threads.py

Prints both times, their ratio and whether the two results are identical (they must be: each
run's simulation is the same computation either way). About a minute and a half on two cores.
"""
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from labsim import arm as generator  # noqa: E402
from pend_id.data import load_runs  # noqa: E402
from pend_id.diagnosis import arm as armdiag  # noqa: E402


def main():
    folder = Path(tempfile.mkdtemp())
    generator.generate(folder, 'pole_coulomb', 101)
    runs = load_runs(folder)
    include = ['pole_coulomb', 'pole_stribeck', 'pole_viscous']
    armdiag.simulate(armdiag.arm_model('cefetmg2024'), runs[0])        # compiled (cached on disk)
    times, results = {}, {}
    cores = os.cpu_count
    for mode in ('serial', 'threads'):
        armdiag.os.cpu_count = (lambda: 1) if mode == 'serial' else cores
        t0 = time.perf_counter()
        res = armdiag.diagnose(runs, 'cefetmg2024', include=include)
        times[mode] = time.perf_counter() - t0
        results[mode] = json.dumps([(c['effect'], c['cv_gain'], c['params']) for c in res['candidates']])
    armdiag.os.cpu_count = cores
    print(f'arm diagnose, {len(runs)} runs, {os.cpu_count()} cores: one run after another {times["serial"]:.1f} s '
          f'(baseline), side by side {times["threads"]:.1f} s: x{times["serial"] / times["threads"]:.2f} faster; '
          f'results identical: {results["serial"] == results["threads"]}')


if __name__ == '__main__':
    main()
