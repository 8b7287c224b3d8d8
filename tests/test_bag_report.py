"""Bags and trial reports: a synthetic trial written to a real MCAP bag reads back intact with
rosbags and with mcap, its metadata round-trips, and the report finds the tracking errors and
timing faults planted in it."""

import copy
import json
import math
import signal
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hexabio_bringup.record import bag as bagmod
from hexabio_bringup.record.bag import (
    BagClosedError,
    BagWriter,
    read_bag,
    read_metadata,
    read_series,
    typestore,
)
from hexabio_bringup.report.trial_report import format_table, make_report, timing_stats
from hexabio_control.protocol.files import protocol_from_dict
from hexabio_kinematics.rig import default_rig
from hexabio_kinematics.transforms import pose_from_xyzrpy, poses_from_xyzrpy

from helpers.processes import REPO

NS = '/hexabio'
T0_NS = 1_700_000_000 * 10 ** 9  # trial start, epoch ns (stamps far from 0, as on a rig)
MS = 10 ** 6
MEAS_OFFSET_NS = 400_000  # measurements are stamped 0.4 ms after each setpoint
ERROR_AMPLITUDE = np.array([10e-6, 20e-6, 5e-6, 1e-4, 2e-4, 5e-5])  # m, rad
ERROR_PHASE = np.arange(6) * 0.7  # rad
ERROR_FREQUENCY = 5.0  # Hz: a whole number of periods in every 2 s analysed window
TRUE_SCALE = 0.5  # the ground truth is off the command by half the measured error
GAP = range(3000, 3005)  # legs/command sequence numbers dropped from the bag
LATE_STATE = 2000  # this legs/state message is received 0.7 ms late
METADATA = {'trial_id': 'synthetic-1', 'operator': 'yes', 'note': '1:30',
            'controller': 'SISO', 'control_period': 0.001, 'gains': {'kp': [1.0, 2.5]}}
PROTOCOL = {
    'name': 'synthetic', 'move_time': 1.0, 'preconditioning_cycles': 1,
    'phases': [
        {'name': 'sine_x', 'pause_before': 0.5, 'cycles': 2, 'axes': {
            'x': {'waveform': 'sine', 'amplitude': 0.002, 'frequency': 1.0}}},
        {'name': 'bend', 'pause_before': 0.5, 'pause_after': 0.5, 'cycles': 2,
         'preconditioning_cycles': 0, 'axes': {
             'rx': {'waveform': 'haversine', 'amplitude': 0.035, 'frequency': 1.0},
             'z': {'waveform': 'haversine', 'amplitude': -0.0004, 'frequency': 2.0}}},
    ]}


def planted_error(t):
    """(N, 6) m/rad error at trial times t (N,), s."""
    return ERROR_AMPLITUDE * np.sin(2 * np.pi * ERROR_FREQUENCY * t[:, None] + ERROR_PHASE)


