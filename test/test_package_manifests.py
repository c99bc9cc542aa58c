"""Every package.xml declares what its package imports, with rosdep keys that exist.

The imports are read from the source (``ast``): a module of the package (``src/PKG/PKG``) needs an
``exec_depend`` (or ``depend``), a module of its ``test/`` folder an ``exec_depend`` or a
``test_depend``. :data:`KEYS` maps each third-party import to its rosdep key; every key was looked up
in rosdistro's ``rosdep/python.yaml`` (``rosbags`` has no system package: its key is the pip one,
``python3-rosbags-pip``). A ROS package is its own key. The standard library needs nothing.
"""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())

KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'matplotlib': 'python3-matplotlib',
        'numba': 'python3-numba', 'yaml': 'python3-yaml', 'ruamel': 'python3-ruamel.yaml',
        'serial': 'python3-serial', 'websockets': 'python3-websockets', 'hypothesis': 'python3-hypothesis',
        'pytest': 'python3-pytest', 'rosbags': 'python3-rosbags-pip'}
"""Third-party import -> rosdep key (rosdistro rosdep/python.yaml)."""
ROS = {'rclpy', 'std_msgs', 'sensor_msgs', 'std_srvs', 'diagnostic_msgs', 'rcl_interfaces',
       'rosgraph_msgs', 'ament_index_python', 'action_msgs', 'rosidl_default_runtime'}
"""ROS packages imported or depended on here (pend_interfaces: the action's messages, the generated
code's runtime): each is its own key."""
TEST_HELPERS = {'pend_bridge/fuzz.py'}
"""Package modules used only by tests and benchmarks: their imports may be test_depends."""


def imports(files):
    found = set()
    for path in files:
        for n in ast.walk(ast.parse(path.read_text())):
            if isinstance(n, ast.Import):
                found |= {a.name.split('.')[0] for a in n.names}
            elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                found.add(n.module.split('.')[0])
    return found - set(sys.stdlib_module_names)


def key(module):
    if module in KEYS:
        return KEYS[module]
    assert module in ROS or module in PACKAGES, f'{module}: no rosdep key known; add it to KEYS'
    return module


def declared(pkg):
    root = ET.parse(SRC / pkg / 'package.xml').getroot()
    tags = {}
    for tag in ('depend', 'exec_depend', 'test_depend', 'build_depend'):
        tags[tag] = {e.text.strip() for e in root.findall(tag)}
    return tags


@pytest.mark.parametrize('pkg', PACKAGES)
def test_every_direct_import_is_declared_with_a_known_key(pkg):
    tags = declared(pkg)
    run = tags['depend'] | tags['exec_depend']
    code = [p for p in (SRC / pkg / pkg).rglob('*.py')]
    helpers = [p for p in code if f'{pkg}/{p.name}' in TEST_HELPERS]
    for module in sorted(imports([p for p in code if p not in helpers]) - {pkg}):
        assert key(module) in run, f'{pkg} imports {module}: package.xml lacks <exec_depend>{key(module)}</exec_depend>'
    tests = helpers + list((SRC / pkg / 'test').rglob('*.py'))
    for module in sorted(imports(tests) - {pkg}):
        assert key(module) in run | tags['test_depend'], \
            f'{pkg} tests import {module}: package.xml lacks <test_depend>{key(module)}</test_depend>'
    known = set(KEYS.values()) | ROS | set(PACKAGES)
    for tag, keys in tags.items():
        assert keys <= known, f'{pkg}: <{tag}> {sorted(keys - known)}: not a key this check knows'
