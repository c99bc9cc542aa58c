"""Every executable is found the way `ros2 run` finds it (ament index + lib/<pkg>/<exe>) and starts."""
import os
import subprocess
import time

import pytest
from ament_index_python.packages import get_package_prefix

PACKAGES = ['pend_plant', 'pend_control', 'pend_bridge', 'pend_id', 'pend_console']
ARGS = {'console': ['--ros-args', '-p', 'port:=0']}
"""Arguments a node starts with here: the console on any free port (8080 may be taken on a shared host)."""


def executables():
    found = []
    for pkg in PACKAGES:
        lib = os.path.join(get_package_prefix(pkg), 'lib', pkg)
        for name in sorted(os.listdir(lib)) if os.path.isdir(lib) else []:
            found.append((pkg, name))
    return found


def test_all_packages_are_in_the_ament_index():
    for pkg in PACKAGES:
        prefix = get_package_prefix(pkg)
        assert os.path.exists(os.path.join(prefix, 'share', pkg, 'package.xml'))
    names = {name for _, name in executables()}
    assert {'plant_sim', 'pend-plant', 'pend-demo', 'pend-id', 'pend-tune', 'identifier', 'recorder',
            'replay', 'cascade_pidf', 'lqr', 'smc', 'arm_pid', 'arm_state_feedback', 'serial_bridge',
            'firmware_emulator', 'pend-graph', 'console'} <= names


@pytest.mark.parametrize('pkg, name', executables())
def test_executable_starts(ros_domain, tmp_path, pkg, name):
    path = os.path.join(get_package_prefix(pkg), 'lib', pkg, name)
    assert os.access(path, os.X_OK)
    if name.startswith('pend-'):      # command-line tools: --help exits 0
        out = subprocess.run([path, '--help'], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert 'usage' in out.stdout.lower()
        return
    # nodes: start (their first log line: imports done, node up, on a loaded machine that may take
    # long), stay up for a moment, stop cleanly on Ctrl-C
    log = open(tmp_path / 'log.txt', 'w')
    proc = subprocess.Popen([path, *ARGS.get(name, [])], stdout=log, stderr=subprocess.STDOUT,
                            env=dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0'))
    end = time.monotonic() + 120
    # (a ROS log line has '[': the firmware emulator is no node and prints its own first line)
    first = 'serving on' if name == 'firmware_emulator' else '['
    while first not in (tmp_path / 'log.txt').read_text() and proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(0.5)
    assert proc.poll() is None, (tmp_path / 'log.txt').read_text()
    proc.send_signal(subprocess.signal.SIGINT)
    assert proc.wait(timeout=15) == 0, (tmp_path / 'log.txt').read_text()
