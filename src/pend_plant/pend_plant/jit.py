"""The numba options of every compiled law and integrator (one place, so they cannot drift apart).

``error_model='numpy'``: a float division by zero gives inf or nan, as in numpy, instead of raising
ZeroDivisionError. Under numba's default ('python') every division is preceded by a zero test and
an exception path, which keeps the integrator's arithmetic from being scheduled freely: with it the
window simulations of ``diagnose`` ran about 1.3x slower, with bit-identical results. Nothing here
relies on the exception: the integrator's divisions are guarded (a rate reversal is located only
when the rate changes sign; the mass-matrix determinant is positive) and every parameter that
divides (a Stribeck velocity, a lag's time constant) is bounded away from zero by its declaration.

``inline='always'`` (given by the callers that want it): the effect laws, the force sums, the
accelerations and the stick test are inlined into the RK4 step at numba's level, so LLVM sees the
whole step at once; again bit-identical, about 1.4x faster on diagnose's windows, at the price of
a longer first compilation (about 14 s instead of 9 s on this machine; cached on disk after it).
Inlining the RK4 step and the event loop too would gain a little more but compiles for a minute.
"""
from numba import njit


def compiled(**options):
    """``numba.njit`` with the project's options (cached on disk, numpy's error model)."""
    return njit(cache=True, error_model='numpy', **options)
