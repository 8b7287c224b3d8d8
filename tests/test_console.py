"""The operator console's HTTP API and node, in a real process on a real socket (port 0):
the shipped lists, an invalid upload refused naming the field with nothing started, the
token beyond 127.0.0.1, a real trial run through the CLI then listed, its report and bag
downloaded, the ABORT on hexabio/faults and the live data decoded from the graph's topics.
"""
import io
import json
from pathlib import Path
import re
import tarfile
import threading
import time
import urllib.error
import urllib.request

from geometry_msgs.msg import PoseStamped
from hexabio_msgs.msg import Fault, LegStates
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from helpers.processes import REPO, start, stop

BAD_PROTOCOL = """\
name: bad
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
move_time: 2.0
preconditioning_cycles: 1
phases:
  - name: shear_x
    cycles: 2
    axes:
      x: {waveform: haversine, amplitude: 0.001, frequency: -0.5}
"""
STARTUP = 90.0  # s: the node imports the kinematics and numba's cached kernels


class Console:
    """A console node process: its base URL, token (or None) and output root."""

    def __init__(self, tmp_path: Path, host: str = '127.0.0.1', out: Path | None = None):
        self.out = out or tmp_path / 'out'
        port_file = tmp_path / f'port-{host}'
        self.log = tmp_path / f'console-{host}.log'
        self.process = start(self.log, 'python', '-m', 'hexabio_bringup.nodes.console_node',
                             '--host', host, '--port', '0', '--port-file', port_file,
                             '--out', self.out)
        deadline = time.monotonic() + STARTUP
        url = None
        while time.monotonic() < deadline and url is None:
            assert self.process.poll() is None, self.log.read_text()
            m = re.search(r'open (http://\S+)', self.log.read_text())
            url = m.group(1) if m and port_file.exists() else None
            time.sleep(0.2)
        assert url, f'no URL after {STARTUP} s:\n{self.log.read_text()}'
        self.url = url
        self.port = int(port_file.read_text())
        self.base = f'http://{host}:{self.port}'
        m = re.search(r'token=([\w-]+)', url)
        self.token = m.group(1) if m else None

    def request(self, path: str, data: bytes | None = None, headers: dict | None = None,
                token: bool = True, timeout: float = 30.0):
        """(status, headers, body bytes) of GET (or POST with data) path."""
        url = self.base + path
        if token and self.token:
            url += ('&' if '?' in url else '?') + f'token={self.token}'
        req = urllib.request.Request(url, data=data, headers=headers or {},
                                     method='POST' if data is not None else 'GET')
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return r.status, r.headers, r.read()
        except urllib.error.HTTPError as err:
            return err.code, err.headers, err.read()

    def json(self, path: str, data: bytes | None = None, expect: int = 200):
        status, _, body = self.request(path, data)
        assert status == expect, body
        return json.loads(body)

    def live_batch(self, timeout: float = 10.0) -> dict:
        """The first batch of the event stream."""
        suffix = f'?token={self.token}' if self.token else ''
        with urllib.request.urlopen(self.base + '/api/live' + suffix, timeout=timeout) as r:
            assert r.headers['Content-Type'] == 'text/event-stream'
            while True:
                line = r.readline().decode()
                if line.startswith('data: '):
                    return json.loads(line[len('data: '):])

    def wait_finished(self, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            status = self.json('/api/status')
            if not status['running']:
                return status
            time.sleep(1.0)
        raise AssertionError(f'the trial did not finish in {timeout} s: {status}')

    def stop(self) -> None:
        stop(self.process, timeout=40)


@pytest.fixture
def console(install_dir, tmp_path):
    c = Console(tmp_path)
    yield c
    c.stop()


def test_the_shipped_lists_are_what_the_cli_runs(console):
    from hexabio_control.joint_load import available_load_protocols
    from hexabio_control.protocol.files import available_protocols

    shipped = console.json('/api/shipped')
    assert shipped['protocols']['position'] == available_protocols()
    assert 'demo' in shipped['protocols']['position']
    assert shipped['protocols']['load'] == available_load_protocols()
    assert 'default_rig' in shipped['rigs']
    assert 'specimen_ovine_lumbar_fsu' in shipped['specimens']
    assert shipped['controllers']['position'] == ['siso', 'decoupled', 'dynamics_pd']
    assert shipped['clocks'] == ['lockstep', 'realtime']
    status, headers, body = console.request('/')
    assert status == 200 and b'id="abort"' in body
    status, _, body = console.request('/plotly.min.js')
    assert status == 200 and len(body) > 1_000_000  # the venv's plotly, served locally


def test_an_invalid_upload_names_the_field_and_starts_nothing(console):
    status, _, body = console.request('/api/upload?kind=protocol&name=bad.yaml',
                                      BAD_PROTOCOL.encode())
    result = json.loads(body)
    assert status == 400 and not result['ok']
    assert ['phases.0.axes.x.frequency', 'Input should be greater than 0'] in result['fields']
    assert 'invalid protocol bad.yaml' in result['error']  # the CLI's message
    assert 'ref' not in result  # nothing to start a trial with
    # a start naming something not offered: 400 naming the field, nothing started
    status, _, body = console.request('/api/start', json.dumps(
        {'kind': 'position', 'protocol': 'upload:bad.yaml'}).encode())
    assert status == 400 and json.loads(body)['field'] == 'protocol'
    status, _, body = console.request('/api/start', json.dumps(
        {'kind': 'position', 'protocol': 'demo', 'clock': 'sundial'}).encode())
    assert status == 400 and json.loads(body)['field'] == 'clock'
    assert console.json('/api/status')['trial'] is None
    assert not [p for p in (console.out / 'console').iterdir() if p.name != 'uploads']
    # a valid upload is accepted and can be chosen
    good = (REPO / 'ros_ws/src/hexabio_control/hexabio_control/protocols/hold_home.yaml')
    result = console.json('/api/upload?kind=protocol&name=mine.yaml', good.read_bytes())
    assert result['ok'] and result['ref'].startswith('upload:')


def test_beyond_127_0_0_1_every_request_needs_the_token(install_dir, tmp_path):
    c = Console(tmp_path, host='127.0.0.2')  # loopback, but not 127.0.0.1
    try:
        assert c.token and f'token={c.token}' in c.url
        for path in ('/', '/api/shipped', '/api/trials', '/plotly.min.js'):
            assert c.request(path, token=False)[0] == 403, path
        assert c.request('/api/abort', b'', token=False)[0] == 403
        assert c.request('/api/shipped?token=wrong', token=False)[0] == 403
        assert c.request('/api/shipped')[0] == 200  # query parameter
        assert c.request('/api/shipped', headers={'X-Hexabio-Token': c.token},
                         token=False)[0] == 200
        status, headers, _ = c.request('/')
        cookie = headers['Set-Cookie'].split(';')[0]
        assert c.request('/api/trials', headers={'Cookie': cookie}, token=False)[0] == 200
        # a wrong query token beside a good header is not kept as the cookie
        status, headers, _ = c.request('/?token=wrong', headers={'X-Hexabio-Token': c.token},
                                       token=False)
        assert status == 200 and 'Set-Cookie' not in headers
    finally:
        c.stop()
    assert c.process.returncode == 0, c.log.read_text()


def test_a_trial_runs_through_the_cli_and_its_report_and_bag_download(console):
    info = console.json('/api/start', json.dumps(
        {'kind': 'position', 'protocol': 'hold_home', 'clock': 'lockstep'}).encode())
    assert info['command'].startswith('hexabio trial --protocol hold_home')
    assert info['total'] == pytest.approx(5.5)
    status, _, body = console.request('/api/start', json.dumps(
        {'kind': 'position', 'protocol': 'hold_home'}).encode())
    assert status == 409  # one trial at a time
    status = console.wait_finished(timeout=300)
    trial = status['trial']
    assert trial['returncode'] == 0, trial['output']
    assert trial['reports'] == [info['dir']]
    listed = console.json('/api/trials')
    assert listed[0]['dir'] == info['dir'] and listed[0]['protocol'] == 'hold_home'
    assert listed[0]['valid'] is True and listed[0]['aborted'] is False
    report = console.json(f'/api/report?dir={info["dir"]}')
    on_disk = json.loads((console.out / info['dir'] / 'report.json').read_text())
    assert report['report'] == on_disk
    assert [row[0] for row in report['rms']['rows']][0] == 'RMS tracking error'
    assert report['rms']['rows'][0][1]['x'] == pytest.approx(
        on_disk['rms_tracking_error']['x'] * 1e6)
    assert report['plots'] and report['has_bag']
    status, headers, body = console.request(
        f'/api/file?dir={info["dir"]}&name=report.json&download=1')
    assert status == 200 and json.loads(body) == on_disk
    assert 'attachment' in headers['Content-Disposition']
    status, _, png = console.request(f'/api/file?dir={info["dir"]}&name={report["plots"][0]}')
    assert status == 200 and png.startswith(b'\x89PNG')
    status, headers, body = console.request(f'/api/bag?dir={info["dir"]}', timeout=120)
    assert status == 200 and headers['Content-Type'] == 'application/x-tar'
    with tarfile.open(fileobj=io.BytesIO(body)) as tar:
        files = {m.name: m.size for m in tar.getmembers() if m.isfile()}
    bag = console.out / info['dir'] / 'bag'
    label = info['dir'].replace('/', '_') + '_bag'
    assert files == {f'{label}/{p.relative_to(bag).as_posix()}': p.stat().st_size
                     for p in bag.rglob('*') if p.is_file()}
    assert any(name.endswith('.mcap') for name in files)
    # outside the output root, or not a trial: refused
    assert console.request('/api/report?dir=../..')[0] == 404
    assert console.request(f'/api/file?dir={info["dir"]}&name=../report.json')[0] == 404


@pytest.fixture
def ros():
    """An rclpy node of the test's own (context) spun on a thread."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('console_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    thread.join(timeout=5)


def test_the_node_shows_the_graphs_streams_and_publishes_the_abort(console, ros):
    faults = []
    ros.create_subscription(Fault, '/hexabio/faults', faults.append,
                            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub_legs = ros.create_publisher(LegStates, '/hexabio/legs/state', qos)
    pub_pose = ros.create_publisher(PoseStamped, '/hexabio/platform/pose', qos)
    from hexabio_kinematics import default_rig
    rig = default_rig()
    T = rig.T_home @ rig.T_platform_cor  # the COR 2 mm up from home, in base
    T[2, 3] += 0.002
    T = T @ np.linalg.inv(rig.T_platform_cor)
    from hexabio_core.arrays import pose_to_wire
    x, y, z, qx, qy, qz, qw = pose_to_wire(T)
    deadline = time.monotonic() + 30
    batch = {'series': {}}
    k = 0
    while time.monotonic() < deadline and not {'legs', 'measured'} <= set(batch['series']):
        for _ in range(20):
            k += 1
            legs = LegStates(status=LegStates.STATUS_OK, sequence=k)
            legs.header.stamp.sec, legs.header.stamp.nanosec = divmod(k * 1_000_000, 10 ** 9)
            legs.actuator_force = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0]
            legs.redundant_force = -700.0
            pub_legs.publish(legs)
            pose = PoseStamped()
            pose.header = legs.header
            pose.header.frame_id = 'base'
            p, o = pose.pose.position, pose.pose.orientation
            p.x, p.y, p.z, o.x, o.y, o.z, o.w = x, y, z, qx, qy, qz, qw
            pub_pose.publish(pose)
            time.sleep(0.005)
        batch = console.live_batch()
    assert batch['series']['legs']['v'][-1] == [100.0, 200.0, 300.0, 400.0, 500.0, 600.0,
                                                -700.0]
    assert batch['series']['measured']['v'][-1][2] == pytest.approx(0.002, abs=1e-9)
    assert batch['state']['rig_status'] == 'OK'
    newest = batch['series']['legs']['t'][-1]
    assert console.json('/api/abort', b'')['published']
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not faults:
        time.sleep(0.1)
    assert faults, 'no Fault on /hexabio/faults'
    f = faults[0]
    assert (f.severity, f.code, f.source) == (Fault.SEVERITY_FAULT, Fault.FAULT_OPERATOR_ABORT,
                                              'console')
    # stamped with the newest state's stamp (simulation time in lockstep)
    assert f.header.stamp.sec + 1e-9 * f.header.stamp.nanosec >= newest - 1e-9
    batch = console.live_batch()
    assert batch['state']['fault'].startswith('console: ')
    assert any(e['kind'] == 'fault' and e['code'] == 'FAULT_OPERATOR_ABORT'
               for e in batch['log'])
