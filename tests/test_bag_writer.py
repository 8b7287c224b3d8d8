"""BagWriter's MCAP storage (FastMcapWriter) writes the file rosbags' own writer writes, byte
for byte, per message and in blocks; the bag reads back with rosbags and the mcap package."""
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from hexabio_bringup.bag import BagWriter, read_bag, typestore

TOPICS = {'/hexabio/a': 'geometry_msgs/msg/WrenchStamped',
          '/hexabio/b': 'geometry_msgs/msg/PoseStamped'}


def _messages(n: int):
    """(topic, t_ns, payload) with payloads of a fixed size per topic, times interleaved."""
    store = typestore()
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        for topic, msgtype in TOPICS.items():
            msg = store.types[msgtype]
            header = store.types['std_msgs/msg/Header'](
                stamp=store.types['builtin_interfaces/msg/Time'](sec=k, nanosec=7),
                frame_id='base')
            if msgtype.endswith('WrenchStamped'):
                V = store.types['geometry_msgs/msg/Vector3']
                W = store.types['geometry_msgs/msg/Wrench']
                m = msg(header=header, wrench=W(force=V(*rng.normal(size=3)),
                                                torque=V(*rng.normal(size=3))))
            else:
                P, Pt, Q = (store.types[f'geometry_msgs/msg/{x}']
                            for x in ('Pose', 'Point', 'Quaternion'))
                m = msg(header=header, pose=P(position=Pt(*rng.normal(size=3)),
                                              orientation=Q(0.0, 0.0, 0.0, 1.0)))
            out.append((topic, 1_000_000 * k + len(topic), bytes(store.serialize_cdr(m, msgtype))))
    return out


def _plain(path, messages):
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, mt, typestore=store) for t, mt in TOPICS.items()}
        for topic, t, data in messages:
            w.write(conns[topic], t, data)


def test_per_message_writes_give_rosbags_own_file(tmp_path):
    messages = _messages(30_000)  # 60 000 messages: several 1 MiB chunks
    _plain(tmp_path / 'plain' / 'bag', messages)  # same name: it is in the metadata
    with BagWriter(tmp_path / 'fast' / 'bag') as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for topic, t, data in messages:
            bag.write_raw(topic, t, data)
    assert ((tmp_path / 'fast' / 'bag' / 'bag.mcap').read_bytes()
            == (tmp_path / 'plain' / 'bag' / 'bag.mcap').read_bytes())


def test_block_writes_give_the_file_of_the_same_writes_one_by_one(tmp_path):
    messages = _messages(20_000)
    by_topic = {t: [(ts, d) for tt, ts, d in messages if tt == t] for t in TOPICS}
    with BagWriter(tmp_path / 'one' / 'bag') as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for topic, rows in by_topic.items():
            for ts, d in rows:
                bag.write_raw(topic, ts, d)
    with BagWriter(tmp_path / 'block' / 'bag') as bag:
        for topic, msgtype in TOPICS.items():
            bag.add_topic(topic, msgtype)
        for topic, rows in by_topic.items():
            t = np.array([ts for ts, _ in rows], dtype=np.int64)
            payloads = np.frombuffer(b''.join(d for _, d in rows), dtype=np.uint8)
            bag.write_block(topic, t, payloads.reshape(len(rows), -1))
        assert bag.counts == {t: len(r) for t, r in by_topic.items()}
    assert ((tmp_path / 'block' / 'bag' / 'bag.mcap').read_bytes()
            == (tmp_path / 'one' / 'bag' / 'bag.mcap').read_bytes())
    back = read_bag(tmp_path / 'block' / 'bag', list(TOPICS))
    assert [len(back[t]) for t in TOPICS] == [20_000, 20_000]
    from mcap.reader import make_reader
    with open(tmp_path / 'block' / 'bag' / 'bag.mcap', 'rb') as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages()]
    assert len(times) == 40_000 and times == sorted(times)
