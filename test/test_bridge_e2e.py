"""End to end through the real-plant path (issue 9, section 4), on a loaded machine:

emulator on a pty (send jitter, dropped frames) -> serial_bridge -> cascade_pidf balancing ->
recorder -> pend-id compare / diagnose on that bag; then the same bag through replay drives nothing.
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

from pend_id.bagfile import bag_info
from pend_id.data import load_runs

pytestmark = pytest.mark.ros

def pend_id_cli():
    from ament_index_python.packages import get_package_prefix
    return os.path.join(get_package_prefix('pend_id'), 'lib', 'pend_id', 'pend-id')


BURN = 'import time\nend = time.time() + 60\nwhile time.time() < end: pass\n'


@pytest.mark.xfail(strict=False, reason=(
    'real time across four processes: on the shared 2-core machine at load averages of 12-20 '
    'a host process stalls for tenths of a second, the pole is lost or the firmware heartbeat '
    '(0.5 s) stops the motor, as designed. Not yet seen passing here. See docs/bridge.md, Tests.'))
def test_real_plant_path_records_bags_the_tools_accept(launch, probe, tmp_path):
    # the firmware in its own process, as the real board is: upright at rest (an equilibrium until
    # the controller runs; the set-point steps excite it), sensor noise, late and lost INFO frames.
    # (A damped pivot to slow the fall is no way out: the thesis cascade is unstable on it.)
    link = str(tmp_path / 'due')
    emu = launch('pend_bridge', 'firmware_emulator', args=[
        '--link', link, '--effect', 'cart_viscous:b_v=2.0', '--initial-state', '0.433,0,0,0',
        '--noise', '1e-4,1e-3', '--seed', '3', '--jitter', '0.003', '--drop-rate', '0.01'])
    assert emu.wait_for_output('serving on', 30), emu.output()
    # more load on the loaded machine: a busy loop at the lowest priority
    load = subprocess.Popen(['nice', '-n', '19', sys.executable, '-c', BURN])
    try:
        bag = tmp_path / 'real'
        rec = launch('pend_id', 'recorder', {
            'topics': ['joint_states', 'pwm_cmd', 'pwm_applied', 'setpoint'], 'bag': str(bag)})
        # a loaded machine stalls processes for tenths of a second: wider host-side timeouts (the
        # firmware's own watchdogs stay as they are)
        bridge = launch('pend_bridge', 'serial_bridge', {'port': link, 'sensor_timeout': 0.5,
                                                         'reply_timeout': 2.0})
        ctrl = launch('pend_control', 'cascade_pidf', {'preset': 'armax_rootlocus',
                                                       'state_timeout': 0.5})
        states = probe.collect(JointState, 'joint_states')
        pwm = probe.collect(Float64, 'pwm_cmd')
        applied = probe.collect(Float64, 'pwm_applied')
        assert probe.spin_until(lambda: len(pwm) > 20, 30), ctrl.output() + bridge.output()
        assert probe.call(Trigger, '/serial_bridge/reference', Trigger.Request()).success
        reply = probe.call(SetBool, '/serial_bridge/enable', SetBool.Request(data=True))
        assert reply.success, reply.message
        reply = probe.call(SetBool, '/cascade_pidf/enable', SetBool.Request(data=True))
        assert reply.success, reply.message
        sp = probe.node.create_publisher(Float64, 'setpoint', 10)
        t0 = time.monotonic()
        n0 = len(states)
        for target in (0.45, 0.40, 0.47, 0.43):                  # set-point steps, 2 s each
            sp.publish(Float64(data=target))
            probe.spin_for(2.0)
        run = states[n0:]
        assert time.monotonic() - t0 >= 8.0
        assert max(abs(s.position[1]) for s in run) < math.radians(10), bridge.output()
        assert 'motor stopped' not in bridge.output() and 'no INFO' not in bridge.output()
        assert any(abs(m.data) > 0.5 for m in applied[-100:])          # the motor was driven
        assert probe.call(SetBool, '/cascade_pidf/enable', SetBool.Request(data=False)).success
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

    # the same bag through replay, the bridge still armed: it drives nothing
    replay = launch('pend_id', 'replay', {'bag': str(bag), 'rate': 4.0, 'delay': 0.5})
    replayed = probe.collect(JointState, '/replay/joint_states')
    n_applied = len(applied)
    assert probe.spin_until(lambda: replay.proc.poll() is not None, 30), replay.output()
    assert replay.proc.returncode == 0 and len(replayed) > 100, replay.output()
    assert probe.node.count_publishers('/pwm_cmd') == 1                # the controller only
    assert len(applied) > n_applied + 100
    assert all(m.data == 0.0 for m in applied[n_applied:])             # the motor stayed off
    assert 'motor stopped' not in bridge.output()
    # told to drive the live graph, it refuses: the bridge publishes joint_states
    live = launch('pend_id', 'replay', {'bag': str(bag), 'live_control': True})
    assert live.proc.wait(timeout=30) == 2
    assert 'live_control refused' in live.output()
