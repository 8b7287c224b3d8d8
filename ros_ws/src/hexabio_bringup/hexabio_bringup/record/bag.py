"""Trial bags: rosbag2 (version 9, MCAP storage) written and read with rosbags, no rclpy.

A bag is a directory holding ``<name>.mcap`` and ``metadata.yaml``; rosbag2 (``ros2 bag``),
the ``mcap`` package and rosbags all read it. A long recording may be split into files
(``BagWriter.split``): ``<name>_0.mcap``, ``<name>_1.mcap`` ..., in time order, all listed in
metadata.yaml (rosbag2's own split bags). Trial metadata goes into the bag's
``custom_data`` (string -> string). Times: the bag's log time is the receive time (ns); a
message's ``header.stamp`` is when its data was valid. Series are in s and SI units.

A crash-safe bag (``BagWriter(chunk_duration=...)``, the recorder's) closes a chunk after
``chunk_duration`` s of log time and hands it to the OS at once, and writes its custom_data
up front: a writer killed mid-recording leaves an MCAP without summary or metadata.yaml
whose complete chunks ``bag_recovery.recover_bag`` (``hexabio bag recover``) makes a bag of.
"""
from __future__ import annotations

from functools import lru_cache
from importlib.metadata import version
from io import StringIO
import json
import os
from pathlib import Path
import struct
import threading
from typing import Any, Iterable
import zlib

from mcap.reader import make_reader
import numpy as np
from rosbags.interfaces import (
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from ruamel.yaml import YAML
from scipy.spatial.transform import Rotation

from hexabio_core.streams import TOPICS

MSG_PACKAGE = 'hexabio_msgs'
# The ROS distribution whose message definitions (typestore) the bags are written with: in
# metadata.yaml's ros_distro, where rosbags' Writer puts 'rosbags'.
ROS_DISTRO = 'jazzy'
# The MCAP metadata record of a crash-safe bag that holds its custom_data from the start
# (rosbag2's own 'rosbag2' record is written at close only).
CUSTOM_DATA_RECORD = 'hexabio_custom_data'


def _discovered_qos(durability: QosDurability) -> Qos:
    # as DDS discovery reports a publisher (what the recorder stores, as rosbag2 does):
    # reliability and durability; history and depth unknown, durations infinite
    never = QosTime(*divmod(2**63 - 1, 1_000_000_000))
    return Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, durability, never, never,
               QosLiveliness.AUTOMATIC, never, False)


# the lockstep graph's publishers (hexabio_core.nodes.common: QOS_STREAM_LOCKSTEP for
# the streams, QOS_EVENTS for events and faults), as its recorder finds them
_QOS_STREAM = _discovered_qos(QosDurability.TRANSIENT_LOCAL)
_QOS_EVENTS = _discovered_qos(QosDurability.VOLATILE)
_EVENT_TOPICS = frozenset({TOPICS['trial_events'], TOPICS['faults']})


def graph_offered_qos(topic: str) -> list[Qos]:
    """The offered_qos_profiles the lockstep graph's recorder stores for a topic.

    For bags written without a graph (the offline runner's): one publisher, as DDS
    discovery reports it (reliable; history and depth unknown, durations infinite).

    Parameters
    ----------
    topic : str
        The topic's full name.

    Returns
    -------
    list of rosbags.interfaces.Qos
        One profile: volatile for the trial events and the faults, transient_local for the
        streams.
    """
    return [_QOS_EVENTS if topic in _EVENT_TOPICS else _QOS_STREAM]


class BagError(RuntimeError):
    """A bag cannot be written or read as asked."""


class BagClosedError(BagError):
    """A write to a BagWriter after close()."""


# -- types -----------------------------------------------------------------------------------
def msg_dir() -> Path:
    """Directory of the hexabio_msgs .msg files.

    The installed package's share directory (ament index) when ament_index_python imports
    and AMENT_PREFIX_PATH is set; else the source tree ``ros_ws/src/hexabio_msgs/msg`` found
    from this file (in the source tree or in a colcon install space of the workspace).

    Returns
    -------
    Path
        A directory that holds .msg files.

    Raises
    ------
    BagError
        No such directory is found.
    """
    if os.environ.get('AMENT_PREFIX_PATH'):
        try:  # on use: without the ament index the source tree's msg directory serves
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
    """The rosbags Jazzy typestore with every hexabio_msgs message registered (cached).

    Parameters
    ----------
    directory : str or Path, optional
        The .msg files' directory (default: msg_dir()).

    Returns
    -------
    rosbags.typesys.store.Typestore
        The typestore; one per directory, shared (types a bag defines may be registered
        into it when read).

    Raises
    ------
    BagError
        No directory given and msg_dir() finds none.
    """
    return _typestore(str(Path(directory) if directory else msg_dir()))


