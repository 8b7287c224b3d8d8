"""An operator's ABORT (what the console's button publishes: a Fault with code
FAULT_OPERATOR_ABORT) during a graph trial: leg_servo holds from its next state, the trial
runner ends the trial after holding for HOLD_AFTER_ABORT, the report says aborted and the
command exits non-zero; the bag holds the abort and the hold."""
import json
import threading
import time

from hexabio_msgs.msg import Fault, LegCommands
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from hexabio_bringup.record.bag import read_bag
from hexabio_core.nodes.common import QOS_EVENTS
from hexabio_core.streams import TOPICS


def test_an_operator_abort_holds_the_legs_and_ends_the_trial_with_its_report(
        tmp_path, install_dir, spawn):
    out = tmp_path / 'trial'
    trial = spawn('trial', 'hexabio', 'trial', '--protocol', 'demo', '--clock', 'lockstep',
                  '--quiet', '--out', out)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('test_operator', context=context)
    sim_time = [0.0]
    node.create_subscription(Clock, TOPICS['clock'], lambda m: sim_time.__setitem__(
        0, m.clock.sec + 1e-9 * m.clock.nanosec), 10)
    pub = node.create_publisher(Fault, TOPICS['faults'], QOS_EVENTS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    try:
        deadline = time.monotonic() + 120
        while sim_time[0] < 4.0 and trial.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert trial.poll() is None and sim_time[0] >= 4.0, trial.log.read_text()[-2000:]
        fault = Fault(severity=Fault.SEVERITY_FAULT, code=Fault.FAULT_OPERATOR_ABORT,
                      source='test_operator', message='operator abort: test')
        fault.header.stamp = node.get_clock().now().to_msg()
        pub.publish(fault)
        t_abort = sim_time[0]
        code = trial.wait(timeout=120)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    log = trial.log.read_text()
    assert code == 1, log[-2000:]
    report = json.loads((out / 'report.json').read_text())
    assert not report['valid']
    assert 'operator abort: test' in report['run']['aborted'], report['run']
    msgs = read_bag(out / 'bag', [TOPICS['faults'], TOPICS['legs_command']])
    assert any(m.code == Fault.FAULT_OPERATOR_ABORT for _, m in msgs[TOPICS['faults']])
    commands = [m for _, m in msgs[TOPICS['legs_command']]]
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in commands])
    modes = np.array([m.mode for m in commands])
    # the trial moved before the abort and held from shortly after it to its last step
    assert (modes[stamps < t_abort - 0.5] != LegCommands.MODE_HOLD).any()
    held = np.flatnonzero(modes != LegCommands.MODE_HOLD)
    first_hold = held[-1] + 1
    assert first_hold < len(modes), 'the legs never held'
    assert stamps[first_hold] < t_abort + 0.2  # the fault reached leg_servo at once
    assert stamps[-1] < 33.5  # the trial ended early (the demo is 33 s plus its settle)
    # and ran its last HOLD_AFTER_ABORT (0.5 s) in the hold, recorded
    assert stamps[-1] - stamps[first_hold] > 0.4, (stamps[first_hold], stamps[-1])
    lengths = np.array([m.length for m in commands[first_hold:]])
    assert np.ptp(lengths, axis=0).max() < 1e-7  # braked: the hold does not creep
