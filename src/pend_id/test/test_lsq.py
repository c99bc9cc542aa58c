"""The one least-squares engine (pend_id.identification.lsq): behaviour a fit relies on when data misbehave."""
import numpy as np

from pend_id.identification.lsq import covariance, levenberg_marquardt


def _fun(x):
    return np.array([x[0] - 1.0, x[1] + 2.0, 0.0]), None


def test_a_residual_whose_sensitivity_overflows_is_left_out_not_fatal():
    """A diverging window's finite-difference row can be nan, inf or astronomically large: the fit
    goes on without that row (it crashed in SVD before: 1 of 150 campaign realisations)."""
    for row in ([np.nan, np.inf], [1e200, -1e200]):
        res = levenberg_marquardt(_fun, lambda x, r, a: np.array([[1.0, 0.0], [0.0, 1.0], row]), np.zeros(2))
        np.testing.assert_allclose(res.x, [1.0, -2.0], atol=1e-9)
        assert np.all(np.isfinite(covariance(res, 3)))


def test_a_hessian_that_is_not_finite_gives_an_unknown_covariance():
    res = levenberg_marquardt(_fun, lambda x, r, a: np.eye(3, 2), np.zeros(2), max_iter=0)
    res.H[0, 0] = np.nan
    assert np.all(np.isnan(covariance(res, 3)))


def test_a_trial_step_that_diverges_is_refused_without_a_warning():
    """A trial whose simulation blows up (here: a Jacobian ten times too small overshoots) has
    residuals ~1e200: its cost overflows to inf and the step is refused, the damping raised. Users saw numpy's 'overflow encountered' warnings from
    each such trial in diagnose's output (the campaign's log); none is raised now."""
    import warnings

    def fun(x):          # a minimum at 1, and a trial past 3 "diverges"
        r = np.array([x[0] - 1.0, 0.0]) if x[0] < 3.0 else np.array([1e200, 1e200])
        return r, None
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        res = levenberg_marquardt(fun, lambda x, r, a: np.array([[0.1], [0.0]]), np.array([-100.0]),
                                  lam0=1e-9)
    np.testing.assert_allclose(res.x, [1.0], atol=1e-6)
