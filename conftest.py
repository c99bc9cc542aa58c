"""Shared fixtures: run the project's executables the way `ros2 run` does, on an isolated DDS domain."""
import itertools
import os
import random
import signal
import subprocess
import time

import pytest


def executable(package, name):
    """Path of `ros2 run <package> <name>`: the ament index prefix of the package + lib/<package>/<name>."""
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{package}/{name}: no executable at {path}')
    return path


def ros_args(params):
    """`--ros-args -p name:=value ...` for a dict of parameters."""
    args = ['--ros-args']
    for key, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            value = '[' + ','.join(repr(v) if isinstance(v, str) else str(v) for v in value) + ']'
        args += ['-p', f'{key}:={value}']
    return args


def _worker():
    """This pytest-xdist worker's number (0 when the suite runs in one process)."""
    name = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    return int(name[2:]) if name[2:].isdigit() else 0


DOMAINS_PER_WORKER = 50
"""DDS domains each worker cycles through (worker w: 1 + 50 w ... 50 + 50 w, under Linux's safe
101 for two workers): tests on one worker run one after another, so a domain comes back only 50
tests later, and the workers' ranges never meet."""
_domains = itertools.count(random.Random().randrange(DOMAINS_PER_WORKER))

# Nodes a test starts without the ros_domain fixture (an rclpy node in the test process, a command
# line of the docs) share a domain of their worker's own, never the other worker's
os.environ['ROS_DOMAIN_ID'] = str(1 + DOMAINS_PER_WORKER * _worker() + next(_domains) % DOMAINS_PER_WORKER)


@pytest.fixture
def ros_domain(monkeypatch):
    """A DDS domain of its own for this test, so parallel runs never hear each other."""
    domain = str(1 + DOMAINS_PER_WORKER * _worker() + next(_domains) % DOMAINS_PER_WORKER)
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
    return domain


class Launched:
    """A started executable; its output is kept in a log file for the test to read."""

    def __init__(self, argv, log_path):
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, 'w')
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=dict(os.environ, PYTHONUNBUFFERED='1'))

    def output(self):
        self._log.flush()
        with open(self.log_path) as f:
            return f.read()

    def wait_for_output(self, text, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        return text in self.output()

    def stop(self, sig=signal.SIGINT, timeout=10.0):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode


@pytest.fixture
def launch(ros_domain, tmp_path):
    """launch(package, executable, params={}, args=[]) starts `ros2 run package executable`."""
    started = []

    def _launch(package, name, params=None, args=()):
        argv = [executable(package, name), *args]
        if params:
            argv += ros_args(params)
        proc = Launched(argv, tmp_path / f'{name}-{len(started)}.log')
        started.append(proc)
        return proc

    yield _launch
    for proc in reversed(started):
        proc.stop()

