"""Benchmark: our ARMAX (prediction error, Levenberg-Marquardt) against SIPPY's ARMAX (ILLS).

Both fit every one of the 28 real runs of ``data/tcc_identification`` (the thesis' data selection, percent
units) on their own, for both thesis models, theta/U ARMAX(3,3,2,1) and x/theta ARMAX(3,3,2,0), in the
same process. SIPPY (sippy-unipi 1.0.1, ``system_identification(..., 'ARMAX', ARMAX_mod='ILLS')``) has no
multi-experiment mode, hence the per-run fits; ours is also timed on the merged data.

SIPPY's ARMAX delay ``theta`` means a total input delay of ``theta + 1`` samples (its regressors start
at u(t-1)), so nk = 1 is ``theta = 0``, and nk = 0 (x/theta) is fitted as ``theta = 0`` on the input
advanced by one sample (``y[:-1]``, ``u[1:]``), which is the same model. Both models are scored with
the same function: our one-step-ahead ``compare`` (initial conditions estimated) on the original data.

Our ARMAX runs its Levenberg-Marquardt loop in numba-compiled kernels (``pend_id.identification.armax_kernels``); the
warm-up call before timing loads them from numba's on-disk cache (the very first run compiles them,
about 10 s).

Run:  PYTHONPATH=src/pend_plant:src/pend_id .venv/bin/python bench/armax.py [--repeat N]
Prints times, the time ratio SIPPY/ours, and the mean / median 1-step fits. Nothing is asserted.
"""
import argparse
import contextlib
import io
import time
import warnings
from pathlib import Path

import numpy as np

from pend_id.identification.armax import armax
from pend_id.data import load_runs
from pend_id.identification.metrics import compare
from pend_id.identification.polynomial import PolynomialModel
from pend_id.identification.thesis import segments

REPO = Path(__file__).resolve().parents[1]
MODELS = (('theta/U', (3, 3, 2, 1), 0, 2), ('x/theta', (3, 3, 2, 0), 2, 1))


def sippy_armax(y, u, na, nb, nc, nk):
    """SIPPY ILLS fit, returned as our PolynomialModel (same orders, same delay)."""
    from sippy_unipi import system_identification
    if nk == 0:
        y, u = y[:-1], u[1:]
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        m = system_identification(y, u, 'ARMAX', ARMAX_orders=[na, nb, nc, max(nk - 1, 0)],
                                  ARMAX_mod='ILLS', tsample=0.01, max_iterations=100)
    A = np.asarray(m.DENOMINATOR[0][0], dtype=float)[:na + 1]
    num = np.asarray(m.NUMERATOR[0][0], dtype=float)
    B = num if nk == 0 else np.concatenate([[0.0], num])
    C = np.asarray(m.NUMERATOR_H[0][0], dtype=float)[:nc + 1]
    return PolynomialModel(A, [B[:nk + nb]], C, [nk])


def ours(y, u, na, nb, nc, nk):
    return armax((y, u), na, nb, nc, nk)


def bench(fitter, pairs, orders, repeat):
    best, models = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        models = [fitter(y, u, *orders) for y, u in pairs]
        best = min(best, time.perf_counter() - t0)
    fits = np.array([compare(m, (y, u), 1).fits[0] for m, (y, u) in zip(models, pairs)])
    return best, fits


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=3, help='best of N timings')
    args = ap.parse_args()
    armax(([0.0, 1, 0, 2, 1, 3, 2, 1, 0, 1, 2, 0], [1.0, -1, 1, 1, -1, 1, -1, -1, 1, 1, -1, 1]), 1, 1, 1, 1)
    # ^ warm-up: loads (or compiles, on the very first run) the numba kernels outside the timing
    segs = segments(load_runs(REPO / "data" / "tcc_identification"), matlab_quirks=False)
    total = {'ours': 0.0, 'sippy': 0.0}
    for name, orders, ci, co in MODELS:
        pairs = [(s.data[:, co], s.data[:, ci]) for s in segs]
        t_ours, f_ours = bench(ours, pairs, orders, args.repeat)
        t_sippy, f_sippy = bench(sippy_armax, pairs, orders, args.repeat)
        total['ours'] += t_ours
        total['sippy'] += t_sippy
        t0 = time.perf_counter()
        merged = armax(pairs, *orders)
        t_merged = time.perf_counter() - t0
        better = int(np.sum(f_ours >= f_sippy - 1e-9))
        nmp = [i for i, (y, u) in enumerate(pairs)
               if np.max(np.abs(np.roots(sippy_armax(y, u, *orders).C))) >= 1]
        ok = np.setdiff1d(np.arange(len(pairs)), nmp)
        print(f'ARMAX{orders} {name}, {len(pairs)} runs fitted one by one')
        print(f'  ours : {t_ours * 1e3:8.1f} ms   1-step fit mean {np.mean(f_ours):6.2f} %  '
              f'median {np.median(f_ours):6.2f} %  min {np.min(f_ours):6.2f} %')
        print(f'  SIPPY: {t_sippy * 1e3:8.1f} ms   1-step fit mean {np.mean(f_sippy):6.2f} %  '
              f'median {np.median(f_sippy):6.2f} %  min {np.min(f_sippy):6.2f} %')
        print(f'  SIPPY C non-minimum-phase (unstable one-step predictor) on {len(nmp)} runs {nmp}; '
              f'on the other {len(ok)}: mean fit ours {np.mean(f_ours[ok]):.2f} %, SIPPY {np.mean(f_sippy[ok]):.2f} %')
        worse = [(i, round(float(f_sippy[i] - f_ours[i]), 3)) for i in np.flatnonzero(f_ours < f_sippy - 1e-9)]
        print(f'  time ratio SIPPY/ours = {t_sippy / t_ours:.1f}x;  ours at least as good on '
              f'{better}/{len(pairs)} runs (SIPPY better on run: by %: {worse})')
        print(f'  ours on the merged data: {t_merged * 1e3:.1f} ms, {merged.info["iterations"]} iterations, '
              f'pooled 1-step fit {compare(merged, pairs, 1).pooled_fit:.2f} %')
    print(f'TOTAL time ratio SIPPY/ours = {total["sippy"] / total["ours"]:.1f}x '
          f'({total["sippy"] * 1e3:.0f} ms / {total["ours"] * 1e3:.0f} ms)')


if __name__ == '__main__':
    main()