# -- writing ---------------------------------------------------------------------------------
# The MCAP file is written by _McapStorage below, plugged into rosbags' rosbag2 Writer, which
# keeps the rosbag2 layer: connections, type definitions and hashes, QoS, custom_data and
# metadata.yaml (and the same YAML in the file's 'rosbag2' metadata record). _McapStorage
# writes the records rosbags' McapWriter writes, in the same order and chunking, so the file
# is the one rosbags writes, byte for byte (tests/test_bag_writer.py compares them); it only
# does the work differently: a message is one struct call into a bytearray, a block of
# fixed-size messages is one numpy record array written to the file as it is, and a message
# index is one array. Measured (60 000 messages of ~100 bytes): rosbags' Writer.write
# 2.7 us per message (BytesIO and int.to_bytes calls), BagWriter.write_raw 1.5 us; a demo
# trial's 301 531 messages in blocks: 0.14 s in all, encoding and close included.
MCAP_MAGIC = b'\x89MCAP0\r\n'  # MCAP's records: https://mcap.dev/spec
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 7, 8, 11, 12
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 13, 14, 15
_RECORD = struct.Struct('<BQ')  # opcode, record length
# a Message record up to its payload: opcode, length, channel, sequence (0, as rosbags), log
# time, publish time (the log time, as rosbags)
_MESSAGE = struct.Struct('<BQHIQQ')
_CHUNK_LIMIT = 2**20  # bytes: a chunk closes after the message that takes it past (rosbags')
_NO_TIME = 2**63 - 1  # start time of a chunk without messages (rosbags')
_NO_SPAN = 2**64      # chunk_span_ns without a time bound: never reached


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack('<I', len(data)) + data


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


@lru_cache(maxsize=None)
def _message_dtype(size: int) -> np.dtype:
    """_MESSAGE and a payload of ``size`` bytes as a packed numpy record."""
    return np.dtype([('head', 'u1', (15,)), ('log_time', '<u8'), ('publish_time', '<u8'),
                     ('data', 'u1', (size,))])


def _message_records(n: int, size: int) -> np.ndarray:
    """A block of n MCAP Message records (zeros) whose ``data``, (n, size) uint8, takes payloads.

    _McapStorage.write_records fills in the rest.
    """
    return np.zeros(n, dtype=_message_dtype(size))  # fresh pages: zeroed for free


class _ChannelIndex:
    """One channel's (log time, offset in the chunk) pairs in a chunk: a Message Index."""

    __slots__ = ('blocks', 'pending')

    def __init__(self):
        self.blocks: list[np.ndarray] = []  # (m, 2) uint64
        self.pending: list[int] = []        # t, offset, t, offset, ... of single messages

    def add_block(self, t_ns: np.ndarray, offsets: np.ndarray) -> None:
        self._flush()
        block = np.empty((len(t_ns), 2), dtype='<u8')
        block[:, 0], block[:, 1] = t_ns, offsets
        self.blocks.append(block)

    def _flush(self) -> None:
        if self.pending:
            self.blocks.append(np.array(self.pending, dtype='<u8'))
            self.pending = []

    def tobytes(self) -> bytes:
        self._flush()
        return b''.join(b.tobytes() for b in self.blocks)


class _Chunk:
    """The chunk being filled: its records as buffers in file order, its message indexes."""

    __slots__ = ('start', 'end', 'size', 'parts', 'tail', 'index')

    def __init__(self):
        self.start, self.end, self.size = _NO_TIME, 0, 0
        self.parts: list = []        # bytes-like, in order; then tail
        self.tail = bytearray()      # records written one by one since the last block
        self.index: dict[int, _ChannelIndex] = {}  # by first message in this chunk

    def append(self, record: bytes) -> None:
        self.tail += record
        self.size += len(record)


