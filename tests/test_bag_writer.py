"""BagWriter's MCAP storage writes the bag rosbags' own writer writes, byte for byte (the
.mcap file and metadata.yaml), per message (the recorder's write_raw) and in blocks (the
offline runner's write_block and write_columns); the bag reads back with rosbags and with
the mcap package: the payloads and log times written, the custom_data set."""
import io
import json
import struct

from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader
import numpy as np
import pytest
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from ruamel.yaml import YAML

from hexabio_bringup.record.bag import (
    BagClosedError,
    BagError,
    BagWriter,
    read_bag,
    read_metadata,
    typestore,
)
from hexabio_bringup.record.cdr import FixedLayout

TOPICS = {'/hexabio/a': 'geometry_msgs/msg/WrenchStamped',
          '/hexabio/b': 'geometry_msgs/msg/PoseStamped'}
EVENTS = ('/hexabio/trial/events', 'hexabio_msgs/msg/TrialEvent')  # variable size
METADATA = {'trial_id': 'abc123', 'protocol': 'demo', 'rig': 'default', 'cycles': 33501,
            'servo_params': {'kp': 314.16, 'limits': [1, 2]}, 'flag': 'yes', 'empty': ''}
# a publisher's QoS as the recorder finds it (rosbags' Qos, into metadata.yaml)
QOS = Qos(QosHistory.KEEP_LAST, 1000, QosReliability.RELIABLE, QosDurability.VOLATILE,
          QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
T0 = 1_765_000_000_000_000_000  # ns: log times are receive times (epoch)


def _header(store, k: int, frame: str):
    return store.types['std_msgs/msg/Header'](
        stamp=store.types['builtin_interfaces/msg/Time'](sec=k, nanosec=7), frame_id=frame)


def _messages(n: int):
    """(topic, t_ns, payload) with payloads of a fixed size per topic, times interleaved."""
    store = typestore()
    rng = np.random.default_rng(3)
    V, W, P, Pt, Q = (store.types[f'geometry_msgs/msg/{x}']
                      for x in ('Vector3', 'Wrench', 'Pose', 'Point', 'Quaternion'))
    out = []
    for k in range(n):
        for topic, msgtype in TOPICS.items():
            if msgtype.endswith('WrenchStamped'):
                m = store.types[msgtype](header=_header(store, k, 'load_cell'), wrench=W(
                    force=V(*rng.normal(size=3)), torque=V(*rng.normal(size=3))))
            else:
                m = store.types[msgtype](header=_header(store, k, 'base'), pose=P(
                    position=Pt(*rng.normal(size=3)), orientation=Q(0.0, 0.0, 0.0, 1.0)))
            out.append((topic, T0 + 1_000_000 * k + len(topic),
                        bytes(store.serialize_cdr(m, msgtype))))
    return out


def _event(store, k: int, text: str) -> bytes:
    msg = store.types[EVENTS[1]](header=_header(store, k, ''), event=1, trial_id='abc123',
                                 phase='shear_x', cycle=k, message=text)
    return bytes(store.serialize_cdr(msg, EVENTS[1]))


def _rosbags_bag(path, writes, topics, metadata=None, qos=()):
    """The bag rosbags' own writer makes of the same writes (topic, t_ns, payload)."""
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        for key, value in (metadata or {}).items():
            w.set_custom_data(key, value if isinstance(value, str) else json.dumps(value))
        conns = {t: w.add_connection(t, mt, typestore=store, offered_qos_profiles=list(qos))
                 for t, mt in topics.items()}
        for topic, t, data in writes:
            w.write(conns[topic], t, data)


def _same_bag(a, b) -> None:
    """Two bag directories of the same name hold the same .mcap and metadata.yaml, but for
    the distro: BagWriter's (a) says its typestore's, jazzy, where rosbags' (b) says
    'rosbags'. The data section byte for byte (header, chunks, message indexes), then the
    rosbag2 record's metadata and the summary record for record."""
    assert a.name == b.name  # the name is in the metadata
    files = [x / f'{x.name}.mcap' for x in (a, b)]
    data = [f.read_bytes() for f in files]
    summaries, records = [], []
    for raw in data:
        reader = make_reader(io.BytesIO(raw))
        summaries.append(reader.get_summary())
        records.append({m.name: m.metadata for m in reader.iter_metadata()})
    ours, theirs = summaries
    (start,) = {i.offset for i in ours.metadata_indexes} | {i.offset for i in
                                                             theirs.metadata_indexes}
    assert data[0][:start] == data[1][:start]
    info = [YAML(typ='safe').load(r['rosbag2']['serialized_metadata']) for r in records]
    assert (info[0].pop('ros_distro'), info[1].pop('ros_distro')) == ('jazzy', 'rosbags')
    assert info[0] == info[1] and records[0].keys() == records[1].keys() == {'rosbag2'}
    for field in ('schemas', 'channels', 'chunk_indexes', 'statistics'):
        assert getattr(ours, field) == getattr(theirs, field), field
    meta = (a / 'metadata.yaml').read_text()
    assert meta.count('  ros_distro: jazzy\n') == 1
    assert meta.replace('  ros_distro: jazzy\n', '  ros_distro: rosbags\n') == (
        b / 'metadata.yaml').read_text()


def _by_topic(writes) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list] = {}
    for topic, t, data in writes:
        out.setdefault(topic, []).append((t, data))
    return out


