"""Every command line of the README and docs/*.md runs here, so the docs cannot drift from the code.

The commands are found in three places, and every one is checked:

* the lines of the fenced ```sh and ```bash blocks (a trailing ``\\`` joins lines; ``#`` starts a
  comment; a line that is only a comment is skipped);
* in a plain fenced block (no language: a command shown with its output), every line that starts
  with ``$ `` (the rest of the block is output). A plain block may not show a command line without
  the ``$ `` (:func:`test_plain_blocks_mark_their_commands`), so none escapes the check; nor may an
  indented code block show a command (it has no language: write it as a ```sh block);
* the inline code spans of the text that are command lines (:data:`INLINE`: ``ros2 run|launch|
  service|topic ...`` with its arguments, ``pend-TOOL SUB ...``, ``python ...``, ``make TARGET``,
  ``source FILE``); those of one section (heading to heading) are one block, as the steps of a
  section are run together. A span that is a synopsis of alternatives (``a | b``) or has ``<name>``
  placeholders is no command line; write it out.

In all of them ``[--option ...]`` marks an optional part: the line runs with it. A word of
alternatives ``a|b|c`` (no spaces) runs once for each. Each block runs in a fresh folder (the
repository's ``data`` linked into it) on the test's own DDS domain, its lines checked as follows:

* ``pend-*`` command lines run as written and must exit 0 — except the long ones (:data:`LONG`: the
  diagnosis on the 28 real runs takes minutes), which run with ``--help`` instead, and every
  ``--option`` of the line must be one their help lists; a ``--out FILE`` of a long line is stood in
  by the nominal model (``utfpr2022`` saved there), for the lines after it that use the file;
* ``ros2 run PKG EXE ARGS``: the executable is found the way ``ros2 run`` finds it and started with
  the line's arguments (all nodes of a block together); each must come up (its first log line)
  and still run when the block's other lines have been checked, then stop cleanly on Ctrl-C;
* ``ros2 service call NAME TYPE`` / ``ros2 topic echo NAME`` / ``ros2 topic pub NAME TYPE DATA``:
  the ``ros2`` command line tool is not installed here, so the line is checked against the running
  nodes of its block: NAME must be offered by them (a topic published or subscribed), with that
  TYPE; DATA's fields must be the message's; ``ros2 action send_goal NAME TYPE GOAL`` likewise:
  the action offered with that TYPE, GOAL's fields the goal's;
* ``ros2 launch PKG FILE``: the launch file is installed in ``share/PKG/launch``;
* ``make TARGET [VAR=value]``: the target is in the Makefile, and the variable set there (running
  ``make test`` from a test would recurse);
  ``source FILE``: the file exists in the repository;
* ``python bench/NAME.py ...``: a benchmark (minutes; they are not run by tests): the script exists
  and, when the line has options, they are ones its ``--help`` lists;
* ``python -m pytest ARGS``: a test run (it would recurse): every path of ARGS exists and a ``-m``
  marker is declared in pytest.ini; ``python -m MODULE ARGS`` and ``python -c CODE`` run as written,
  as from the repository's root (its ``labsim`` importable);
* ``bags/NAME`` (an argument naming a bag an experiment wrote, which a fresh folder does not have)
  is stood in by a bag of the first run of ``data/tcc_identification`` written there, for the
  lines that read it.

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


COMMAND = re.compile(r'(pend-[a-z]+|ros2|python3?|make|source)(\s|$)')
"""The first word of a command line (of a plain block without ``$ ``, or of an inline span)."""
INLINE = {'pend-': 2, 'ros2': 4, 'python': 2, 'make': 2, 'source': 2}
"""Fewest words an inline span starting with this needs to be a command line (`pend-id` alone, or
``ros2 bag play``, names a tool; ``ros2 run PKG EXE``, ``pend-tune ranges``, ``make demo`` run)."""
BAG = re.compile(r'bags/id_\d{8}_\d{6}')


def _clean(body):
    """The command lines of a block's text: ``\\`` joins lines, ``#`` comments dropped."""
    lines = []
    for raw in body.replace('\\\n', ' ').splitlines():
        line = raw.split(' #')[0].strip() if not raw.lstrip().startswith('#') else ''
        if line:
            lines.append(line)
    return lines


