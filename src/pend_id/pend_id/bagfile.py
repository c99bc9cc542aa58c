"""Crash-safe rosbag2 recording and reading (the `rosbags` library, no ROS import).

A :class:`BagRecorder` writes a standard **multi-file rosbag2 bag** (format version 9, Jazzy), storage
MCAP or sqlite3, the layout ``ros2 bag record --max-bag-duration`` produces::

    <bag>/metadata.yaml        lists the closed files (rewritten after each one closes)
    <bag>/<bag>_0.mcap         chunk 0: the first `chunk_duration` s
    <bag>/<bag>_1.mcap         chunk 1 ...
    <bag>/.partial_<i>/        the chunk being written (not listed in metadata.yaml)

Crash safety: every chunk is a complete storage file written by `rosbags.rosbag2.Writer` into a
hidden folder; when it is closed (after ``chunk_duration`` s of record time) it is moved into the bag and
``metadata.yaml`` is replaced atomically (write a temporary file, ``os.replace``). So at any instant the
bag on disk is a valid bag of all closed chunks: a process killed by SIGKILL loses only the open chunk,
at most ``chunk_duration`` s plus the caller's :meth:`BagRecorder.tick` period. :meth:`BagRecorder.close`
(Ctrl-C, SIGTERM, end of experiment) closes the open chunk too and removes the hidden folder.

Messages are given already serialized (CDR, exactly what was on the wire: an rclpy ``raw=True``
subscription) with their type name (``sensor_msgs/msg/JointState``) and a timestamp in ns (receive time).
Types are looked up in the ROS 2 Jazzy typestore; others can be registered from their ``.msg`` text.
"""
from __future__ import annotations

import io
import math
import os
import queue
import shutil
import threading
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, TypesysError, get_typestore, get_types_from_msg
from ruamel.yaml import YAML

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
"""Storage plugin names accepted by :class:`BagRecorder` (as ``ros2 bag record -s``)."""

SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
BAG_VERSION = 9
"""rosbag2 metadata version written (ROS 2 Jazzy)."""


class BagError(ValueError):
    """A bag that cannot be written or read: the message names the bag and what is wrong."""


