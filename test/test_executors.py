"""No node spins rclpy's ``MultiThreadedExecutor``.

In the pinned rclpy (7.1.6) its wait offers again every task still queued in its thread pool, so
it returns at once while one is and the spinning thread takes the interpreter from everything else
(ros2/rclpy issue 1452, fixed upstream after 7.1.6). It cost ``serial_bridge`` 5530 of 6000 INFO
frames answered too late at 100 Hz (``bench/bridge_latency.py``) and made the identifier's 15 s
lockstep experiment take 2.5 minutes; no functional test saw either (they run in lockstep). Nodes
spin one thread and run blocking work in threads of their own (``serial_bridge``'s services wait
for the firmware in theirs, pend_plant.deferred_service). They spin rclpy's EventsExecutor
(pend_plant.ros_run) unless told otherwise. This reads every module of the packages.
"""
import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / 'src'


def _uses(path, name):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id == name:
            return node.lineno
        if isinstance(node, ast.Attribute) and node.attr == name:
            return node.lineno
        if isinstance(node, ast.alias) and node.name == name:
            return getattr(node, 'lineno', 0) or 1
    return None


def test_no_node_spins_the_multithreaded_executor():
    modules = [p for p in SRC.glob('*/*/**/*.py') if '/test/' not in str(p)]
    assert len(modules) > 50           # the packages' modules were found
    found = [f'{p.relative_to(SRC)}:{line}' for p in modules
             if (line := _uses(p, 'MultiThreadedExecutor')) is not None]
    assert not found, f'MultiThreadedExecutor (busy-waits in the pinned rclpy) used in {found}'