def _line_no(text, pos):
    return text[:pos].count(chr(10)) + 1


def _fences(text):
    return list(re.finditer(r'^```(\w*)\n(.*?)^```', text, re.S | re.M))


def inline_command(span):
    """The command line an inline code span is, or None (a name, a synopsis, not a command)."""
    s = ' '.join(span.split())
    m = COMMAND.match(s)
    if not m or ' | ' in s or re.search(r'<[\w ./-]+>', s):
        return None
    try:
        words = shlex.split(s)
    except ValueError:
        return None
    need = INLINE['pend-' if m.group(1).startswith('pend-') else m.group(1).rstrip('3')]
    return s if len(words) >= need else None


def blocks():
    """[(id, [command line])] of every ```sh/```bash block, every plain block's ``$ `` lines and every
    section's inline command lines, of the docs."""
    out = []
    for doc in DOCS:
        text = doc.read_text()
        for m in _fences(text):
            lang, body = m.group(1), m.group(2)
            if lang in ('sh', 'bash'):
                lines = _clean(body)
            elif lang == '':
                lines = _clean('\n'.join(ln[2:] for ln in body.replace('\\\n', ' ').splitlines()
                                         if ln.startswith('$ ')))
            else:
                continue
            if lines:
                out.append((f'{doc.name}:{_line_no(text, m.start())}', lines))
        prose = re.sub(r'^```.*?^```', lambda f: re.sub(r'[^\n]', ' ', f.group(0)), text, flags=re.S | re.M)
        starts = [0] + [h.start() for h in re.finditer(r'^#+ ', prose, re.M)] + [len(prose)]
        for a, b in zip(starts, starts[1:]):
            spans = [(sp.start(), inline_command(sp.group(1)))
                     for sp in re.finditer(r'(?<!`)`([^`]+)`(?!`)', prose[a:b])]
            lines = [c for _, c in spans if c]
            if lines:
                first = next(pos for pos, c in spans if c)
                out.append((f'{doc.name}:{_line_no(text, a + first)}', lines))
    return out


def expand(line):
    """The lines a synopsis line stands for: ``[--opt ...]`` included, one line per alternative of
    each ``a|b`` word."""
    line = re.sub(r'\[(--[^\[\]]*)\]', r'\1', line)
    lines = [line]
    for word in shlex.split(line):
        if '|' in word and ' ' not in word and not word.startswith(('{', '"')):
            lines = [ln.replace(word, alt, 1) for ln in lines for alt in word.split('|')]
    return lines


BLOCKS = blocks()


def test_the_docs_have_command_blocks():
    assert len(BLOCKS) >= 6 and sum(len(lines) for _, lines in BLOCKS) >= 20
    assert [b for b in BLOCKS if b[0] == 'bridge.md:149'], 'the ```bash block is not read'
    assert any('consistency data/tcc_identification' in ln for _, lines in BLOCKS for ln in lines), \
        'the $ lines of plain blocks are not read'
    assert any('-p port:=/dev/ttyACM0' in ln for _, lines in BLOCKS for ln in lines), 'inline commands are not read'


