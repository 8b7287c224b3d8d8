"""Trials through the real ROS graph (one process per node): the demo in lockstep equals
the offline run; on the wall clock (a hardware rig's way), safety: kill leg_servo -> watchdog
hold and the bag reads back, NaN setpoints refused.
"""
import json
import threading
import time

from hexabio_msgs.msg import Fault, LegCommands, LegStates
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor

from hexabio_bringup import trial
from hexabio_bringup.graph import default_specs, Graph
from hexabio_bringup.graph_trial import TrialRunner
from hexabio_bringup.record.bag import read_bag, read_metadata
from hexabio_bringup.report.compare import report_differences
from hexabio_control.protocol.files import load_protocol, protocol_path
from hexabio_core.nodes.common import BackgroundSpin, make_executor, QOS_EVENTS, QOS_STREAM
from hexabio_core.streams import TOPICS
import hexabio_kinematics as hk

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')


def test_graph_and_offline_runs_of_the_demo_agree(tmp_path, install_dir):
    """The main job: the demo through the lockstep graph gives the offline report."""
    reports = {}
    for mode in ('graph', 'offline'):
        out = tmp_path / mode
        args = ['--protocol', 'demo', '--controller', 'decoupled', '--quiet', '--out', str(out)]
        assert trial.main(args + (['--offline'] if mode == 'offline' else [])) == 0
        reports[mode] = json.loads((out / 'report.json').read_text())
    g, o = reports['graph'], reports['offline']
    assert g['valid'] and o['valid'] and g['run']['aborted'] == ''
    differences = report_differences(o, g, 1e-9)
    assert not differences, differences[:10]
    for a in AXES:  # and the figures are the rig's: sub-micrometre, as README states
        assert o['rms_tracking_error_true'][a] < (2e-6 if a in 'xyz' else np.radians(0.001))
    meta = read_metadata(tmp_path / 'graph' / 'bag')
    assert meta['mode'] == 'processes' and meta['controller'] == 'decoupled'
    assert meta['clock'] == 'lockstep'


class _Watcher:
    """A separate rclpy participant that records what the rig publishes."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('test_watcher', context=self.context)
        self.states, self.commands, self.faults = [], [], []
        self.node.create_subscription(LegStates, TOPICS['legs_state'],
                                      lambda m: self.states.append((time.monotonic(), m)),
                                      QOS_STREAM)
        self.node.create_subscription(LegCommands, TOPICS['legs_command'],
                                      lambda m: self.commands.append(m), QOS_STREAM)
        self.node.create_subscription(Fault, TOPICS['faults'],
                                      lambda m: self.faults.append(m), QOS_EVENTS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def test_killing_leg_servo_mid_trial_holds_the_rig_and_the_bag_reads_back(tmp_path,
                                                                         install_dir):
    rig = hk.default_rig()
    protocol = load_protocol(protocol_path('demo'))
    bag = tmp_path / 'bag'
    specs = default_specs(controller='decoupled', record_to=bag, metadata={'test': 'kill'},
                          clock='realtime')
    watcher = _Watcher()
    rclpy.init()
    runner = TrialRunner(rig, protocol, 'kill-test', settle=0.5, clock='realtime')
    spin = BackgroundSpin(make_executor())
    spin.executor.add_node(runner)
    try:
        with Graph(specs, tmp_path / 'logs') as graph:
            graph.wait_ready(60.0)
            deadline = time.monotonic() + 30
            while runner.pose_seen < 50 and time.monotonic() < deadline:
                time.sleep(0.05)
            streamer = threading.Thread(target=runner.stream, args=(None,), daemon=True)
            streamer.start()
            time.sleep(3.0)
            assert watcher.states[-1][1].status == LegStates.STATUS_OK
            graph.kill('leg_servo')
            assert not graph.alive()['leg_servo']
            time.sleep(1.0)
            runner.abort = 'test over'
            streamer.join(5)
            codes = graph.stop()
    finally:
        spin.stop()
        runner.destroy_node()
        rclpy.try_shutdown()
        watcher.close()
    stale = [f for f in watcher.faults if f.code == Fault.FAULT_STALE_COMMAND]
    assert stale, [f.message for f in watcher.faults]
    idle_ms = float(stale[0].message.split('for ')[1].split(' ms')[0])
    assert idle_ms <= 25.0  # watchdog 20 ms, checked once per 1 ms cycle
    assert codes['recorder'] == 0
    msgs = read_bag(bag, [TOPICS['faults'], TOPICS['legs_state']])
    assert any(m.code == Fault.FAULT_STALE_COMMAND for _, m in msgs[TOPICS['faults']])
    states = [m for _, m in msgs[TOPICS['legs_state']]]
    seqs = [m.sequence for m in states]
    # every state the rig published is in the bag once (nothing recorded is lost); the bag
    # is in receive order, which a reliable retransmission can move off publication order
    assert sorted(seqs) == list(range(min(seqs), max(seqs) + 1)) and len(seqs) > 1000
    # the rig held from the stale fault to the end, and braked legs do not move: the last
    # 0.5 s of the bag (every sample: the recorder loses none)
    assert all(m.status == LegStates.STATUS_HOLDING for m in states[-500:]), sorted(
        {m.status for m in states[-500:]})
    lengths = np.array([m.actuator_length for m in states[-500:]])
    assert np.ptp(lengths, axis=0).max() < 1e-7
    from mcap.reader import make_reader
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count >= len(seqs)


def test_nan_setpoints_are_refused_and_nothing_unsafe_reaches_a_leg(tmp_path, install_dir):
    from geometry_msgs.msg import PoseStamped
    specs = [s for s in default_specs(controller='decoupled', clock='realtime')
             if s.executable != 'recorder']
    watcher = _Watcher()
    pub = watcher.node.create_publisher(PoseStamped, TOPICS['setpoint_pose'], QOS_STREAM)
    with Graph(specs, tmp_path / 'logs') as graph:
        graph.wait_ready(60.0)
        deadline = time.monotonic() + 30
        while len(watcher.commands) < 100 and time.monotonic() < deadline:
            time.sleep(0.05)
        bad = PoseStamped()
        bad.header.frame_id = 'base'
        bad.pose.position.x = float('nan')
        bad.pose.orientation.w = 1.0
        far = PoseStamped()
        far.pose.position.z = 0.9  # legs far out of stroke
        far.pose.orientation.w = 1.0
        n_before = len(watcher.commands)
        for k in range(200):
            pub.publish(bad if k % 2 else far)
            time.sleep(0.002)
        time.sleep(1.5)  # one diagnostics period
        graph.stop()
    watcher.close()
    after = watcher.commands[n_before:]
    assert len(after) > 100
    lo, hi = hk.default_rig().actuator_stroke
    for c in after:
        assert np.isfinite(c.length).all() and np.isfinite(c.velocity).all()
        assert np.isfinite(c.force).all()
        assert c.mode == LegCommands.MODE_HOLD or ((c.length >= lo) & (c.length <= hi)).all()
    refused = [f for f in watcher.faults if f.source == 'leg_servo'
               and f.code == Fault.FAULT_INVALID_INPUT]
    assert 1 <= len(refused) < 20  # logged once per burst, not 200 times
