"""The numba options of every compiled law and integrator (one place, so they cannot drift apart).

``error_model='numpy'``: a float division by zero gives inf or nan, as in numpy, instead of raising
ZeroDivisionError. Under numba's default ('python') every division is preceded by a zero test and
an exception path, which keeps the integrator's arithmetic from being scheduled freely: with it the
window simulations ran 1.3-1.5x slower, with bit-identical results. Nothing here
relies on the exception: the integrator's divisions are guarded (a rate reversal is located only
when the rate changes sign; the mass-matrix determinant is positive) and every parameter that
divides (a Stribeck velocity, a lag's time constant) is bounded away from zero by its declaration.

``inline='always'`` (given by the callers that want it): the effect laws, the force sums, the
accelerations and the stick test are inlined into the RK4 step at numba's level, so LLVM sees the
whole step at once; again bit-identical, 1.8-2.2x the speed of numba's defaults in all
(``python bench/kernel_options.py``), at the price of a longer first compilation (15-19 s instead
of 9 s on this machine; cached on disk after it).
Inlining the RK4 step and the event loop too would gain a little more but compiles for a minute.
"""
from numba import njit


OPTIONS = {'cache': True, 'error_model': 'numpy'}


def compiled(**options):
    """``numba.njit`` with the project's :data:`OPTIONS` (cached on disk, numpy's error model) and
    the caller's (``inline``, ``parallel``)."""
    return njit(**OPTIONS, **options)
