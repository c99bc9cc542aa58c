"""The launch files and ``pend-graph`` start the same graphs: same executables, YAML files, remappings.

The launch files are read as source (``ast``): ``launch`` is not installable here, so they are
imported only where it exists. Every node has a YAML parameter file installed in its package's
``share/<pkg>/config`` (:data:`NODE_FILES`), keyed ``/**:`` (renamed nodes still match), holding only
parameters the node declares (a controller is started with the file, in this process, and asked). ``pend-graph balance`` really starts the
graph from those files and the pole stays up.
"""
import ast
import importlib.util
import math
import os

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool

from pend_id import graph as runner

PACKAGES = ['pend_plant', 'pend_control', 'pend_bridge', 'pend_id', 'pend_console']
NODE_FILES = {
    ('pend_plant', 'plant_sim'): [('pend_plant', 'plant_sim.yaml')],
    ('pend_bridge', 'serial_bridge'): [('pend_control', 'serial_bridge.yaml')],
    ('pend_control', 'cascade_pidf'): [('pend_control', 'cascade_armax.yaml'), ('pend_control', 'cascade_whitebox.yaml')],
    ('pend_control', 'lqr'): [('pend_control', 'lqr.yaml')],
    ('pend_control', 'smc'): [('pend_control', 'smc.yaml')],
    ('pend_control', 'arm_pid'): [('pend_control', 'arm_pid.yaml')],
    ('pend_control', 'arm_state_feedback'): [('pend_control', 'arm_state_feedback.yaml')],
    ('pend_id', 'identifier'): [('pend_id', 'identifier.yaml')],
    ('pend_id', 'recorder'): [('pend_id', 'recorder.yaml')],
    ('pend_id', 'replay'): [('pend_id', 'replay.yaml')],
    ('pend_console', 'console'): [('pend_console', 'console.yaml')],
}
"""The parameter files of every node (the firmware emulator is no node), as installed."""
IN_PROCESS = {'cascade_pidf': ('pend_control.cascade_node', 'CascadeNode', None),
              'lqr': ('pend_control.lqr_node', 'LQRNode', None), 'smc': ('pend_control.smc_node', 'SMCNode', None),
              'arm_pid': ('pend_control.arm_nodes', 'ArmPIDNode', None),
              'arm_state_feedback': ('pend_control.arm_nodes', 'ArmStateFeedbackNode', None),
              'recorder': ('pend_id.nodes.recorder_node', 'Recorder', 'close'),
              'replay': ('pend_id.nodes.replay_node', 'Replay', 'stop')}
"""Nodes without a table of their parameters: (module, class, method that stops it) to make one here."""


