"""Live streaming to Foxglove (issue #15): the bridge's complete message definitions, its channel
table, and the bridge on a running rig graph read by an independent WebSocket client, as the
Foxglove app reads it (its messages decoded with rosbags from the advertised schema text).

The core tests need no DDS; the graph test starts the rig (sim_rig, estimator, leg_servo on the
wall clock) and the bridge in their own processes and talks to it over a real socket."""

import asyncio
import json
from pathlib import Path
import struct
import sys
import time

import numpy as np
import pytest
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from hexabio_bringup.foxglove_bridge import (
    ChannelTable,
    DefinitionError,
    Demand,
    EVENT,
    msg_dependencies,
    offered,
    qos_kind,
    ros2msg_definition,
    SEPARATOR,
    STREAM,
)

from helpers.processes import REPO

MSG_SRC = REPO / 'ros_ws' / 'src' / 'hexabio_msgs' / 'msg'
SUBPROTOCOL = 'foxglove.sdk.v1'  # what the Foxglove SDK's server (and the app) speak
OP_MESSAGE_DATA = 0x01


# ---- complete message definitions ---------------------------------------------------------
def _share(prefix: Path, package: str, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = prefix / 'share' / package / 'msg' / f'{name}.msg'
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_a_definition_is_the_msg_file_then_each_dependency_once_as_rosbag2_writes_it(tmp_path):
    first, second = tmp_path / 'first', tmp_path / 'second'
    _share(first, 'pkg_a', {
        'Outer': '# an outer message\nuint8 MODE_X=1  # a constant\nInner[] inners\n'
                 'pkg_b/Leaf leaf\nstring<=8 short_name\nfloat64[6] values  # m\n',
        'Inner': 'pkg_b/Leaf[<=3] leaves\nint32 n\n'})
    _share(first, 'pkg_b', {'Leaf': 'float64 x\n'})
    _share(second, 'pkg_b', {'Leaf': 'float32 shadowed\n'})  # later prefix: not read
    delimiter = '\n' + '=' * 80 + '\nMSG: '
    expected = ('# an outer message\nuint8 MODE_X=1  # a constant\nInner[] inners\n'
                'pkg_b/Leaf leaf\nstring<=8 short_name\nfloat64[6] values  # m\n'
                + delimiter + 'pkg_a/Inner\npkg_b/Leaf[<=3] leaves\nint32 n\n'
                + delimiter + 'pkg_b/Leaf\nfloat64 x\n')
    # sorted dependencies, depth first, each once (Leaf: used by Outer and by Inner)
    assert ros2msg_definition('pkg_a/msg/Outer', [first, second]) == expected
    assert ros2msg_definition('pkg_a/Outer', [first, second]) == expected
    # the first prefix that has a file wins (an overlay's package shadows the underlay's)
    assert ros2msg_definition('pkg_a/msg/Outer', [second, first]) == \
        expected.replace('float64 x', 'float32 shadowed')
    assert msg_dependencies('std_msgs/Header header\nPoint p\nstring s\n', 'geo') == \
        ['geo/Point', 'std_msgs/Header']
    with pytest.raises(DefinitionError, match='no pkg_a/msg/Missing.msg'):
        ros2msg_definition('pkg_a/msg/Missing', [first])
    _share(first, 'pkg_a', {'Broken': 'pkg_c/Gone g\n'})
    with pytest.raises(DefinitionError, match='pkg_c/msg/Gone.msg'):
        ros2msg_definition('pkg_a/msg/Broken', [first])
    with pytest.raises(DefinitionError, match="'std_srvs/srv/Trigger' is not"):
        ros2msg_definition('std_srvs/srv/Trigger', [first])


def test_a_hexabio_definition_is_its_msg_file_with_its_dependencies_and_rosbags_reads_it(
        install_dir):
    text = ros2msg_definition('hexabio_msgs/msg/LegStates')
    own = (MSG_SRC / 'LegStates.msg').read_text()
    assert text.startswith(own)
    parts = text[len(own):].split('\n' + SEPARATOR + '\nMSG: ')
    assert parts[0] == ''
    named = dict(p.split('\n', 1) for p in parts[1:])
    assert list(named) == ['std_msgs/Header', 'builtin_interfaces/Time']  # Header's, depth first
    assert 'builtin_interfaces/Time stamp' in named['std_msgs/Header']
    assert 'uint32 nanosec' in named['builtin_interfaces/Time']
    # an independent reader makes the same type of it as of the .msg files
    store = get_typestore(Stores.EMPTY)
    types = get_types_from_msg(text, 'hexabio_msgs/msg/LegStates')
    assert set(types) == {'hexabio_msgs/msg/LegStates', 'std_msgs/msg/Header',
                          'builtin_interfaces/msg/Time'}
    store.register(types)
    fields = [f[0] for f in store.fielddefs['hexabio_msgs/msg/LegStates'][1]]
    assert fields[:2] == ['header', 'actuator_length'] and fields[-1] == 'sequence'
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    pose = get_types_from_msg(ros2msg_definition('geometry_msgs/msg/PoseStamped'),
                              'geometry_msgs/msg/PoseStamped')
    assert pose['geometry_msgs/msg/Pose'] == \
        tuple(jazzy.fielddefs['geometry_msgs/msg/Pose'][:2])


# ---- which topics, as which channels ------------------------------------------------------
def test_the_table_offers_the_rigs_topics_and_follows_the_graph(tmp_path):
    _share(tmp_path, 'm', {'A': 'float64 x\n', 'B': 'int32 y\n'})
    assert offered('/hexabio/legs/state') and offered('/tf') and offered('/diagnostics')
    assert not offered('/rosout') and not offered('/rig2/hexabio/legs/state')
    assert offered('/rig2/hexabio/legs/state', '/rig2') and not offered('/hexabio/x', '/rig2')
    assert qos_kind('/hexabio/faults') == EVENT and qos_kind('/tf_static') == EVENT
    assert qos_kind('/rig2/hexabio/trial/events', '/rig2') == EVENT
    assert qos_kind('/hexabio/legs/state') == STREAM and qos_kind('/tf') == STREAM
    table = ChannelTable('/', [tmp_path])
    added, removed = table.update([('/hexabio/a', ['m/msg/A']), ('/rosout', ['m/msg/A']),
                                   ('/hexabio/two', ['m/msg/A', 'm/msg/B']),
                                   ('/hexabio/none', ['m/msg/Missing'])])
    assert [s.topic for s in added] == ['/hexabio/a'] and removed == []
    assert added[0].schema == 'float64 x\n' and added[0].schema_name == 'm/msg/A'
    assert set(table.skipped) == {'/hexabio/two', '/hexabio/none'}
    assert '2 types advertised' in table.skipped['/hexabio/two']
    assert table.update([('/hexabio/a', ['m/msg/A'])]) == ([], [])
    added, removed = table.update([('/hexabio/a', ['m/msg/B'])])  # its type changed
    assert [s.type_name for s in removed] == ['m/msg/A']
    assert [s.type_name for s in added] == ['m/msg/B']
    added, removed = table.update([])
    assert added == [] and [s.topic for s in removed] == ['/hexabio/a']
    assert table.channels == {} and table.skipped == {}


def test_demand_counts_each_channels_clients():
    demand = Demand()
    demand.subscribe(1, 10)
    demand.subscribe(2, 10)
    demand.subscribe(2, 11)
    assert demand.wanted() == {10, 11} and demand.clients() == 2
    version = demand.version
    demand.unsubscribe(1, 10)
    assert demand.wanted() == {10, 11} and demand.version != version
    demand.unsubscribe(2, 10)
    demand.unsubscribe(2, 10)  # again (a disconnect after an unsubscribe): no effect
    assert demand.wanted() == {11} and demand.clients() == 1


# ---- the bridge on the rig graph ----------------------------------------------------------
WATCHED = {  # topic -> schema name
    '/hexabio/legs/state': 'hexabio_msgs/msg/LegStates',
    '/hexabio/platform/pose': 'geometry_msgs/msg/PoseStamped',
    '/hexabio/load_cell/wrench': 'geometry_msgs/msg/WrenchStamped',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    # rig_view's: what the app's 3D panel draws (tf2_msgs built in the workspace)
    '/tf': 'tf2_msgs/msg/TFMessage',
    '/tf_static': 'tf2_msgs/msg/TFMessage',
    '/hexabio/rig/markers': 'visualization_msgs/msg/MarkerArray',
}
TEST_TOPIC = '/hexabio/test/pose'
PUBLISHER = r'''
import sys, time
import rclpy
from geometry_msgs.msg import PoseStamped
rclpy.init()
node = rclpy.create_node('pose_publisher')
pub = node.create_publisher(PoseStamped, sys.argv[1], 10)
msg = PoseStamped()
for k in range(600):
    pub.publish(msg)
    time.sleep(0.1)
'''


class Client:
    """A Foxglove WebSocket protocol client on the `websockets` package: what the app does."""

    def __init__(self, ws):
        self.ws = ws
        self.channels: dict[int, dict] = {}  # id -> advertised channel
        self.unadvertised: set[int] = set()
        self.frames: list[tuple[int, int, bytes, float]] = []  # sub id, log time, data, at

    async def pump(self, seconds: float) -> None:
        """Read for ``seconds``: advertisements into channels, message data into frames."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                message = await asyncio.wait_for(self.ws.recv(), left)
            except asyncio.TimeoutError:
                return
            if isinstance(message, bytes):
                assert message[0] == OP_MESSAGE_DATA, message[:1]
                sub, log_time = struct.unpack_from('<IQ', message, 1)
                self.frames.append((sub, log_time, message[13:], time.time()))
                continue
            op = json.loads(message)
            if op['op'] == 'advertise':
                self.channels.update({c['id']: c for c in op['channels']})
            elif op['op'] == 'unadvertise':
                self.unadvertised.update(op['channelIds'])
                for i in op['channelIds']:
                    self.channels.pop(i, None)

    def by_topic(self) -> dict[str, dict]:
        return {c['topic']: c for c in self.channels.values()}

    async def until(self, predicate, what: str, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                raise AssertionError(f'timed out waiting for {what}; advertised: '
                                     f'{sorted(self.by_topic())}')
            await self.pump(0.2)

    async def subscribe(self, subs: dict[int, int]) -> None:
        await self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sub, 'channelId': channel} for sub, channel in subs.items()]}))

    async def unsubscribe(self, subs) -> None:
        await self.ws.send(json.dumps({'op': 'unsubscribe', 'subscriptionIds': list(subs)}))


def _decoder(channel: dict):
    """rosbags' deserializer for an advertised channel, from its schema text alone."""
    assert channel['schemaEncoding'] == 'ros2msg' and channel['encoding'] == 'cdr'
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel['schema'], channel['schemaName']))
    return lambda data: store.deserialize_cdr(data, channel['schemaName'])


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _bridge_status(decoded_diagnostics) -> dict[str, str] | None:
    for msg in reversed(decoded_diagnostics):
        for st in msg.status:
            if st.name == 'foxglove_bridge':
                return {kv.key: kv.value for kv in st.values}
    return None


