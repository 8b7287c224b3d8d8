"""Crash-safe recording (issue #18): a writer killed mid-recording leaves an MCAP without
summary, footer or metadata.yaml that the default readers refuse; its chunks close every
100 ms of log time and reach the OS at once, so it loses at most that span, and ``hexabio bag
recover`` makes a bag of the rest that rosbags' AnyReader and the mcap package read. Cases:
a writer SIGKILLed at a known message; the real recorder node SIGKILLed mid-stream and after
the stream; a BagWriter's file cut at random bytes and one with a torn chunk (the mcap
package's own stream reader says which records are intact). Offline bags carry the QoS
profiles the graph's publishers offer and the graph's distro.
"""
import io
import json
import shutil
import signal
import struct
import subprocess
import sys
import time

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import parse_qos
from ruamel.yaml import YAML

from hexabio_bringup import trial
from hexabio_bringup.graph import ros_arg_value
from hexabio_bringup.record import bag_tool
from hexabio_bringup.record.bag import (
    BagWriter,
    graph_offered_qos,
    read_metadata,
    ROS_DISTRO,
    typestore,
)
from hexabio_bringup.record.bag_recovery import recover_bag, scan_bag
from hexabio_bringup.record.recording import metadata_entries
from hexabio_bringup.report.validity import recovery_reason

METADATA = {'trial_id': 'crash1', 'protocol': 'demo', 'cycles': 3}
CHUNK = 0.1  # s: the recorder's chunk_duration
# 14 streams of the graph's sizes (bytes of CDR), 1 kHz each
SIZES = [312, 272, 80, 72, 72, 72, 72, 72, 72, 72, 80, 184, 160, 120]