def _read_rosbags(path) -> dict[str, list[tuple[int, bytes]]]:
    with Reader(path) as reader:
        return _by_topic((c.topic, t, bytes(d)) for c, t, d in reader.messages())


def _read_mcap(path) -> dict[str, list[tuple[int, bytes]]]:
    with open(path / f'{path.name}.mcap', 'rb') as f:
        out = []
        for _, channel, message in make_reader(f).iter_messages():
            assert message.publish_time == message.log_time and message.sequence == 0
            out.append((channel.topic, message.log_time, bytes(message.data)))
    return _by_topic(out)


def _check_message_indexes(path) -> int:
    """Every Message Index entry after a chunk names a message of its channel at its log
    time and offset in that chunk (read with the mcap package's record parser); returns
    how many."""
    checked, chunk = 0, None
    with open(path / f'{path.name}.mcap', 'rb') as f:
        for record in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                assert record.compression == '' and len(record.data) == record.uncompressed_size
                chunk = record.data
            elif isinstance(record, MessageIndex):
                for t, offset in record.records:
                    op, _, cid, _, log_time = struct.unpack_from('<BQHIQ', chunk, offset)
                    assert (op, cid, log_time) == (0x05, record.channel_id, t)
                    checked += 1
    return checked


def test_per_message_writes_give_rosbags_own_bag(tmp_path):
    writes = _messages(30_000)  # 60 000 messages: several 1 MiB chunks
    _rosbags_bag(tmp_path / 'plain' / 'bag', writes, TOPICS, METADATA)
    with BagWriter(tmp_path / 'fast' / 'bag', METADATA) as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for topic, t, data in writes:
            bag.write_raw(topic, t, data)
    _same_bag(tmp_path / 'fast' / 'bag', tmp_path / 'plain' / 'bag')


