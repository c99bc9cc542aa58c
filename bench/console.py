"""Console latency and CPU: joint_states at 100 Hz -> the browser having drawn it.

A publisher in this process sends joint_states at 100 Hz stamped with the wall clock; the
console node (a process of its own, as `ros2 run pend_console console`) serves the page to
Debian's headless chromium; the page records, for every frame it draws, the age of the newest
sample drawn (draw time - stamp). Printed: p50 and p99 of that latency, the baseline in the same
run (the same messages' DDS latency to a plain rclpy subscriber in this process) and the ratio,
and the console node's CPU in % of one core over the run (from /proc, user + system). Goal:
p99 under 100 ms, console under 15 % of a core. ``--model NAME`` also draws the model's
prediction (its worker process's CPU is printed apart).

    python bench/console.py [--seconds 30] [--model utfpr2022]
"""
import argparse
import math
import os
import random
import re
import subprocess
import sys
import threading
import time

import numpy as np

CHROMIUM_ARGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                 '--disable-background-networking', '--disable-component-update', '--disable-sync']


def cpu_seconds(pid):
    """user + system CPU time of a process, s (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def children(pid):
    try:
        with open(f'/proc/{pid}/task/{pid}/children') as f:
            return [int(p) for p in f.read().split()]
    except OSError:
        return []


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else math.nan


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=30.0, help='measured span (default 30 s)')
    ap.add_argument('--model', default='', help='also draw this model over the plant')
    args = ap.parse_args()
    os.environ['ROS_DOMAIN_ID'] = str(random.randint(1, 200))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    import rclpy
    from ament_index_python.packages import get_package_prefix
    from playwright.sync_api import sync_playwright
    from sensor_msgs.msg import JointState

    exe = os.path.join(get_package_prefix('pend_console'), 'lib', 'pend_console', 'console')
    log = open('/tmp/pend-bench-console.log', 'w')
    argv = [exe, '--ros-args', '-p', 'port:=0'] + (['-p', f'model:={args.model}'] if args.model else [])
    proc = subprocess.Popen(argv,
                            stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED='1'))
    rclpy.init()
    node = rclpy.create_node('bench_console')
    pub = node.create_publisher(JointState, 'joint_states', 100)
    dds_lat = []
    measuring = threading.Event()

    def on_state(msg):
        if measuring.is_set():
            dds_lat.append((time.time() - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)) * 1e3)
    node.create_subscription(JointState, 'joint_states', on_state, 100)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [rclpy.spin_once(node, timeout_sec=0.05) for _ in iter(stop.is_set, True)])
    spinner.start()

    def publish():
        k, t_next = 0, time.monotonic()
        while not stop.is_set():
            now = time.time()
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(now), int((now % 1) * 1e9)
            msg.name = ['cart', 'pole']
            msg.position = [0.433 + 0.1 * math.sin(k * 0.01), 0.02 * math.sin(k * 0.03)]
            msg.velocity = [0.0, 0.0]
            msg.effort = [0.0, 0.0]
            pub.publish(msg)
            k += 1
            t_next += 0.01
            time.sleep(max(0.0, t_next - time.monotonic()))
    publisher = threading.Thread(target=publish)
    publisher.start()
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            m = re.search(r'console at http://127\.0\.0\.1:(\d+)/', open(log.name).read())
            if m or proc.poll() is not None:
                break
            time.sleep(0.1)
        if not m:
            sys.exit(f'console did not start: {open(log.name).read()}')
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path='/usr/bin/chromium', args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={'width': 1400, 'height': 1000})
            page.goto(f'http://127.0.0.1:{m.group(1)}/')
            page.wait_for_function('window.__pend && window.__pend.buf.t.length > 100', timeout=60000)
            time.sleep(2.0)                                    # settle
            page.evaluate('window.__pend.latency.length = 0; window.__pend.drawn = 0')
            pids = [proc.pid] + children(proc.pid)
            cpu0 = {p: cpu_seconds(p) for p in pids}
            t0 = time.monotonic()
            measuring.set()
            time.sleep(args.seconds)
            measuring.clear()
            elapsed = time.monotonic() - t0
            cpu = {p: (cpu_seconds(p) - cpu0[p]) / elapsed * 100 for p in pids if os.path.exists(f'/proc/{p}')}
            lat = page.evaluate('window.__pend.latency.slice()')
            drawn = page.evaluate('window.__pend.drawn')
            browser.close()
    finally:
        stop.set()
        publisher.join()
        spinner.join()
        proc.send_signal(2)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            print('console did not stop on SIGINT within 20 s: killed', file=sys.stderr)
            proc.kill()
            proc.wait()
        node.destroy_node()
        rclpy.try_shutdown()
    c50, c99, d50, d99 = pct(lat, 50), pct(lat, 99), pct(dds_lat, 50), pct(dds_lat, 99)
    print(f'console bench: {args.seconds:g} s at 100 Hz, {len(dds_lat)} joint_states, '
          f'{drawn} frames drawn ({drawn / elapsed:.1f} Hz)' + (f', model {args.model}' if args.model else ''))
    print(f'  joint_states -> drawn in the browser: p50 {c50:.1f} ms, p99 {c99:.1f} ms (goal p99 < 100 ms)')
    print(f'  baseline, joint_states -> rclpy subscriber: p50 {d50:.2f} ms, p99 {d99:.2f} ms')
    print(f'  ratio console / DDS hop: p50 {c50 / d50:.0f}x, p99 {c99 / d99:.0f}x')
    print(f'  console node CPU: {cpu.get(proc.pid, math.nan):.1f} % of a core (goal < 15 %)')
    for p, v in cpu.items():
        if p != proc.pid:
            print(f'  its worker process {p} (model prediction): {v:.1f} % of a core')
    print(f'  load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')


if __name__ == '__main__':
    main()
