"""Crash-safe rosbag2 recording and reading (the `rosbags` library, no ROS import).

A :class:`BagRecorder` writes a standard rosbag2 bag (format version 9, Jazzy).

**MCAP storage: one file** (what Foxglove and ``ros2 bag`` open as one recording)::

    <bag>/metadata.yaml        written when the bag is closed
    <bag>/<bag>.mcap           the messages, in MCAP chunks of ``chunk_duration`` s each

Crash safety: every ``chunk_duration`` s of record time the open MCAP chunk is closed, written and
flushed to the disk (``fsync``). A process killed by SIGKILL leaves a file cut after its last whole
chunk, without the summary and ``metadata.yaml``: the readers here (:func:`salvage`, called by every
reading function) rebuild a complete bag from its whole chunks and keep the cut file beside it as
``<bag>.mcap.cut``. So a crash loses at most the open chunk, ``chunk_duration`` s plus the caller's
:meth:`BagRecorder.tick` period.

**sqlite3 storage: one file per chunk** (the layout ``ros2 bag record --max-bag-duration``
produces; sqlite3 has no chunks to flush)::

    <bag>/metadata.yaml        lists the closed files (rewritten after each one closes)
    <bag>/<bag>_0.db3          chunk 0: the first `chunk_duration` s
    <bag>/<bag>_1.db3          chunk 1 ...
    <bag>/.partial_<i>/        the chunk being written (not listed in metadata.yaml)

Every chunk is a complete storage file written by `rosbags.rosbag2.Writer` into a hidden folder;
when it is closed it is moved into the bag and ``metadata.yaml`` is replaced atomically (write a
temporary file, ``os.replace``). So at any instant the bag on disk is a valid bag of all closed
chunks. ``split=True`` gives MCAP this layout too.

:meth:`BagRecorder.close` (Ctrl-C, SIGTERM, end of experiment) finishes the bag either way.

Messages are given already serialized (CDR, exactly what was on the wire: an rclpy ``raw=True``
subscription) with their type name (``sensor_msgs/msg/JointState``) and a timestamp in ns (receive time).
Types are looked up in the ROS 2 Jazzy typestore; others can be registered from their ``.msg`` text.
"""
from __future__ import annotations