def test_recorder_style_writes_give_rosbags_own_bag_and_read_back(tmp_path):
    """As the recorder writes: topics declared with their publishers' QoS as they are
    discovered, then each message as it is taken (bytes, receive times that go back and
    forth between topics, equal times), events of any size, one larger than a chunk."""
    store = typestore()
    topics = {**TOPICS, EVENTS[0]: EVENTS[1]}
    writes = []
    for i, (topic, t, data) in enumerate(_messages(12_000)):
        writes.append((topic, t - (i % 7) * 400_000, data))  # take order, not time order
        if i % 500 == 0:
            writes.append((EVENTS[0], t, _event(store, i, 'x' * (i % 37))))
    writes.insert(9_000, (EVENTS[0], T0 + 5, _event(store, 1, 'big' * 900_000)))  # 2.7 MB
    _rosbags_bag(tmp_path / 'plain' / 'bag', writes, topics, METADATA, [QOS])
    with BagWriter(tmp_path / 'fast' / 'bag', METADATA) as bag:
        for topic, msgtype in topics.items():
            bag.add_topic(topic, msgtype, [QOS])
        for topic, t, data in writes:
            bag.write_raw(topic, t, memoryview(data) if t % 2 else data)
        assert bag.counts == {t: len(m) for t, m in _by_topic(writes).items()}
    _same_bag(tmp_path / 'fast' / 'bag', tmp_path / 'plain' / 'bag')
    path = tmp_path / 'fast' / 'bag'
    written = {t: sorted(m) for t, m in _by_topic(writes).items()}  # (log time, bytes)
    for read in (_read_rosbags(path), _read_mcap(path)):
        assert {t: sorted(m) for t, m in read.items()} == written
    assert _check_message_indexes(path) == len(writes)
    events = read_bag(path, [EVENTS[0]])[EVENTS[0]]
    assert events[0][1].message == 'big' * 900_000 and events[0][1].trial_id == 'abc123'


