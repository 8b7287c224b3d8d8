"""Recovery of an unfinished bag: the MCAP a killed writer left made a complete bag again.

The MCAP a killed writer leaves has no summary, footer or metadata.yaml; this makes a
complete rosbag2 bag of it again. No rclpy.

``scan_mcap`` reads a file's records from its magic on and keeps every intact one: a chunk
is kept when its record is whole, its CRC (when it has one) matches and its records parse;
the scan stops at the first record that is cut off or does not parse (a killed writer
leaves a cut, a lost disk cache a corrupt tail). ``recover_bag`` writes the kept messages
(their log times and bytes as recorded) with BagWriter into a complete bag of the same
name: its channels' offered_qos_profiles and types as recorded, the custom_data from the
file (a crash-safe bag writes it up front: bag.CUSTOM_DATA_RECORD), message counts and
duration in metadata.yaml; the unfinished files are kept beside it as ``<file>.orig``. It
returns what was recovered and what was lost: the last recovered log time, the bytes
after it and the log time span they or the caller's ``end_time_ns`` show were lost.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import mmap
from pathlib import Path
import re
import shutil
import struct
import zlib

import lz4.frame
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from ruamel.yaml import YAML
import zstandard

from hexabio_bringup.record.bag import (
    BagError,
    BagWriter,
    CUSTOM_DATA_RECORD,
    MCAP_MAGIC,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
)

_OPCODES = frozenset(range(1, 16))  # MCAP's records (0x01-0x0f); anything else: corrupt
_RECORD = struct.Struct('<BQ')
_CHUNK_HEAD = struct.Struct('<QQQI')  # start, end, uncompressed size, uncompressed crc
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel, sequence, log time, publish time
ORIGINAL_SUFFIX = '.orig'


class _Corrupt(ValueError):
    """A record that does not parse."""


@dataclass
class Schema:
    """An MCAP Schema record: a message type's definition.

    Attributes
    ----------
    name : str
        The message type, e.g. 'hexabio_msgs/msg/LegStates'.
    encoding : str
        'ros2msg' or 'ros2idl'.
    data : str
        The definition's text.
    """

    name: str
    encoding: str
    data: str


@dataclass
class Channel:
    """An MCAP Channel record: a topic.

    Attributes
    ----------
    topic : str
        The topic's name.
    schema_id : int
        Its Schema's id in the file.
    encoding : str
        The messages' encoding ('cdr').
    metadata : dict of str to str
        The channel's metadata (rosbag2: offered_qos_profiles).
    """

    topic: str
    schema_id: int
    encoding: str
    metadata: dict[str, str]


@dataclass
class FileScan:
    """What scan_mcap found in one MCAP file.

    Attributes
    ----------
    path : Path
        The file.
    size : int
        Its size, bytes.
    kept_bytes : int
        The end of the last intact record, bytes from the start.
    complete : bool
        The footer was reached: nothing to recover.
    stop : str
        Why the scan stopped before the footer ('' when complete).
    chunks : int
        Intact chunks.
    messages : int
        Intact messages.
    first_ns, last_ns : int or None
        The first and last log time of the intact messages, ns (None: none).
    partial_chunk_ns : tuple of (int, int) or None
        The log time span a cut-off chunk's header gives, ns.
    schemas : dict of int to Schema
        The intact schemas by id.
    channels : dict of int to Channel
        The intact channels by id.
    custom_data : dict of str to str or None
        The newest CUSTOM_DATA_RECORD's entries (a crash-safe bag's).
    rosbag2_metadata : str or None
        rosbag2's own metadata record (YAML, written at close).
    segments : list of tuple of (int, int, int, bytes or None)
        (opcode, offset, length, decompressed records or None) of the intact chunks (their
        bodies) and top-level messages (whole records), in file order.
    """

    path: Path
    size: int = 0
    kept_bytes: int = 0       # the end of the last intact record
    complete: bool = False    # the footer was reached: nothing to recover
    stop: str = ''            # why the scan stopped before the footer
    chunks: int = 0           # intact chunks
    messages: int = 0
    first_ns: int | None = None  # log times of the intact messages
    last_ns: int | None = None
    partial_chunk_ns: tuple[int, int] | None = None  # log times of a cut-off chunk's header
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    custom_data: dict[str, str] | None = None  # the newest CUSTOM_DATA_RECORD
    rosbag2_metadata: str | None = None        # rosbag2's own record (written at close)
    segments: list[tuple[int, int, int, bytes | None]] = field(default_factory=list)
    # (opcode, offset, length, decompressed records or None) of the intact chunks (their
    # bodies) and top-level messages (whole records)


def _string(buf, at: int, end: int) -> tuple[str, int]:
    if at + 4 > end:
        raise _Corrupt('string length past the record')
    (n,) = struct.unpack_from('<I', buf, at)
    if at + 4 + n > end:
        raise _Corrupt('string past the record')
    try:
        return bytes(buf[at + 4:at + 4 + n]).decode(), at + 4 + n
    except UnicodeDecodeError:
        raise _Corrupt('a string is not UTF-8') from None


def _string_map(buf, at: int, end: int) -> tuple[dict[str, str], int]:
    if at + 4 > end:
        raise _Corrupt('map length past the record')
    (n,) = struct.unpack_from('<I', buf, at)
    stop = at + 4 + n
    if stop > end:
        raise _Corrupt('map past the record')
    out, at = {}, at + 4
    while at < stop:
        key, at = _string(buf, at, stop)
        out[key], at = _string(buf, at, stop)
    return out, stop


def _schema(buf, at: int, end: int) -> tuple[int, Schema]:
    if at + 2 > end:
        raise _Corrupt('schema record too short')
    (sid,) = struct.unpack_from('<H', buf, at)
    name, at = _string(buf, at + 2, end)
    encoding, at = _string(buf, at, end)
    data, _ = _string(buf, at, end)
    return sid, Schema(name, encoding, data)


def _channel(buf, at: int, end: int) -> tuple[int, Channel]:
    if at + 4 > end:
        raise _Corrupt('channel record too short')
    cid, sid = struct.unpack_from('<HH', buf, at)
    topic, at = _string(buf, at + 4, end)
    encoding, at = _string(buf, at, end)
    metadata, _ = _string_map(buf, at, end)
    return cid, Channel(topic, sid, encoding, metadata)


def _decompress(compression: str, data, size: int) -> bytes:
    if compression == 'lz4':
        return lz4.frame.decompress(bytes(data))
    if compression == 'zstd':
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    raise _Corrupt(f'unknown chunk compression {compression!r}')


def _records(buf, at: int, end: int):
    """(opcode, body start, body end) of the records in buf[at:end]; _Corrupt on a cut."""
    while at < end:
        if at + 9 > end:
            raise _Corrupt('a record cut off in its opcode and length')
        op, n = _RECORD.unpack_from(buf, at)
        if at + 9 + n > end:
            raise _Corrupt(f'record 0x{op:02x} of {n} bytes cut off')
        yield op, at + 9, at + 9 + n
        at += 9 + n


class _Scanner:
    """The state of one file's scan: schemas and channels as they come."""

    def __init__(self, scan: FileScan):
        self.scan = scan

    def inner(self, buf, op: int, a: int, b: int, lo: int = 0, hi: int = 2**64) -> None:
        """Take in a schema, channel or message record (top level or in a chunk).

        A message must lie in the chunk's log time [lo, hi], ns.
        """
        scan = self.scan
        if op == OP_SCHEMA:
            sid, schema = _schema(buf, a, b)
            scan.schemas[sid] = schema
        elif op == OP_CHANNEL:
            cid, channel = _channel(buf, a, b)
            if channel.schema_id not in scan.schemas:
                raise _Corrupt(f'channel {cid} ({channel.topic}) before its schema')
            scan.channels[cid] = channel
        elif op == OP_MESSAGE:
            if b - a < _MESSAGE_HEAD.size:
                raise _Corrupt('message record too short')
            cid, _, t, _ = _MESSAGE_HEAD.unpack_from(buf, a)
            if cid not in scan.channels:
                raise _Corrupt(f'a message of unknown channel {cid}')
            if not lo <= t <= hi:
                raise _Corrupt(f'a message at {t} ns outside its chunk [{lo}, {hi}] ns')
            scan.messages += 1
            scan.first_ns = t if scan.first_ns is None else min(scan.first_ns, t)
            scan.last_ns = t if scan.last_ns is None else max(scan.last_ns, t)
        elif op not in _OPCODES:
            raise _Corrupt(f'unknown opcode 0x{op:02x}')

    def chunk(self, buf, a: int, b: int) -> bytes | None:
        """Check a whole chunk record's body and take in its records.

        Returns the decompressed records (None when uncompressed: they are the file's
        bytes).
        """
        if b - a < _CHUNK_HEAD.size:
            raise _Corrupt('chunk record too short')
        lo, hi, size, crc = _CHUNK_HEAD.unpack_from(buf, a)
        compression, at = _string(buf, a + _CHUNK_HEAD.size, b)
        if at + 8 > b:
            raise _Corrupt('chunk record too short')
        (n,) = struct.unpack_from('<Q', buf, at)
        at += 8
        if at + n != b:
            raise _Corrupt(f'chunk records of {n} bytes in a record of {b - at}')
        data = None
        records, r0, r1 = buf, at, b
        if compression:
            try:
                data = _decompress(compression, buf[at:b], size)
            except _Corrupt:
                raise
            except Exception as err:  # noqa: BLE001 (a corrupt compressed stream: any error)
                raise _Corrupt(f'{compression} chunk does not decompress: {err}') from None
            records, r0, r1 = data, 0, len(data)
        if r1 - r0 != size:
            raise _Corrupt(f'chunk of {r1 - r0} bytes, its header says {size}')
        if crc and zlib.crc32(records[r0:r1]) != crc:
            raise _Corrupt('chunk CRC mismatch')
        saved = (dict(self.scan.schemas), dict(self.scan.channels), self.scan.messages,
                 self.scan.first_ns, self.scan.last_ns)
        try:
            for op, x, y in _records(records, r0, r1):
                if op not in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                    raise _Corrupt(f'record 0x{op:02x} inside a chunk')
                self.inner(records, op, x, y, lo, hi)
        except _Corrupt:  # the chunk is lost whole: forget what it added
            (self.scan.schemas, self.scan.channels, self.scan.messages, self.scan.first_ns,
             self.scan.last_ns) = saved
            raise
        return data


