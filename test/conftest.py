"""Fixtures of the integration tests (the repository's conftest.py has `ros_domain` and `launch`)."""
import pytest

from rosprobe import Probe


@pytest.fixture
def probe(ros_domain):
    """A probe node in the test process, on the test's own DDS domain."""
    p = Probe()
    yield p
    p.close()