def _text(node):
    """A string-valued launch expression as the runner writes it: names become ``{name}``."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        return '{%s}' % node.id
    if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id == 'CONTROLLER_FILES':
        return '{controller_file}'
    raise AssertionError(f'unexpected expression in a launch file: {ast.dump(node)}')


def launch_nodes(path):
    """[(package, executable, [(pkg, yaml)], [(from, to)])] and CONTROLLER_FILES of a launch file."""
    tree = ast.parse(open(path).read())
    nodes, files = [], None
    for n in ast.walk(tree):
        if isinstance(n, ast.Assign) and any(getattr(t, 'id', '') == 'CONTROLLER_FILES' for t in n.targets):
            files = ast.literal_eval(n.value)
        if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Node':
            kw = {k.arg: k.value for k in n.keywords}
            yamls = [(_text(p.args[0]), _text(p.args[1])) for p in kw['parameters'].elts
                     if isinstance(p, ast.Call) and getattr(p.func, 'id', '') == 'share']
            remap = [tuple(_text(x) for x in t.elts) for t in kw['remappings'].elts] if 'remappings' in kw else []
            nodes.append((_text(kw['package']), _text(kw['executable']), yamls, remap))
    return nodes, files


@pytest.mark.parametrize('name', list(runner.GRAPHS))
def test_launch_file_and_runner_name_the_same_graph(name):
    (package, launch_file), specs = runner.GRAPHS[name]
    path = os.path.join(get_package_share_directory(package), 'launch', launch_file)
    assert os.path.isfile(path), f'{launch_file} is not installed in share/{package}/launch'
    nodes, files = launch_nodes(path)
    assert files == runner.CONTROLLER_FILES
    assert nodes == [(s.package, s.executable, s.files, [tuple(r) for r in s.remap]) for s in specs]
    if importlib.util.find_spec('launch') and importlib.util.find_spec('launch_ros'):
        spec = importlib.util.spec_from_file_location('graph_launch', path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        assert module.generate_launch_description().entities


def _node_parameters(executable, params_file):
    """The parameters a node declares when started with ``params_file`` (a cascade's ``preset``
    decides which gains it has): the node is made in this process and asked."""
    import importlib
    import rclpy
    module, cls, stop = IN_PROCESS[executable]
    node_class = getattr(importlib.import_module(module), cls)
    rclpy.init(args=['--ros-args'] + (['--params-file', params_file] if params_file else []))
    try:
        node = node_class()
        try:
            return set(node.list_parameters([], 0).names)
        finally:
            if stop:
                getattr(node, stop)()
            node.destroy_node()
    finally:
        rclpy.shutdown()


def declared(package, executable, params_file=None):
    """Parameter names a node declares: its table, or for a controller, the node started with
    ``params_file`` (its parameters depend on it)."""
    if executable == 'plant_sim':
        from pend_plant.sim_loop import PARAMS
        return set(PARAMS)
    if executable == 'serial_bridge':
        from pend_bridge.bridge import PARAMS
        return set(PARAMS)
    if executable == 'identifier':
        from pend_id.identifier.core import PARAMS
        return set(PARAMS)
    if executable == 'console':
        from pend_console.console_node import PARAMS
        return {name for name, _, _ in PARAMS}
    if executable in IN_PROCESS:
        return _node_parameters(executable, params_file)
    return None


def test_every_yaml_file_is_installed_keyed_for_any_node_name_and_known(ros_domain):
    seen = 0
    for pkg in PACKAGES:
        folder = os.path.join(get_package_share_directory(pkg), 'config')
        for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
            if not name.endswith('.yaml'):
                continue
            data = yaml.safe_load(open(os.path.join(folder, name)))
            assert list(data) == ['/**'] and list(data['/**']) == ['ros__parameters'], (pkg, name)
            seen += 1
    assert seen >= 9
    for _, specs in runner.GRAPHS.values():
        for s in specs:
            for pkg, f in s.files:
                for ctrl, cf in runner.CONTROLLER_FILES.items():
                    path = runner.config_file(pkg, f.format(controller_file=cf))
                    params = yaml.safe_load(open(path))['/**']['ros__parameters']
                    known = declared(s.package, s.executable, path)
                    if known is not None:
                        assert set(params) <= known, (path, set(params) - known)


def test_every_node_has_a_yaml_file_of_parameters_it_declares(ros_domain):
    from test_executables import executables
    nodes = {(pkg, name) for pkg, name in executables()
             if not name.startswith('pend-') and name != 'firmware_emulator'}
    assert nodes == set(NODE_FILES), f'nodes without a parameter file here: {nodes - set(NODE_FILES)}'
    installed = {(pkg, name) for pkg in PACKAGES
                 for name in (os.listdir(os.path.join(get_package_share_directory(pkg), 'config'))
                              if os.path.isdir(os.path.join(get_package_share_directory(pkg), 'config')) else [])
                 if name.endswith('.yaml')}
    assert installed == {f for files in NODE_FILES.values() for f in files}, 'a YAML file of no node'
    for (package, executable), files in NODE_FILES.items():
        for pkg, name in files:
            path = os.path.join(get_package_share_directory(pkg), 'config', name)
            data = yaml.safe_load(open(path))
            assert list(data) == ['/**'] and list(data['/**']) == ['ros__parameters'], path
            params = set(data['/**']['ros__parameters'])
            known = declared(package, executable, path)
            assert known is not None, f'{executable}: no source of its declared parameters'
            assert params and params <= known, (path, params - known)


@pytest.mark.ros
@pytest.mark.timeout(900)
def test_pend_graph_balance_starts_the_graph_and_the_lqr_moves_the_cart_upright(probe, tmp_path):
    # exactly upright at rest (it stays so while the controller, disabled, answers 0 %); then a
    # set-point step the LQR follows with the pole kept up
    extra = tmp_path / 'extra.yaml'
    extra.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'initial_state': [0.433, 0.0, 0.0, 0.0], 'q_x': 10.0, 'q_theta': 100.0, 'u_max': 70.0,
        'watchdog_timeout': 2.0, 'state_timeout': 5.0}}}))
    argvs = runner.resolve('balance', 'lqr', lockstep=True, params_files=[str(extra)])
    assert [os.path.basename(a[0]) for a in argvs] == ['plant_sim', 'lqr']
    graph = runner.Running(argvs, str(tmp_path))
    try:
        states = probe.collect(JointState, 'joint_states', 1000)
        cmds = probe.collect(Float64, 'pwm_cmd', 1000)
        setpoint = probe.node.create_publisher(Float64, 'setpoint', 10)
        # enable once the controller answers states (its 0 % while disabled), not when the probe
        # sees the first one: under load the controller's subscription matched later than the
        # probe's, and enable was refused for want of a state (CI, once in four runs)
        assert probe.spin_until(lambda: states and cmds, 120), open(tmp_path / 'plant_sim.log').read()
        # the set-point is sent, and taken, before enable: published after it, it raced the
        # publisher's discovery, and in lock-step the 500 states could all pass before the LQR
        # had it (the cart stayed at exactly 0.433 m: CI, once). The controller's own diagnostics
        # say when it has it.
        diags = probe.collect(DiagnosticArray, '/diagnostics', 100)

        def taken():
            return any(kv.key == 'setpoint_m' and kv.value == '0.55'
                       for d in diags for s in d.status if s.name.startswith('lqr') for kv in s.values)
        while not taken():
            setpoint.publish(Float64(data=0.55))
            assert probe.spin_until(taken, 0.6) or graph.poll() is None, 'the LQR never took the set-point'
        reply = probe.call(SetBool, '/lqr/enable', SetBool.Request(data=True), timeout=120)
        assert reply.success, reply.message
        n = len(states)
        while len(states) < n + 500:                                   # 5 s of simulated time
            assert probe.spin_until(lambda: len(states) > n + 500, 0.2) or graph.poll() is None
        assert graph.poll() is None
        assert max(abs(s.position[1]) for s in states[n:]) < math.radians(15)
        assert states[-1].position[0] > 0.433 + 0.05                    # on its way to 0.55 m
    finally:
        graph.stop()


def test_pend_graph_dry_run_prints_the_command_lines(capsys):
    assert runner.main(['identification', '--controller', 'smc', '--dry-run']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3 and 'smc.yaml' in lines[1] and 'pwm_cmd:=pwm_ctrl' in lines[1]
    assert 'identifier.yaml' in lines[2] and 'mode:=on_controller' in lines[2]
    with pytest.raises(SystemExit):
        runner.main(['real'])                    # needs --port
