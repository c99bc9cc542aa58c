"""End to end through the real-plant path (issue 9, section 4), on a loaded machine:

emulator on a pty (send jitter, dropped frames) -> serial_bridge -> lqr balancing ->
recorder -> pend-id compare / diagnose on that bag; then the same bag through replay drives nothing.

The emulator runs in lockstep (``--lockstep``): while the host drives the motor, each firmware cycle
waits for the host's answer to the last INFO, so a host process that the loaded machine stalls
pauses the plant instead of letting the pole fall. Everything else is as on the rig: four processes,
real DDS, the pty, jitter and lost frames, the firmware stamps, the loader. The host-side timeouts
are widened (a stall pauses the INFO stream too), and the bridge stamps on the firmware's clock
(``follow_host_clock`` false: in lockstep the emulated time runs slower than the host's whenever the
host cannot keep up); the firmware's own watchdogs run in its time.

The same scenario in real time (the emulator does not wait: a host stall of tenths of a second
loses the pole or trips the heartbeat, as designed) is a benchmark, not a test:
``python bench/bridge_e2e.py`` runs it several times and prints how often it held.

The balancing controller is an LQR with Q = diag(100, 1, 100, 1), not the thesis cascade: the
cascade's delay margin on this plant is under one sample (one extra period of loop delay loses the
pole), and through a serial bridge an answer sometimes misses the next firmware cycle; with Q = I
the cart drifts to a rail end within 25 s even without delay. ``python bench/delay_margin.py``
measures both.
"""
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from pend_id.data.bagfile import bag_info
from pend_id.data import load_runs

pytestmark = pytest.mark.ros

def pend_id_cli():
    from ament_index_python.packages import get_package_prefix
    return os.path.join(get_package_prefix('pend_id'), 'lib', 'pend_id', 'pend-id')


BURN = 'import time\nend = time.time() + 60\nwhile time.time() < end: pass\n'


REALTIME = os.environ.get('PEND_E2E_REALTIME') == '1'
"""Set by bench/bridge_e2e.py: the emulator in real time and the original host timeouts."""
LOCKSTEP_S = 0.0 if REALTIME else 2.0
HOST_TIMEOUT_S = 0.5 if REALTIME else 3.0