def scan_mcap(path: str | Path) -> FileScan:
    """Every intact record of an MCAP file from its magic on (see the module doc).

    Parameters
    ----------
    path : str or Path
        The MCAP file.

    Returns
    -------
    FileScan
        What was found; a file without the MCAP magic keeps nothing.

    Raises
    ------
    OSError
        The file cannot be read.
    """
    path = Path(path)
    scan = FileScan(path=path, size=path.stat().st_size)
    with path.open('rb') as f:
        if scan.size < len(MCAP_MAGIC) or f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            scan.stop = 'no MCAP magic at the start'
            return scan
        scan.kept_bytes = len(MCAP_MAGIC)
        if scan.size == len(MCAP_MAGIC):
            scan.stop = 'nothing after the magic'
            return scan
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            _scan_records(buf, scan)  # an mmap: its slices are bytes
    return scan


def _scan_records(buf, scan: FileScan) -> None:
    scanner = _Scanner(scan)
    at, end = scan.kept_bytes, scan.size
    try:
        while at < end:
            if at + 9 > end:
                raise _Corrupt('a record cut off in its opcode and length')
            op, n = _RECORD.unpack_from(buf, at)
            if op not in _OPCODES:
                raise _Corrupt(f'unknown opcode 0x{op:02x}')
            a, b = at + 9, at + 9 + n
            if b > end:
                if op == OP_CHUNK and a + 16 <= end:  # its header says what it held
                    lo, hi = struct.unpack_from('<QQ', buf, a)
                    if lo <= hi:
                        scan.partial_chunk_ns = (lo, hi)
                raise _Corrupt(f'record 0x{op:02x} of {n} bytes cut off after {end - a}')
            if op == OP_CHUNK:
                data = scanner.chunk(buf, a, b)
                scan.chunks += 1
                scan.segments.append((OP_CHUNK, a, n, data))
            elif op == OP_MESSAGE:
                scanner.inner(buf, op, a, b)
                scan.segments.append((OP_MESSAGE, at, 9 + n, None))
            elif op in (OP_SCHEMA, OP_CHANNEL):
                scanner.inner(buf, op, a, b)
            elif op == OP_METADATA:
                name, x = _string(buf, a, b)
                entries, _ = _string_map(buf, x, b)
                if name == CUSTOM_DATA_RECORD:
                    scan.custom_data = entries
                elif name == 'rosbag2':
                    scan.rosbag2_metadata = entries.get('serialized_metadata')
            elif op == OP_FOOTER:
                scan.kept_bytes = _after_magic(buf, b, end)
                scan.complete = True
                return
            at = b
            scan.kept_bytes = at
            if op == OP_DATA_END:  # the summary's records repeat what came before
                scan.stop = 'no footer after the data section'
                return _scan_summary(buf, scan, at)
        scan.stop = 'the file ends after an intact record'
    except _Corrupt as err:
        scan.stop = f'at byte {at}: {err}'