def _offline_columns(store, layout: FixedLayout, n: int, k0: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(k0)
    ns = np.arange(k0, k0 + n, dtype=np.int64) * 1_000_000
    cols = {'header.stamp.sec': ns // 1_000_000_000, 'header.stamp.nanosec': ns % 1_000_000_000}
    for name in layout.fields:
        if name not in cols:
            dt = layout.dtype[name]
            cols[name] = (rng.integers(0, 200, (n,) + dt.shape) if dt.base.kind in 'iu'
                          else rng.normal(size=(n,) + dt.shape))
    return cols


def test_block_and_column_writes_give_the_bag_of_the_same_writes_one_by_one(tmp_path):
    """The offline runner's path: each topic's column block at once (write_columns, or
    write_block of encoded payloads), events one by one between; the file is the one the
    same messages written one by one make, and it reads back as written."""
    store = typestore()
    frames = {'/hexabio/a': 'load_cell', '/hexabio/b': 'base'}
    layouts = {t: FixedLayout(store, mt, {'header.frame_id': frames[t]})
               for t, mt in TOPICS.items()}
    blocks = []  # (topic, t_ns, columns): 2 blocks per topic, the second crosses chunks
    for k0, n in ((0, 3), (3, 25_000)):
        for topic in TOPICS:
            t = T0 + np.arange(k0, k0 + n, dtype=np.int64) * 1_000_000 + len(topic)
            blocks.append((topic, t, _offline_columns(store, layouts[topic], n, k0)))
    events = [(EVENTS[0], T0 + 10**9 * k, _event(store, k, f'phase {k}')) for k in range(4)]
    topics = {**TOPICS, EVENTS[0]: EVENTS[1]}
    one_by_one = []
    for i, (topic, t, cols) in enumerate(blocks):
        one_by_one += [(topic, int(ti), data)
                       for ti, data in zip(t, layouts[topic].encode(cols))]
        one_by_one.append(events[i])
    _rosbags_bag(tmp_path / 'plain' / 'bag', one_by_one, topics, METADATA)
    for how in ('write_columns', 'write_block'):
        with BagWriter(tmp_path / how / 'bag', METADATA) as bag:
            for topic, msgtype in topics.items():
                bag.add_topic(topic, msgtype)
            for i, (topic, t, cols) in enumerate(blocks):
                if how == 'write_columns':
                    bag.write_columns(topic, t, layouts[topic], cols)
                else:
                    bag.write_block(topic, t, layouts[topic].encode_rows(cols))
                bag.write_raw(*events[i])
            assert bag.counts == {t: len(m) for t, m in _by_topic(one_by_one).items()}
        _same_bag(tmp_path / how / 'bag', tmp_path / 'plain' / 'bag')
    path = tmp_path / 'write_columns' / 'bag'
    written = _by_topic(one_by_one)
    assert _read_rosbags(path) == written
    assert _read_mcap(path) == written
    assert _check_message_indexes(path) == len(one_by_one)
    with open(path / 'bag.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    stats = summary.statistics
    assert stats.message_count == len(one_by_one) and len(summary.chunk_indexes) > 2
    assert stats.message_start_time == min(t for _, t, _ in one_by_one)
    assert stats.message_end_time == max(t for _, t, _ in one_by_one)
    first = read_bag(path, ['/hexabio/a'])['/hexabio/a'][0][1]
    assert first.header.frame_id == 'load_cell' and first.header.stamp.sec == 0


def test_metadata_and_custom_data_round_trip(tmp_path):
    path = tmp_path / 'bag'
    with BagWriter(path, METADATA) as bag:
        bag.add_topic('/hexabio/a', TOPICS['/hexabio/a'])
        bag.set_metadata('cycles', 33_000)  # replaces
        bag.set_metadata('aborted', None)
        bag.write_block('/hexabio/a', np.array([T0 + 3, T0 + 1]),
                        np.zeros((2, 80), dtype=np.uint8))
    expected = {k: v if isinstance(v, str) else json.dumps(v) for k, v in METADATA.items()}
    expected.update(cycles='33000', aborted='null')
    assert read_metadata(path) == expected                     # metadata.yaml
    assert read_metadata(path / 'bag.mcap') == expected        # the file's metadata record
    with Reader(path) as reader:  # its duration is last - first + 1
        assert (reader.message_count, reader.start_time, reader.duration) == (2, T0 + 1, 3)
        assert [(c.topic, c.msgtype, c.msgcount) for c in reader.connections] == [
            ('/hexabio/a', TOPICS['/hexabio/a'], 2)]


def test_an_empty_bag_and_refused_writes_leave_rosbags_own_bag(tmp_path):
    _rosbags_bag(tmp_path / 'plain' / 'bag', [], TOPICS, METADATA)
    bag = BagWriter(tmp_path / 'fast' / 'bag', METADATA)
    for topic, msgtype in TOPICS.items():
        bag.add_topic(topic, msgtype)
    with pytest.raises(BagError, match='log time -1 ns'):
        bag.write_raw('/hexabio/a', -1, b'\x00\x01\x00\x00')
    with pytest.raises(BagError, match='before the epoch'):
        bag.write_block('/hexabio/a', np.array([5, -5]), np.zeros((2, 8), dtype=np.uint8))
    with pytest.raises(BagError, match='uint8'):
        bag.write_block('/hexabio/a', np.array([5]), np.zeros((1, 8)))
    with pytest.raises(BagError, match='undeclared'):
        bag.write_raw('/hexabio/c', 5, b'')
    bag.close()
    bag.close()
    with pytest.raises(BagClosedError):
        bag.write_raw('/hexabio/a', 5, b'')
    assert bag.counts == dict.fromkeys(TOPICS, 0)
    _same_bag(tmp_path / 'fast' / 'bag', tmp_path / 'plain' / 'bag')
    assert _read_rosbags(tmp_path / 'fast' / 'bag') == {}
    assert _read_mcap(tmp_path / 'fast' / 'bag') == {}


def test_the_file_reads_with_mcap_from_a_stream_too(tmp_path):
    """The mcap package's streaming reader (no summary, every record in file order)."""
    writes = _messages(2_000)
    with BagWriter(tmp_path / 'bag') as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for topic, t, data in writes:
            bag.write_raw(topic, t, data)
    stream = io.BytesIO((tmp_path / 'bag' / 'bag.mcap').read_bytes())
    messages = [(m.channel_id, m.log_time, bytes(m.data))
                for m in StreamReader(stream).records if isinstance(m, Message)]
    channels = {t: i + 1 for i, t in enumerate(TOPICS)}
    assert messages == [(channels[topic], t, data) for topic, t, data in writes]
