"""Loop latency: from a ``joint_states`` message to the ``pwm_cmd`` the controller sends in answer.

The bench publishes joint_states (the cart at mid-rail, the pole upright: the LQR's operating point)
at a fixed rate and times each answer of the ``lqr`` controller (enabled, one pwm_cmd per state; the
k-th answer belongs to the k-th state, the topics are reliable and ordered). Two set-ups:

* ``in-process``: the controller node (:class:`pend_control.lqr_node.LQRNode`) in this process, in an
  executor thread of its own (the baseline);
* ``across processes``: the ``lqr`` executable started as ``ros2 run`` starts it (DDS over loopback).

Each with the controller spinning in either executor (``PEND_EXECUTOR``, pend_plant.ros_run: the
SingleThreadedExecutor, the baseline, and the EventsExecutor, every pend node's default), at 100 Hz
and 1 kHz for ``--seconds`` s (default 60). The bench's own node always spins in the EventsExecutor.
Printed: p50, p99 and max latency (ms), missed cycles (no answer before the next state was sent, or
none at all) and the ratio of each p99 to the baseline's (SingleThreadedExecutor, in-process) at the
same rate. Goal at 100 Hz across processes: p99 < 2 ms, no missed cycle.
"""
import argparse
import math
import os
import random
import subprocess
import threading
import time

import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

PARAMS = ['-p', 'state_timeout:=10.0', '-p', 'u_max:=70.0']


def _spin(executor, stop):
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.01)


def run(rate_hz, seconds, across, executor):
    os.environ['PEND_EXECUTOR'] = executor        # the controller's (a subprocess inherits it)
    rclpy.init(args=None if across else ['--ros-args', *PARAMS])     # in-process: the controller's parameters
    node = rclpy.create_node('loop_latency')
    stop, threads, proc, ctrl = threading.Event(), [], None, None
    if across:
        from ament_index_python.packages import get_package_prefix
        exe = os.path.join(get_package_prefix('pend_control'), 'lib', 'pend_control', 'lqr')
        proc = subprocess.Popen([exe, '--ros-args', *PARAMS], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    else:
        from pend_control.lqr_node import LQRNode
        from pend_plant.ros_run import make_executor
        ctrl = LQRNode()
        ex_c = make_executor()
        ex_c.add_node(ctrl)
        threads.append(threading.Thread(target=_spin, args=(ex_c, stop), daemon=True))
    got, answered = [], threading.Event()

    def on_cmd(_):
        got.append(time.perf_counter())
        answered.set()
    node.create_subscription(Float64, 'pwm_cmd', on_cmd, 10000)
    pub = node.create_publisher(JointState, 'joint_states', 10)
    ex = EventsExecutor()
    ex.add_node(node)
    threads.append(threading.Thread(target=_spin, args=(ex, stop), daemon=True))
    for t in threads:
        t.start()
    client = node.create_client(SetBool, '/lqr/enable')
    if not client.wait_for_service(timeout_sec=60):
        raise RuntimeError('lqr did not come up')
    msg = JointState(name=['cart', 'pole'], position=[0.433, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])

    def send():
        msg.header.stamp = node.get_clock().now().to_msg()
        answered.clear()
        t = time.perf_counter()
        pub.publish(msg)
        return t
    future = client.call_async(SetBool.Request(data=True))
    while not (future.done() and got):              # enabled, and it answers us
        send()
        answered.wait(0.1)
    time.sleep(0.5)
    # One state per period; its answer is the next pwm_cmd. A state not answered within the period
    # is a missed cycle; its late answer is awaited (up to 1 s) before the next state, so answers
    # are never credited to the wrong state.
    period, n = 1.0 / rate_hz, int(seconds * rate_hz)
    lat, missed = [], 0
    t0 = time.perf_counter()
    for k in range(n):
        while time.perf_counter() < t0 + k * period:
            time.sleep(min(2e-4, max(0.0, t0 + k * period - time.perf_counter())))
        before = len(got)
        t_send = send()
        if answered.wait(max(0.0, t0 + (k + 1) * period - time.perf_counter())) and len(got) > before:
            lat.append(got[before] - t_send)
        else:
            missed += 1
            answered.wait(1.0)
            t0 = time.perf_counter() - (k + 1) * period      # the schedule restarts after the stall
    stop.set()
    for t in threads:
        t.join(2.0)
    if proc:
        proc.send_signal(subprocess.signal.SIGINT)
        proc.wait(15)
    if ctrl:
        ctrl.destroy_node()
    node.destroy_node()
    rclpy.shutdown()
    lat = np.array(lat) if lat else np.array([math.nan])
    return {'p50': np.percentile(lat, 50) * 1e3, 'p99': np.percentile(lat, 99) * 1e3, 'max': lat.max() * 1e3,
            'missed': missed, 'cycles': n}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--seconds', type=float, default=60.0, help='duration of each measurement, s')
    args = ap.parse_args(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 200)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    print(f'loop latency joint_states -> pwm_cmd (lqr), {args.seconds:g} s each; '
          f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
    for rate in (100.0, 1000.0):
        base = None
        for executor, across in (('single', False), ('single', True), ('events', False), ('events', True)):
            r = run(rate, args.seconds, across, executor)
            base = base or r['p99']
            print(f'  {rate:6.0f} Hz {executor:6s} {"across processes" if across else "in-process      "}: '
                  f'p50 {r["p50"]:.3f} ms, p99 {r["p99"]:.3f} ms, max {r["max"]:.3f} ms, '
                  f'missed {r["missed"]} of {r["cycles"]} cycles; p99 x{r["p99"] / base:.2f} of single in-process',
                  flush=True)


if __name__ == '__main__':
    main()
