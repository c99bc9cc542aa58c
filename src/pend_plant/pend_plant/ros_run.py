"""Running a pend node until Ctrl-C or SIGTERM: the one ``main`` loop every pend node uses.

rclpy's own signal handler shuts the context down the moment a signal arrives, before a node's
last words could leave: a controller's final 0 % on ``pwm_cmd``, the bridge's ``<PWM#0>`` and
``STOP``, the identifier's 0 % and the close of its bag. So rclpy starts without it; SIGINT and
SIGTERM only set a flag, the spin loop (``spin_once`` with a 0.1 s timeout, so a quiet graph still
sees the flag) ends after the callback in progress, and ``on_exit(node)`` runs with the context
still valid. Nothing is raised inside a callback: no callback is left half done (rclpy's
EventsExecutor would also swallow such an exception, see pend_console).

The teardown after that has a deadline: once in about fifteen runs of bench/bridge_latency.py (every
node of the graph stopped at once) the bridge never returned from ``destroy_node``: rmw_fastrtps'
``destroy_participant`` spun in ``DomainParticipant::set_listener`` with the interpreter lock held,
at 100 % of a core. Its last words were out by then; a process that cannot end is still wrong (a
launch file waits for it, a test hangs), so past ``TEARDOWN_S`` faulthandler (a C thread: it needs
no interpreter lock) prints where every thread is and ends the process with status 1.

The executor is rclpy's EventsExecutor (its queue of events is C++; an exception raised in a
callback still ends the spin, as with the SingleThreadedExecutor, whose every ``spin_once``
rebuilds its wait set in Python): bench/loop_latency.py measures both (figures in the README's
"Benchmarks"). ``PEND_EXECUTOR=single`` in the
environment selects the SingleThreadedExecutor (the baseline of that bench, and a way back should
the experimental executor misbehave). The EventsExecutor of rclpy 7.1 cannot run a coroutine as a
service callback (``Service.send_response`` raises TypeError on the coroutine): a service that
must wait (serial_bridge's, for the firmware) answers from a thread of its own instead
(:mod:`pend_plant.deferred_service`).
"""
import faulthandler
import os
import signal
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

SPIN_TIMEOUT = 0.1
"""s: the longest a signal waits for the spin loop on a graph where nothing happens."""
TEARDOWN_S = 10.0
"""s the teardown (executor, node, context) may take after ``on_exit`` before the process is ended."""
EXECUTORS = {'events': EventsExecutor, 'single': SingleThreadedExecutor}
"""``PEND_EXECUTOR`` values: the executor a pend node spins in (default ``events``)."""


def make_executor():
    """The executor named by ``PEND_EXECUTOR`` (``events``, the default, or ``single``).

    Call it after ``rclpy.init``: the EventsExecutor binds the default context when created."""
    name = os.environ.get('PEND_EXECUTOR', 'events') or 'events'
    if name not in EXECUTORS:
        raise ValueError(f'PEND_EXECUTOR={name!r}: expected one of {", ".join(EXECUTORS)}')
    return EXECUTORS[name]()


def _refuse(name, err):
    rclpy.logging.get_logger(name).fatal(str(err))
    rclpy.try_shutdown()
    raise SystemExit(2)


def run(make_node, on_exit=None, *, args=None, name='pend', executor=None, until=None, refused=(ValueError,)):
    """Create the node with ``make_node()``, spin it until a signal, a shutdown or ``until(node)``,
    then call ``on_exit(node)`` (the context still valid) and destroy it; returns the node (so
    ``main`` can read why it stopped).

    A node whose start-up parameters are refused (``refused`` exceptions or ParameterException),
    or a refused ``PEND_EXECUTOR``, logs the reason and exits with status 2. ``executor``: a callable making the executor after
    ``rclpy.init`` (an executor class), default :func:`make_executor`
    (rclpy 7.1.6's MultiThreadedExecutor busy-waits: ros2/rclpy issue 1452)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):     # SIGINT even if started with it ignored
        signal.signal(sig, lambda *_: stop.set())
    try:
        executor = (executor or make_executor)()
    except ValueError as err:            # PEND_EXECUTOR refused
        _refuse(name, err)
    try:
        node = make_node()
    except tuple(refused) + (ParameterException,) as err:
        _refuse(name, err)
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok() and not (until and until(node)):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if on_exit is not None:
            on_exit(node)
        faulthandler.dump_traceback_later(TEARDOWN_S, exit=True)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    return node