class _McapStorage:
    """rosbags' StorageWriter for MCAP (rosbags.rosbag2.Writer.STORAGE_PLUGINS), fast.

    Writes ``<bag>/<bag name>.mcap`` uncompressed, as rosbags' McapWriter does by default
    (measured on a demo trial's 47 MiB: lz4 would cost ~50 ms and zstd ~85 ms, more than
    the ~20 ms the whole file takes to write). ``write`` takes one message, ``write_records``
    n messages of one channel at once (_message_records). The per-channel counts and the
    time range are kept here (``counts``, ``time_range``, per file; ``bag_counts``,
    ``bag_time_range`` over the files): _Rosbag2Writer hands them to rosbags' Writer at close,
    for metadata.yaml. ``split`` finishes the file and goes on in the next.

    Crash safety (``chunk_span_ns``, ``sync``, ``write_custom_data``; BagWriter sets them):
    a chunk also closes after the message that makes it span more than ``chunk_span_ns`` of
    log time, and every closed chunk goes to the OS at once (os.fsync too with ``sync``).
    """

    def __init__(self, path: Path, compression) -> None:
        if compression != CompressionMode.NONE:  # BagWriter bypasses Writer.write, which
            # compresses messages; chunk compression is not implemented (nor needed: above)
            raise BagError(f'bag compression {compression!r} is not implemented')
        self._dir = path
        self.path = path / f'{path.name}.mcap'
        self._schemas: dict[str, tuple[int, bytes]] = {}  # msgtype -> (id, record)
        self._channels: list[bytes] = []
        self.counts: dict[int, int] = {}
        self.files: list[dict] = []  # the finished files of a split bag (rosbag2's 'files')
        self._earlier_counts: dict[int, int] = {}
        self._earlier_range = [_NO_TIME, 0]
        self.chunk_span_ns = _NO_SPAN
        self.sync = False
        self._custom_data: dict[str, str] | None = None
        self._open_file()

    def _open_file(self) -> None:
        self._file = self.path.open('xb')
        self._file.write(MCAP_MAGIC + _record(OP_HEADER, _string('ros2')
                                          + _string(f'rosbags-{version("rosbags")}')))
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._time_range = [_NO_TIME, 0]  # of the closed chunks
        self._chunk = _Chunk()
        if self._custom_data is not None:
            self._write_metadata(CUSTOM_DATA_RECORD, self._custom_data)

    def _write_metadata(self, name: str, entries: dict[str, str]) -> None:
        """Write a Metadata record and keep its Metadata Index for the summary.

        It lands between chunks: the open chunk is still in memory.
        """
        f = self._file
        body = b''.join(_string(k) + _string(v) for k, v in entries.items())
        start = f.tell()
        f.write(_record(OP_METADATA, _string(name) + struct.pack('<I', len(body)) + body))
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, struct.pack(
            '<QQ', start, f.tell() - start) + _string(name)))

    def write_custom_data(self, custom_data: dict[str, str]) -> None:
        """Write the custom_data as it is now in a CUSTOM_DATA_RECORD, at once.

        Also at the start of every later file: recovery finds the newest.
        """
        self._custom_data = dict(custom_data)
        self._write_metadata(CUSTOM_DATA_RECORD, self._custom_data)
        self._to_os()

    def flush(self) -> None:
        """Close the open chunk (if it holds any record) and hand the file to the OS."""
        if self._chunk.size:
            self._close_chunk()
        self._to_os()

    def _to_os(self) -> None:
        self._file.flush()
        if self.sync:
            os.fsync(self._file.fileno())

    def add_msgtype(self, connection) -> None:
        encoding = 'ros2msg' if connection.msgdef.format == MessageDefinitionFormat.MSG \
            else 'ros2idl'
        sid = len(self._schemas) + 1
        record = _record(OP_SCHEMA, struct.pack('<H', sid) + _string(connection.msgtype)
                         + _string(encoding) + _string(connection.msgdef.data))
        self._schemas[connection.msgtype] = (sid, record)
        self._chunk.append(record)

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        metadata = _string('offered_qos_profiles') + _string(offered_qos_profiles)
        record = _record(OP_CHANNEL, struct.pack('<HH', connection.id,
                                                  self._schemas[connection.msgtype][0])
                         + _string(connection.topic)
                         + _string(connection.ext.serialization_format)
                         + struct.pack('<I', len(metadata)) + metadata)
        self._channels.append(record)
        self.counts[connection.id] = 0
        self._chunk.append(record)

    def write(self, connection, timestamp: int, data: bytes | memoryview) -> None:
        """One message: timestamp int ns (log and publish time), data its bytes."""
        chunk = self._chunk
        cid = connection.id
        size = len(data) if type(data) is bytes else memoryview(data).nbytes
        record = _MESSAGE.pack(OP_MESSAGE, _MESSAGE.size - 9 + size, cid, 0, timestamp,
                               timestamp)  # struct.error if a time is not a uint64
        index = chunk.index.get(cid)
        if index is None:
            index = chunk.index[cid] = _ChannelIndex()
        index.pending += (timestamp, chunk.size)
        chunk.tail += record
        chunk.tail += data
        chunk.size += _MESSAGE.size + size
        if timestamp < chunk.start:
            chunk.start = timestamp
        if timestamp > chunk.end:
            chunk.end = timestamp
        self.counts[cid] += 1
        if chunk.size > _CHUNK_LIMIT or chunk.end - chunk.start > self.chunk_span_ns:
            self._close_chunk()

    def write_records(self, connection, t_ns: np.ndarray, records: np.ndarray) -> None:
        """Write n messages of one channel at once, as n write() calls would.

        t_ns (n,) int ns, records (n,) from _message_records with their payloads in (the
        rest is filled in here).
        """
        n = len(records)
        t = np.asarray(t_ns, dtype=np.int64).reshape(n)
        if n and t.min() < 0:
            raise BagError(f'{connection.topic}: log time {int(t.min())} ns before the epoch')
        cid = connection.id
        step = records.itemsize
        records['head'] = np.frombuffer(_MESSAGE.pack(OP_MESSAGE, step - 9, cid, 0, 0, 0),
                                        dtype=np.uint8)[:15]
        records['log_time'] = records['publish_time'] = t
        a = 0
        while a < n:
            chunk = self._chunk
            # as many as write() would put in this chunk: up to the first past the limit
            m = min(n - a, max(0, _CHUNK_LIMIT - chunk.size) // step + 1)
            if self.chunk_span_ns != _NO_SPAN:  # and up to the first past the time bound
                tm = t[a:a + m]
                span = (np.maximum.accumulate(np.maximum(tm, chunk.end))
                        - np.minimum.accumulate(np.minimum(tm, chunk.start)))
                over = np.flatnonzero(span > self.chunk_span_ns)
                if over.size:
                    m = int(over[0]) + 1
            tm = t[a:a + m]
            index = chunk.index.get(cid)
            if index is None:
                index = chunk.index[cid] = _ChannelIndex()
            index.add_block(tm, chunk.size + step * np.arange(m))
            if chunk.tail:
                chunk.parts.append(chunk.tail)
                chunk.tail = bytearray()
            chunk.parts.append(records[a:a + m])
            chunk.size += step * m
            chunk.start = min(chunk.start, int(tm.min()))
            chunk.end = max(chunk.end, int(tm.max()))
            self.counts[cid] += m
            if chunk.size > _CHUNK_LIMIT or chunk.end - chunk.start > self.chunk_span_ns:
                self._close_chunk()
            a += m

    def time_range(self) -> tuple[int, int]:
        """(first, last) log time written to this file, ns; (2**63 - 1, 0) before any."""
        return (min(self._time_range[0], self._chunk.start),
                max(self._time_range[1], self._chunk.end))

    def bag_time_range(self) -> tuple[int, int]:
        """(first, last) log time written to the bag's files, ns."""
        first, last = self.time_range()
        return min(first, self._earlier_range[0]), max(last, self._earlier_range[1])

    def bag_counts(self) -> dict[int, int]:
        """Messages written per channel id, over the bag's files."""
        return {cid: n + self._earlier_counts.get(cid, 0) for cid, n in self.counts.items()}

    def size(self) -> int:
        """Bytes of this file so far (the open chunk included)."""
        return self._file.tell() + self._chunk.size

    def split(self) -> None:
        """Finish this file and go on in the next, ``<name>_<i>.mcap``.

        This file gets its summary and footer, no rosbag2 metadata record; the next repeats
        the schemas and channels; the first file becomes ``<name>_0.mcap``. Nothing to do
        while this file holds no message.
        """
        if not any(self.counts.values()):
            return
        self._finish(None)
        if not self.files:
            first = self._dir / f'{self._dir.name}_0.mcap'
            self.path.rename(first)
            self.path = first
        self.files.append(self._file_info())
        for cid, n in self.counts.items():
            self._earlier_counts[cid] = self._earlier_counts.get(cid, 0) + n
        self._earlier_range = list(self.bag_time_range())
        self.counts = dict.fromkeys(self.counts, 0)
        self.path = self._dir / f'{self._dir.name}_{len(self.files)}.mcap'
        self._open_file()
        for _, record in self._schemas.values():
            self._chunk.append(record)
        for record in self._channels:
            self._chunk.append(record)

    def _file_info(self) -> dict:
        first, last = self.time_range()
        first = min(first, last)
        return {'path': self.path.name, 'starting_time': {'nanoseconds_since_epoch': first},
                'duration': {'nanoseconds': last - first},
                'message_count': sum(self.counts.values())}

    def bag_files(self, info: dict) -> None:
        """A split bag's files into rosbag2 metadata ``info`` (rosbags' Writer lists one)."""
        if self.files:
            files = self.files + [self._file_info()]
            info['relative_file_paths'] = [f['path'] for f in files]
            info['files'] = files

    def _close_chunk(self) -> None:
        chunk, f = self._chunk, self._file
        if chunk.tail:
            chunk.parts.append(chunk.tail)
        crc = 0  # no crc, as rosbags; a crash-safe bag's lets recovery find a torn chunk
        if self.chunk_span_ns != _NO_SPAN:  # (~0.1 ms per 100 ms chunk at 1 kHz x 14)
            for part in chunk.parts:
                crc = zlib.crc32(part, crc)
        head = struct.pack('<QQQI', chunk.start, chunk.end, chunk.size, crc) + _string('') \
            + struct.pack('<Q', chunk.size)  # no compression, as rosbags
        chunk_start = f.tell()
        f.write(_RECORD.pack(OP_CHUNK, len(head) + chunk.size) + head)
        for part in chunk.parts:
            f.write(part)
        chunk_end = f.tell()
        offsets = []
        for cid, index in chunk.index.items():
            offsets.append(struct.pack('<HQ', cid, f.tell()))
            data = index.tobytes()
            f.write(_record(OP_MESSAGE_INDEX, struct.pack('<HI', cid, len(data)) + data))
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, (
            struct.pack('<QQQQI', chunk.start, chunk.end, chunk_start, chunk_end - chunk_start,
                        10 * len(offsets)) + b''.join(offsets)
            + struct.pack('<Q', f.tell() - chunk_end) + _string('')
            + struct.pack('<QQ', chunk.size, chunk.size))))
        self._time_range = list(self.time_range())
        self._chunk = _Chunk()
        if self.chunk_span_ns != _NO_SPAN:
            self._to_os()

    def close(self, version: int, metadata: str) -> None:
        """Finish the file as rosbags does; ``metadata`` is rosbag2's YAML.

        The last chunk, the metadata record, the summary (schemas, channels, chunk indexes,
        metadata index, statistics), summary offsets and the footer.
        """
        del version  # rosbags writes the same MCAP for rosbag2 v8 and v9
        info = _safe_yaml().load(metadata)
        info['ros_distro'] = ROS_DISTRO
        self.bag_files(info)  # a split bag: the record lists all its files
        self._finish(_yaml_text(info).strip())

    def _finish(self, metadata: str | None) -> None:
        if self._chunk.size:
            self._close_chunk()
        f = self._file
        if metadata is not None:
            metadata_start = f.tell()
            entry = _string('serialized_metadata') + _string(metadata)
            f.write(_record(OP_METADATA, _string('rosbag2') + struct.pack('<I', len(entry))
                            + entry))
            metadata_end = f.tell()
        f.write(_record(OP_DATA_END, struct.pack('<I', 0)))
        groups = []  # (opcode, start, end) of the summary's record groups
        for opcode, records in ((OP_SCHEMA, [r for _, r in self._schemas.values()]),
                                (OP_CHANNEL, self._channels),
                                (OP_CHUNK_INDEX, self._chunk_indexes)):
            start = f.tell()
            f.write(b''.join(records))
            groups.append((opcode, start, f.tell()))
        summary_start = groups[0][1]
        start = f.tell()
        f.write(b''.join(self._metadata_indexes))
        if metadata is not None:
            f.write(_record(OP_METADATA_INDEX, struct.pack('<QQ', metadata_start,
                                                            metadata_end - metadata_start)
                            + _string('rosbag2')))
        groups.append((OP_METADATA_INDEX, start, f.tell()))
        first, last = self.time_range()
        start = f.tell()
        f.write(_record(OP_STATISTICS, struct.pack(
            '<QHIIIIQQI', sum(self.counts.values()), len(self._schemas), len(self._channels),
            0, len(self._metadata_indexes) + int(metadata is not None),
            len(self._chunk_indexes), first, last,
            10 * len(self.counts))
            + b''.join(struct.pack('<HQ', cid, n) for cid, n in sorted(self.counts.items()))))
        groups.append((OP_STATISTICS, start, f.tell()))
        offsets_start = f.tell()
        f.write(b''.join(_record(OP_SUMMARY_OFFSET, struct.pack('<BQQ', op, a, b - a))
                         for op, a, b in groups if b != a))
        f.write(_record(OP_FOOTER, struct.pack('<QQI', summary_start, offsets_start, 0))
                + MCAP_MAGIC)
        f.close()

    def abort(self) -> None:
        """Close the file as it is (no summary: readers may refuse it)."""
        self._file.close()