def _metadata(bag) -> dict:
    return YAML(typ='safe').load((bag / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']


def _any_reader(bag) -> dict[str, list[tuple[int, object]]]:
    """Every message of a bag through rosbags' AnyReader, decoded: {topic: [(t, msg)]}."""
    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def _mcap_package(bag) -> list[tuple[str, int, bytes]]:
    """(topic, log time, data) of a complete bag's files through the mcap package."""
    out = []
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as f:
            out += [(c.topic, m.log_time, bytes(m.data))
                    for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    return out


def _refused_by_the_default_readers(bag) -> None:
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(Exception, match='metadata'):  # rosbags: no metadata.yaml
        with AnyReader([bag], default_typestore=typestore()):
            pass
    for path in bag.glob('*.mcap'):  # the mcap package: no summary, no footer
        with open(path, 'rb') as f, pytest.raises(McapError):
            make_reader(f).get_summary()


def _recover_cli(bag, *args) -> dict:
    """``hexabio bag recover BAG --json``; its account."""
    out = subprocess.run([sys.executable, '-m', 'hexabio_bringup.cli', 'bag', 'recover',
                          str(bag), '--json', *args], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


# ---- a writer killed at a known message -----------------------------------------------------
KILLED_WRITER = r'''
import os, signal, sys
from hexabio_bringup.record.bag import BagWriter, typestore
store = typestore()
String = store.types['std_msgs/msg/String']
sizes = [int(s) for s in sys.argv[4].split(',')]
chunk = None if sys.argv[3] == 'none' else float(sys.argv[3])
bag = BagWriter(sys.argv[1], {'trial_id': 'killed'}, chunk_duration=chunk)
topics = [f'/hexabio/t{i}' for i in range(len(sizes))]
for topic in topics:
    bag.add_topic(topic, 'std_msgs/msg/String')
n = int(sys.argv[2])
for take in range(0, n, 20):  # as the recorder takes: every 20 ms what each topic has
    for topic, size in zip(topics, sizes):
        for k in range(take, min(take + 20, n)):
            msg = String(data=str(k).ljust(size - 9, '.'))
            bag.write_raw(topic, k * 1_000_000, bytes(store.serialize_cdr(msg, msg.__msgtype__)))
os.kill(os.getpid(), signal.SIGKILL)
'''


@pytest.mark.parametrize('chunk', [CHUNK, None])
def test_a_killed_writer_loses_at_most_one_chunk_duration(tmp_path, chunk):
    """14 topics at 1 kHz of log time written as the recorder takes them, then SIGKILL:
    with chunk_duration every topic is recovered, in whole, to within 100 ms (+ one sample)
    of the newest message written; with rosbags' 1 MiB chunks alone (before) the loss is
    several times that (the bound means something)."""
    bag, n = tmp_path / 'bag', 2345
    killed = subprocess.run([sys.executable, '-c', KILLED_WRITER, str(bag), str(n),
                             str(chunk or 'none'), ','.join(map(str, SIZES))],
                            capture_output=True, text=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    _refused_by_the_default_readers(bag)
    report = _recover_cli(bag, '--end-time-ns', str((n - 1) * 1_000_000))
    data = _any_reader(bag)
    assert len(data) == len(SIZES) or chunk is None  # 1 MiB: a topic may have none at all
    lost_ms = {}
    for topic, items in data.items():  # each topic a whole prefix of what was written
        k = [int(m.data.rstrip('.')) for _, m in items]
        assert k == list(range(len(k))), topic
        assert [t for t, _ in items] == [i * 1_000_000 for i in k]
        lost_ms[topic] = n - 1 - k[-1]
    worst = max(lost_ms.values()) if len(data) == len(SIZES) else n
    print(f'\nchunk_duration {chunk}: {report["messages"]} messages recovered; the worst '
          f'topic lost its last {worst} ms; recovery: {report["lost_duration_s"] * 1e3:.0f} '
          f'ms lost after the newest recovered message')
    assert report['messages'] == sum(len(v) for v in data.values())
    if chunk is None:
        assert worst > 3 * CHUNK * 1e3  # 1 MiB is ~0.5 s of these streams
    else:
        assert worst <= CHUNK * 1e3 + 1
        assert report['lost_duration_s'] <= CHUNK + 1e-3
        assert read_metadata(bag) == {'trial_id': 'killed'}  # written at open
    assert sorted((t, m.data) for t, items in data.items() for _, m in items) == sorted(
        (t, typestore().deserialize_cdr(d, 'std_msgs/msg/String').data)
        for t, _, d in _mcap_package(bag))
    assert list(bag.glob('*.orig')) == [bag / 'bag.mcap.orig']  # the unfinished file, kept


# ---- the recorder node --------------------------------------------------------------------
# Publishes the graph's streams at 1 kHz with the nodes' QoS (nodes/common.py, lockstep) and
# a trial event, once the recorder's status shows every publisher matched; prints MARK when
# half are sent, and in 'end' mode waits until the recorder has written all (two statuses
# saying so: a take that found nothing, and so flushed, ran between them).
PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import LegStates, TrialEvent
from std_msgs.msg import String
from hexabio_core.nodes.common import QOS_EVENTS, stream_qos

n, mode = int(sys.argv[1]), sys.argv[2]
rclpy.init()
node = rclpy.create_node('stream_publisher')
streams = {'/hexabio/legs/state': LegStates(), '/hexabio/load_cell/wrench': WrenchStamped(),
           '/hexabio/platform/pose': PoseStamped(), '/hexabio/platform/twist': TwistStamped()}
pubs = {t: node.create_publisher(type(m), t, stream_qos(True)) for t, m in streams.items()}
events = node.create_publisher(TrialEvent, '/hexabio/trial/events', QOS_EVENTS)
statuses = []
node.create_subscription(
    String, '/hexabio/recorder/status', lambda m: statuses.append(json.loads(m.data)),
    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.TRANSIENT_LOCAL))
topics = [*streams, '/hexabio/trial/events']

def spin_until(done, timeout):
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    return done()

assert spin_until(lambda: statuses and all(statuses[-1].get('publishers', {}).get(t)
                                           for t in topics)
                  and all(p.get_subscription_count() for p in [*pubs.values(), events]), 30)
events.publish(TrialEvent(event=TrialEvent.EVENT_TRIAL_START, trial_id='crash1'))
t0 = time.monotonic()
for k in range(n):
    m = streams['/hexabio/legs/state']
    m.sequence = k
    streams['/hexabio/load_cell/wrench'].wrench.force.x = float(k)
    streams['/hexabio/platform/pose'].pose.position.x = float(k)
    streams['/hexabio/platform/twist'].twist.linear.x = float(k)
    for topic, msg in streams.items():
        pubs[topic].publish(msg)
    if k == n // 2:
        print('MARK', time.time_ns(), flush=True)
    time.sleep(max(0.0, t0 + (k + 1) * 1e-3 - time.monotonic()))
if mode == 'end':
    total = 4 * n + 1
    assert spin_until(lambda: sum(s['messages'] >= total for s in statuses) >= 2, 30), \
        statuses[-1]
    print('DONE', json.dumps(statuses[-1]), flush=True)
'''


def _recorder(install_dir, spawn, bag):
    exe = install_dir / 'hexabio_bringup' / 'lib' / 'hexabio_bringup' / 'recorder'
    return spawn('recorder', exe, '--ros-args', '-p', f'output:={bag}',
                 '-p', 'metadata:=' + ros_arg_value(metadata_entries(METADATA)))


def _values(data) -> dict[str, list[float]]:
    """The counter each stream's messages carry (see PUBLISHER)."""
    get = {'/hexabio/legs/state': lambda m: m.sequence,
           '/hexabio/load_cell/wrench': lambda m: m.wrench.force.x,
           '/hexabio/platform/pose': lambda m: m.pose.position.x,
           '/hexabio/platform/twist': lambda m: m.twist.linear.x}
    return {t: [get[t](m) for _, m in data.get(t, [])] for t in get}


def _check_recovered_recording(bag, report) -> dict:
    """The recovered bag opens with both readers, every message decodes, each stream is
    whole from its first message to its last recovered; its metadata is the recorder's."""
    data = _any_reader(bag)
    for topic, values in _values(data).items():
        assert values == list(range(len(values))), topic  # nothing missing before the cut
    assert len(data['/hexabio/trial/events']) == 1
    assert sum(len(v) for v in data.values()) == report['messages'] == len(_mcap_package(bag))
    assert read_metadata(bag) == {k: v if isinstance(v, str) else json.dumps(v)
                                  for k, v in METADATA.items()}
    info = _metadata(bag)
    assert info['ros_distro'] == ROS_DISTRO and info['message_count'] == report['messages']
    for entry in info['topics_with_message_count']:  # as the graph's publishers offer them
        meta = entry['topic_metadata']
        assert entry['message_count'] == len(data[meta['name']])
        assert parse_qos(meta['offered_qos_profiles']) == graph_offered_qos(meta['name'])
    return data


def test_the_recorder_killed_mid_stream_leaves_a_bag_recover_makes_readable(
        install_dir, spawn, tmp_path):
    bag = tmp_path / 'bag'
    recorder = _recorder(install_dir, spawn, bag)
    publisher = subprocess.Popen([sys.executable, '-c', PUBLISHER, '3000', 'kill'],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = ''
    try:
        for line in publisher.stdout:
            if line.startswith('MARK'):
                break
        kill_ns = time.time_ns()
        recorder.kill()  # SIGKILL mid-stream (the publisher streams on)
        recorder.wait(10)
        publisher.wait(60)
    finally:
        if publisher.poll() is None:
            publisher.kill()
    assert line.startswith('MARK'), publisher.stderr.read() + recorder.log.read_text()
    _refused_by_the_default_readers(bag)
    report = _recover_cli(bag, '--end-time-ns', str(kill_ns))
    data = _check_recovered_recording(bag, report)
    last = max(t for items in data.values() for t, _ in items)
    assert report['last_log_time_ns'] == last
    assert report['lost_log_time_ns'] == [last, kill_ns]
    assert report['custom_data_from'] == 'hexabio_custom_data'
    counts = {t: len(v) for t, v in _values(data).items()}
    print(f'\nrecorder SIGKILLed after {min(counts.values())}-{max(counts.values())} samples '
          f'of 4 streams at 1 kHz: lost {report["lost_duration_s"] * 1e3:.0f} ms before the '
          f'kill ({report["lost_bytes"]} bytes of the file cut off)')
    line = recovery_reason({**report, 'lost_duration_s': report['lost_duration_s']})
    assert 'recovered up to log time' in line and ' ms of the trial after it lost' in line


def test_the_recorder_killed_after_the_stream_loses_nothing(install_dir, spawn, tmp_path):
    """A lull flushes the open chunk: a recorder killed once the trial's stream has ended
    (or paused) keeps every message it took."""
    bag, n = tmp_path / 'bag', 1500
    recorder = _recorder(install_dir, spawn, bag)
    publisher = subprocess.run([sys.executable, '-c', PUBLISHER, str(n), 'end'],
                               capture_output=True, text=True, timeout=120)
    assert publisher.returncode == 0, publisher.stderr + recorder.log.read_text()
    recorder.kill()
    recorder.wait(10)
    _refused_by_the_default_readers(bag)
    report = recover_bag(bag)
    data = _check_recovered_recording(bag, report)
    assert {t: len(v) for t, v in _values(data).items()} == dict.fromkeys(_values(data), n)
    assert report['lost_log_time_ns'] is None  # no partial chunk, no end time given


# ---- a file cut anywhere, a torn chunk --------------------------------------------------------
def _write_bag(path, chunk_duration, n=1500) -> None:
    """A bag as the recorder writes it (14 topics at 1 kHz, variable-size events), closed."""
    store = typestore()
    String = store.types['std_msgs/msg/String']
    with BagWriter(path, METADATA, chunk_duration=chunk_duration) as bag:
        for i, _ in enumerate(SIZES):
            bag.add_topic(f'/hexabio/t{i}', 'std_msgs/msg/String',
                          graph_offered_qos('/hexabio/legs/state'))
        bag.add_topic('/hexabio/trial/events', 'std_msgs/msg/String',
                      graph_offered_qos('/hexabio/trial/events'))
        for take in range(0, n, 20):
            for i, size in enumerate(SIZES):
                for k in range(take, min(take + 20, n)):
                    msg = String(data=f'{i}:{k}'.ljust(size - 9, '.'))
                    bag.write_raw(f'/hexabio/t{i}', k * 1_000_000 + i,
                                  bytes(store.serialize_cdr(msg, msg.__msgtype__)))
            if take % 300 == 0:
                msg = String(data='event ' * (take // 20))
                bag.write_raw('/hexabio/trial/events', take * 1_000_000,
                              bytes(store.serialize_cdr(msg, msg.__msgtype__)))


def _intact_messages(raw: bytes) -> list[tuple[int, int, bytes]]:
    """(channel, log time, data) of the messages the mcap package's stream reader yields from
    a file before it meets a cut or a bad CRC: the intact chunks' messages."""
    out = []
    try:
        for record in StreamReader(io.BytesIO(raw), validate_crcs=True).records:
            if isinstance(record, Message):
                out.append((record.channel_id, record.log_time, bytes(record.data)))
    except (McapError, EOFError, ValueError, struct.error):
        pass
    return out


def _recovered(bag) -> list[tuple[int, int, bytes]]:
    """(channel id as recorded, log time, data) of a recovered bag, both readers agreeing."""
    topics = {f'/hexabio/t{i}': i + 1 for i in range(len(SIZES))}
    topics['/hexabio/trial/events'] = len(SIZES) + 1
    ours = sorted((topics[t], ts, d) for t, ts, d in _mcap_package(bag))
    store = typestore()
    with AnyReader([bag], default_typestore=store) as reader:
        theirs = sorted((topics[c.topic], t, bytes(store.serialize_cdr(
            reader.deserialize(raw, c.msgtype), c.msgtype))) for c, t, raw in reader.messages())
    assert ours == theirs
    return ours


@pytest.mark.parametrize('chunk_duration', [CHUNK, None])
def test_a_file_cut_at_any_byte_recovers_every_complete_chunk(tmp_path, chunk_duration):
    full = tmp_path / 'full'
    _write_bag(full, chunk_duration)
    raw = (full / 'full.mcap').read_bytes()
    rng = np.random.default_rng(18)
    with open(full / 'full.mcap', 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    cuts = sorted({0, 5, 8, 20, 200, len(raw) - 1, *(e + d for e in ends[:3] for d in (-1, 0, 1)),
                   *rng.integers(8, len(raw), 12).tolist()})
    for cut in cuts:
        bag = tmp_path / f'cut{cut}' / 'bag'
        bag.mkdir(parents=True)
        (bag / 'bag.mcap').write_bytes(raw[:cut])
        expected = sorted(_intact_messages(raw[:cut]))
        report = recover_bag(bag)
        assert _recovered(bag) == expected, cut
        assert report['messages'] == len(expected)
        scan = report['scans'][0]  # complete: up to the footer (its closing magic cut)
        assert report['lost_bytes'] == (0 if scan['complete'] else cut - scan['intact_bytes'])
        complete = sum(e <= cut for e in ends)
        assert scan['chunks'] == complete, cut
        info = _metadata(bag)
        assert info['message_count'] == len(expected) and info['ros_distro'] == ROS_DISTRO
        if expected and chunk_duration:  # written at open: known from the first chunk on
            assert info['custom_data'] == read_metadata(full)
    print(f'\n{len(cuts)} cuts of a {len(raw)}-byte file in {len(chunks)} chunks: every '
          'complete chunk recovered')


def test_a_whole_file_without_metadata_yaml_recovers_its_metadata_exactly(tmp_path):
    """The writer killed between the file's footer and metadata.yaml: the recovered
    metadata.yaml is the one the writer would have written (counts, duration, QoS, hashes,
    custom_data, distro), byte for byte."""
    full = tmp_path / 'full' / 'bag'
    _write_bag(full, CHUNK)
    bag = tmp_path / 'bag'
    shutil.copytree(full, bag)
    (bag / 'metadata.yaml').unlink()
    assert bag_tool.main(['info', str(bag)]) == 0
    report = recover_bag(bag)
    assert (bag / 'metadata.yaml').read_text() == (full / 'metadata.yaml').read_text()
    assert report['lost_bytes'] == 0 and report['scans'][0]['complete']
    assert report['custom_data_from'] == 'rosbag2 record'
    assert bag_tool.main(['recover', str(bag)]) == 0  # complete now: nothing to do


def test_a_torn_chunk_ends_the_recovery_before_it(tmp_path):
    """A crash-safe chunk carries its CRC: a chunk whose bytes changed (a torn write after a
    power loss) is refused with everything after it, the chunks before it kept."""
    full = tmp_path / 'full'
    _write_bag(full, CHUNK)
    raw = bytearray((full / 'full.mcap').read_bytes())
    with open(full / 'full.mcap', 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    victim = chunks[len(chunks) // 2]
    raw[victim.chunk_start_offset + victim.chunk_length - 30] ^= 0xFF  # in a message
    bag = tmp_path / 'torn' / 'bag'
    bag.mkdir(parents=True)
    (bag / 'bag.mcap').write_bytes(bytes(raw))
    expected = sorted(_intact_messages(bytes(raw)))
    report = recover_bag(bag)
    assert _recovered(bag) == expected
    assert report['scans'][0]['chunks'] == len(chunks) // 2
    assert 'CRC' in report['scans'][0]['stop']
    assert report['scans'][0]['intact_bytes'] == victim.chunk_start_offset


def test_a_split_bag_recovers_every_file(tmp_path):
    """A split bag killed in its third file: the first two as they were, the third's intact
    chunks; the file names and metadata.yaml's list as BagWriter.split makes them."""
    store = typestore()
    String = store.types['std_msgs/msg/String']
    full = tmp_path / 'bag'
    written = []
    with BagWriter(full, METADATA, chunk_duration=CHUNK) as bag:
        bag.add_topic('/hexabio/a', 'std_msgs/msg/String')
        for k in range(3000):
            data = bytes(store.serialize_cdr(String(data=f'{k}' * 20), 'std_msgs/msg/String'))
            bag.write_raw('/hexabio/a', k * 1_000_000, data)
            written.append(data)
            if k in (999, 1999):
                bag.split()
    files = sorted(full.glob('*.mcap'))
    assert [f.name for f in files] == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    (full / 'metadata.yaml').unlink()
    last = files[-1].read_bytes()
    files[-1].write_bytes(last[:len(last) // 2])
    report = recover_bag(full)
    assert report['files'] == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    data = _any_reader(full)['/hexabio/a']
    assert 2000 < len(data) < 3000
    assert [bytes(store.serialize_cdr(m, 'std_msgs/msg/String')) for _, m in data] == \
        written[:len(data)]
    assert [s.complete for s in scan_bag(full)] == [True] * 3
    assert _metadata(full)['relative_file_paths'] == report['files']


# ---- offline bags --------------------------------------------------------------------------
def test_offline_bags_carry_the_graph_qos_profiles_and_distro(tmp_path):
    """What the graph's recorder stores (the recorder tests above check graph_offered_qos
    against real publishers with the nodes' QoS) and its distro, in an offline trial's bag."""
    out = tmp_path / 'out'
    assert trial.main(['--protocol', 'hold_home', '--offline', '--quiet', '--out',
                       str(out)]) == 0
    info = _metadata(out / 'bag')
    assert info['ros_distro'] == ROS_DISTRO == 'jazzy'
    names = set()
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        names.add(meta['name'])
        qos = parse_qos(meta['offered_qos_profiles'])
        assert qos == graph_offered_qos(meta['name']), meta['name']
        durability = 'volatile' if meta['name'] == '/hexabio/trial/events' else \
            'transient_local'
        assert [(q.reliability.name, q.durability.name.lower()) for q in qos] == [
            ('RELIABLE', durability)]
    assert {'/hexabio/legs/state', '/hexabio/trial/events'} <= names