class Msgs:
    """rosbags message constructors."""

    def __init__(self):
        self.t = typestore().types

    def header(self, t_ns, frame):
        sec, nanosec = divmod(int(t_ns), 10 ** 9)
        return self.t['std_msgs/msg/Header'](
            stamp=self.t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec),
            frame_id=frame)

    def pose(self, t_ns, T, frame='base'):
        x, y, z = (float(v) for v in T[:3, 3])
        qx, qy, qz, qw = (float(v) for v in Rotation.from_matrix(T[:3, :3]).as_quat())
        g = self.t
        return g['geometry_msgs/msg/PoseStamped'](
            header=self.header(t_ns, frame), pose=g['geometry_msgs/msg/Pose'](
                position=g['geometry_msgs/msg/Point'](x=x, y=y, z=z),
                orientation=g['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)))

    def wrench(self, t_ns, w):
        g = self.t
        v3 = g['geometry_msgs/msg/Vector3']
        return g['geometry_msgs/msg/WrenchStamped'](
            header=self.header(t_ns, 'specimen_cor'), wrench=g['geometry_msgs/msg/Wrench'](
                force=v3(x=w[0], y=w[1], z=w[2]), torque=v3(x=w[3], y=w[4], z=w[5])))

    def leg_command(self, t_ns, seq, length):
        return self.t['hexabio_msgs/msg/LegCommands'](
            header=self.header(t_ns, 'base'), mode=1, length=length, velocity=np.zeros(6),
            force=np.zeros(6), redundant_mode=0, redundant_length=0.0,
            redundant_velocity=0.0, redundant_force=0.0, sequence=seq)

    def leg_state(self, t_ns, seq, length):
        return self.t['hexabio_msgs/msg/LegStates'](
            header=self.header(t_ns, 'base'), actuator_length=length,
            actuator_velocity=np.zeros(6), actuator_force=np.full(6, 100.0),
            sensing_length=length + 0.01, sensing_velocity=np.zeros(6), redundant_length=0.5,
            redundant_velocity=0.0, redundant_force=-200.0, status=0, sequence=seq)

    def event(self, t_ns, e):
        return self.t['hexabio_msgs/msg/TrialEvent'](
            header=self.header(t_ns, ''), event=e.event, trial_id='synthetic-1',
            phase=e.phase, cycle=e.cycle, message=e.message)

    def fault(self, t_ns):
        return self.t['hexabio_msgs/msg/Fault'](
            header=self.header(t_ns, ''), severity=1, code=3, source='leg_servo',
            field='length', message='leg 2 near its stroke limit')


def rig_under_test():
    # a COR off the platform axis and turned, so that platform -> COR conversion matters
    return default_rig().with_cor(pose_from_xyzrpy([0.01, -0.02, 0.15, 0.0, 0.0, 0.3]))


def write_trial(path, protocol, rig, error_scale=1.0):
    """A 1 kHz synthetic trial: setpoints from the protocol, measurements = command + the
    planted error, stamped 0.4 ms later. Returns {topic: messages written}."""
    m = Msgs()
    T_cor_home = np.asarray(rig.T_home) @ np.asarray(rig.T_platform_cor)
    T_pc_inv = np.linalg.inv(np.asarray(rig.T_platform_cor))
    k = np.arange(int(protocol.duration * 1000) + 1)
    t_cmd = k * 1e-3
    t_meas = t_cmd + MEAS_OFFSET_NS * 1e-9
    q_cmd = protocol.sample(t_cmd).offset
    q_meas = protocol.sample(t_meas).offset + error_scale * planted_error(t_meas)
    q_true = protocol.sample(t_meas).offset + TRUE_SCALE * planted_error(t_meas)
    T_platform = T_cor_home @ poses_from_xyzrpy(q_cmd) @ T_pc_inv
    T_meas = T_cor_home @ poses_from_xyzrpy(q_meas)
    T_true = T_cor_home @ poses_from_xyzrpy(q_true)
    with BagWriter(path, METADATA) as bag:
        for e in protocol.events():
            t_ns = T0_NS + round(e.t * 1e9)
            bag.write(f'{NS}/trial/events', t_ns, m.event(t_ns, e))
        bag.write(f'{NS}/faults', T0_NS + 2000 * MS, m.fault(T0_NS + 2000 * MS))
        for i in k:
            stamp = T0_NS + int(i) * MS
            length = np.full(6, 0.5 + 1e-6 * i)
            bag.write(f'{NS}/setpoint/pose', stamp + 100_000, m.pose(stamp, T_platform[i]))
            s_meas = stamp + MEAS_OFFSET_NS
            bag.write(f'{NS}/specimen/pose', s_meas + 200_000, m.pose(s_meas, T_meas[i]))
            bag.write(f'{NS}/sim/specimen_pose_true', s_meas + 100_000,
                      m.pose(s_meas, T_true[i]))
            bag.write(f'{NS}/specimen/wrench', s_meas + 200_000,
                      m.wrench(s_meas, [1.0, 2.0, -30.0, 0.1, 0.2, 0.3]))
            if i not in GAP:
                bag.write(f'{NS}/legs/command', stamp + 150_000,
                          m.leg_command(stamp, int(i), length))
            late = 700_000 if i == LATE_STATE else 0
            bag.write(f'{NS}/legs/state', stamp + 500_000 + 200_000 + late,
                      m.leg_state(stamp + 500_000, int(i), length))
        return bag.counts


@pytest.fixture(scope='module')
def protocol():
    return protocol_from_dict(copy.deepcopy(PROTOCOL))


@pytest.fixture(scope='module')
def trial(tmp_path_factory, protocol):
    path = tmp_path_factory.mktemp('trial') / 'bag'
    rig = rig_under_test()
    counts = write_trial(path, protocol, rig)
    return path, rig, counts


def test_typestore_finds_the_messages_in_the_source_tree_and_in_the_install(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    source = bagmod.msg_dir()
    assert source == REPO / 'ros_ws/src/hexabio_msgs/msg'
    install = REPO / 'ros_ws/install/hexabio_msgs'
    if not (install / 'share/hexabio_msgs/msg').is_dir():
        pytest.skip('the workspace is not built')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(install))
    installed = bagmod.msg_dir()
    assert installed == install / 'share/hexabio_msgs/msg'
    names = sorted(p.stem for p in source.glob('*.msg'))
    assert names == sorted(p.stem for p in installed.glob('*.msg'))
    a, b = typestore(source), typestore(installed)
    for name in names:
        assert a.hash_rihs01(f'hexabio_msgs/msg/{name}') == \
            b.hash_rihs01(f'hexabio_msgs/msg/{name}')


def test_bag_reads_back_with_rosbags(trial, protocol):
    path, _, counts = trial
    data = read_bag(path)
    assert {t: len(v) for t, v in data.items()} == counts
    assert counts[f'{NS}/legs/command'] == counts[f'{NS}/legs/state'] - len(GAP)
    times = [t for t, _ in data[f'{NS}/specimen/pose']]
    assert times == sorted(times)
    t_ns, state = data[f'{NS}/legs/state'][10]
    assert t_ns == T0_NS + 10 * MS + 700_000
    assert (state.header.stamp.sec, state.header.stamp.nanosec) == divmod(T0_NS + 10 * MS
                                                                          + 500_000, 10 ** 9)
    np.testing.assert_allclose(state.actuator_length, 0.5 + 1e-5)
    assert (state.sequence, state.redundant_force) == (10, -200.0)
    events = [m for _, m in data[f'{NS}/trial/events']]
    assert [(e.event, e.phase, e.cycle) for e in events] == \
        [(e.event, e.phase, e.cycle) for e in protocol.events()]
    only = read_bag(path, [f'{NS}/faults', f'{NS}/not/recorded'])
    assert len(only[f'{NS}/faults']) == 1 and only[f'{NS}/not/recorded'] == []


def test_series_are_columns_in_si(trial):
    path, rig, _ = trial
    s = read_series(path)
    pose = s[f'{NS}/specimen/pose']
    n = len(pose['t'])
    assert pose['xyzrpy'].shape == (n, 6) and pose['frame_id'] == 'base'
    np.testing.assert_allclose(pose['t'] - pose['stamp'], 200e-6, atol=1e-6)
    assert s[f'{NS}/specimen/wrench']['wrench'][0].tolist() == [1.0, 2.0, -30.0, 0.1, 0.2, 0.3]
    legs = s[f'{NS}/legs/state']
    assert legs['actuator_length'].shape == (n, 6)
    assert legs['sequence'][:3].tolist() == [0, 1, 2] and 'STATUS_OK' not in legs
    ev = s[f'{NS}/trial/events']
    assert ev['event'][0] == 0 and ev['phase'][1] == 'sine_x'
    # the COR of the first setpoint (home) sits at the rig's home COR
    T_cor_home = np.asarray(rig.T_home) @ np.asarray(rig.T_platform_cor)
    np.testing.assert_allclose(pose['xyzrpy'][0, :3], T_cor_home[:3, 3], atol=1e-4)


def test_bag_reads_back_with_mcap(trial):
    from mcap.reader import make_reader

    path, _, counts = trial
    (mcap_file,) = path.glob('*.mcap')
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(counts)
        for topic, channel in channels.items():
            schema = summary.schemas[channel.schema_id]
            assert (schema.encoding, channel.message_encoding) == ('ros2msg', 'cdr')
            assert summary.statistics.channel_message_counts[channel.id] == counts[topic]
        assert summary.schemas[channels[f'{NS}/legs/state'].schema_id].name == \
            'hexabio_msgs/msg/LegStates'
        store = typestore()
        _, _, message = next(reader.iter_messages(topics=[f'{NS}/faults']))
        fault = store.deserialize_cdr(message.data, 'hexabio_msgs/msg/Fault')
        assert (fault.code, fault.source) == (3, 'leg_servo')


def test_metadata_round_trips_in_custom_data(trial):
    path, _, _ = trial
    stored = read_metadata(path)
    assert stored == {k: v if isinstance(v, str) else json.dumps(v) for k, v in METADATA.items()}
    assert {k: json.loads(stored[k]) for k in ('control_period', 'gains')} == \
        {k: METADATA[k] for k in ('control_period', 'gains')}
    (mcap_file,) = path.glob('*.mcap')
    assert read_metadata(mcap_file) == stored  # the rosbag2 record inside the .mcap


def test_write_raw_takes_rclpy_serialized_bytes(tmp_path):
    serialization = pytest.importorskip('rclpy.serialization')
    geometry = pytest.importorskip('geometry_msgs.msg')
    msg = geometry.PoseStamped()
    msg.header.frame_id = 'base'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.pose.position.x, msg.pose.orientation.w = 0.25, 1.0
    with BagWriter(tmp_path / 'raw', {}) as bag:
        bag.add_topic('/raw', 'geometry_msgs/msg/PoseStamped')
        bag.write_raw('/raw', 7, serialization.serialize_message(msg))
        bag.write('/raw', 8, typestore().deserialize_cdr(
            serialization.serialize_message(msg), 'geometry_msgs/msg/PoseStamped'))
    (first, second) = read_bag(tmp_path / 'raw')['/raw']
    assert first[0] == 7 and first[1] == second[1]
    assert (first[1].pose.position.x, first[1].header.stamp.nanosec) == (0.25, 345)


def test_close_is_idempotent_and_keeps_everything_written(tmp_path):
    m = Msgs()
    with pytest.raises(RuntimeError, match='boom'):
        with BagWriter(tmp_path / 'crash', {'a': 'b'}) as bag:
            bag.write('/f', 1, m.fault(1))
            raise RuntimeError('boom')
    bag.close()
    with pytest.raises(BagClosedError):
        bag.write('/f', 2, m.fault(2))
    assert len(read_bag(tmp_path / 'crash')['/f']) == 1
    assert read_metadata(tmp_path / 'crash') == {'a': 'b'}


def test_close_from_a_signal_handler_loses_no_message(tmp_path):
    m = Msgs()
    bag = BagWriter(tmp_path / 'signal', {})
    previous = signal.signal(signal.SIGALRM, lambda *_: bag.close())
    written, deadline = 0, time.monotonic() + 20.0
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        while time.monotonic() < deadline:
            bag.write('/hexabio/legs/state', written, m.leg_state(written, written, np.ones(6)))
            written += 1
    except BagClosedError:
        pass
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert bag.closed and written > 0
    got = read_bag(tmp_path / 'signal')['/hexabio/legs/state']
    assert [t for t, _ in got] == list(range(written))


def test_timing_stats_find_late_cycles_and_missing_sequence_numbers():
    seq = np.delete(np.arange(1000, dtype=np.int64), [100, 101, 102, 500])
    stamp = seq * 1e-3
    stats = timing_stats(stamp, stamp + 2e-4, seq, 1e-3)
    assert stats['sequence'] == {'first': 0, 'last': 999, 'missing': 4, 'gaps': 2,
                                 'out_of_order': 0}
    assert stats['stamp_period']['late_count'] == 2  # the 4 ms and the 2 ms gap
    assert stats['stamp_period']['max'] == pytest.approx(4e-3)
    wrap = np.array([2 ** 32 - 2, 2 ** 32 - 1, 0, 2])  # uint32 wraps: one number missing
    assert timing_stats(np.arange(4) * 1e-3, np.arange(4) * 1e-3, wrap,
                        1e-3)['sequence']['missing'] == 1


def test_report_finds_the_planted_errors_and_timing_faults(trial, protocol, tmp_path):
    path, rig, _ = trial
    report = make_report(path, tmp_path / 'out', protocol, rig)
    assert json.loads((tmp_path / 'out/report.json').read_text()) == report
    for name in ('tracking.png', 'error.png'):
        assert (tmp_path / 'out' / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    axes = ['x', 'y', 'z', 'rx', 'ry', 'rz']
    rms = np.array([report['rms_tracking_error'][a] for a in axes])
    np.testing.assert_allclose(rms, ERROR_AMPLITUDE / math.sqrt(2), rtol=2e-3)
    peak = np.array([report['peak_tracking_error'][a] for a in axes])
    np.testing.assert_allclose(peak, ERROR_AMPLITUDE, rtol=2e-3)
    rms_true = np.array([report['rms_tracking_error_true'][a] for a in axes])
    np.testing.assert_allclose(rms_true, TRUE_SCALE * ERROR_AMPLITUDE / math.sqrt(2),
                               rtol=2e-3)
    assert report['samples_analysed'] == 4000  # 2 phases x 2 analysed 1 s cycles at 1 kHz
    assert max(report['command_vs_protocol_peak'].values()) < 1e-9
    assert report['warnings'] == []
    assert report['time_origin']['source'] == 'EVENT_TRIAL_START'
    assert report['metadata'] == read_metadata(path)

    cmd = report['timing'][f'{NS}/legs/command']
    assert cmd['sequence']['missing'] == len(GAP) and cmd['sequence']['gaps'] == 1
    assert cmd['stamp_period']['late_count'] == 1
    assert cmd['stamp_period']['max'] == pytest.approx((len(GAP) + 1) * 1e-3, abs=1e-6)
    state = report['timing'][f'{NS}/legs/state']
    assert state['sequence']['missing'] == 0
    assert state['stamp_period']['late_count'] == 0
    assert state['receive_period']['late_count'] == 1  # received 0.7 ms late: a 1.7 ms period
    assert state['stamp_period']['mean'] == pytest.approx(1e-3, abs=1e-7)
    assert state['latency']['mean'] == pytest.approx(200e-6, abs=2e-6)

    assert report['faults']['count'] == 1
    assert report['faults']['by_code'] == {'FAULT_LIMIT': 1}
    assert report['events']['count'] == len(protocol.events())
    assert report['events']['by_event']['EVENT_CYCLE_START'] == 5


def test_report_with_the_wrong_cor_says_so(trial, protocol, tmp_path):
    path, _, _ = trial
    report = make_report(path, tmp_path, protocol, default_rig(), plot=False)
    assert report['warnings'] and 'T_platform_cor' in report['warnings'][0]


def test_format_table_compares_controllers(trial, protocol, tmp_path):
    path, rig, _ = trial
    siso = make_report(path, tmp_path, protocol, rig, plot=False)
    decoupled = copy.deepcopy(siso)
    decoupled['rms_tracking_error'] = {a: v / 4 for a, v in siso['rms_tracking_error'].items()}
    table = format_table({'SISO': siso, 'decoupled SISO': decoupled})
    lines = table.splitlines()
    assert 'SISO' in lines[1] and 'decoupled SISO' in lines[1] and 'reduction' in lines[1]
    x = next(line for line in lines if line.startswith('x (um)')).split()
    assert float(x[2]) == pytest.approx(1e6 * ERROR_AMPLITUDE[0] / math.sqrt(2), rel=2e-3)
    assert float(x[-1]) == pytest.approx(75.0)
    rx = next(line for line in lines if line.startswith('rx (deg)')).split()
    assert float(rx[2]) == pytest.approx(math.degrees(ERROR_AMPLITUDE[3]) / math.sqrt(2),
                                         rel=2e-3)
    assert lines[-1].split() == ['mean', '75.0']
