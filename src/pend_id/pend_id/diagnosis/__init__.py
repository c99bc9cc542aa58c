"""Model against measurement: where a physical model fails and which physical effect is missing.

Plain Python (no ROS). Entry points (JSON-ready dicts, schemas in docs/diagnosis.md):

* :func:`compare` - H-step prediction fits of x and theta, residual by regime, worst windows;
  :func:`compare_closed_loop` - the model with a controller in the loop from recorded set-points;
* :func:`diagnose` - candidate effects of the catalog ranked with their evidence;
* :func:`fit` - re-estimate free parameters plus added effects, held-out fit before and after;
* :func:`ladder` - add the best effect, refit, repeat while the held-out error falls;
* :func:`run_ladder` - the ladder plus its report files, for the identifier node.

Modules: prediction (windows, batched k-step prediction), estimate (LM with variable projection of
the window initial states), session (data split, weights, fits), defaults (the constants the command line shows), candidates (grids, ranking, alike
flags), regimes, report (PNG, HTML), synthetic (simulated experiments), cli (``pend-id``).
"""
__all__ = ['compare', 'compare_closed_loop', 'diagnose', 'fit', 'jsonable', 'ladder', 'run_ladder']


def __getattr__(name):
    # the entry points import api (and scipy.signal, about a second) when first used, not when a
    # submodule such as cli is: `pend-id diagnose --help` then answers at once
    if name in __all__:
        from . import api
        return getattr(api, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