def test_plain_blocks_mark_their_commands():
    """A plain block (output shown) marks each command with ``$ ``; a block of commands is ```sh."""
    bad = []
    for doc in DOCS:
        text = doc.read_text()
        for m in _fences(text):
            if m.group(1) == '':
                for i, ln in enumerate(m.group(2).splitlines()):
                    if COMMAND.match(ln.strip()):
                        bad.append(f'{doc.name}:{_line_no(text, m.start()) + 1 + i}: {ln.strip()}')
        prose = re.sub(r'^```.*?^```', lambda f: re.sub(r'[^\n]', ' ', f.group(0)), text, flags=re.S | re.M)
        for i, ln in enumerate(prose.splitlines()):
            if ln.startswith('    ') and COMMAND.match(ln.strip().removeprefix('$ ')):
                bad.append(f'{doc.name}:{i + 1}: {ln.strip()} (an indented code block)')
    assert not bad, 'command lines the test would not check (make the block ```sh, or mark them $ ):\n' + '\n'.join(bad)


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


def _run_python(argv, cwd, env):
    if len(argv) > 1 and argv[1].startswith('bench/'):
        assert (REPO / argv[1]).is_file(), f'{shlex.join(argv)}: no such benchmark'
        opts = [a.split('=')[0] for a in argv[2:] if a.startswith('--')]
        if opts:
            out = subprocess.run(['python', str(REPO / argv[1]), '--help'], cwd=cwd, env=env,
                                 capture_output=True, text=True, timeout=120)
            assert out.returncode == 0, out.stderr
            for opt in opts:
                assert opt in out.stdout, f'{shlex.join(argv)}: {opt} is not an option of {argv[1]}'
        return
    if argv[1:3] == ['-m', 'pytest']:
        args = argv[3:]
        for i, a in enumerate(args):
            if a == '-m':
                markers = re.findall(r'^\s+(\w+):', (REPO / 'pytest.ini').read_text(), re.M)
                assert args[i + 1] in markers, f'{shlex.join(argv)}: no marker {args[i + 1]} in pytest.ini'
            elif not a.startswith('-') and ('/' in a or a.endswith('.py')) and (i == 0 or args[i - 1] not in ('-k', '-m')):
                assert (REPO / a.split('::')[0]).exists(), f'{shlex.join(argv)}: no {a}'
        return
    env = dict(env, PYTHONPATH=os.pathsep.join([str(REPO)] + [p for p in [env.get('PYTHONPATH')] if p]))
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f'{shlex.join(argv)} exited {out.returncode}: {out.stderr[-2000:]}'