def test_real_plant_path_records_bags_the_tools_accept(launch, probe, tmp_path):
    # the firmware in its own process, as the real board is: upright at rest (an equilibrium until
    # the controller runs; the set-point steps excite it), sensor noise, late and lost INFO frames.
    # (A damped pivot to slow the fall is no way out: the thesis cascade is unstable on it.)
    link = str(tmp_path / 'due')
    emu = launch('pend_bridge', 'firmware_emulator', args=[
        '--link', link, '--effect', 'cart_viscous:b_v=2.0', '--initial-state', '0.433,0,0,0',
        '--noise', '1e-4,1e-3', '--seed', '3', '--jitter', '0.003', '--drop-rate', '0.01',
        '--lockstep', str(LOCKSTEP_S)])
    assert emu.wait_for_output('serving on', 30), emu.output()
    # more load on the loaded machine: a busy loop at the lowest priority
    load = subprocess.Popen(['nice', '-n', '19', sys.executable, '-c', BURN])
    try:
        bag = tmp_path / 'real'
        rec = launch('pend_id', 'recorder', {
            'topics': ['joint_states', 'pwm_cmd', 'pwm_applied', 'setpoint'], 'bag': str(bag)})
        # a loaded machine stalls processes for tenths of a second: wider host-side timeouts (the
        # firmware's own watchdogs stay as they are)
        bridge = launch('pend_bridge', 'serial_bridge', {
            'port': link, 'sensor_timeout': HOST_TIMEOUT_S, 'reply_timeout': 2.0,
            **({} if REALTIME else {'command_timeout': HOST_TIMEOUT_S, 'follow_host_clock': False})})
        ctrl = launch('pend_control', 'lqr', {
            'q_x': 100.0, 'q_theta': 100.0, 'state_timeout': HOST_TIMEOUT_S,
            **({} if REALTIME else {'max_state_age': HOST_TIMEOUT_S})})
        states = probe.collect(JointState, 'joint_states')
        pwm = probe.collect(Float64, 'pwm_cmd')
        applied = probe.collect(Float64, 'pwm_applied')
        assert probe.spin_until(lambda: len(pwm) > 20, 30), ctrl.output() + bridge.output()
        assert probe.call(Trigger, '/serial_bridge/reference', Trigger.Request()).success
        reply = probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=True))
        assert reply.success, reply.message
        reply = probe.call(SetBool, '/lqr/enable', SetBool.Request(data=True))
        assert reply.success, reply.message
        sp = probe.node.create_publisher(Float64, 'setpoint', 10)
        # the controller and the recorder take the set-points: sent before they matched, a step
        # would be lost (discovery takes seconds on this loaded machine)
        assert probe.spin_until(lambda: sp.get_subscription_count() >= 2, 60), sp.get_subscription_count()
        t0 = time.monotonic()
        n0 = len(states)
        for k, target in enumerate((0.45, 0.40, 0.47, 0.43)):    # set-point steps, 2 s each
            sp.publish(Float64(data=target))
            if REALTIME:
                probe.spin_for(2.0)
            else:   # 2 s of the firmware's time (it runs slower than the host's under load)
                assert probe.spin_until(lambda: len(states) >= n0 + 200 * (k + 1), 120), bridge.output()
        run = states[n0:]
        assert time.monotonic() - t0 >= 8.0 if REALTIME else len(run) >= 800
        assert max(abs(s.position[1]) for s in run) < math.radians(10), bridge.output()
        assert 'motor stopped' not in bridge.output() and 'no INFO' not in bridge.output()
        assert any(abs(m.data) > 0.5 for m in applied[-100:])          # the motor was driven
        probe.spin_for(0.3)
        assert rec.stop(signal.SIGINT) == 0
    finally:
        load.kill()
        load.wait()

    # the loader takes the bag as one run on the firmware's grid, despite jitter and drops
    runs = load_runs(bag)
    assert len(runs) <= 2 and max(len(r) for r in runs) > 700
    assert all(r.Ts == pytest.approx(0.01, rel=1e-3) for r in runs)
    received = bag_info(bag)['topics']['/joint_states']['count']
    assert sum(len(r) for r in runs) > received          # frames were lost, and filled
    env = dict(os.environ)
    out = tmp_path / 'compare.json'
    res = subprocess.run([pend_id_cli(), 'compare', str(bag), '--model',
                          'utfpr2022', '--json', str(out)], capture_output=True, text=True,
                         timeout=240, env=env)
    assert res.returncode == 0, res.stderr + res.stdout
    assert json.loads(out.read_text())
    out = tmp_path / 'diagnose.json'
    res = subprocess.run([pend_id_cli(), 'diagnose', str(bag), '--model',
                          'utfpr2022', '--include', 'cart_viscous', 'pole_viscous', '--json',
                          str(out)], capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0, res.stderr + res.stdout
    assert json.loads(out.read_text())

    # the same bag through replay while the controller still balances the armed plant (an upright
    # pole left at 0 % falls: the bridge would trip on the angle, whatever the replay does): the
    # motor follows the live controller's commands only, nothing trips, the pole stays up
    probe.spin_for(1.0)      # take in what queued while compare and diagnose ran (not spun)
    n_applied, n_pwm, n_states = len(applied), len(pwm), len(states)
    # 400 states/s at rate 4: a queue of 50 overflowed while the probe's one thread also took the
    # live topics (61 of 958 arrived once), so the probe keeps all of them; and the replay waits
    # for it (a fixed 0.5 s delay once let only the last 38 through: discovery took 2.3 s)
    replayed = probe.collect(JointState, '/replay/joint_states', qos=2000)
    replay = launch('pend_id', 'replay', {'bag': str(bag), 'rate': 4.0, 'delay': 0.2,
                                          'wait_for_subscribers': ['joint_states']})
    assert probe.spin_until(lambda: replay.proc.poll() is not None, 30), replay.output()
    assert replay.proc.returncode == 0 and len(replayed) > 100, replay.output()
    assert probe.node.count_publishers('/pwm_cmd') == 1                # the controller only
    assert len(applied) > n_applied + 100
    live_cmds = [max(-70.0, min(70.0, m.data)) for m in pwm[max(0, n_pwm - 5):]]
    assert all(min(abs(a.data - c) for c in live_cmds) <= 0.006 for a in applied[n_applied:])
    assert max(abs(s.position[1]) for s in states[n_states:]) < math.radians(10)
    assert 'motor stopped' not in bridge.output()
    # told to drive the live graph, it refuses: the bridge publishes joint_states
    live = launch('pend_id', 'replay', {'bag': str(bag), 'live_control': True})
    assert live.proc.wait(timeout=30) == 2
    assert 'live_control refused' in live.output()
    assert probe.call(SetBool, '/lqr/enable', SetBool.Request(data=False)).success