def typestore():
    """The ROS 2 Jazzy typestore of `rosbags` (message definitions for serialisation)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _yaml():
    y = YAML(typ='safe')
    y.default_flow_style = False
    return y


def qos_dict(history='keep_last', depth=10, reliability='reliable', durability='volatile'):
    """A QoS description for :class:`BagRecorder` (names as in ``ros2 topic info -v``, lower case)."""
    return {'history': history, 'depth': int(depth), 'reliability': reliability, 'durability': durability}


def _qos(d):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    zero = QosTime(0, 0)
    return Qos(QosHistory[d['history'].upper()], int(d['depth']), QosReliability[d['reliability'].upper()],
               QosDurability[d['durability'].upper()], zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class BagRecorder:
    """Write serialized messages to a crash-safe multi-file rosbag2 bag (see the module docstring).

    Parameters
    ----------
    path : bag directory to create; it must not exist.
    storage : ``'mcap'`` or ``'sqlite3'``.
    chunk_duration : record time per file, s (> 0); bounds what a SIGKILL can lose.
    custom_data : optional ``{str: str}`` stored in ``metadata.yaml`` (e.g. the experiment's parameters).
    types : optional typestore (default: ROS 2 Jazzy).
    qos : optional ``callable(topic) -> dict or None``: the QoS the topic's publisher offers, as
        ``{'history': 'keep_last' | 'keep_all', 'depth': int, 'reliability': 'reliable' | 'best_effort',
        'durability': 'volatile' | 'transient_local'}`` (:func:`qos_dict`); stored as the topic's
        ``offered_qos_profiles`` so ``ros2 bag play`` republishes with the recorder's QoS.
    threaded : write from a thread of its own: :meth:`write`, :meth:`tick` only queue the work (the
        caller never waits for the disk, and may call from any thread: sqlite3 objects must stay in
        the thread that made them). Errors of the writer thread are raised by the next call.
    """

    def __init__(self, path, storage='mcap', chunk_duration=0.5, custom_data=None, types=None, threaded=False,
                 qos=None):
        if storage not in STORAGES:
            raise BagError(f'storage must be one of {sorted(STORAGES)}, got {storage!r}')
        if not (isinstance(chunk_duration, (int, float)) and math.isfinite(chunk_duration)
                and chunk_duration > 0):
            raise BagError(f'chunk_duration must be a finite number of seconds > 0, got {chunk_duration!r}')
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists already; a bag is never overwritten')
        self.storage = storage
        self.chunk_ns = int(chunk_duration * 1e9)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.types = types or typestore()
        self._qos_of = qos
        self._qos = {}            # topic -> [Qos] offered (asked once, at the topic's first message)
        self._files = []          # metadata 'files' entries of the closed chunks
        self._topics = {}         # (topic, msgtype) -> merged topic entry of the closed chunks
        self._writer = None
        self._conns = {}
        self._chunk_start = None
        self._index = 0
        self._closed = False
        self.path.mkdir(parents=True)
        self._write_metadata()
        self._queue = self._thread = self._error = None
        if threaded:
            self._queue = queue.Queue()
            self._thread = threading.Thread(target=self._serve, name=f'bag {self.path.name}', daemon=True)
            self._thread.start()

    def _serve(self):
        while True:
            job = self._queue.get()
            if job is None:
                return
            try:
                job[0](*job[1:])
            except Exception as err:  # kept for the caller: raised by its next call
                self._error = err

    def _run(self, *job):
        if self._error is not None:
            err, self._error = self._error, None
            raise BagError(f'{self.path}: writing failed: {err}') from err
        if self._queue is None:
            job[0](*job[1:])
        else:
            self._queue.put(job)

    # ------------------------------------------------------------------ writing
    def register_type(self, msgtype, msgdef):
        """Make a message type outside the Jazzy typestore known, from its ``.msg`` definition text."""
        self.types.register(get_types_from_msg(msgdef, msgtype))

    def write(self, topic, msgtype, data, t_ns):
        """Append one serialized message (``bytes``, CDR) of ``msgtype`` on ``topic`` at ``t_ns`` ns."""
        if self._closed:
            raise BagError(f'{self.path}: bag is closed')
        self._run(self._write, topic, msgtype, bytes(data), int(t_ns))

    def tick(self, now_ns):
        """Close the open chunk if it is ``chunk_duration`` old at ``now_ns`` (call it periodically)."""
        if not self._closed:
            self._run(self._tick, int(now_ns))

    def close(self):
        """Close the open chunk and finish the bag (idempotent; waits for the writer thread)."""
        if self._closed:
            return
        self._closed = True
        if self._queue is not None:
            self._queue.put((self._finish,))
            self._queue.put(None)
            self._thread.join()
            if self._error is not None:
                err, self._error = self._error, None
                raise BagError(f'{self.path}: closing failed: {err}') from err
        else:
            self._finish()

    def _write(self, topic, msgtype, data, t_ns):
        if self._writer is not None and t_ns - self._chunk_start >= self.chunk_ns:
            self._close_chunk()
        if self._writer is None:
            self._open_chunk(t_ns)
        key = (topic, msgtype)
        conn = self._conns.get(key)
        if conn is None:
            try:
                if topic not in self._qos:
                    offered = self._qos_of(topic) if self._qos_of else None
                    self._qos[topic] = [_qos(offered)] if offered else []
                conn = self._writer.add_connection(topic, msgtype, typestore=self.types,
                                                   offered_qos_profiles=self._qos[topic])
            except (KeyError, TypesysError):
                raise BagError(f'{self.path}: unknown message type {msgtype!r} on {topic}; '
                               'register it with register_type(msgtype, msgdef)') from None
            self._conns[key] = conn
        self._writer.write(conn, t_ns, data)

    def _tick(self, now_ns):
        if self._writer is not None and now_ns - self._chunk_start >= self.chunk_ns:
            self._close_chunk()

    def _finish(self):
        if self._writer is not None:
            self._close_chunk()

    @property
    def closed(self):
        return self._closed

    @property
    def counts(self):
        """Messages per topic in the closed chunks."""
        out = {}
        for (topic, _), entry in self._topics.items():
            out[topic] = out.get(topic, 0) + entry['message_count']
        return out

    @property
    def message_count(self):
        """Messages in the closed chunks."""
        return sum(f['message_count'] for f in self._files)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # ------------------------------------------------------------------ chunks
    def _open_chunk(self, t_ns):
        tmp = self.path / f'.partial_{self._index}'
        if tmp.exists():
            shutil.rmtree(tmp)
        self._writer = Writer(tmp, version=BAG_VERSION, storage_plugin=STORAGES[self.storage])
        self._writer.open()
        self._conns = {}
        self._chunk_start = t_ns

    def _close_chunk(self):
        writer, self._writer = self._writer, None
        writer.close()
        tmp = writer.path
        info = _yaml().load((tmp / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        name = f'{self.path.name}_{self._index}{SUFFIX[self.storage]}'
        os.replace(tmp / info['relative_file_paths'][0], self.path / name)
        shutil.rmtree(tmp)
        entry = dict(info['files'][0], path=name)
        self._files.append(entry)
        for t in info['topics_with_message_count']:
            meta = t['topic_metadata']
            key = (meta['name'], meta['type'])
            if key in self._topics:
                self._topics[key]['message_count'] += t['message_count']
            else:
                self._topics[key] = {'topic_metadata': dict(meta), 'message_count': t['message_count']}
        self._index += 1
        self._write_metadata()

    def _write_metadata(self):
        starts = [f['starting_time']['nanoseconds_since_epoch'] for f in self._files]
        ends = [f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                for f in self._files]
        start = min(starts) if starts else 0
        info = {
            'version': BAG_VERSION,
            'storage_identifier': self.storage,
            'relative_file_paths': [f['path'] for f in self._files],
            'duration': {'nanoseconds': (max(ends) - start) if ends else 0},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': [dict(v) for v in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'files': [dict(f) for f in self._files],
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }
        text = io.StringIO()
        _yaml().dump({'rosbag2_bagfile_information': info}, text)
        tmp = self.path / '.metadata.yaml.tmp'
        tmp.write_text(text.getvalue(), 'utf8')
        os.replace(tmp, self.path / 'metadata.yaml')


# ---------------------------------------------------------------------- reading

def _open(path):
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as err:  # rosbags raises several unrelated types for unreadable bags
        raise BagError(f'{path}: cannot open as a rosbag2 bag: {err}') from None
    return reader


def _wanted(reader, topics):
    if topics is None:
        return reader.connections
    names = {t.lstrip('/') for t in topics}
    return [c for c in reader.connections if c.topic.lstrip('/') in names]


def iter_raw(path, topics=None):
    """Stream ``(topic, msgtype, t_ns, data bytes)`` of a bag in time order (``topics``: optional filter).

    A generator: the bag stays open until it is exhausted or closed, so long bags are not loaded whole.
    """
    reader = _open(path)
    try:
        conns = _wanted(reader, topics)
        if conns:
            for c, t, raw in reader.messages(connections=conns):
                yield c.topic, c.msgtype, int(t), bytes(raw)
    finally:
        reader.close()


def read_raw(path, topics=None):
    """``[(topic, msgtype, t_ns, data bytes)]`` of a bag, in time order (``topics``: optional filter)."""
    return list(iter_raw(path, topics))


def read_messages(path, topics=None):
    """``[(topic, msgtype, t_ns, message)]`` of a bag, deserialized (rosbags message objects), time order."""
    reader = _open(path)
    try:
        conns = _wanted(reader, topics)
        if not conns:
            return []
        return [(c.topic, c.msgtype, int(t), reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages(connections=conns)]
    finally:
        reader.close()


def bag_info(path):
    """Summary of a bag: ``{'storage', 'files', 'start_ns', 'duration_s', 'message_count', 'topics':
    {topic: {'type', 'count'}}, 'custom_data'}`` (from its metadata.yaml, via rosbags)."""
    path = Path(path)
    meta = path / 'metadata.yaml'
    if not meta.exists():
        raise BagError(f'{path}: no metadata.yaml (not a rosbag2 bag directory)')
    info = _yaml().load(meta.read_text())['rosbag2_bagfile_information']
    topics = {}
    for t in info.get('topics_with_message_count', []):
        entry = topics.setdefault(t['topic_metadata']['name'], {'type': t['topic_metadata']['type'], 'count': 0})
        entry['count'] += t['message_count']
    return {'storage': info['storage_identifier'], 'files': list(info['relative_file_paths']),
            'start_ns': info['starting_time']['nanoseconds_since_epoch'],
            'duration_s': info['duration']['nanoseconds'] * 1e-9, 'message_count': info['message_count'],
            'topics': topics, 'custom_data': dict(info.get('custom_data') or {})}


def serialize(msg, msgtype, types=None):
    """CDR bytes of a rosbags message object (``types.msg_types[msgtype](...)``)."""
    return bytes((types or typestore()).serialize_cdr(msg, msgtype))
