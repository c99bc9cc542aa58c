"""Fixtures of the integration tests (the repository's conftest.py has `ros_domain` and `launch`)."""
import os

import pytest

from rosprobe import Probe


@pytest.fixture
def probe(ros_domain):
    """A probe node in the test process, on the test's own DDS domain."""
    p = Probe()
    yield p
    p.close()


@pytest.fixture(scope='module')
def realisation():
    """The realisation the suite's slice diagnoses ("none", hybrid engine, seed 8000): generated once
    into ``LABSIM_CACHE`` and reused."""
    from labsim import campaign, realise
    cache = os.environ.get('LABSIM_CACHE', str(campaign.DEFAULT_CACHE))
    folder = campaign.folder_of(cache, 'none', 8000, 'hybrid')
    realise.realise('none', 8000, folder, 'hybrid')
    return folder
