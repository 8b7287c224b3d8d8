'''Trial bags: rosbag2 (version 9, MCAP storage) written and read with rosbags, no rclpy.

A bag is a directory holding ``<name>.mcap`` and ``metadata.yaml``; rosbag2 (``ros2 bag``),
the ``mcap`` package and rosbags all read it. Trial metadata goes into the bag's
``custom_data`` (string -> string). Times: the bag's log time is the receive time (ns); a
message's ``header.stamp`` is when its data was valid. Series are in s and SI units.
'''
from __future__ import annotations

from functools import lru_cache
import json
import os
from pathlib import Path
import struct
import threading
from typing import Any, Iterable

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import get_typestore, get_types_from_msg, Stores
from ruamel.yaml import YAML
from scipy.spatial.transform import Rotation

MSG_PACKAGE = 'hexabio_msgs'
NS = '/hexabio'
# The graph's recorded streams (docs/architecture.md) and their types.
TOPICS = {
    f'{NS}/legs/state': 'hexabio_msgs/msg/LegStates',
    f'{NS}/legs/command': 'hexabio_msgs/msg/LegCommands',
    f'{NS}/load_cell/wrench': 'geometry_msgs/msg/WrenchStamped',
    f'{NS}/platform/pose': 'geometry_msgs/msg/PoseStamped',
    f'{NS}/platform/twist': 'geometry_msgs/msg/TwistStamped',
    f'{NS}/specimen/pose': 'geometry_msgs/msg/PoseStamped',
    f'{NS}/specimen/wrench': 'geometry_msgs/msg/WrenchStamped',
    f'{NS}/setpoint/pose': 'geometry_msgs/msg/PoseStamped',
    f'{NS}/sim/specimen_pose_true': 'geometry_msgs/msg/PoseStamped',
    f'{NS}/sim/specimen_wrench_true': 'geometry_msgs/msg/WrenchStamped',
    f'{NS}/load_control/status': 'hexabio_msgs/msg/LoadControlStatus',
    f'{NS}/trial/events': 'hexabio_msgs/msg/TrialEvent',
    f'{NS}/faults': 'hexabio_msgs/msg/Fault',
}


class BagError(RuntimeError):
    '''A bag cannot be written or read as asked.'''


class BagClosedError(BagError):
    '''A write to a BagWriter after close().'''


# -- types -----------------------------------------------------------------------------------
def msg_dir() -> Path:
    '''Directory of the hexabio_msgs .msg files.

    The installed package's share directory (ament index) when ament_index_python imports
    and AMENT_PREFIX_PATH is set; else the source tree ``ros_ws/src/hexabio_msgs/msg`` found
    from this file (in the source tree or in a colcon install space of the workspace).
    '''
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:
            from ament_index_python.packages import get_package_share_directory
            share = Path(get_package_share_directory(MSG_PACKAGE)) / 'msg'
            if any(share.glob('*.msg')):
                return share
        except (ImportError, LookupError, OSError, ValueError):
            pass
    for parent in Path(__file__).resolve().parents:
        for candidate in (parent / MSG_PACKAGE / 'msg', parent / 'src' / MSG_PACKAGE / 'msg',
                          parent / 'ros_ws' / 'src' / MSG_PACKAGE / 'msg'):
            if any(candidate.glob('*.msg')):
                return candidate
    raise BagError(f'cannot find the {MSG_PACKAGE} .msg files: source the workspace '
                   '(AMENT_PREFIX_PATH) or run from the source tree')


