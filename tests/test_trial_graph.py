"""Trials through the real ROS graph (one process per node): end to end, safety (kill
leg_servo -> watchdog hold, bag reads back), NaN setpoints, and agreement with the offline
run.

The graph-vs-offline trial runs with a 0.25 s watchdog: this virtual machine's host
preempts it for up to ~20 ms at times (tests/benchmarks/bench_latency.py measures it), which
trips the default 20 ms watchdog now and then and aborts a trial. The kill test keeps the
default 20 ms: it is what it checks.
"""
import json
import threading
import time
import warnings

from hexabio_msgs.msg import Fault, LegCommands, LegStates
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

import hexabio_kinematics as hk
from hexabio_bringup import trial
from hexabio_bringup.bag import read_bag, read_metadata
from hexabio_bringup.graph import default_specs, Graph
from hexabio_bringup.graph_trial import TrialRunner
from hexabio_control.protocol import load_protocol, protocol_path
from hexabio_control.servo import ServoParams
from hexabio_kinematics.nodes.common import (BackgroundSpin, make_executor, QOS_EVENTS,
                                             QOS_STREAM, TOPICS)

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')


def test_graph_and_offline_runs_of_a_protocol_agree(tmp_path, install_dir):
    reports = {}
    for mode in ('graph', 'offline'):
        out = tmp_path / mode
        args = ['--protocol', 'demo', '--controller', 'decoupled', '--quiet', '--out', str(out),
                '--watchdog', '0.25']
        assert trial.main(args + (['--offline'] if mode == 'offline' else [])) == 0
        reports[mode] = json.loads((out / 'report.json').read_text())
    g, o = reports['graph'], reports['offline']
    assert g['run']['aborted'] == ''
    # Same protocol, same physics: the setpoints follow the protocol in both, and the
    # specimen tracks it in both. The graph's error is what its timing costs, and that is
    # the host's: 20-45 % of its cycles are late here (the hypervisor preempts the VM; see
    # bench_latency.py); measured 2-7 um and 0.002-0.005 deg RMS on a quiet host, 45 um in
    # z with another job on both cores, against the offline run's 0.1-0.7 um and
    # 1e-5-6e-4 deg. So the graph is held to 20 % of each axis's peak motion: a wrong
    # frame, sign, time origin or a stalled loop fails it, the host's jitter does not.
    # When the host starves the rig itself (measured: 65 % late cycles, 63 % of its cycles
    # overrun, in one CI run), the sampled loop sees delays of tens of ms and can degrade or
    # diverge; then what must hold is the safety: past its pose-error limit the servo holds.
    protocol = load_protocol(protocol_path('demo'))
    peak = np.abs(protocol.sample(np.arange(0.0, protocol.duration, 1e-3)).offset).max(axis=0)
    rig_timing = g['run']['diagnostics']['sim_rig']
    starved = float(rig_timing['overruns']) > 0.25 * float(rig_timing['cycles'])
    tracked = True
    for k, a in enumerate(AXES):
        floor = 10e-6 if a in 'xyz' else np.radians(0.01)
        assert o['rms_tracking_error_true'][a] < max(0.01 * peak[k], floor / 10), a
        within = g['rms_tracking_error_true'][a] < max(0.2 * peak[k], floor)
        assert within or starved, (a, rig_timing)
        tracked &= within
    if not tracked:
        # a starved host: tracking is not judged, safety is. A loop that diverged past the
        # servo's pose-error limit (with 1.5x room for the COR's lever arm) must have held
        # there; one that degraded but stayed inside it (measured: 29 % overruns, 157 um
        # RMS in x) need not.
        limit_t, limit_r = ServoParams().max_pose_error
        peak = g['peak_tracking_error']
        beyond = [a for a in AXES
                  if peak[a] is None or peak[a] > 1.5 * (limit_t if a in 'xyz' else limit_r)]
        held = any('pose error' in f and 'beyond the limit' in f for f in g['run']['faults'])
        assert held or not beyond, (beyond, g['run']['faults'])
        warnings.warn(f'graph trial on a starved host ({rig_timing}): tracking not judged')
    assert g['command_vs_protocol_peak'] == pytest.approx(o['command_vs_protocol_peak'],
                                                          rel=0.02, abs=1e-5)
    meta = read_metadata(tmp_path / 'graph' / 'bag')
    assert meta['mode'] == 'processes' and meta['controller'] == 'decoupled'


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
    specs = default_specs(controller='decoupled', record_to=bag, metadata={'test': 'kill'})
    watcher = _Watcher()
    rclpy.init()
    runner = TrialRunner(rig, protocol, 'kill-test', settle=0.5)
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
    assert all(m.status == LegStates.STATUS_HOLDING for m in states[-500:])
    lengths = np.array([m.actuator_length for m in states[-500:]])
    assert np.ptp(lengths, axis=0).max() < 1e-7
    from mcap.reader import make_reader
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count >= len(seqs)


def test_nan_setpoints_are_refused_and_nothing_unsafe_reaches_a_leg(tmp_path, install_dir):
    from geometry_msgs.msg import PoseStamped
    specs = [s for s in default_specs(controller='decoupled') if s.executable != 'recorder']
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