def _after_magic(buf, at: int, end: int) -> int:
    """The end of the file's closing magic when it follows the footer at ``at``."""
    n = len(MCAP_MAGIC)
    return at + n if at + n <= end and buf[at:at + n] == MCAP_MAGIC else at


def _scan_summary(buf, scan: FileScan, at: int) -> None:
    """After Data End: the summary and the footer (nothing there holds a message)."""
    try:
        for op, _, b in _records(buf, at, scan.size):
            scan.kept_bytes = b
            if op == OP_FOOTER:
                scan.complete, scan.stop = True, ''
                scan.kept_bytes = _after_magic(buf, b, scan.size)
                return
    except _Corrupt as err:
        scan.stop = f'in the summary: {err}'


def iter_messages(scan: FileScan):
    """The intact messages of a scanned file, in file order.

    Parameters
    ----------
    scan : FileScan
        scan_mcap's result (the file is read again).

    Yields
    ------
    tuple of (int, int, bytes)
        (channel id, log time ns, the message's data).
    """
    if not scan.segments:
        return
    with scan.path.open('rb') as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
        for op, offset, length, data in scan.segments:
            if op == OP_MESSAGE:  # a top-level message record
                records, a, b = m, offset, offset + length
            elif data is None:  # a chunk's body: past its header and compression
                a = _string(m, offset + _CHUNK_HEAD.size, offset + length)[1] + 8
                records, b = m, offset + length
            else:
                records, a, b = data, 0, len(data)
            for op_, x, y in _records(records, a, b):
                if op_ == OP_MESSAGE:
                    cid, _, t, _ = _MESSAGE_HEAD.unpack_from(records, x)
                    yield cid, t, records[x + _MESSAGE_HEAD.size:y]  # bytes (a copy)


