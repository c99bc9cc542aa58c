"""A ROS service whose reply is computed in a thread of its own, under either executor.

The bridge's services wait for the firmware to confirm (``<SETX>`` takes seconds): run in the
executor's one thread they would stop ``pwm_cmd`` from being forwarded and the watchdog from
running meanwhile. The SingleThreadedExecutor can await a coroutine service callback; the
EventsExecutor of rclpy 7.1 cannot (it hands the coroutine to ``Service.send_response``, which
raises TypeError). Both executors pass whatever the callback returns, with the request's header, to
the service's ``send_response``. So the callback here starts the work in a thread and returns a
:class:`Pending` at once, and the service's ``send_response`` sends the reply when the work is
done, from the worker thread (a service may reply from any thread: the MultiThreadedExecutor
does). Work on one lock runs one call at a time (a ``threading.Lock``: calls waiting for it at
once are not promised their arrival order).
"""
import threading

__all__ = ['Pending', 'create_deferred_service']


class Pending:
    """A reply being computed by ``work()`` in a worker thread; sent exactly once, by whichever
    of the worker and :meth:`deliver` comes second."""

    def __init__(self, work):
        self._lock = threading.Lock()
        self._response = None
        self._send = None
        threading.Thread(target=self._run, args=(work,), name='deferred-service', daemon=True).start()

    def _run(self, work):
        response = work()
        with self._lock:
            self._response, send = response, self._send
        if send is not None:
            send(response)

    def deliver(self, send):
        """Call ``send(response)`` once the response exists (now, if it does)."""
        with self._lock:
            self._send, response = send, self._response
        if response is not None:
            send(response)


def create_deferred_service(node, srv_type, name, work, lock):
    """``node.create_service(srv_type, name, ...)`` answered by ``work(request, response) ->
    response``, run in a thread of its own while holding ``lock`` (a ``threading.Lock``), so the
    executor goes on with every other callback meanwhile (one call at a time per lock). ``work`` must not raise: what it
    returns is the reply."""
    def callback(request, response):
        def run():
            with lock:
                return work(request, response)
        return Pending(run)

    service = node.create_service(srv_type, name, callback)
    send = service.send_response

    def send_response(response, header):
        if isinstance(response, Pending):
            response.deliver(lambda reply: send(reply, header))
        else:
            send(response, header)
    service.send_response = send_response
    return service
