"""Nothing is rerun: a test fails the first time it fails.

colcon-core requires pytest-rerunfailures and pytest-repeat, so they are installed with it; pytest.ini
keeps them out (``-p no:rerunfailures -p no:repeat``): a ``flaky`` marker or ``--reruns`` would
otherwise rerun a failing test and report it passed. No test asks for a rerun either.
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_rerun_and_repeat_plugins_are_not_loaded(pytestconfig):
    for name in ('rerunfailures', 'repeat'):
        assert not pytestconfig.pluginmanager.has_plugin(name), f'pytest plugin {name} is loaded'


def test_no_test_asks_for_a_rerun():
    asked = [str(p.relative_to(ROOT)) for p in [*ROOT.glob('test/*.py'), *ROOT.glob('src/*/test/*.py'),
                                                 ROOT / 'conftest.py', ROOT / 'pytest.ini', ROOT / 'Makefile']
             if p != Path(__file__) and re.search(r'mark\.flaky|--reruns|reruns\s*=|--count\b', p.read_text())]
    assert not asked, asked