async def _session(port: int, spawn) -> None:
    import websockets

    from hexabio_kinematics import default_rig
    from hexabio_kinematics.kinematics import inverse_kinematics

    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                  proxy=None, max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info = json.loads(await ws.recv())
        assert info['op'] == 'serverInfo' and info['name'] == 'hexabio /foxglove_bridge'
        client = Client(ws)
        await client.until(lambda: set(WATCHED) <= set(client.by_topic()),
                           'the rig\'s topics advertised')
        channels = client.by_topic()
        assert all(t.startswith('/hexabio/') or t in ('/diagnostics', '/tf', '/tf_static')
                   for t in channels), sorted(channels)
        assert '/rosout' not in channels and '/parameter_events' not in channels
        for topic, schema_name in WATCHED.items():
            c = channels[topic]
            assert (c['schemaName'], c['schemaEncoding'], c['encoding']) == \
                (schema_name, 'ros2msg', 'cdr'), c
        assert channels['/hexabio/legs/state']['schema'] == \
            ros2msg_definition('hexabio_msgs/msg/LegStates')
        # nothing is sent before a subscription
        await client.pump(0.5)
        assert client.frames == []

        subs = {1: '/hexabio/legs/state', 2: '/hexabio/platform/pose',
                3: '/hexabio/load_cell/wrench', 4: '/diagnostics', 5: '/tf', 6: '/tf_static'}
        decode = {sub: _decoder(channels[t]) for sub, t in subs.items()}
        await client.subscribe({sub: channels[t]['id'] for sub, t in subs.items()})
        t0 = time.time()
        await client.until(lambda: {f[0] for f in client.frames} == set(subs),
                           'messages on every subscription', 30)
        await client.pump(2.5)  # two diagnostics periods at least
        got = {sub: [(log, decode[sub](data)) for s, log, data, _ in client.frames
                     if s == sub] for sub in subs}
        # ~1 kHz for 2.5 s, less what best effort drops on a loaded host
        assert len(got[1]) > 250, len(got[1])
        legs = [m for _, m in got[1]]
        rig = default_rig()
        home = inverse_kinematics(rig, rig.T_home)
        lengths = np.array([m.actuator_length for m in legs])
        np.testing.assert_allclose(lengths, np.broadcast_to(home, lengths.shape), atol=2e-3)
        sequence = np.array([m.sequence for m in legs])
        stamps = np.array([_stamp(m) for m in legs])
        assert (np.diff(sequence) > 0).all() and (np.diff(stamps) > 0).all()
        log_times = np.array([log for log, _ in got[1]]) * 1e-9
        assert (np.diff(log_times) >= 0).all()
        assert t0 - 5.0 < log_times[0] and log_times[-1] < time.time() + 1.0  # receive times
        poses = [m for _, m in got[2]]
        assert all(m.header.frame_id == 'base' for m in poses)
        z = np.array([m.pose.position.z for m in poses])
        np.testing.assert_allclose(z, rig.T_home[2, 3], atol=2e-3)
        q = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                       m.pose.orientation.w] for m in poses])
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
        assert all(m.header.frame_id == 'load_cell' for _, m in got[3])
        assert np.diff([_stamp(m) for _, m in got[3]]).min() > 0
        diagnostics = [m for _, m in got[4]]
        names = {st.name for m in diagnostics for st in m.status}
        assert {'sim_rig', 'leg_servo', 'sensing_frame_estimator', 'foxglove_bridge'} <= names
        status = _bridge_status(diagnostics)
        assert status['subscribed'] == '6' and status['clients'] == '1', status
        # the frames: base -> platform streaming, the static ones latched (transient local)
        tf = {(t.header.frame_id, t.child_frame_id) for _, m in got[5] for t in m.transforms}
        assert tf == {('base', 'platform')}, tf
        static = {(t.header.frame_id, t.child_frame_id) for _, m in got[6] for t in m.transforms}
        assert static == {('platform', 'load_cell'), ('platform', 'specimen_cor')}, static
        assert int(status['forwarded']) > 0 and int(status['channels']) >= len(WATCHED)

        # unsubscribing stops that stream (and the bridge's ROS subscription); others go on
        await client.unsubscribe([1, 3])
        await client.pump(0.5)
        client.frames.clear()
        diagnostics.clear()
        status = None

        def settled():
            diagnostics.extend(decode[4](d) for s, _, d, _ in client.frames if s == 4)
            client.frames[:] = [f for f in client.frames if f[0] != 4]
            nonlocal status
            status = _bridge_status(diagnostics)
            return status is not None and status['subscribed'] == '4'
        await client.until(settled, 'the bridge to drop two subscriptions', 10)
        client.frames.clear()
        await client.pump(1.0)
        received = {f[0] for f in client.frames}
        assert 1 not in received and 3 not in received
        assert 2 in received, received

        # a topic that appears is advertised, and unadvertised once its publisher is gone
        publisher = spawn('publisher', sys.executable, '-c', PUBLISHER, TEST_TOPIC)
        await client.until(lambda: TEST_TOPIC in client.by_topic(), f'{TEST_TOPIC} advertised')
        test_id = client.by_topic()[TEST_TOPIC]['id']
        publisher.terminate()
        publisher.wait(timeout=10)
        await client.until(lambda: test_id in client.unadvertised,
                           f'{TEST_TOPIC} unadvertised', 30)


