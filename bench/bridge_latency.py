"""Latency of the real-plant path, through the firmware emulator at 100 Hz:

    INFO leaves the emulator -> serial_bridge -> joint_states -> cascade_pidf -> pwm_cmd ->
    serial_bridge -> the PWM frame answering it arrives at the emulator.

    python bench/bridge_latency.py [--seconds 60] [--bridge-executor events single] [--rt 0 50]

The emulator runs in this process with a receiver thread that timestamps every host frame as its
bytes arrive (perf_counter); the bridge and the controller are the installed executables. Each PWM
frame is paired with the last INFO written before it (so a latency over one period, 10 ms, would
be folded into the next period: it shows as a lost frame). Prints p50, p99 and max of the latency,
INFO frames sent, PWM answers received and frames lost (INFO without an answer), and the ratio
against a baseline measured in the same process: a bare Python echo on a pty (read INFO, write PWM).
The path is measured once per executor the bridge spins (``PEND_EXECUTOR``, pend_plant.ros_run:
the EventsExecutor, its default, and the SingleThreadedExecutor, its executor before; the
controller spins its default either way), and once per ``--rt`` priority (0, the default: the
ordinary scheduler; otherwise the bridge, the controller and the emulator under SCHED_FIFO at it).
Goal (issue 9): p99 under 2 ms, nothing lost.
"""
import argparse
import os
import pty
import select
import signal
import subprocess
import sys
import threading
import time
import tty

import numpy as np


def executable(package, name):
    from ament_index_python.packages import get_package_prefix
    return os.path.join(get_package_prefix(package), 'lib', package, name)


def pair(sent, received):
    """Latencies (s) of answers paired with the last INFO sent before them, and INFO unanswered."""
    sent = sorted(sent, key=lambda s: s[1])
    t_sent = np.array([t for _, t in sent])
    lat, answered = [], set()
    for t, _ in received:
        k = int(np.searchsorted(t_sent, t, side='right')) - 1
        if k >= 0 and k not in answered:
            answered.add(k)
            lat.append(t - t_sent[k])
    return np.array(lat), len(sent) - len(answered)


def report(name, lat, lost, sent, base=None):
    p50, p99, mx = (np.percentile(lat, 50) * 1e3, np.percentile(lat, 99) * 1e3,
                    lat.max() * 1e3) if len(lat) else (float('nan'),) * 3
    line = (f'{name:13s} INFO {sent:6d}  answers {len(lat):6d}  lost {lost:5d}  '
            f'p50 {p50:7.3f} ms  p99 {p99:7.3f} ms  max {mx:7.3f} ms')
    if base is not None:
        line += f'  (p50 x{p50 / base[0]:.1f}, p99 x{p99 / base[1]:.1f} the baseline)'
    print(line, flush=True)
    return p50, p99


def baseline(seconds):
    """A bare echo on a pty: a writer sends INFO-sized frames at 100 Hz, a reader answers each."""
    from pend_bridge.protocol import FrameParser, encode
    master, slave = pty.openpty()
    tty.setraw(slave)
    info = encode('INFO', 1, 10, 50.0, 0.0, 0.0, 50.0, 53)
    sent, received, stop = [], [], threading.Event()

    def echo():
        p = FrameParser()
        while not stop.is_set():
            if select.select([slave], [], [], 0.05)[0]:
                for _ in p.feed(os.read(slave, 4096)):
                    os.write(slave, encode('PWM', 0.0))

    def listen():
        p = FrameParser()
        while not stop.is_set():
            if select.select([master], [], [], 0.05)[0]:
                chunk = os.read(master, 4096)
                now = time.perf_counter()
                received.extend((now, f) for f in p.feed(chunk))
    threads = [threading.Thread(target=f, daemon=True) for f in (echo, listen)]
    for t in threads:
        t.start()
    next_t = time.perf_counter()
    end = next_t + seconds
    k = 0
    while next_t < end:
        os.write(master, info)
        sent.append((k, time.perf_counter()))
        k += 1
        next_t += 0.01
        time.sleep(max(0.0, next_t - time.perf_counter()))
    time.sleep(0.05)
    stop.set()
    for t in threads:
        t.join()
    os.close(master)
    os.close(slave)
    return pair(sent, received) + (len(sent),)


