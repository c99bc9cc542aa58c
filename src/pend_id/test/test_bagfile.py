"""Crash-safe rosbag2 recording (pend_id.data.bagfile): round trip, both storages, SIGKILL, the loader."""
import math
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from pend_id.data.bagfile import (BagError, BagRecorder, bag_info, mcap_chunks, read_messages, read_raw,
                             serialize, typestore)
from pend_id.data import load_runs

TS = typestore()
FLOAT = 'std_msgs/msg/Float64'
JOINTS = 'sensor_msgs/msg/JointState'


def float_msg(v):
    return serialize(TS.types[FLOAT](data=float(v)), FLOAT)


def joint_msg(t_ns, x, theta):
    Time = TS.types['builtin_interfaces/msg/Time']
    Header = TS.types['std_msgs/msg/Header']
    msg = TS.types[JOINTS](header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=''),
                           name=['cart', 'pole'], position=np.array([x, theta]),
                           velocity=np.array([0.0, 0.0]), effort=np.array([0.0, 0.0]))
    return serialize(msg, JOINTS)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_multi_file(tmp_path, storage):
    path = tmp_path / 'run'
    t0 = 1_700_000_000 * 10**9
    with BagRecorder(path, storage, chunk_duration=0.5, custom_data={'seed': 7}) as bag:
        for k in range(250):                       # 2.5 s at 100 Hz
            bag.write('/pwm_cmd', FLOAT, float_msg(k), t0 + k * 10**7)
            if k % 2 == 0:
                bag.write('/setpoint', FLOAT, float_msg(-k), t0 + k * 10**7 + 1)
    info = bag_info(path)
    assert info['storage'] == storage
    # MCAP: one file (what Foxglove opens as one recording) of 0.5 s chunks; sqlite3: a file a chunk
    assert len(info['files']) == (1 if storage == 'mcap' else 5)
    assert all(f.endswith('.mcap' if storage == 'mcap' else '.db3') for f in info['files'])
    if storage == 'mcap':
        chunks = mcap_chunks(path)
        assert len(chunks) == 5 and sum(c[2] for c in chunks) == 375
        assert all(end - start < 0.5e9 for start, end, _ in chunks)
    assert info['topics'] == {'/pwm_cmd': {'type': FLOAT, 'count': 250},
                              '/setpoint': {'type': FLOAT, 'count': 125}}
    assert info['custom_data'] == {'seed': '7'}
    assert not any(p.name.startswith('.') for p in path.iterdir())   # no partial chunk left behind
    msgs = read_messages(path, topics=['pwm_cmd'])
    assert [m[3].data for m in msgs] == list(range(250))
    assert [m[2] for m in msgs] == [t0 + k * 10**7 for k in range(250)]
    # the standard reader sees one bag, time ordered across files and topics
    with AnyReader([path], default_typestore=TS) as reader:
        stamps = [t for _, t, _ in reader.messages()]
        assert len(stamps) == 375 and stamps == sorted(stamps)
        assert reader.duration == pytest.approx(2.49e9 + 1, rel=1e-6)


def test_raw_bytes_are_kept_exactly(tmp_path):
    path = tmp_path / 'raw'
    data = [float_msg(math.pi * k) for k in range(10)]
    with BagRecorder(path) as bag:
        for k, d in enumerate(data):
            bag.write('/x', FLOAT, d, 10**9 + k)
    assert [r[3] for r in read_raw(path)] == data
    assert read_raw(path, topics=['absent']) == []


def test_loader_reads_a_recorded_run(tmp_path):
    """pend_id.data.load_runs understands what the recorder writes (joint_states + pwm_cmd)."""
    path = tmp_path / 'exp'
    t0 = 10**12
    with BagRecorder(path, 'sqlite3', chunk_duration=0.3) as bag:
        for k in range(120):
            t = t0 + k * 10**7
            bag.write('/joint_states', JOINTS, joint_msg(t, 0.4 + 0.001 * k, 0.01 * math.sin(k / 10)), t + 2000)
            bag.write('/pwm_cmd', FLOAT, float_msg(10.0 * (k % 7)), t + 5000)
    (run,) = load_runs(path)
    assert len(run) == 120 and run.Ts == pytest.approx(0.01)
    np.testing.assert_allclose(run.x, 0.4 + 0.001 * np.arange(120))
    np.testing.assert_allclose(run.u, 10.0 * (np.arange(120) % 7))