def bag_files(directory: Path) -> list[Path]:
    """A bag directory's MCAP files in time order: ``<name>.mcap`` or ``<name>_<i>.mcap``.

    Parameters
    ----------
    directory : Path
        The bag directory (``<name>``).

    Returns
    -------
    list of Path
        The split files ``<name>_<i>.mcap`` by i, then any other .mcap by name.

    Raises
    ------
    BagError
        The directory holds no .mcap file.
    """
    files = sorted(directory.glob('*.mcap'))
    if not files:
        raise BagError(f'{directory}: no .mcap file to recover')
    split = re.compile(rf'{re.escape(directory.name)}_(\d+)\.mcap')

    def key(p: Path):
        m = split.fullmatch(p.name)
        return (0, int(m.group(1)), '') if m else (1, 0, p.name)
    return sorted(files, key=key)


def _register(store, schema: Schema) -> None:
    if schema.name in store.types:
        return
    try:
        types = (get_types_from_msg(schema.data, schema.name) if schema.encoding == 'ros2msg'
                 else get_types_from_idl(schema.data))
        store.register(types)
    except Exception as err:  # noqa: BLE001 (a definition rosbags cannot parse)
        raise BagError(f'schema {schema.name} ({schema.encoding}) cannot be read: '
                       f'{err}') from None


def _custom_data(scans: list[FileScan]) -> tuple[dict[str, str], str]:
    for scan in reversed(scans):
        if scan.rosbag2_metadata:
            info = YAML(typ='safe').load(scan.rosbag2_metadata) or {}
            return ({str(k): str(v) for k, v in (info.get('custom_data') or {}).items()},
                    'rosbag2 record')
    for scan in reversed(scans):
        if scan.custom_data is not None:
            return dict(scan.custom_data), CUSTOM_DATA_RECORD
    return {}, 'none in the file'


def scan_bag(directory: str | Path) -> list[FileScan]:
    """Scan every MCAP file of a bag directory, in time order.

    Parameters
    ----------
    directory : str or Path
        The bag directory.

    Returns
    -------
    list of FileScan
        scan_mcap's of bag_files'.

    Raises
    ------
    BagError
        The directory holds no .mcap file.
    """
    return [scan_mcap(p) for p in bag_files(Path(directory))]


