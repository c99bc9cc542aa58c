"""The diagnosis' defaults that its command line shows (a module of constants only, so that
``pend-id diagnose --help`` answers without importing the estimator and scipy; :mod:`.session`
re-exports them)."""

HORIZON_S = 0.25
"""Estimation window (and main reported prediction horizon), s."""

HORIZONS_S = (0.05, 0.2, 0.5)
"""Prediction horizons reported by default, s."""

LOOKBACK_S = 0.2
"""State-estimation span before each prediction origin, s."""

STATES = ('smoothed', 'refitted', 'estimated', 'measured')
"""Where windows start: ``smoothed`` measured states corrected within their uncertainty (the
previous release's method); ``refitted``: estimation windows as ``smoothed``, each prediction window's origin a free
unknown fitted on its lookback from the smoothed state (:data:`.session.PREDICTION_ORIGIN_ITERS`; the default);
``estimated``: every window's state a free unknown (the first release's method, kept as an
ablation); ``measured``: positions and forward-difference rates as logged (the naive ablation)."""
DEFAULT_STATES = 'refitted'
"""The :data:`STATES` rule every command and function uses unless told otherwise."""