def _stand_in_bag(path):
    """A bag an experiment could have written at ``path``: the first run of data/tcc_identification."""
    import numpy as np
    from pend_id.data.bagfile import BagRecorder, serialize, typestore
    from pend_id.data.runs import load_runs
    ts = typestore()
    Time, Header = ts.types['builtin_interfaces/msg/Time'], ts.types['std_msgs/msg/Header']
    JointState, Float64 = ts.types['sensor_msgs/msg/JointState'], ts.types['std_msgs/msg/Float64']
    run = load_runs(REPO / 'data' / 'tcc_identification')[0]
    path.parent.mkdir(parents=True, exist_ok=True)
    with BagRecorder(path, 'mcap') as bag:
        for k in range(len(run)):
            t = 1_000_000_000 + int(round(run.t[k] * 1e9))
            js = JointState(header=Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id=''),
                            name=['cart', 'pole'], position=np.array([run.x[k], run.theta[k]]),
                            velocity=np.array([0.0, 0.0]), effort=np.array([0.0, 0.0]))
            bag.write('/pwm_cmd', 'std_msgs/msg/Float64', serialize(Float64(data=float(run.u[k])), 'std_msgs/msg/Float64'), t)
            bag.write('/joint_states', 'sensor_msgs/msg/JointState', serialize(js, 'sensor_msgs/msg/JointState'), t + 1)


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
    for line in [one for synopsis in lines for one in expand(synopsis)]:
        for bag in set(BAG.findall(line)):
            if not (cwd / bag).exists():
                _stand_in_bag(cwd / bag)
            line = line.replace(bag, str(cwd / bag))
        argv = shlex.split(os.path.expandvars(line.replace('$PWD', str(cwd))))
        if argv[-1] == '&':           # a node put in the background: every `ros2 run` keeps running here
            argv = argv[:-1]
        if argv[0] == 'make':
            text = (REPO / 'Makefile').read_text()
            targets = re.findall(r'^([a-z][\w-]*):', text, re.M)
            assert all(t in targets for t in argv[1:] if '=' not in t), f'{line}: no such make target'
            assert all(re.search(rf'^{re.escape(v.split("=")[0])} \??=', text, re.M)
                       for v in argv[1:] if '=' in v), f'{line}: no such make variable'
        elif argv[0] == 'source':
            assert (REPO / argv[1]).exists() or argv[1].startswith('install/'), line
        elif argv[0].startswith('pend-'):
            _run_tool(argv, cwd, env)
        elif argv[0] in ('python', 'python3'):
            _run_python(argv, cwd, env)
        elif argv[:2] == ['ros2', 'run']:
            nodes.append((line, launch(argv[2], argv[3], args=argv[4:])))
        elif argv[:2] == ['ros2', 'launch']:
            from ament_index_python.packages import get_package_share_directory
            assert os.path.isfile(os.path.join(get_package_share_directory(argv[2]), 'launch', argv[3])), line
        elif argv[:3] in (['ros2', 'service', 'call'], ['ros2', 'topic', 'echo']):
            graph_checks.append((line, argv))
        elif argv[:3] == ['ros2', 'action', 'send_goal']:
            name, kind, data = [a for a in argv[3:] if not a.startswith('-')]
            import yaml
            pkg, _, cls = kind.split('/')
            import importlib
            fields = getattr(importlib.import_module(f'{pkg}.action'), cls).Goal.get_fields_and_field_types()
            assert set(yaml.safe_load(data) or {}) <= set(fields), f'{line}: {kind} goals have the fields {sorted(fields)}'
            graph_checks.append((line, ['ros2', 'action', 'send_goal', name, kind]))
        elif argv[:3] == ['ros2', 'topic', 'pub']:
            name, kind, data = [a for a in argv[3:] if not a.startswith('-')]
            import yaml
            fields = _msg_type(kind).get_fields_and_field_types()
            assert set(yaml.safe_load(data)) <= set(fields), f'{line}: {kind} has the fields {sorted(fields)}'
            graph_checks.append((line, ['ros2', 'topic', 'pub', name, kind]))
        else:
            pytest.fail(f'{where}: no rule to check {line!r} (see this test\'s docstring)')
    try:
        for line, proc in nodes:
            # (a ROS log line has '[': the firmware emulator is no node and prints its own first line)
            first = 'serving on' if os.path.basename(proc.argv[0]) == 'firmware_emulator' else '['
            assert proc.wait_for_output(first, timeout=120), f'{line} did not start: {proc.output()}'
        for line, argv in graph_checks:
            name = argv[3]
            if argv[1] == 'service':
                _msg_type(argv[4])
                found = lambda: dict(probe.node.get_service_names_and_types()).get(name)  # noqa: E731
            elif argv[1] == 'action':
                from rclpy.action import get_action_names_and_types
                found = lambda: dict(get_action_names_and_types(probe.node)).get(name)  # noqa: E731
            else:
                found = lambda: dict(probe.node.get_topic_names_and_types()).get(name)  # noqa: E731
            assert probe.spin_until(lambda: found(), 60), f'{line}: {name} is not offered by the block\'s nodes'
            if argv[1] in ('service', 'action') or argv[2] == 'pub':
                assert argv[4] in found(), f'{line}: {name} has type {found()}'
        time.sleep(0.5)
        for line, proc in nodes:
            assert proc.proc.poll() is None, f'{line} exited: {proc.output()}'
    finally:
        codes = [(line, proc.stop(signal.SIGINT, timeout=30), proc) for line, proc in nodes]
    for line, code, proc in codes:
        assert code == 0, f'{line} exited {code} on Ctrl-C: {proc.output()[-2000:]}'
