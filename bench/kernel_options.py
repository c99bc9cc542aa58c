"""Benchmark: the cart-pole integrator compiled with numba's defaults against the project's options.

The same source (``pend_plant/kernel.py`` and the laws of ``pend_plant/effects/friction.py``) is
compiled three times in this process: with plain ``njit`` (the baseline), with numpy's error model
only, and with the project's options (``pend_plant/jit.py``: numpy's error model, and the laws, force
sums, accelerations and stick test inlined). Each simulates the same batches of estimation windows
(0.25 s at Ts = 10 ms with the estimator's 2.5 ms RK4 step, random states and commands) for a model
without effects and for rail Coulomb, pivot Stribeck and rail Stribeck plus an input delay. Prints
the compile time, microseconds per window, the speed-up over the baseline, and whether every
simulated state is bit-identical to the baseline's.

    python bench/kernel_options.py [--windows N] [--repeats R]
"""
import argparse
import importlib
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', 'src', 'pend_plant'))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

import pend_plant.jit as jit  # noqa: E402
from pend_plant.model import load_model  # noqa: E402
from pend_plant.effects import make_effect  # noqa: E402
from pend_plant.simulate import pack  # noqa: E402

MODULES = ('pend_plant.effects.friction', 'pend_plant.kernel')


def baseline(**options):
    options.pop('inline', None)
    return njit(cache=False, **options)


def error_model_only(**options):
    options.pop('inline', None)
    return njit(cache=False, error_model='numpy', **options)


def project(**options):
    # the project's options, not cached (the cached copy is the one in use elsewhere)
    return njit(**{**jit.OPTIONS, 'cache': False}, **options)


def load_kernel(compiled):
    """A fresh copy of the kernel module compiled with ``compiled`` (restores the modules after)."""
    saved = {m: sys.modules.pop(m) for m in MODULES}
    real = jit.compiled
    jit.compiled = compiled
    try:
        importlib.import_module('pend_plant.effects.friction')
        return importlib.import_module('pend_plant.kernel')
    finally:
        jit.compiled = real
        sys.modules.update(saved)


def cases(nominal):
    return {
        'no effect': nominal,
        'rail Coulomb': nominal.with_effects(make_effect('cart_coulomb', b_c=0.5)),
        'pivot Stribeck': nominal.with_effects(make_effect('pole_stribeck', b_s=3e-3, eta_s=0.05)),
        'rail Stribeck + delay': nominal.with_effects(make_effect('cart_stribeck', b_s=0.3, eta_s=0.05),
                                                      make_effect('input_delay', delay=0.012)),
    }


def batch(model, n, rng):
    plant, codes, P = pack(model)
    k0, K = 40, 25
    s0 = np.column_stack([rng.uniform(0.2, 0.8, n), rng.normal(0, 0.2, n), rng.normal(0, 0.03, n),
                          rng.normal(0, 0.3, n)])
    s0[::4, 1] = 0.0            # a quarter of the windows start at rest on the rail (stick tests)
    s0[1::4, 3] = 0.0
    u = np.ascontiguousarray(np.clip(rng.normal(0, 25, (n, k0 + K)), -100, 100))
    return (np.repeat(plant[:1], n, 0), codes, np.repeat(P[:1], n, 0), s0, np.zeros(n), u, k0,
            model.plant.sample_time, 2.5e-3)


def run(kernel, args, repeats):
    n, K = args[3].shape[0], args[5].shape[1] - args[6]
    X, F = np.empty((n, K + 1, 4)), np.empty((n, K))
    kernel.run_batch(*args, X, F)
    t0 = time.perf_counter()
    for _ in range(repeats):
        kernel.run_batch(*args, X, F)
    return (time.perf_counter() - t0) / max(repeats, 1), X.copy()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--windows', type=int, default=4000)
    ap.add_argument('--repeats', type=int, default=5)
    a = ap.parse_args()
    nominal = load_model('utfpr2022')
    rng = np.random.default_rng(1)
    data = {name: batch(m, a.windows, rng) for name, m in cases(nominal).items()}
    variants = {}
    for label, compiled in (('numba defaults (baseline)', baseline), ('error model only', error_model_only),
                            ('project options', project)):
        kernel = load_kernel(compiled)
        t0 = time.perf_counter()
        run(kernel, data['no effect'], 0)  # compiles
        variants[label] = (kernel, time.perf_counter() - t0)
    print(f'{a.windows} windows of 0.25 s per case, mean of {a.repeats} repeats, both cores')
    base = {}
    for label, (kernel, t_compile) in variants.items():
        print(f'{label}: first compilation {t_compile:.1f} s')
        for name, args in data.items():
            t, X = run(kernel, args, a.repeats)
            if label.endswith('(baseline)'):
                base[name] = (t, X)
                print(f'  {name:22s} {1e6 * t / a.windows:6.1f} us/window')
            else:
                same = np.array_equal(X, base[name][1], equal_nan=True)
                print(f'  {name:22s} {1e6 * t / a.windows:6.1f} us/window  {base[name][0] / t:4.2f} x the baseline  '
                      f'{"bit-identical" if same else "DIFFERENT from the baseline"}')


if __name__ == '__main__':
    main()
