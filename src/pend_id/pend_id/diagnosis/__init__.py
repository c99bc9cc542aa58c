"""Model against measurement: where a physical model fails and which physical effect is missing.

Plain Python (no ROS). Entry points (JSON-ready dicts, schemas in docs/diagnosis.md):

* :func:`compare` - H-step prediction fits of x and theta, residual by regime, worst windows;
  :func:`compare_closed_loop` - the model with a controller in the loop from recorded set-points;
* :func:`diagnose` - candidate effects of the catalog ranked with their evidence;
* :func:`fit` - re-estimate free parameters plus added effects, held-out fit before and after;
* :func:`ladder` - add the best effect, refit, repeat while the held-out error falls;
* :func:`run_ladder` - the ladder plus its report files, for the identifier node.

Modules: prediction (windows, batched k-step prediction), estimate (LM with variable projection of
the window initial states), session (data split, weights, fits), candidates (grids, ranking, alike
flags), regimes, report (PNG, HTML), synthetic (simulated experiments), cli (``pend-id``).
"""
from .api import compare, compare_closed_loop, diagnose, fit, jsonable, ladder, run_ladder

__all__ = ['compare', 'compare_closed_loop', 'diagnose', 'fit', 'jsonable', 'ladder', 'run_ladder']
