"""A small in-test ROS node: subscribe, publish and call services from a test (real DDS)."""
import time

import rclpy
from rclpy.node import Node


class Probe:
    """Owns an rclpy context for one test; ``spin_until(cond, timeout)`` pumps callbacks."""

    def __init__(self, name='probe'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients = {}

    def collect(self, msg_type, topic, qos=50):
        bucket = []
        self.node.create_subscription(msg_type, topic, bucket.append, qos)
        return bucket

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, condition, timeout=20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    SETTLE = 0.1
    """Seconds a new client spins after it first sees its service, before its first request: short,
    since tests call right after feeding states that go stale within 0.5 s (state_timeout)."""

    def call(self, srv_type, name, request, timeout=20.0):
        # One client per service, kept: with rmw_fastrtps a server that has not yet matched a new
        # client's response reader drops the response ("failed to send response (timeout): client
        # will not receive response"), although wait_for_service already says the service is there;
        # the client then waits in vain. A client per call met that race on every call; a kept client
        # meets it once, and the settle after discovery lets the server's side match first.
        key = (srv_type, name)
        fresh = key not in self._clients
        if fresh:
            self._clients[key] = self.node.create_client(srv_type, name)
        client = self._clients[key]
        if not client.wait_for_service(timeout_sec=timeout):
            if fresh:
                self.node.destroy_client(self._clients.pop(key))
            raise TimeoutError(f'service {name} not available')
        if fresh:
            self.spin_for(self.SETTLE)
        future = client.call_async(request)
        self.spin_until(future.done, timeout)
        if not future.done():
            raise TimeoutError(f'service {name} did not answer')
        return future.result()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