def recover_bag(directory: str | Path, end_time_ns: int | None = None) -> dict:
    """Rebuild a complete bag from the intact records of an unfinished one.

    The new MCAP files and metadata.yaml replace the old files in the directory (built in
    ``.recovery`` first; metadata.yaml comes last); the unfinished files are kept as
    ``<file>.orig``.

    Parameters
    ----------
    directory : str or Path
        The bag directory.
    end_time_ns : int, optional
        The log time the recording should have reached, ns (e.g. the trial's last step),
        which makes the lost span known when no cut-off chunk shows it.

    Returns
    -------
    dict
        What was recovered and lost (JSON-ready): bag, files, original_files, messages,
        topics (messages per topic), custom_data_from, first_log_time_ns and
        last_log_time_ns, lost_bytes (after the last intact records), lost_log_time_ns
        ([last recovered, lost end] or None when unknown), lost_duration_s, and scans (one
        account per file).

    Raises
    ------
    BagError
        The bag has its metadata.yaml already (it is complete), holds no MCAP file, or a
        schema cannot be read.
    """
    directory = Path(directory)
    if (directory / 'metadata.yaml').exists():
        raise BagError(f'{directory} has its metadata.yaml: the bag is complete')
    scans = scan_bag(directory)
    custom, custom_source = _custom_data(scans)
    store = get_typestore(Stores.ROS2_JAZZY)  # plus the bag's own definitions, as recorded
    work = directory / '.recovery'
    if work.exists():
        shutil.rmtree(work)  # a recovery that did not finish
    tmp = work / directory.name
    topics: dict[str, int] = {}
    bag = BagWriter(tmp, custom, store)
    try:
        for i, scan in enumerate(scans):
            if i:
                bag.split()
            names = {}
            for cid, ch in scan.channels.items():
                schema = scan.schemas[ch.schema_id]
                _register(store, schema)
                qos = parse_qos(ch.metadata.get('offered_qos_profiles', ''))
                bag.add_topic(ch.topic, schema.name, qos)
                names[cid] = ch.topic
            for cid, t, data in iter_messages(scan):
                bag.write_raw(names[cid], t, data)
                topics[names[cid]] = topics.get(names[cid], 0) + 1
    finally:
        bag.close()
    made = bag.files
    originals = []
    for scan in scans:
        kept = scan.path.with_name(scan.path.name + ORIGINAL_SUFFIX)
        scan.path.rename(kept)
        originals.append(kept.name)
    for path in made:
        path.rename(directory / path.name)
    (tmp / 'metadata.yaml').rename(directory / 'metadata.yaml')  # last: the bag is complete
    shutil.rmtree(work)
    return _report(directory, scans, topics, custom_source, end_time_ns,
                   [p.name for p in made], originals)


def _report(directory: Path, scans: list[FileScan], topics: dict[str, int],
            custom_source: str, end_time_ns: int | None, made: list[str],
            originals: list[str]) -> dict:
    firsts = [s.first_ns for s in scans if s.first_ns is not None]
    lasts = [s.last_ns for s in scans if s.last_ns is not None]
    last = max(lasts) if lasts else None
    ends = [s.partial_chunk_ns[1] for s in scans if s.partial_chunk_ns] + (
        [int(end_time_ns)] if end_time_ns is not None else [])
    lost_end = max(ends) if ends else None
    lost = None
    if last is not None and lost_end is not None and lost_end > last:
        lost = [last, lost_end]
    return {
        'bag': str(directory), 'files': made, 'original_files': originals,
        'messages': sum(topics.values()), 'topics': topics,
        'custom_data_from': custom_source,
        'first_log_time_ns': min(firsts) if firsts else None, 'last_log_time_ns': last,
        'lost_bytes': sum(s.size - s.kept_bytes for s in scans if not s.complete),
        'lost_log_time_ns': lost,
        'lost_duration_s': None if lost is None else (lost[1] - lost[0]) * 1e-9,
        'scans': [{'path': s.path.name, 'bytes': s.size, 'intact_bytes': s.kept_bytes,
                   'complete': s.complete, 'stop': s.stop, 'chunks': s.chunks,
                   'messages': s.messages,
                   'partial_chunk_log_time_ns': list(s.partial_chunk_ns)
                   if s.partial_chunk_ns else None} for s in scans],
    }