CRASHER = textwrap.dedent('''
    import os, signal, sys
    from pend_id.data.bagfile import BagRecorder, serialize, typestore
    ts = typestore()
    bag = BagRecorder(sys.argv[1], sys.argv[2], chunk_duration=0.5)
    for k in range(10_000):
        t = 10**9 + k * 5 * 10**6                      # 200 messages per second of record time
        if k == 470:                                   # 2.35 s: four chunks closed, one open
            os.kill(os.getpid(), signal.SIGKILL)
        bag.write('/pwm_cmd', 'std_msgs/msg/Float64',
                  serialize(ts.types['std_msgs/msg/Float64'](data=float(k)), 'std_msgs/msg/Float64'), t)
        bag.tick(t)
''')


def _killed(tmp_path, storage):
    path = tmp_path / 'killed'
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, '-c', CRASHER, str(path), storage], env=env, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    return path


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_loses_only_the_open_chunk(tmp_path, storage):
    path = _killed(tmp_path, storage)
    if storage == 'mcap':     # one file, cut after its last flushed chunk, no summary, no metadata
        assert [p.name for p in path.iterdir()] == ['killed.mcap']
    else:
        assert any(p.name.startswith('.partial') for p in path.iterdir())    # the chunk that was open
    values = [m[3].data for m in read_messages(path)]
    # everything in the closed chunks (0-2.0 s of record time), nothing half-written
    assert values == list(range(400))
    with AnyReader([path], default_typestore=TS) as reader:
        assert sum(c.msgcount for c in reader.connections) == 400
    if storage == 'mcap':     # salvaged in place; the cut file kept
        assert sorted(p.name for p in path.iterdir()) == ['killed.mcap', 'killed.mcap.cut', 'metadata.yaml']
        assert bag_info(path)['message_count'] == 400