import io
import logging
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
    split : one storage file per chunk also with MCAP (sqlite3 always splits).
    """

    def __init__(self, path, storage='mcap', chunk_duration=0.5, custom_data=None, types=None, threaded=False,
                 qos=None, split=False):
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
        self.single = storage == 'mcap' and not split
        self._pending = {}        # single file: (topic, msgtype) -> messages in the open chunk
        if self.single:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
            for k, v in self.custom_data.items():
                self._writer.set_custom_data(k, v)
            self._writer.open()
            self._writer.storage.bio.flush()     # the MCAP header is on the disk from the start
        else:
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
        if self.single:
            if self._chunk_start is None:
                self._chunk_start = t_ns
            elif t_ns - self._chunk_start >= self.chunk_ns:
                self._flush(t_ns)
        else:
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
        if self.single:
            self._pending[key] = self._pending.get(key, 0) + 1

    def _tick(self, now_ns):
        if self.single:
            if self._chunk_start is not None and now_ns - self._chunk_start >= self.chunk_ns:
                self._flush(now_ns)
        elif self._writer is not None and now_ns - self._chunk_start >= self.chunk_ns:
            self._close_chunk()

    def _flush(self, now_ns):
        """Single file: write the open MCAP chunk and flush it to the disk (rosbags' McapWriter
        keeps a chunk in memory until 1 MiB; closing it early is what bounds a crash's loss)."""
        st = self._writer.storage
        if st.chunk.bio.tell():
            st.close_chunk()
            st.bio.flush()
            os.fsync(st.bio.fileno())
        for (topic, msgtype), n in self._pending.items():
            entry = self._topics.setdefault((topic, msgtype), {'message_count': 0})
            entry['message_count'] += n
        self._pending = {}
        self._chunk_start = now_ns

    def _finish(self):
        if self.single:
            self._flush(self._chunk_start or 0)
            self._writer.close()
            self._writer = None
        elif self._writer is not None:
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
        if self.single:
            return sum(e['message_count'] for e in self._topics.values())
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


# ---------------------------------------------------------------------- salvage

MCAP_MAGIC = b'\x89MCAP0\r\n'
_DATA_END, _FOOTER = 0x0F, 0x02


def _whole_records_end(data):
    """Offset just past the last whole top-level record of MCAP bytes, or None when ``data`` is
    not MCAP or already finished (its data-end record reached)."""
    if not data.startswith(MCAP_MAGIC):
        return None
    pos = end = len(MCAP_MAGIC)
    while pos + 9 <= len(data):
        op = data[pos]
        nxt = pos + 9 + int.from_bytes(data[pos + 1:pos + 9], 'little')
        if op in (_DATA_END, _FOOTER):
            return None
        if nxt > len(data):
            break
        pos = end = nxt
    return end


def salvage(path):
    """Rebuild a single-file MCAP bag cut by a crash (no ``metadata.yaml``; the file ends inside or
    after a chunk, without its summary): its whole chunks become a complete bag in place, the cut
    file is kept as ``<name>.mcap.cut``. Returns a one-line report, or None when ``path`` needs no
    salvage (a finished bag, a file, a sqlite3 bag). Raises BagError when nothing can be saved."""
    from rosbags.rosbag2.storage_mcap import McapReader
    path = Path(path)
    if not path.is_dir() or (path / 'metadata.yaml').exists():
        return None
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        return None
    cut = files[0]
    data = cut.read_bytes()
    if len(data) <= len(MCAP_MAGIC) and MCAP_MAGIC.startswith(data):
        raise BagError(f'{path}: {cut.name} was cut before its first chunk was written: no message to salvage')
    end = _whole_records_end(data)
    if end is None:
        raise BagError(f'{path}: no metadata.yaml and {cut.name} is not a cut MCAP recording')
    footer = (bytes([_DATA_END]) + (4).to_bytes(8, 'little') + bytes(4)
              + bytes([_FOOTER]) + (20).to_bytes(8, 'little') + bytes(20) + MCAP_MAGIC)
    fixed = path / '.salvage.mcap'
    fixed.write_bytes(data[:end] + footer)
    rebuilt = path.parent / f'.{path.name}.salvaged'
    if rebuilt.exists():
        shutil.rmtree(rebuilt)
    reader = McapReader(fixed)
    try:
        reader.open()
        writer = Writer(rebuilt, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        types = typestore()    # the type hashes live in the lost metadata.yaml: recomputed from the types
        for c in reader.connections:
            if c.msgtype not in types.fielddefs:
                types.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=types,
                                             serialization_format=c.ext.serialization_format,
                                             offered_qos_profiles=c.ext.offered_qos_profiles)
                 for c in reader.connections}
        n = 0
        for c, t, raw in reader.messages(reader.connections):
            writer.write(conns[c.id], t, raw)
            n += 1
        writer.close()
    except Exception as err:  # rosbags raises several unrelated types for damaged files
        raise BagError(f'{path}: {cut.name} is cut and could not be salvaged: {err}') from None
    finally:
        reader.close()
        fixed.unlink()
    if n == 0:
        shutil.rmtree(rebuilt)
        raise BagError(f'{path}: {cut.name} was cut before its first chunk was complete: no message to salvage')
    os.replace(cut, path / f'{cut.name}.cut')
    # the rebuilt bag's file is named after its folder: renamed to the bag's own name
    info = _yaml().load((rebuilt / 'metadata.yaml').read_text())
    name = cut.name
    os.replace(rebuilt / info['rosbag2_bagfile_information']['relative_file_paths'][0], path / name)
    meta = info['rosbag2_bagfile_information']
    meta['relative_file_paths'] = [name]
    for f in meta.get('files', []):
        f['path'] = name
    text = io.StringIO()
    _yaml().dump(info, text)
    tmp = path / '.metadata.yaml.tmp'
    tmp.write_text(text.getvalue(), 'utf8')
    os.replace(tmp, path / 'metadata.yaml')
    shutil.rmtree(rebuilt)
    return (f'{path}: salvaged a recording cut by a crash: {n} messages in its whole chunks kept, '
            f'{len(data) - end} bytes of the last, unfinished chunk lost (the cut file is kept as {cut.name}.cut)')


def mcap_chunks(path):
    """The chunks of a (finished or salvaged) single-file MCAP bag: ``[(start_ns, end_ns, messages)]``
    in file order (the crash-safety unit of :class:`BagRecorder`)."""
    from rosbags.rosbag2.storage_mcap import McapReader
    path = Path(path)
    salvage(path)
    files = [path] if path.is_file() else sorted(path.glob('*.mcap'))
    out = []
    for f in files:
        r = McapReader(f)
        r.open()
        try:
            out += [(c.message_start_time, c.message_end_time, sum(c.channel_count.values())) for c in r.chunks]
        finally:
            r.close()
    return out


# ---------------------------------------------------------------------- reading

def _open(path):
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    note = salvage(path)
    if note:
        logging.getLogger(__name__).warning(note)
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
    if not meta.exists() and path.exists():
        note = salvage(path)
        if note:
            logging.getLogger(__name__).warning(note)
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
