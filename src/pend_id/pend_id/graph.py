"""``pend-graph``: start one of the project's ROS graphs as separate processes, without ``ros2 launch``.

The graphs are those of the launch files (``pend_control/launch/balance.launch.py``,
``real.launch.py``, ``pend_id/launch/identification.launch.py``): the same executables, found the way
``ros2 run`` finds them, the same YAML parameter files installed in each package's ``share/<pkg>/config``
(keys ``/**:``), the same remappings. ``--params-file`` adds a YAML file applied after the defaults to
every node, as the launch files' ``params_file`` argument does. (A test reads the launch files'
source and checks that they and :data:`GRAPHS` name the same executables and files.)

Usage::

    pend-graph balance --controller lqr --params-file my.yaml
    pend-graph identification --controller lqr --lockstep
    pend-graph real --port /dev/ttyACM0 --controller cascade_pidf
    pend-graph balance --dry-run            # print the command lines only

Ctrl-C (or SIGTERM) stops every node with SIGINT, in reverse order; the runner also stops when any
node exits, with that node's exit code.
"""
from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field

CONTROLLER_FILES = {'lqr': 'lqr.yaml', 'smc': 'smc.yaml', 'cascade_pidf': 'cascade_armax.yaml'}
"""The parameter file of each controller executable (in ``share/pend_control/config``)."""


@dataclass
class NodeSpec:
    """One process of a graph; strings may hold ``{controller}``, ``{controller_file}``, ``{port}``,
    ``{lockstep}``, filled in by :func:`resolve`."""

    package: str
    executable: str
    files: list = field(default_factory=list)          # [(package, file in share/<package>/config)]
    params: dict = field(default_factory=dict)         # set after the files (-p)
    remap: list = field(default_factory=list)          # [(from, to)]


GRAPHS = {
    'balance': (('pend_control', 'balance.launch.py'), [
        NodeSpec('pend_plant', 'plant_sim', [('pend_plant', 'plant_sim.yaml')], {'lockstep': '{lockstep}'}),
        NodeSpec('pend_control', '{controller}', [('pend_control', '{controller_file}')]),
    ]),
    'identification': (('pend_id', 'identification.launch.py'), [
        NodeSpec('pend_plant', 'plant_sim', [('pend_plant', 'plant_sim.yaml')], {'lockstep': '{lockstep}'}),
        NodeSpec('pend_control', '{controller}', [('pend_control', '{controller_file}')],
                 remap=[('pwm_cmd', 'pwm_ctrl'), ('pwm_cmd_stamped', 'pwm_ctrl_stamped')]),
        NodeSpec('pend_id', 'identifier', [('pend_id', 'identifier.yaml')], {'mode': 'on_controller'}),
    ]),
    'real': (('pend_control', 'real.launch.py'), [
        NodeSpec('pend_bridge', 'serial_bridge', [('pend_control', 'serial_bridge.yaml')], {'port': '{port}'}),
        NodeSpec('pend_control', '{controller}', [('pend_control', '{controller_file}')]),
    ]),
}
"""Graph name -> ((package, launch file), nodes)."""

DEFAULT_CONTROLLER = {'balance': 'lqr', 'identification': 'lqr', 'real': 'cascade_pidf'}


def config_file(package, name):
    """``share/<package>/config/<name>`` of the install."""
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory(package), 'config', name)


def executable(package, name):
    """Path of ``ros2 run <package> <name>``."""
    from ament_index_python.packages import get_package_prefix
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{package}/{name}: no executable at {path}')
    return path


def _value(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (list, tuple)):
        return '[' + ','.join(repr(x) if isinstance(x, str) else str(x) for x in v) + ']'
    return str(v)


def resolve(graph, controller=None, port='', lockstep=False, params_files=(), overrides=None):
    """The command lines (argv lists) of ``graph``; ``overrides``: {executable: {param: value}}."""
    if graph not in GRAPHS:
        raise ValueError(f'unknown graph {graph!r}: one of {", ".join(GRAPHS)}')
    controller = controller or DEFAULT_CONTROLLER[graph]
    if controller not in CONTROLLER_FILES:
        raise ValueError(f'unknown controller {controller!r}: one of {", ".join(CONTROLLER_FILES)}')
    fill = {'controller': controller, 'controller_file': CONTROLLER_FILES[controller], 'port': port,
            'lockstep': 'true' if lockstep else 'false'}
    out = []
    for spec in GRAPHS[graph][1]:
        exe = spec.executable.format(**fill)
        argv = [executable(spec.package, exe), '--ros-args']
        for pkg, name in spec.files:
            argv += ['--params-file', config_file(pkg, name.format(**fill))]
        for f in params_files:
            argv += ['--params-file', os.path.abspath(f)]
        params = {k: v.format(**fill) if isinstance(v, str) else v for k, v in spec.params.items()}
        params.update((overrides or {}).get(exe, {}))
        for k, v in params.items():
            argv += ['-p', f'{k}:={_value(v)}']
        for a, b in spec.remap:
            argv += ['-r', f'{a}:={b}']
        out.append(argv)
    return out


class Running:
    """The processes of a started graph, each with its log file (or the terminal)."""

    def __init__(self, argvs, log_dir=None):
        self.procs = []
        for argv in argvs:
            log = open(os.path.join(log_dir, os.path.basename(argv[0]) + '.log'), 'w') if log_dir else None
            self.procs.append((subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT if log else None), log))

    def poll(self):
        """The exit code of the first node that ended, or None while all run."""
        for proc, _ in self.procs:
            if proc.poll() is not None:
                return proc.returncode
        return None

    def stop(self, timeout=15.0, only=None):
        """SIGINT to every node (``only``: those of these executable names), in reverse order."""
        for proc, log in reversed(self.procs):
            if only is not None and os.path.basename(proc.args[0]) not in only:
                continue
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if log:
                log.close()


def main(argv=None):
    ap = argparse.ArgumentParser(prog='pend-graph', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('graph', choices=list(GRAPHS))
    ap.add_argument('--controller', choices=list(CONTROLLER_FILES), help='default: lqr (real: cascade_pidf)')
    ap.add_argument('--params-file', action='append', default=[], help='extra YAML for every node (repeatable)')
    ap.add_argument('--lockstep', action='store_true', help='plant_sim waits for each command (deterministic)')
    ap.add_argument('--port', default='', help='real: serial device of the Arduino Due')
    ap.add_argument('--log-dir', help='write each node\'s output to <log-dir>/<executable>.log')
    ap.add_argument('--dry-run', action='store_true', help='print the command lines and exit')
    args = ap.parse_args(argv)
    if args.graph == 'real' and not args.port and not args.dry_run:
        ap.error('graph real needs --port')
    for f in args.params_file:
        if not os.path.isfile(f):
            ap.error(f'--params-file {f}: no such file')
    argvs = resolve(args.graph, args.controller, args.port, args.lockstep, args.params_file)
    for a in argvs:
        print(shlex.join(a), flush=True)
    if args.dry_run:
        return 0
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if args.log_dir:
        os.makedirs(args.log_dir, exist_ok=True)
    graph = Running(argvs, args.log_dir)
    code = None
    while not stop.wait(0.2):
        code = graph.poll()
        if code is not None:
            print(f'pend-graph: a node exited with code {code}: stopping the graph', file=sys.stderr)
            break
    graph.stop()
    return 0 if code is None else code


if __name__ == '__main__':
    sys.exit(main())
