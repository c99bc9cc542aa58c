"""The graph across hosts: plant_sim and a controller in two network namespaces joined by a veth pair.

The test creates the namespaces (``ip netns``), a veth pair between them with one address each, and
starts ``plant_sim`` in the first and ``lqr`` in the second. DDS runs over UDP only (Fast DDS'
shared-memory transport would bypass the network between processes of one machine), discovery
through the other side's address (``ROS_STATIC_PEERS``). A probe in the controller's namespace
enables the controller with the pole resting upright, tilts it (plant_sim's ``initial_state``) and
watches the pole: it stays up, and the veth's packet counters show the traffic crossed the
interface. (Started tilted, the pole fell under the disabled controller's zero commands whenever
discovery across the namespaces took longer than the fall, and enable was then refused: a race,
not a result.) Where namespaces are refused (no ``ip``, no CAP_NET_ADMIN) the test
is skipped with the reason.
"""
import json
import os
import subprocess
import sys
import textwrap

import pytest
from ament_index_python.packages import get_package_prefix

pytestmark = pytest.mark.ros

PROBE = textwrap.dedent('''
    import json, math, sys, time
    import rclpy
    from sensor_msgs.msg import JointState
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from std_srvs.srv import SetBool
    TILTED = [0.433, 0.0, 0.02, 0.0]
    rclpy.init()
    node = rclpy.create_node('netns_probe')
    states = []
    node.create_subscription(JointState, 'joint_states', states.append, 1000)
    def spin_until(cond, timeout):
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        return cond()
    ok = spin_until(lambda: len(states) > 5, 120)
    def call(srv_type, name, request):
        client = node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=120):
            return None
        future = client.call_async(request)
        spin_until(future.done, 60)
        return future.result() if future.done() else None
    # Enabled with the pole resting exactly upright (it stays there under the zero commands the
    # disabled controller answers with, however long discovery across the namespaces takes), then
    # tilted: changing plant_sim's initial_state resets the plant there.
    answer = call(SetBool, '/lqr/enable', SetBool.Request(data=True)) if ok else None
    enabled = bool(answer and answer.success)
    tilt = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=TILTED)
    result = call(SetParameters, '/plant_sim/set_parameters',
                  SetParameters.Request(parameters=[Parameter(name='initial_state', value=tilt)])) if enabled else None
    tilted = bool(result and result.results[0].successful)
    n = len(states)
    spin_until(lambda: len(states) > n + 300, 180)        # 3 s of simulated time, controlled
    print(json.dumps({'heard': ok, 'enabled': enabled, 'tilted': tilted, 'states': len(states) - n,
                      'theta': [s.position[1] for s in states[n:]]}))
''')


def executable(package, name):
    return os.path.join(get_package_prefix(package), 'lib', package, name)


def sh(*cmd, check=True):
    return subprocess.run(cmd, capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts():
    """Two network namespaces joined by a veth pair: yields [(namespace, address, veth)] x 2."""
    tag = f'{os.getpid() % 100000}'
    a, b = f'pend_a{tag}', f'pend_b{tag}'
    net = f'10.213.{os.getpid() % 250}'
    made = []
    try:
        for ns in (a, b):
            out = sh('ip', 'netns', 'add', ns, check=False)
            if out.returncode:
                pytest.skip(f'network namespaces refused here: ip netns add: {out.stderr.strip()}')
            made.append(ns)
        sh('ip', 'link', 'add', f'va{tag}', 'netns', a, 'type', 'veth', 'peer', 'name', f'vb{tag}', 'netns', b)
        for ns, dev, addr in ((a, f'va{tag}', f'{net}.1'), (b, f'vb{tag}', f'{net}.2')):
            sh('ip', '-n', ns, 'addr', 'add', f'{addr}/24', 'dev', dev)
            sh('ip', '-n', ns, 'link', 'set', dev, 'up')
            sh('ip', '-n', ns, 'link', 'set', 'lo', 'up')
            sh('ip', '-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
        yield [(a, f'{net}.1', f'va{tag}'), (b, f'{net}.2', f'vb{tag}')]
    except (FileNotFoundError, subprocess.CalledProcessError) as err:
        pytest.skip(f'network namespaces refused here: {getattr(err, "stderr", "") or err}')
    finally:
        for ns in made:
            sh('ip', 'netns', 'del', ns, check=False)


def rx_packets(ns, dev):
    return int(sh('ip', 'netns', 'exec', ns, 'cat', f'/sys/class/net/{dev}/statistics/rx_packets').stdout)


@pytest.mark.timeout(900)
def test_plant_and_controller_in_two_network_namespaces_keep_the_pole_up(two_hosts, ros_domain, tmp_path):
    (ns_a, ip_a, dev_a), (ns_b, ip_b, _) = two_hosts
    base = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
                PYTHONUNBUFFERED='1')
    env_a, env_b = dict(base, ROS_STATIC_PEERS=ip_b), dict(base, ROS_STATIC_PEERS=ip_a)
    rx0 = rx_packets(ns_a, dev_a)
    logs, procs = [], []

    def start(ns, env, argv, name):
        log = open(tmp_path / f'{name}.log', 'w')
        logs.append(log)
        procs.append(subprocess.Popen(['ip', 'netns', 'exec', ns, *argv], env=env, stdout=log,
                                      stderr=subprocess.STDOUT))
    try:
        start(ns_a, env_a, [executable('pend_plant', 'plant_sim'), '--ros-args', '-p',
                            'initial_state:=[0.433,0.0,0.0,0.0]', '-p', 'lockstep:=true',
                            '-p', 'watchdog_timeout:=2.0'], 'plant_sim')
        start(ns_b, env_b, [executable('pend_control', 'lqr'), '--ros-args', '-p', 'q_x:=10.0',
                            '-p', 'q_theta:=100.0', '-p', 'u_max:=70.0', '-p', 'state_timeout:=5.0'], 'lqr')
        out = subprocess.run(['ip', 'netns', 'exec', ns_b, sys.executable, '-c', PROBE], env=env_b,
                             capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-3000:]
        res = json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        for p in reversed(procs):
            p.send_signal(subprocess.signal.SIGINT)
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
        for log in logs:
            log.close()
    assert res['heard'] and res['enabled'] and res['tilted'], (res, (tmp_path / 'plant_sim.log').read_text())
    assert res['states'] >= 300
    assert max(abs(t) for t in res['theta']) < 0.2, 'the pole fell'
    assert rx_packets(ns_a, dev_a) - rx0 > 300          # the commands came over the veth