def through_the_bridge(seconds, bridge_executor='events', rt=0):
    import rclpy
    from std_srvs.srv import SetBool, Trigger

    from pend_bridge.emulator import FirmwareEmulator
    from pend_plant.effect_spec import parse_effect
    from pend_plant.model import load_model

    # a stiff pivot: the plant stays inside its limits whatever the controller does, so the run
    # measures the path, not the balancing
    model = load_model('utfpr2022').with_effects(parse_effect('cart_viscous:b_v=5.0'),
                                                 parse_effect('pole_coulomb:b_c=2.0'))
    prefix = ['chrt', '-f', str(rt)] if rt else []     # SCHED_FIFO, as ros2_control's controller_manager
    if rt:                                              # the emulator's threads inherit it
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt))
    emu = FirmwareEmulator(model, [0.433, 0.0, 0.0, 0.0]).start(timestamps=True)
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '91'))
    os.environ.update(env)
    env.pop('PEND_EXECUTOR', None)
    procs = [subprocess.Popen(prefix + [executable('pend_bridge', 'serial_bridge'), '--ros-args', '-p',
                               f'port:={emu.port}', '-p', 'sensor_timeout:=0.5'],
                              env=dict(env, PEND_EXECUTOR=bridge_executor), stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT),
             subprocess.Popen(prefix + [executable('pend_control', 'cascade_pidf'), '--ros-args', '-p',
                               'state_timeout:=1.0'], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.STDOUT)]
    rclpy.init()
    node = rclpy.create_node('bench_latency')
    try:
        def call(srv, name, req):
            cli = node.create_client(srv, name)
            if not cli.wait_for_service(timeout_sec=30):
                raise RuntimeError(f'no service {name}')
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
            if not (fut.done() and fut.result().success):
                raise RuntimeError(f'{name} failed: {fut.result()}')
        for srv, name, req in ((Trigger, '/serial_bridge/reference', Trigger.Request()),
                               (Trigger, '/serial_bridge/reset', Trigger.Request()),
                               (SetBool, '/serial_bridge/enable', SetBool.Request(data=True)),
                               (SetBool, '/cascade_pidf/enable', SetBool.Request(data=True))):
            deadline = time.monotonic() + 30
            while True:                               # until the bridge hears the firmware
                try:
                    call(srv, name, req)
                    break
                except RuntimeError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(0.5)
        time.sleep(1.0)                               # settle
        t0 = time.perf_counter()
        time.sleep(seconds)
        t1 = time.perf_counter()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:     # never leave one spinning behind the bench
                print(f'{os.path.basename(p.args[0])} did not exit within 15 s of SIGINT: killed', flush=True)
                p.kill()
                p.wait()
        emu.close()
        if rt:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    sent = [(k, t) for k, t in emu.sent_times if t0 <= t <= t1]
    received = [(t, f) for t, f in emu.timestamps if f.command == 'PWM' and t0 <= t <= t1 + 0.01]
    return pair(sent, received) + (len(sent),)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='measured run, s (default 60)')
    ap.add_argument('--bridge-executor', nargs='+', choices=['events', 'single'], default=['events', 'single'],
                    help="the bridge's executors to measure, in turn (default: events single)")
    ap.add_argument('--rt', type=int, nargs='+', default=[0], metavar='PRIO',
                    help='SCHED_FIFO priorities to measure the path at, in turn (0: the default '
                         'scheduler; 50: what ros2_control asks for its control loop; needs the '
                         'right to, e.g. root or an rtprio limit)')
    args = ap.parse_args(argv)
    print(f'load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores', flush=True)
    lat, lost, n = baseline(min(args.seconds, 10.0))
    base = report('baseline', lat, lost, n)
    for rt in args.rt:
        for executor in args.bridge_executor:
            lat, lost, n = through_the_bridge(args.seconds, executor, rt)
            report(f'bridge/{executor}' + (f'/fifo{rt}' if rt else ''), lat, lost, n, base)
    return 0


if __name__ == '__main__':
    sys.exit(main())