def test_a_file_cut_inside_a_chunk_keeps_its_whole_chunks(tmp_path):
    """Power lost while a chunk was being written: the file ends inside it. Pass criterion: a cut
    anywhere inside chunk i (its first byte, its middle, its last byte) keeps exactly the i whole
    chunks before it (100 values each), as a clean prefix."""
    killed = _killed(tmp_path, 'mcap')
    data = (killed / 'killed.mcap').read_bytes()
    chunks, pos = [], 8
    while pos + 9 <= len(data):           # the top-level MCAP records: opcode, length, body
        n = int.from_bytes(data[pos + 1:pos + 9], 'little')
        if data[pos] == 0x06:
            chunks.append((pos, pos + 9 + n))
        pos += 9 + n
    assert len(chunks) == 4
    for i, (start, end) in enumerate(chunks):
        for cut in (start + 1, (start + end) // 2, end - 1):
            path = tmp_path / f'cut{i}_{cut}'
            path.mkdir()
            (path / f'{path.name}.mcap').write_bytes(data[:cut])
            if i == 0:
                with pytest.raises(BagError):   # nothing whole to keep: said, not an empty bag
                    read_messages(path)
                continue
            values = [m[3].data for m in read_messages(path)]
            assert values == list(range(100 * i)), (i, cut, len(values))


def test_refusals(tmp_path):
    with pytest.raises(BagError, match='storage'):
        BagRecorder(tmp_path / 'a', storage='rosbag1')
    with pytest.raises(BagError, match='chunk_duration'):
        BagRecorder(tmp_path / 'b', chunk_duration=0.0)
    with pytest.raises(BagError, match='chunk_duration'):
        BagRecorder(tmp_path / 'b', chunk_duration=math.nan)
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists'):
        BagRecorder(tmp_path / 'exists')
    bag = BagRecorder(tmp_path / 'c')
    with pytest.raises(BagError, match='unknown message type'):
        bag.write('/y', 'my_msgs/msg/Nope', b'\x00\x01\x00\x00', 1)
    bag.close()
    with pytest.raises(BagError, match='closed'):
        bag.write('/x', FLOAT, float_msg(1), 2)
    with pytest.raises(BagError, match='no such bag'):
        read_messages(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'empty' / 'empty.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='before its first chunk'):
        read_messages(tmp_path / 'empty')


def test_custom_type_registered_from_its_definition(tmp_path):
    path = tmp_path / 'custom'
    bag = BagRecorder(path)
    bag.register_type('pend_msgs/msg/Gains', 'float64 kp\nfloat64 ki\nstring name\n')
    Gains = bag.types.types['pend_msgs/msg/Gains']
    bag.write('/gains', 'pend_msgs/msg/Gains',
              bytes(bag.types.serialize_cdr(Gains(kp=1.5, ki=0.25, name='inner'), 'pend_msgs/msg/Gains')), 5)
    bag.close()
    with AnyReader([path]) as reader:        # the definition travels in the bag itself
        (conn,) = reader.connections
        _, _, raw = next(reader.messages())
        msg = reader.deserialize(raw, conn.msgtype)
    assert (msg.kp, msg.ki, msg.name) == (1.5, 0.25, 'inner')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_threaded_writer_accepts_calls_from_any_thread(tmp_path, storage):
    """sqlite3 objects live in one thread: the threaded recorder serves callers on several threads."""
    import threading
    path = tmp_path / 'threads'
    bag = BagRecorder(path, storage, chunk_duration=0.2, threaded=True)

    def writer(topic, offset):
        for k in range(200):
            bag.write(topic, FLOAT, float_msg(k), 10**9 + k * 10**7 + offset)
            bag.tick(10**9 + k * 10**7 + offset)

    threads = [threading.Thread(target=writer, args=(f'/t{i}', i)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    bag.close()
    info = bag_info(path)
    assert {t: v['count'] for t, v in info['topics'].items()} == {'/t0': 200, '/t1': 200, '/t2': 200}
    assert len(info['files']) == (1 if storage == 'mcap' else 10)
    for i in range(3):
        assert [m[3].data for m in read_messages(path, [f't{i}'])] == list(range(200))


def test_threaded_writer_reports_errors_on_the_next_call(tmp_path):
    bag = BagRecorder(tmp_path / 'err', threaded=True)
    bag.write('/y', 'my_msgs/msg/Nope', b'\x00\x01\x00\x00', 1)
    with pytest.raises(BagError, match='unknown message type'):
        bag.close()


def test_offered_qos_profiles_are_stored_for_bag_play(tmp_path):
    from pend_id.data.bagfile import qos_dict
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    offered = {'/pwm_cmd': qos_dict(depth=1, reliability='best_effort'), '/setpoint': None}
    rec = BagRecorder(tmp_path / 'q', 'mcap', 0.5, qos=offered.get)
    for k in range(3):
        for topic in offered:
            rec.write(topic, 'std_msgs/msg/Float64', serialize_message(Float64(data=float(k))), k * 10 ** 8)
    rec.close()
    import yaml
    topics = {t['topic_metadata']['name']: t['topic_metadata'] for t in yaml.safe_load(
        (tmp_path / 'q' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['topics_with_message_count']}
    (q,) = topics['/pwm_cmd']['offered_qos_profiles']
    assert (q['history'], q['depth'], q['reliability'], q['durability']) == ('keep_last', 1, 'best_effort', 'volatile')
    assert topics['/setpoint']['offered_qos_profiles'] in ('', [])       # no publisher known: none claimed


def test_split_mcap_keeps_the_one_file_per_chunk_layout(tmp_path):
    path = tmp_path / 'split'
    with BagRecorder(path, 'mcap', chunk_duration=0.5, split=True) as bag:
        for k in range(250):
            bag.write('/pwm_cmd', FLOAT, float_msg(k), 10**9 + k * 10**7)
    assert len(bag_info(path)['files']) == 5
    assert [m[3].data for m in read_messages(path)] == list(range(250))
