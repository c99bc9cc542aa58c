"""A service that waits (pend_plant.deferred_service, serial_bridge's services) leaves the executor
free: while a call waits, the node still answers a topic; calls on one lock are answered one at a
time, in order; in either executor ``PEND_EXECUTOR`` names. Real DDS, the server in a process of
its own as a node is run (pend_plant.ros_run)."""
import os
import signal
import subprocess
import sys
import textwrap

import pytest
from std_msgs.msg import String
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

SERVER = textwrap.dedent('''
    import threading
    from rclpy.node import Node
    from std_msgs.msg import String
    from std_srvs.srv import Trigger
    from pend_plant import ros_run
    from pend_plant.deferred_service import create_deferred_service

    class Server(Node):
        def __init__(self):
            super().__init__('deferred')
            self.go = threading.Semaphore(0)
            self.calls = 0
            pong = self.create_publisher(String, 'pong', 10)
            self.create_subscription(String, 'ping', self.ping, 10)
            self._pong = pong
            create_deferred_service(self, Trigger, '~/wait', self.work, threading.Lock())

        def ping(self, msg):
            if msg.data == 'go':
                self.go.release()
            self._pong.publish(msg)

        def work(self, request, response):
            self.calls += 1
            n = self.calls
            self.go.acquire()            # waits as the bridge waits for the firmware
            response.success, response.message = True, f'call {n}'
            return response

    print('spinning', flush=True)
    ros_run.run(Server)
''')


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_a_waiting_call_leaves_the_node_answering_and_calls_queue_in_order(ros_domain, probe, executor):
    env = dict(os.environ, PEND_EXECUTOR=executor)
    server = subprocess.Popen([sys.executable, '-c', SERVER], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True, env=env)
    try:
        assert server.stdout.readline().strip() == 'spinning'
        pongs = probe.collect(String, 'pong')
        ping = probe.node.create_publisher(String, 'ping', 10)
        client = probe.node.create_client(Trigger, '/deferred/wait')
        assert client.wait_for_service(timeout_sec=30)
        probe.spin_for(probe.SETTLE)

        def answered(text):
            n = len(pongs)
            ping.publish(String(data=text))
            return probe.spin_until(lambda: any(m.data == text for m in pongs[n:]), 2.0)

        assert any(answered('hello') for _ in range(15)), 'the node never answered a ping'
        first = client.call_async(Trigger.Request())
        probe.spin_for(0.3)
        second = client.call_async(Trigger.Request())
        probe.spin_for(0.3)
        assert answered('while waiting'), 'a waiting service call blocked the executor'
        assert not first.done() and not second.done()

        assert answered('go')
        assert probe.spin_until(first.done, 20), 'the first call was never answered'
        assert first.result().message == 'call 1'
        probe.spin_for(0.3)
        assert not second.done(), 'the second call ran beside the first, not after it'
        assert answered('go')
        assert probe.spin_until(second.done, 20), 'the second call was never answered'
        assert second.result().message == 'call 2'
    finally:
        server.send_signal(signal.SIGTERM)
        out, _ = server.communicate(timeout=30)
    assert server.returncode == 0, out