@lru_cache(maxsize=None)
def _typestore(directory: str):
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for path in sorted(Path(directory).glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{MSG_PACKAGE}/msg/{path.stem}'))
    store.register(types)
    return store


def typestore(directory: str | Path | None = None):
    '''rosbags Jazzy typestore with every hexabio_msgs message registered (cached).'''
    return _typestore(str(Path(directory) if directory else msg_dir()))


# -- writing ---------------------------------------------------------------------------------
_MESSAGE = struct.Struct('<BQHIQQ')  # MCAP Message record: opcode, length, channel, seq, times
_CHUNK_LIMIT = 2**20  # bytes: rosbags' chunk size


class FastMcapWriter(McapWriter):
    """rosbags' MCAP storage writer with the per-message work done in one struct call, a
    block of fixed-size messages written at once (numpy) and the message indexes packed in
    one call: the same file, bytes for bytes, in a fraction of the time (rosbags spends
    ~7 us per message in BytesIO and int.to_bytes calls)."""

    def write(self, connection, timestamp: int, data) -> None:
        chunk = self.chunk
        if timestamp < self.message_start_time:
            self.message_start_time = timestamp
        if timestamp > self.message_end_time:
            self.message_end_time = timestamp
        self.channel_stats[connection.id] += 1
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        bio = chunk.bio
        chunk.msgs[connection.id].append((timestamp, bio.tell()))
        bio.write(_MESSAGE.pack(0x05, 22 + len(data), connection.id, 0, timestamp, timestamp))
        bio.write(data)
        if bio.tell() > _CHUNK_LIMIT:
            self.close_chunk()

    def write_block(self, connection, timestamps: np.ndarray, payloads: np.ndarray) -> None:
        """Messages of one connection: timestamps (n,) int ns, payloads (n, size) uint8."""
        n, size = payloads.shape
        rec = np.dtype([('op', 'u1'), ('len', '<u8'), ('cid', '<u2'), ('seq', '<u4'),
                        ('log', '<u8'), ('pub', '<u8'), ('data', 'u1', (size,))])
        a = 0
        while a < n:
            chunk = self.chunk
            # as many as write() would put in this chunk: it closes the chunk after the
            # first message that takes it past the limit
            m = min(n - a, max(0, _CHUNK_LIMIT - chunk.bio.tell()) // rec.itemsize + 1)
            t = np.asarray(timestamps[a:a + m], dtype=np.int64)
            block = np.empty(m, dtype=rec)
            block['op'], block['len'], block['cid'], block['seq'] = 0x05, 22 + size, \
                connection.id, 0
            block['log'] = block['pub'] = t
            block['data'] = payloads[a:a + m]
            lo, hi = int(t.min()), int(t.max())
            self.message_start_time = min(self.message_start_time, lo)
            self.message_end_time = max(self.message_end_time, hi)
            chunk.message_start_time = min(chunk.message_start_time, lo)
            chunk.message_end_time = max(chunk.message_end_time, hi)
            self.channel_stats[connection.id] += m
            offsets = chunk.bio.tell() + rec.itemsize * np.arange(m)
            chunk.msgs[connection.id].extend(zip(t.tolist(), offsets.tolist()))
            chunk.bio.write(block.tobytes())
            if chunk.bio.tell() > _CHUNK_LIMIT:
                self.close_chunk()
            a += m

    def close_chunk(self) -> None:
        """rosbags' close_chunk (same records), with each channel's message index packed in
        one numpy call instead of two int.to_bytes calls per message."""
        from io import BytesIO

        from rosbags.rosbag2.storage_mcap import (PendingChunk, write_record, write_string,
                                                  write_uint16, write_uint32, write_uint64)
        chunk = self.chunk
        rec = BytesIO()
        write_uint64(rec, chunk.message_start_time)
        write_uint64(rec, chunk.message_end_time)
        write_uint64(rec, chunk.bio.tell())
        write_uint32(rec, 0)
        compressed = self.compressor(chunk.bio.getvalue())
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        rec.write(compressed)
        chunk_start = self.bio.tell()
        write_record(self.bio, 0x06, rec)
        chunk_end = self.bio.tell()
        offsets = []
        for cid, msgs in chunk.msgs.items():
            offsets.append((cid, self.bio.tell()))
            rec = BytesIO()
            write_uint16(rec, cid)
            write_uint32(rec, len(msgs) * 16)
            rec.write(np.asarray(msgs, dtype='<u8').tobytes())
            write_record(self.bio, 0x07, rec)
        rec = BytesIO()
        write_uint64(rec, chunk.message_start_time)
        write_uint64(rec, chunk.message_end_time)
        write_uint64(rec, chunk_start)
        write_uint64(rec, chunk_end - chunk_start)
        write_uint32(rec, len(offsets) * 10)
        for cid, offset in offsets:
            write_uint16(rec, cid)
            write_uint64(rec, offset)
        write_uint64(rec, self.bio.tell() - chunk_end)
        write_string(rec, self.compression)
        write_uint64(rec, len(compressed))
        write_uint64(rec, chunk.bio.tell())
        self.chunks.append(rec)
        self.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), type(chunk.msgs)(list))


