"""The fast slice of the protocol fuzzing (hypothesis; bench/fuzz_protocol.py runs >= 1e5 examples).

Derandomized, so a run is reproducible; the properties are in :mod:`pend_bridge.fuzz`.
"""
import pytest
from hypothesis import HealthCheck, given, settings

from pend_bridge.fuzz import PROPERTIES


@pytest.mark.parametrize('name, strategy, check', PROPERTIES, ids=[p[0] for p in PROPERTIES])
def test_property(name, strategy, check):
    run = settings(max_examples=150, derandomize=True, deadline=None, database=None,
                   suppress_health_check=list(HealthCheck))(given(strategy)(check))
    run()
