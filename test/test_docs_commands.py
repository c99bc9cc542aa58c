"""Every command line of the README and docs/*.md runs here, so the docs cannot drift from the code.

The commands are the lines of the fenced ```sh blocks (a trailing ``\\`` joins lines; ``#`` starts a
comment; a line that is only a comment is skipped). Each block runs in a fresh folder (the
repository's ``data`` linked into it) on the test's own DDS domain, its lines checked as follows:

* ``pend-*`` command lines run as written and must exit 0 — except the long ones (:data:`LONG`: the
  diagnosis on the 28 real runs takes minutes), which run with ``--help`` instead, and every
  ``--option`` of the line must be one their help lists; a ``--out FILE`` of a long line is stood in
  by the nominal model (``utfpr2022`` saved there), for the lines after it that use the file;
* ``ros2 run PKG EXE ARGS``: the executable is found the way ``ros2 run`` finds it and started with
  the line's arguments (all nodes of a block together); each must come up (its first log line)
  and still run when the block's other lines have been checked, then stop cleanly on Ctrl-C;
* ``ros2 service call NAME TYPE`` / ``ros2 topic echo NAME``: the ``ros2`` command line tool is not
  installed here, so the line is checked against the running nodes of its block: NAME must be
  offered by them, with that TYPE;
* ``ros2 launch PKG FILE``: the launch file is installed in ``share/PKG/launch``;
* ``make TARGET``: the target is in the Makefile (running ``make test`` from a test would recurse);
  ``source FILE``: the file exists in the repository.

Any other command fails the test: a new kind of line needs a rule here.
"""
import glob
import os
import re
import shlex
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / 'README.md'] + sorted(Path(p) for p in glob.glob(str(REPO / 'docs' / '*.md')))
LONG = {('pend-id', 'compare'), ('pend-id', 'diagnose'), ('pend-id', 'fit'), ('pend-id', 'ladder'),
        ('pend-demo', None)}
"""Commands run with --help (minutes of work on the real runs); their options are checked."""


def blocks():
    """[(id, [command line])] of every ```sh block of the docs."""
    out = []
    for doc in DOCS:
        text = doc.read_text()
        for m in re.finditer(r'^```sh\n(.*?)^```', text, re.S | re.M):
            lines = []
            for raw in m.group(1).replace('\\\n', ' ').splitlines():
                line = raw.split(' #')[0].strip() if not raw.lstrip().startswith('#') else ''
                if line:
                    lines.append(line)
            if lines:
                out.append((f'{doc.name}:{text[:m.start()].count(chr(10)) + 1}', lines))
    return out


BLOCKS = blocks()


def test_the_docs_have_command_blocks():
    assert len(BLOCKS) >= 6 and sum(len(lines) for _, lines in BLOCKS) >= 20


def _long(argv):
    for prog, sub in LONG:
        if argv[0] == prog and (sub is None or (len(argv) > 1 and argv[1] == sub)):
            return True
    return False


def _run_tool(argv, cwd, env):
    if _long(argv):
        n = 1 if argv[0] == 'pend-demo' else 2
        out = subprocess.run(argv[:n] + ['--help'], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        for opt in [a.split('=')[0] for a in argv if a.startswith('--')]:
            assert opt in out.stdout, f'{shlex.join(argv)}: {opt} is not an option of {shlex.join(argv[:n])}'
        if '--out' in argv and argv[argv.index('--out') + 1].endswith('.yaml'):
            from pend_plant.model import load_model
            load_model('utfpr2022').save(os.path.join(cwd, argv[argv.index('--out') + 1]))
        return
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f'{shlex.join(argv)} exited {out.returncode}: {out.stderr[-2000:]}'


def _msg_type(name):
    import importlib
    pkg, kind, cls = name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), cls)


@pytest.mark.timeout(900)
@pytest.mark.parametrize('where, lines', BLOCKS, ids=[b[0] for b in BLOCKS])
def test_command_lines_run(where, lines, launch, tmp_path, probe):
    cwd = tmp_path / 'cwd'
    cwd.mkdir()
    (cwd / 'data').symlink_to(REPO / 'data')
    env = dict(os.environ, PWD=str(cwd), PYTHONUNBUFFERED='1')
    nodes, graph_checks = [], []
    for line in lines:
        argv = shlex.split(os.path.expandvars(line.replace('$PWD', str(cwd))))
        if argv[-1] == '&':           # a node put in the background: every `ros2 run` keeps running here
            argv = argv[:-1]
        if argv[0] == 'make':
            targets = re.findall(r'^([a-z][\w-]*):', (REPO / 'Makefile').read_text(), re.M)
            assert all(t in targets for t in argv[1:]), f'{line}: no such make target'
        elif argv[0] == 'source':
            assert (REPO / argv[1]).exists() or argv[1].startswith('install/'), line
        elif argv[0].startswith('pend-'):
            _run_tool(argv, cwd, env)
        elif argv[:2] == ['ros2', 'run']:
            nodes.append((line, launch(argv[2], argv[3], args=argv[4:])))
        elif argv[:2] == ['ros2', 'launch']:
            from ament_index_python.packages import get_package_share_directory
            assert os.path.isfile(os.path.join(get_package_share_directory(argv[2]), 'launch', argv[3])), line
        elif argv[:3] in (['ros2', 'service', 'call'], ['ros2', 'topic', 'echo']):
            graph_checks.append((line, argv))
        else:
            pytest.fail(f'{where}: no rule to check {line!r} (see this test\'s docstring)')
    try:
        for line, proc in nodes:
            assert proc.wait_for_output('[', timeout=120), f'{line} did not start: {proc.output()}'
        for line, argv in graph_checks:
            name = argv[3]
            if argv[1] == 'service':
                _msg_type(argv[4])
                found = lambda: dict(probe.node.get_service_names_and_types()).get(name)  # noqa: E731
            else:
                found = lambda: dict(probe.node.get_topic_names_and_types()).get(name)  # noqa: E731
            assert probe.spin_until(lambda: found(), 60), f'{line}: {name} is not offered by the block\'s nodes'
            if argv[1] == 'service':
                assert argv[4] in found(), f'{line}: {name} has type {found()}'
        time.sleep(0.5)
        for line, proc in nodes:
            assert proc.proc.poll() is None, f'{line} exited: {proc.output()}'
    finally:
        codes = [(line, proc.stop(signal.SIGINT, timeout=30), proc) for line, proc in nodes]
    for line, code, proc in codes:
        assert code == 0, f'{line} exited {code} on Ctrl-C: {proc.output()[-2000:]}'