class _FastWriter(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: FastMcapWriter}


def _custom_value(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


class BagWriter:
    '''Write a rosbag2 v9 MCAP bag; ``metadata`` goes into custom_data.

    Values of ``metadata`` that are not str are JSON-encoded. ``write`` serializes a rosbags
    message object (CDR); ``write_raw`` takes CDR bytes, e.g. from rclpy's
    ``serialize_message`` (the two are interchangeable). Times are int ns (log time).

    ``close()`` is idempotent and may be called from a signal handler or another thread:
    when it interrupts a write in progress on the same thread it is deferred until that write
    returns, so everything written before close is in the file. Writes after close raise
    BagClosedError. The context manager closes (never aborts), also on an exception.
    '''

    def __init__(self, path: str | Path, metadata: dict[str, Any] | None = None,
                 store=None):
        self.path = Path(path)
        self._store = store or typestore()
        self._writer = _FastWriter(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (metadata or {}).items():
            self._writer.set_custom_data(str(key), _custom_value(value))
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._local = threading.local()
        self._close_pending = False
        self._closed = False

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def counts(self) -> dict[str, int]:
        '''Messages written per topic.'''
        return {t: self._writer.counts[c.id] for t, c in self._connections.items()}

    def set_metadata(self, key: str, value: Any) -> None:
        '''Add or replace a custom_data entry (written at close).'''
        self._writer.set_custom_data(str(key), _custom_value(value))

    def add_topic(self, name: str, msgtype: str, offered_qos_profiles=()) -> None:
        '''Declare a topic; again with the same type is a no-op, another type an error.'''
        with self._locked('add_topic'):
            self._add(name, msgtype, offered_qos_profiles)

    def _add(self, name, msgtype, qos=()):
        conn = self._connections.get(name)
        if conn is not None:
            if conn.msgtype != msgtype:
                raise BagError(f'topic {name} is already {conn.msgtype}, not {msgtype}')
            return conn
        if msgtype not in self._store.types:
            raise BagError(f'unknown message type {msgtype}')
        conn = self._writer.add_connection(name, msgtype, typestore=self._store,
                                           offered_qos_profiles=list(qos))
        self._connections[name] = conn
        return conn

    def write(self, topic: str, t_ns: int, msg: Any) -> None:
        '''Serialize and write a rosbags message; declares the topic on first use.'''
        data = self._store.serialize_cdr(msg, msg.__msgtype__)
        with self._locked('write'):
            self._writer.write(self._add(topic, msg.__msgtype__), int(t_ns), data)

    def write_raw(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        '''Write CDR bytes to a topic declared with add_topic.'''
        with self._locked('write_raw'):
            conn = self._connections.get(topic)
            if conn is None:
                raise BagError(f'write_raw to undeclared topic {topic}: call add_topic')
            self._writer.write(conn, int(t_ns), data)

    def write_block(self, topic: str, t_ns: np.ndarray, payloads: np.ndarray) -> None:
        '''Write n messages of a declared topic at once: t_ns (n,) int ns, payloads
        (n, size) uint8 (CDR, encapsulation header included; fixed-size messages).'''
        with self._locked('write_block'):
            conn = self._connections.get(topic)
            if conn is None:
                raise BagError(f'write_block to undeclared topic {topic}: call add_topic')
            if not len(t_ns):
                return
            w = self._writer
            w.storage.write_block(conn, t_ns, payloads)
            w.counts[conn.id] += len(t_ns)
            w.min_timestamp = min(w.min_timestamp, int(np.min(t_ns)))
            w.max_timestamp = max(w.max_timestamp, int(np.max(t_ns)))

    def close(self) -> None:
        '''Finish the file (index, summary, metadata.yaml). Idempotent; see the class doc.'''
        if self._closed:
            return
        if getattr(self._local, 'depth', 0):  # a signal handler interrupting our own write
            self._close_pending = True
            return
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.close()

    def _locked(self, what: str):
        return _WriteGuard(self, what)

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 (interpreter shutdown: nothing left to report to)
            pass


class _WriteGuard:
    '''Serialises writes; marks this thread as writing so that a close() from a signal
    handler on it is deferred to the end of the write instead of corrupting it.'''

    def __init__(self, bag: BagWriter, what: str):
        self.bag, self.what = bag, what

    def __enter__(self):
        local = self.bag._local
        local.depth = getattr(local, 'depth', 0) + 1  # before the lock: see close()
        self.bag._lock.acquire()
        if self.bag._closed:
            self._leave()
            raise BagClosedError(f'{self.what} after close of {self.bag.path}')

    def _leave(self):
        self.bag._lock.release()
        self.bag._local.depth -= 1

    def __exit__(self, *exc):
        self._leave()
        if self.bag._close_pending:
            self.bag.close()
        return False


# -- reading ---------------------------------------------------------------------------------
def read_metadata(path: str | Path) -> dict[str, str]:
    '''The bag's custom_data as stored (str -> str; non-strings were JSON-encoded).

    ``path`` is a bag directory (its metadata.yaml) or a bare .mcap file (its ``rosbag2``
    metadata record, which rosbag2 and rosbags write at close).
    '''
    path = Path(path)
    load = YAML(typ='safe').load  # YAML 1.2, as rosbags writes it ('yes' stays a string)
    if path.is_dir():
        serialized = load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    else:
        from mcap.reader import make_reader

        with path.open('rb') as stream:
            records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
        serialized = load(records.get('rosbag2', {}).get('serialized_metadata', '{}'))
    return {str(k): str(v) for k, v in (serialized.get('custom_data') or {}).items()}


def _ensure_type(store, conn) -> bool:
    if conn.msgtype in store.types:
        return True
    try:  # a type this tree does not know: use the definition stored in the bag
        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        return True
    except Exception:  # noqa: BLE001 (an unreadable definition: skip the topic)
        return False


def iter_bag(path: str | Path, topics: Iterable[str] | None = None, store=None):
    '''Yield (topic, t_ns, msg) in log-time order; t_ns is the receive (log) time.'''
    store = store or typestore()
    with Reader(Path(path)) as reader:
        wanted = None if topics is None else set(topics)
        conns = [c for c in reader.connections
                 if (wanted is None or c.topic in wanted) and _ensure_type(store, c)]
        if not conns:
            return
        for conn, t_ns, data in reader.messages(connections=conns):
            yield conn.topic, t_ns, store.deserialize_cdr(data, conn.msgtype)


def read_bag(path: str | Path, topics: Iterable[str] | None = None,
             store=None) -> dict[str, list[tuple[int, Any]]]:
    '''{topic: [(t_ns, msg), ...]} in log-time order; requested topics absent are [].'''
    out: dict[str, list] = {t: [] for t in topics} if topics is not None else {}
    for topic, t_ns, msg in iter_bag(path, topics, store):
        out.setdefault(topic, []).append((t_ns, msg))
    return out


def topic_types(path: str | Path) -> dict[str, str]:
    '''{topic: msgtype} of a bag.'''
    with Reader(Path(path)) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


# -- columnar series -------------------------------------------------------------------------
def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def xyzrpy_from_position_quaternion(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    '''(N, 3) positions and (N, 4) quaternions [x, y, z, w] -> (N, 6) [x, y, z, rx, ry, rz].

    X-Y-Z fixed angles (R = Rz Ry Rx), as hexabio_kinematics.transforms; a zero quaternion
    gives NaN angles.
    '''
    angles = np.full((len(q), 3), np.nan)
    ok = np.linalg.norm(q, axis=1) > 0.0
    if ok.any():
        angles[ok] = Rotation.from_quat(q[ok]).as_euler('xyz')
    return np.concatenate([p, angles], axis=1)


def _vec(v) -> list[float]:
    return [v.x, v.y, v.z]


def _columns(msgs: list, fields: dict) -> dict[str, np.ndarray]:
    return {name: np.array([get(m) for m in msgs]) for name, get in fields.items()}


def _pose_series(msgs):
    p = np.array([_vec(m.pose.position) for m in msgs]).reshape(-1, 3)
    q = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                   m.pose.orientation.w] for m in msgs]).reshape(-1, 4)
    return {'xyzrpy': xyzrpy_from_position_quaternion(p, q), 'quaternion': q}


def _wrench_series(msgs):
    return {'wrench': np.array([_vec(m.wrench.force) + _vec(m.wrench.torque)
                                for m in msgs]).reshape(-1, 6)}


def _twist_series(msgs):
    return {'twist': np.array([_vec(m.twist.linear) + _vec(m.twist.angular)
                               for m in msgs]).reshape(-1, 6)}


def _plain_series(msgs):
    '''Every numeric, array and string field of a flat message (header left out).'''
    out = {}
    for name in type(msgs[0]).__dataclass_fields__:
        if name in ('header', '__msgtype__') or name.isupper():  # constants are not data
            continue
        first = getattr(msgs[0], name)
        if isinstance(first, (int, float, np.ndarray, str, bool)):
            out[name] = np.array([getattr(m, name) for m in msgs])
        elif hasattr(first, 'force') and hasattr(first, 'torque'):
            out[name] = np.array([_vec(getattr(m, name).force) + _vec(getattr(m, name).torque)
                                  for m in msgs])
    return out


_SERIES = {
    'geometry_msgs/msg/PoseStamped': _pose_series,
    'geometry_msgs/msg/WrenchStamped': _wrench_series,
    'geometry_msgs/msg/TwistStamped': _twist_series,
}


def series_of(msgtype: str, items: list[tuple[int, Any]]) -> dict[str, np.ndarray]:
    '''Columns of one topic's [(t_ns, msg)]: receive time 't' s and 't_ns', header stamp
    'stamp' s and 'stamp_ns', 'frame_id' (str, of the first message) and the fields (see
    read_series).'''
    msgs = [m for _, m in items]
    out = {'t_ns': np.array([t for t, _ in items], dtype=np.int64)}
    out['t'] = out['t_ns'] * 1e-9
    if msgs and hasattr(msgs[0], 'header'):
        out['stamp_ns'] = np.array([_stamp_ns(m) for m in msgs], dtype=np.int64)
        out['stamp'] = out['stamp_ns'] * 1e-9
        out['frame_id'] = msgs[0].header.frame_id
    if msgs:
        out.update(_SERIES.get(msgtype, _plain_series)(msgs))
    return out


def read_series(path: str | Path, topics: Iterable[str] | None = None,
                store=None) -> dict[str, dict[str, np.ndarray]]:
    '''Columnar arrays of a bag's topics: {topic: {column: array}}.

    Every topic has 't' (N,) receive time, s, and, for messages with a header, 'stamp' (N,)
    header stamp, s, and 'frame_id'; 't_ns' and 'stamp_ns' are the same times as int64 ns
    (float epoch seconds resolve only ~0.2 us: subtract in ns for relative times).
    PoseStamped adds 'xyzrpy' (N, 6) m/rad and 'quaternion' (N, 4) [x, y, z, w];
    WrenchStamped 'wrench' (N, 6) N, N*m; TwistStamped 'twist' (N, 6) m/s, rad/s; other
    messages (LegStates, LegCommands, TrialEvent, Fault, ...) one column per field
    ((N,) scalars or strings, (N, k) arrays; a geometry_msgs/Wrench field as (N, 6)).
    Requested topics absent from the bag are left out.
    '''
    types = topic_types(path)
    data = read_bag(path, topics, store)
    return {topic: series_of(types[topic], items) for topic, items in data.items()
            if topic in types}
