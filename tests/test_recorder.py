"""The recorder node in a real process: every message of the recorded topics reaches the bag,
in order, other topics stay out, the metadata lands in custom_data; bad parameters are
refused by name."""

import json
import signal
import subprocess
import sys
import time

from mcap.reader import make_reader
import numpy as np
import pytest

from hexabio_bringup.graph import ros_arg_value
from hexabio_bringup.record.bag import read_bag, read_metadata
from hexabio_bringup.record.recording import (
    check_output,
    DEFAULT_TOPICS_REGEX,
    metadata_entries,
    parse_metadata,
    RecorderConfig,
    RecorderConfigError,
    STATUS_TOPIC,
    topic_filter,
)

N = 3000  # messages per topic, sent at ~1 kHz
RECORDED = ['/hexabio/test/legs', '/hexabio/test/wrench']
EXCLUDED = '/other/chatter'
METADATA = {'protocol': 'flexion_sine', 'rig': 'default', 'specimen': 'L4-L5 #3',
            'controller': 'siso', 'revision': 'abc123', 'cycles': 3}

# Publishes N messages at ~1 kHz on each topic once the recorder's status says it has matched
# the publishers, waits until every message is acknowledged, prints the recorder's last status.
PUBLISHER = r'''
import json, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from geometry_msgs.msg import WrenchStamped
from hexabio_msgs.msg import LegStates
from std_msgs.msg import String

n, legs_topic, wrench_topic, other_topic = int(sys.argv[1]), *sys.argv[2:5]
rclpy.init()
node = rclpy.create_node('burst_publisher')
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
pubs = [node.create_publisher(LegStates, legs_topic, qos),
        node.create_publisher(WrenchStamped, wrench_topic, qos),
        node.create_publisher(String, other_topic, qos)]
status = {}
node.create_subscription(
    String, '/hexabio/recorder/status', lambda m: status.update(json.loads(m.data)),
    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
               durability=DurabilityPolicy.TRANSIENT_LOCAL))

def spin_until(done, timeout):
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    return done()

# Discovery is not symmetric: wait until both sides have matched.
assert spin_until(lambda: all(status.get('publishers', {}).get(t) for t in sys.argv[2:4])
                  and all(p.get_subscription_count() for p in pubs[:2]), 30), status
legs, wrench, other = LegStates(), WrenchStamped(), String(data='not recorded')
t0 = time.monotonic()
for k in range(n):
    legs.sequence = k
    legs.actuator_length[0] = 0.001 * k
    wrench.header.frame_id = 'load_cell'
    wrench.wrench.force.x = float(k)
    pubs[0].publish(legs)
    pubs[1].publish(wrench)
    pubs[2].publish(other)
    time.sleep(max(0.0, t0 + (k + 1) * 1e-3 - time.monotonic()))
rate = n / (time.monotonic() - t0)
for p in pubs[:2]:
    assert p.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
spin_until(lambda: status.get('messages', 0) >= 2 * n, 10)
print(json.dumps({'rate': rate, 'status': status}), flush=True)
'''


def recorder_command(install_dir, *params):
    exe = install_dir / 'hexabio_bringup' / 'lib' / 'hexabio_bringup' / 'recorder'
    return [exe, '--ros-args', *[a for p in params for a in ('-p', p)]]


def wait_for_exit(process, timeout=20):
    try:
        return process.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f'{process.args[0]} did not exit in {timeout} s:\n{process.log.read_text()}')


def test_recorder_records_every_message_of_the_matching_topics(install_dir, spawn, tmp_path):
    bag = tmp_path / 'trial_bag'
    recorder = spawn('recorder', *recorder_command(
        install_dir, f'output:={bag}',
        'metadata:=' + ros_arg_value(metadata_entries(METADATA))))
    publisher = subprocess.run([sys.executable, '-c', PUBLISHER, str(N), *RECORDED, EXCLUDED],
                               capture_output=True, text=True, timeout=120)
    assert publisher.returncode == 0, publisher.stderr + recorder.log.read_text()
    report = json.loads(publisher.stdout.splitlines()[-1])
    recorder.send_signal(signal.SIGINT)
    assert wait_for_exit(recorder) == 0, recorder.log.read_text()
    log = recorder.log.read_text()
    assert 'recording' in log and 'Traceback' not in log, log

    status = report['status']  # what a trial runner sees while recording
    assert status['bag'] == str(bag) and status['dropped'] == 0
    assert all(status['topics'][t] == N for t in RECORDED), status

    data = read_bag(bag)
    assert sorted(data) == RECORDED  # the excluded topic and the status topic stay out
    legs = data['/hexabio/test/legs']
    wrenches = data['/hexabio/test/wrench']
    np.testing.assert_array_equal([m.sequence for _, m in legs], np.arange(N))
    np.testing.assert_array_equal([m.wrench.force.x for _, m in wrenches], np.arange(N))
    assert wrenches[0][1].header.frame_id == 'load_cell'
    for items in (legs, wrenches):  # receive times: system clock, ns, non-decreasing
        t_ns = np.array([t for t, _ in items])
        assert (np.diff(t_ns) >= 0).all()
        assert abs(t_ns[-1] * 1e-9 - time.time()) < 120

    with open(next(bag.glob('*.mcap')), 'rb') as stream:  # the mcap package reads it too
        reader = make_reader(stream)
        counts = {}
        for schema, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        schemas = {c.topic: reader.get_summary().schemas[c.schema_id].name
                   for c in reader.get_summary().channels.values()}
    assert counts == {t: N for t in RECORDED}
    assert schemas == {RECORDED[0]: 'hexabio_msgs/msg/LegStates',
                       RECORDED[1]: 'geometry_msgs/msg/WrenchStamped'}

    stored = read_metadata(bag)
    assert {k: stored[k] for k in METADATA} == {
        k: v if isinstance(v, str) else json.dumps(v) for k, v in METADATA.items()}
    print(f'\n{2 * N} messages at {2 * report["rate"]:.0f} msg/s, none lost')


