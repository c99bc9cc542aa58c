"""The one main loop of every pend node (pend_plant.ros_run): a signal ends the spin, the node's last
words go out with the context valid, and a teardown that never returns cannot keep the process alive;
in either executor ``PEND_EXECUTOR`` names (the EventsExecutor by default)."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

SCRIPT = textwrap.dedent('''
    import sys, time
    from rclpy.node import Node
    from pend_plant import ros_run
    ros_run.TEARDOWN_S = 2.0
    class Stuck(Node):
        def __init__(self):
            super().__init__('stuck')
            self.create_timer(0.01, lambda: None)
        def destroy_node(self):
            if sys.argv[1] == 'hang':
                time.sleep(60)           # a teardown that does not return (rmw_fastrtps, once)
            super().destroy_node()
    print('spinning', flush=True)
    ros_run.run(Stuck, lambda node: print('last words', flush=True))
    print('exited', flush=True)
''')


def _run(mode, ros_domain, executor=None):
    env = dict(os.environ)
    env.pop('PEND_EXECUTOR', None)
    if executor is not None:
        env['PEND_EXECUTOR'] = executor
    p = subprocess.Popen([sys.executable, '-c', SCRIPT, mode], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, env=env)
    assert p.stdout.readline().strip() == 'spinning'
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    out, _ = p.communicate(timeout=30)
    return p.returncode, out, time.monotonic() - t0


@pytest.mark.parametrize('executor', [None, 'events', 'single'])
def test_a_signal_ends_the_spin_after_the_last_words(ros_domain, executor):
    code, out, _ = _run('ok', ros_domain, executor)
    assert code == 0 and out.split() == ['last', 'words', 'exited'], out


def test_an_unknown_executor_is_refused_with_the_choices(ros_domain):
    env = {**os.environ, 'PEND_EXECUTOR': 'multi'}
    p = subprocess.run([sys.executable, '-c', SCRIPT, 'ok'], capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "PEND_EXECUTOR='multi': expected one of events, single" in p.stderr, p.stderr
    assert 'last words' not in p.stdout


def test_the_default_executor_is_the_events_executor():
    from pend_plant import ros_run
    import rclpy
    from rclpy.experimental import EventsExecutor
    rclpy.init()
    try:
        old = os.environ.pop('PEND_EXECUTOR', None)
        ex = ros_run.make_executor()
        assert type(ex).__name__ == type(EventsExecutor()).__name__ == 'EventsExecutor'
        os.environ['PEND_EXECUTOR'] = 'single'
        assert type(ros_run.make_executor()).__name__ == 'SingleThreadedExecutor'
    finally:
        os.environ.pop('PEND_EXECUTOR', None)
        if old is not None:
            os.environ['PEND_EXECUTOR'] = old
        rclpy.shutdown()


def test_a_teardown_that_never_returns_is_ended_with_the_stacks_printed(ros_domain):
    code, out, elapsed = _run('hang', ros_domain)
    assert code == 1, out                       # faulthandler's exit, not the 60 s sleep
    assert 'last words' in out and 'exited' not in out
    assert 'destroy_node' in out                # where it was stuck, for the log
    assert elapsed < 20