class _Rosbag2Writer(Writer):
    """The rosbags rosbag2 writer on _McapStorage.

    BagWriter writes messages to the storage itself, so the counts and time range reach the
    writer at close (metadata.yaml).
    """

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapStorage}

    def close(self) -> None:
        storage = self.storage
        if isinstance(storage, _McapStorage):
            self.counts.update(storage.bag_counts())
            self.min_timestamp, self.max_timestamp = storage.bag_time_range()
        super().close()
        if isinstance(storage, _McapStorage):  # the distro; a split bag lists every file
            doc = _safe_yaml().load(self.metapath.read_text())
            doc['rosbag2_bagfile_information']['ros_distro'] = ROS_DISTRO
            storage.bag_files(doc['rosbag2_bagfile_information'])
            tmp = self.metapath.with_suffix('.yaml.tmp')
            tmp.write_text(_yaml_text(doc), 'utf8')
            tmp.replace(self.metapath)


def _safe_yaml() -> YAML:
    return YAML(typ='safe')


def _yaml_text(doc: dict) -> str:
    """YAML as rosbags' Writer dumps metadata (safe, block style)."""
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    out = StringIO()
    yaml.dump(doc, out)
    return out.getvalue()


def _custom_value(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


class BagWriter:
    """Write a rosbag2 v9 MCAP bag; ``metadata`` goes into custom_data.

    ``write`` serializes a rosbags message object (CDR); ``write_raw`` takes CDR bytes, e.g.
    from rclpy's ``serialize_message`` (the two are interchangeable); ``write_block``
    (payload arrays) and ``write_columns`` (cdr.FixedLayout columns) write n fixed-size
    messages of a topic at once, the same bytes as n write_raw calls. Times are int ns (log
    time).

    ``close()`` is idempotent and may be called from a signal handler or another thread:
    when it interrupts a write in progress on the same thread it is deferred until that write
    returns, so everything written before close is in the file. Writes after close raise
    BagClosedError. The context manager closes (never aborts), also on an exception.

    ``chunk_duration`` makes the bag crash-safe: a chunk also closes once it spans more than
    that, and goes to the OS at once (``fsync``: to the disk too); the custom_data is written
    at open (and again by each set_metadata); ``flush()`` writes the open chunk out. A
    writer killed then loses at most the open chunk: ``hexabio bag recover`` makes a bag of
    the rest.

    Parameters
    ----------
    path : str or Path
        The bag directory; it must not exist yet.
    metadata : dict of str to Any, optional
        The custom_data; values that are not str are JSON-encoded.
    store : rosbags typestore, optional
        The message definitions (default: typestore()).
    chunk_duration : float, optional
        s of log time a chunk may span (crash-safe); None: chunks of 1 MiB only, rosbags'
        file byte for byte.
    fsync : bool, optional
        With chunk_duration: os.fsync every closed chunk.

    Attributes
    ----------
    path : Path
        The bag directory.

    Raises
    ------
    BagError
        chunk_duration not a positive number of s (below 1e9).
    """

    def __init__(self, path: str | Path, metadata: dict[str, Any] | None = None,
                 store=None, chunk_duration: float | None = None, fsync: bool = False):
        self.path = Path(path)
        if chunk_duration is not None and not 0.0 < chunk_duration < 1e9:
            raise BagError(f'chunk_duration must be a positive number of s, got '
                           f'{chunk_duration!r}')
        self._store = store or typestore()
        self._writer = _Rosbag2Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (metadata or {}).items():
            self._writer.set_custom_data(str(key), _custom_value(value))
        self._writer.open()
        self._storage: _McapStorage = self._writer.storage
        if chunk_duration is not None:
            self._storage.chunk_span_ns = int(round(chunk_duration * 1e9))
            self._storage.sync = bool(fsync)
            self._storage.write_custom_data(self._writer.custom_data)
        self._connections: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._local = threading.local()
        self._close_pending = False
        self._closed = False

    @property
    def closed(self) -> bool:
        """The bag is closed: close() has finished it (or is finishing it)."""
        return self._closed

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        counts = self._storage.bag_counts()
        return {t: counts[c.id] for t, c in self._connections.items()}

    @property
    def file_size(self) -> int:
        """Bytes written to the current file of the bag so far."""
        return self._storage.size()

    @property
    def files(self) -> list[Path]:
        """The bag's MCAP files so far, in time order."""
        st = self._storage
        return [self.path / f['path'] for f in st.files] + [st.path]

    def split(self) -> None:
        """Finish the current file and write on into the next.

        A split bag: each file holds the messages written between two splits (split between
        messages of increasing time for a bag read in time order). No-op while the file
        holds no message.

        Raises
        ------
        BagClosedError
            After close.
        """
        with self._locked('split'):
            self._storage.split()

    def set_metadata(self, key: str, value: Any) -> None:
        """Add or replace a custom_data entry (written at close; a crash-safe bag's now).

        Parameters
        ----------
        key : str
            The entry's name.
        value : Any
            Its value; not a str: JSON-encoded.

        Raises
        ------
        BagClosedError
            After close.
        """
        with self._locked('set_metadata'):
            self._writer.set_custom_data(str(key), _custom_value(value))
            if self._storage.chunk_span_ns != _NO_SPAN:
                self._storage.write_custom_data(self._writer.custom_data)

    def flush(self) -> None:
        """Write the open chunk out and hand the file to the OS (os.fsync with ``fsync``).

        What was written so far then survives the writer being killed.

        Raises
        ------
        BagClosedError
            After close.
        """
        with self._locked('flush'):
            self._storage.flush()

    def add_topic(self, name: str, msgtype: str, offered_qos_profiles=()) -> None:
        """Declare a topic; again with the same type is a no-op.

        Parameters
        ----------
        name : str
            The topic's full name.
        msgtype : str
            Its message type, e.g. 'hexabio_msgs/msg/LegStates'.
        offered_qos_profiles : sequence of rosbags.interfaces.Qos, optional
            Its publishers' QoS, as rosbag2 stores them (e.g. graph_offered_qos).

        Raises
        ------
        BagError
            The topic is declared with another type, or the type is not in the typestore.
        BagClosedError
            After close.
        """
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
        """Serialize and write a rosbags message; declares the topic on first use.

        Parameters
        ----------
        topic : str
            The topic.
        t_ns : int
            Log time, ns.
        msg : Any
            A message object of the typestore.

        Raises
        ------
        BagError
            The topic has another type, or the log time is not in [0, 2**64) ns.
        BagClosedError
            After close.
        """
        data = self._store.serialize_cdr(msg, msg.__msgtype__)
        with self._locked('write'):
            self._write(self._add(topic, msg.__msgtype__), t_ns, data)

    def write_raw(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Write CDR bytes to a topic declared with add_topic.

        Parameters
        ----------
        topic : str
            The topic.
        t_ns : int
            Log time, ns.
        data : bytes or memoryview
            The CDR message, encapsulation header included.

        Raises
        ------
        BagError
            The topic is not declared, or the log time is not in [0, 2**64) ns.
        BagClosedError
            After close.
        """
        with self._locked('write_raw'):
            conn = self._connections.get(topic)
            if conn is None:
                raise BagError(f'write_raw to undeclared topic {topic}: call add_topic')
            self._write(conn, t_ns, data)

    def _write(self, conn, t_ns: int, data) -> None:
        try:
            self._storage.write(conn, int(t_ns), data)
        except struct.error:
            raise BagError(f'{conn.topic}: log time {t_ns!r} ns is not in [0, 2**64) ns') \
                from None

    def write_block(self, topic: str, t_ns: np.ndarray, payloads: np.ndarray) -> None:
        """Write n fixed-size messages of a declared topic at once.

        Parameters
        ----------
        topic : str
            The topic.
        t_ns : (n,) ndarray of int
            Log times, ns.
        payloads : (n, size) ndarray of uint8
            The CDR messages, encapsulation header included.

        Raises
        ------
        BagError
            The topic is not declared, payloads not (n, size) uint8, or a log time before
            the epoch.
        BagClosedError
            After close.
        """
        with self._locked('write_block'):
            conn = self._connections.get(topic)
            if conn is None:
                raise BagError(f'write_block to undeclared topic {topic}: call add_topic')
            payloads = np.asarray(payloads)
            if payloads.dtype != np.uint8 or payloads.ndim != 2 \
                    or len(payloads) != len(t_ns):
                raise BagError(f'write_block to {topic}: payloads must be ({len(t_ns)}, size) '
                               f'uint8, not {payloads.shape} {payloads.dtype}')
            records = _message_records(len(payloads), payloads.shape[1])
            records['data'] = payloads
            self._storage.write_records(conn, t_ns, records)

    def write_columns(self, topic: str, t_ns: np.ndarray, layout,
                      columns: dict[str, np.ndarray]) -> None:
        """Write n messages of a declared topic from columns.

        The bytes of write_block(topic, t_ns, layout.encode_rows(columns)), encoded straight
        into the file's records.

        Parameters
        ----------
        topic : str
            The topic.
        t_ns : (n,) ndarray of int
            Log times, ns.
        layout : cdr.FixedLayout
            The topic's layout.
        columns : dict of str to ndarray
            Field path to (n,) or (n, k) values (see FixedLayout.encode_rows).

        Raises
        ------
        BagError
            The topic is not declared or the layout is of another type, or a log time
            before the epoch.
        KeyError
            A field of the layout has no column.
        BagClosedError
            After close.
        """
        with self._locked('write_columns'):
            conn = self._connections.get(topic)
            if conn is None:
                raise BagError(f'write_columns to undeclared topic {topic}: call add_topic')
            if layout.msgtype != conn.msgtype:
                raise BagError(f'write_columns to {topic} ({conn.msgtype}) with a layout of '
                               f'{layout.msgtype}')
            records = _message_records(len(t_ns), 4 + layout.size)
            layout.encode_rows(columns, out=records['data'])
            self._storage.write_records(conn, t_ns, records)

    def close(self) -> None:
        """Finish the file (index, summary, metadata.yaml). Idempotent; see the class doc."""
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
    """Serialises writes; marks this thread as writing.

    A close() from a signal handler on this thread is then deferred to the end of the write
    instead of corrupting it.
    """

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
    """The bag's custom_data as stored (str -> str; non-strings were JSON-encoded).

    Parameters
    ----------
    path : str or Path
        A bag directory (its metadata.yaml is read) or a bare .mcap file (its ``rosbag2``
        metadata record, which rosbag2 and rosbags write at close).

    Returns
    -------
    dict of str to str
        The custom_data; {} when there is none (or the file has no rosbag2 record).

    Raises
    ------
    OSError
        The bag directory has no metadata.yaml, or the file cannot be opened.
    """
    path = Path(path)
    load = YAML(typ='safe').load  # YAML 1.2, as rosbags writes it ('yes' stays a string)
    if path.is_dir():
        serialized = load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    else:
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
    """Read a bag's messages in log-time order.

    A type the typestore does not know is registered from the definition stored in the
    bag; a topic whose definition cannot be read is skipped.

    Parameters
    ----------
    path : str or Path
        The bag directory.
    topics : iterable of str, optional
        The topics to read (default: all).
    store : rosbags typestore, optional
        The message definitions (default: typestore()).

    Yields
    ------
    tuple of (str, int, Any)
        (topic, t_ns, msg): t_ns the receive (log) time, ns; msg the deserialized message.
    """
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
    """Read a bag's messages into lists per topic, in log-time order.

    Parameters
    ----------
    path : str or Path
        The bag directory.
    topics : iterable of str, optional
        The topics to read (default: all).
    store : rosbags typestore, optional
        The message definitions (default: typestore()).

    Returns
    -------
    dict of str to list of tuple of (int, Any)
        Topic to [(t_ns, msg), ...] (iter_bag's); requested topics absent are [].
    """
    out: dict[str, list] = {t: [] for t in topics} if topics is not None else {}
    for topic, t_ns, msg in iter_bag(path, topics, store):
        out.setdefault(topic, []).append((t_ns, msg))
    return out


def topic_types(path: str | Path) -> dict[str, str]:
    """The message type of every topic of a bag.

    Parameters
    ----------
    path : str or Path
        The bag directory.

    Returns
    -------
    dict of str to str
        Topic to its message type.
    """
    with Reader(Path(path)) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


# -- columnar series -------------------------------------------------------------------------
def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def xyzrpy_from_position_quaternion(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 3) positions and (N, 4) quaternions [x, y, z, w] -> (N, 6) [x, y, z, rx, ry, rz].

    X-Y-Z fixed angles (R = Rz Ry Rx), as hexabio_kinematics.transforms.

    Parameters
    ----------
    p : (N, 3) ndarray
        Positions, m.
    q : (N, 4) ndarray
        Orientations as quaternions [x, y, z, w] (normalised by the conversion).

    Returns
    -------
    (N, 6) ndarray
        The poses, m and rad; a zero quaternion gives NaN angles.
    """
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
    """Every numeric, array and string field of a flat message (header left out)."""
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
    """Columns of one topic's messages.

    Parameters
    ----------
    msgtype : str
        The topic's message type.
    items : list of tuple of (int, Any)
        [(t_ns, msg), ...], as read_bag's.

    Returns
    -------
    dict of str to ndarray
        Receive time 't' s and 't_ns'; for messages with a header, its stamp 'stamp' s and
        'stamp_ns' and 'frame_id' (str, of the first message); and the fields (see
        read_series).
    """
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
    """Columnar arrays of a bag's topics.

    Every topic has 't' (N,) receive time, s, and, for messages with a header, 'stamp' (N,)
    header stamp, s, and 'frame_id'; 't_ns' and 'stamp_ns' are the same times as int64 ns
    (float epoch seconds resolve only ~0.2 us: subtract in ns for relative times).
    PoseStamped adds 'xyzrpy' (N, 6) m/rad and 'quaternion' (N, 4) [x, y, z, w];
    WrenchStamped 'wrench' (N, 6) N, N*m; TwistStamped 'twist' (N, 6) m/s, rad/s; other
    messages (LegStates, LegCommands, TrialEvent, Fault, ...) one column per field
    ((N,) scalars or strings, (N, k) arrays; a geometry_msgs/Wrench field as (N, 6)).

    Parameters
    ----------
    path : str or Path
        The bag directory.
    topics : iterable of str, optional
        The topics to read (default: all).
    store : rosbags typestore, optional
        The message definitions (default: typestore()).

    Returns
    -------
    dict of str to dict of str to ndarray
        Topic to its columns (series_of); requested topics absent from the bag are left
        out.
    """
    types = topic_types(path)
    data = read_bag(path, topics, store)
    return {topic: series_of(types[topic], items) for topic, items in data.items()
            if topic in types}