def test_recorder_closes_the_bag_on_sigterm(install_dir, spawn, tmp_path):
    bag = tmp_path / 'bag'
    recorder = spawn('recorder', *recorder_command(install_dir, f'output:={bag}'))
    deadline = time.monotonic() + 30
    while 'recording' not in recorder.log.read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    recorder.send_signal(signal.SIGTERM)
    assert wait_for_exit(recorder) == 0, recorder.log.read_text()
    assert (bag / 'metadata.yaml').is_file()
    assert read_bag(bag) == {}


def test_invalid_metadata_is_refused_naming_the_parameter(install_dir, tmp_path):
    result = subprocess.run(
        [str(a) for a in recorder_command(install_dir, f'output:={tmp_path / "bag"}',
                                          "metadata:=['protocol']")],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'metadata' in result.stderr and 'Traceback' not in result.stderr
    assert not (tmp_path / 'bag').exists()


def test_an_existing_output_is_refused(install_dir, tmp_path):
    existing = tmp_path / 'old_bag'
    existing.mkdir()
    (existing / 'old_bag.mcap').write_bytes(b'a previous trial')
    result = subprocess.run([str(a) for a in recorder_command(install_dir,
                                                              f'output:={existing}')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'output' in result.stderr and 'exists' in result.stderr
    assert (existing / 'old_bag.mcap').read_bytes() == b'a previous trial'


# ---- the pure core (hexabio_bringup.record.recording) -------------------------------------------
def test_topic_filter_records_the_regex_and_optionally_rosout():
    wanted = topic_filter(DEFAULT_TOPICS_REGEX)
    assert wanted('/hexabio/legs/state') and not wanted('/other/chatter')
    assert not wanted(STATUS_TOPIC) and not wanted('/rosout')
    assert topic_filter(DEFAULT_TOPICS_REGEX, record_rosout=True)('/rosout')
    with pytest.raises(RecorderConfigError, match='topics_regex'):
        topic_filter('([')


def test_metadata_is_key_value_entries():
    assert parse_metadata(['cycles=3', 'note=a=b']) == {'cycles': '3', 'note': 'a=b'}
    assert parse_metadata([]) == {}
    assert parse_metadata(metadata_entries(METADATA)) == {
        k: v if isinstance(v, str) else json.dumps(v) for k, v in METADATA.items()}
    for entries, why in ((['protocol'], r'metadata\[0\]: must be key=value'),
                         (['a=1', '=2'], r'metadata\[1\]'),
                         (['a=1', 'a=2'], "key 'a' given twice")):
        with pytest.raises(RecorderConfigError, match=why):
            parse_metadata(entries)


def test_the_recorder_config_names_a_bad_parameter():
    assert RecorderConfig().custom_data() == {}
    with pytest.raises(RecorderConfigError, match='parameter take_period: must be in'):
        RecorderConfig(take_period=0.0)
    with pytest.raises(RecorderConfigError, match='topics_regex'):
        RecorderConfig(topics_regex='([')
    with pytest.raises(RecorderConfigError, match=r'metadata\[0\]'):
        RecorderConfig(metadata=['x'])
    assert RecorderConfig().wanted('/rig2', ())('/rig2/hexabio/legs/state')


def test_output_must_be_new(tmp_path):
    with pytest.raises(RecorderConfigError, match='output'):
        check_output('')
    (tmp_path / 'empty').mkdir()
    assert check_output(str(tmp_path / 'empty')) == tmp_path / 'empty'  # the writer makes it
    assert not (tmp_path / 'empty').exists()
    (tmp_path / 'file').write_text('x')
    with pytest.raises(RecorderConfigError, match='exists'):
        check_output(str(tmp_path / 'file'))