def test_the_bridge_streams_the_rig_to_a_websocket_client_as_foxglove_reads_it(
        install_dir, spawn, tmp_path):
    from hexabio_bringup.graph import default_specs, Graph

    port_file = tmp_path / 'port'
    exe = install_dir / 'hexabio_bringup' / 'lib' / 'hexabio_bringup' / 'foxglove_bridge'
    with Graph(default_specs(clock='realtime', view=True), tmp_path / 'logs') as graph:
        graph.wait_ready(timeout=120)
        bridge = spawn('bridge', exe, '--ros-args', '-p', 'port:=0', '-p',
                       f'port_file:={port_file}', '-p', 'discovery_period:=0.5')
        deadline = time.monotonic() + 60
        while not port_file.is_file():
            assert bridge.poll() is None, bridge.log.read_text()
            assert time.monotonic() < deadline, bridge.log.read_text()
            time.sleep(0.1)
        port = int(port_file.read_text())
        assert port > 0
        try:
            asyncio.run(_session(port, spawn))
        except AssertionError as err:
            raise AssertionError(f'{err}\nbridge log:\n{bridge.log.read_text()[-3000:]}')
        assert bridge.poll() is None
        bridge.terminate()
        assert bridge.wait(timeout=20) == 0, bridge.log.read_text()
        assert all(graph.alive().values())
    log = bridge.log.read_text()
    assert f'ws://127.0.0.1:{port}' in log and 'Traceback' not in log


def test_a_taken_port_is_one_line_and_exit_2(install_dir, tmp_path):
    import socket

    from helpers.processes import run

    exe = install_dir / 'hexabio_bringup' / 'lib' / 'hexabio_bringup' / 'foxglove_bridge'
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        r = run(exe, '--ros-args', '-p', f'port:={taken.getsockname()[1]}', timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert 'cannot serve on 127.0.0.1:' in r.stderr and 'Traceback' not in r.stderr
