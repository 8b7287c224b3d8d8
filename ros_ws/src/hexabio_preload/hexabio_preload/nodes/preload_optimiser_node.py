"""preload_optimiser: the redundant leg's force that keeps the six ballscrew legs backlash-free.

It runs at a fixed rate (default 250 Hz; issue #4 asks at least 250 Hz).

Inputs: platform/pose and platform/twist (the sensing-frame estimator's), load_cell/wrench
(the specimen's wrench on the platform, in the load cell's frame). The platform's
acceleration is the twist's derivative, low-passed (accel_filter_frequency). Each cycle
runs hexabio_preload's PreloadOptimizer on the newest inputs and publishes
preload/solution (hexabio_msgs/PreloadSolution): the desired redundant-leg force, the six
leg forces it predicts, the smallest margin to the backlash-free bound and the status.
Infeasible demands name the leg (violated_leg: 0..5, 6 = the redundant leg), inputs older
than stale_timeout or non-finite are refused: either way the last feasible preload is
published again (never NaN).

In lockstep (use_sim_time) it runs on the states of its due steps instead of a timer
(hexabio_core.lockstep.PRELOAD_SOLUTION): every twist in order feeds the
acceleration filter, and a due step's pose, twist and load-cell wrench make the solution,
stamped with that state's time (leg_servo waits for it).
"""
from __future__ import annotations

from collections import deque
import sys
import time

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import PreloadSolution as PreloadSolutionMsg
import numpy as np
from rclpy.node import Node

from hexabio_core.health import ALIVE, ERROR, late_rule, Rule
from hexabio_core.lockstep import PRELOAD_SOLUTION, StepClock
from hexabio_core.nodes.common import (
    BurstLog,
    drop_through,
    lockstep_enabled,
    publish_diagnostics,
    QOS_CONTROL,
    QOS_LOCKSTEP,
    run,
    stream_qos,
)
from hexabio_core.nodes.parameters import declare_table
from hexabio_core.nodes.wire import read_pose, read_spatial, stamp_ns, stamp_pair, WireError
from hexabio_core.streams import NAMES
from hexabio_kinematics import default_rig, load_rig
from hexabio_preload.optimizer import (
    PRELOAD_NODE_PARAMS,
    PRELOAD_PARAMS,
    PreloadParams,
    PreloadStep,
)
from hexabio_preload.warmup import prime

# the level of its /diagnostics status (hexabio_core.health): a solver failure leaves
# the redundant leg on the last solution; an infeasible demand holds the last feasible one
PRELOAD_HEALTH = (
    Rule('solves', 'solution published', ALIVE),
    Rule('invalid', 'solver failures', level=ERROR),
    Rule('infeasible', 'infeasible demands (the last feasible preload held)'),
    Rule('inexact', 'QP solves not converged (the nearest feasible tension held)'),
    late_rule('late_cycles', 'cycles'),
)


class PreloadOptimiserNode(Node):

    def __init__(self):
        super().__init__('preload_optimiser')
        node = declare_table(self, PRELOAD_NODE_PARAMS)
        params = declare_table(self, PRELOAD_PARAMS, PreloadParams)
        rate, f_acc = node['rate'], node['accel_filter_frequency']
        self.stale_timeout = node['stale_timeout']
        self.rig = load_rig(node['rig_file']) if node['rig_file'] else default_rig()
        self.step = PreloadStep(self.rig, params, f_acc)
        self.core = self.step.optimizer
        prime(self.rig, params)  # kernels loaded before the first cycle
        self.lockstep = lockstep_enabled(self)
        self.clock = StepClock()
        self._twists: deque = deque()  # lockstep: (stamp ns, twist) in order
        self._poses: dict[int, np.ndarray] = {}
        self._wrenches: dict[int, np.ndarray] = {}
        self._solver_code = (PreloadSolutionMsg.SOLVER_CLOSED_FORM
                             if params.solver == 'closed_form' else PreloadSolutionMsg.SOLVER_QP)
        self.dt = 1.0 / rate
        self._T = self._twist = None
        self._pose_time = self._wrench_time = -np.inf
        self._wrench_lc = np.zeros(6)
        self._burst = BurstLog(self.get_logger())
        self.qos_stream = stream_qos(self.lockstep)
        self.pub = self.create_publisher(PreloadSolutionMsg, NAMES['preload_solution'],
                                         self.qos_stream)
        qos = QOS_LOCKSTEP if self.lockstep else QOS_CONTROL
        self.create_subscription(PoseStamped, NAMES['platform_pose'], self._on_pose,
                                 qos, raw=True)
        self.create_subscription(TwistStamped, NAMES['platform_twist'], self._on_twist,
                                 qos, raw=True)
        self.create_subscription(WrenchStamped, NAMES['load_cell_wrench'], self._on_wrench,
                                 qos, raw=True)
        self.solves = 0
        # timer cycles, those starting more than half a period late, the longest gap (s)
        self.cycles = self.late_cycles = 0
        self.max_gap = 0.0
        self._last_cycle = None
        if not self.lockstep:
            self.create_timer(self.dt, self._cycle)
        publish_diagnostics(self, lambda: {
            'solves': self.solves, 'infeasible': self.core.infeasible_count,
            'invalid': self.core.invalid_count, 'inexact': self.core.inexact_count,
            'cycles': self.cycles,
            'late_cycles': self.late_cycles, 'max_gap_ms': round(self.max_gap * 1e3, 2)},
            rules=PRELOAD_HEALTH, hardware_id=self.rig.name)
        self.get_logger().info(f'preload for rig {self.rig.name!r}: {params.solver}, '
                               f'{rate:g} Hz, margin {params.margin:g} N')

    # ---- inputs ---------------------------------------------------------------------
    def _on_pose(self, data: bytes) -> None:
        try:
            self._T = read_pose(data)[1]
            self._pose_time = time.monotonic()
        except WireError as err:
            self._burst.report('platform/pose', str(err))
            return
        if self.lockstep:
            self._poses[stamp_ns(data)] = self._T
            self._run_ready()

    def _on_twist(self, data: bytes) -> None:
        try:
            stamp, tw = read_spatial(data, TwistStamped)
        except WireError as err:
            self._burst.report('platform/twist', str(err))
            return
        if self.lockstep:
            self._twists.append((stamp_ns(data), tw))
            self._run_ready()
        else:
            self.step.observe_twist(stamp, tw)
            self._twist = tw

    def _on_wrench(self, data: bytes) -> None:
        try:
            self._wrench_lc = read_spatial(data, WrenchStamped)[1]
            self._wrench_time = time.monotonic()
        except WireError as err:
            self._burst.report('load_cell/wrench', str(err))
            return
        if self.lockstep:
            self._wrenches[stamp_ns(data)] = self._wrench_lc
            self._run_ready()

    def _run_ready(self) -> None:
        """Lockstep: each twist in order; a due step once its pose and wrench are in."""
        while self._twists:
            ns, tw = self._twists[0]
            k = ns // self.clock.period_ns
            due = PRELOAD_SOLUTION.due(k)
            if due and (ns not in self._poses or ns not in self._wrenches):
                return
            self._twists.popleft()
            self.step.observe_twist(self.clock.time(k), tw)
            if due:
                t0 = time.perf_counter()
                T, w = self._poses.pop(ns), self._wrenches.pop(ns)
                sol = self.step.solve(T, tw, w)
                self._publish(sol, sol.message, self.clock.stamp_pair(k), t0)
            drop_through(self._poses, ns)  # those of non-due steps too
            drop_through(self._wrenches, ns)

    # ---- the cycle ------------------------------------------------------------------
    def _cycle(self) -> None:
        now = time.monotonic()
        t0 = time.perf_counter()
        if self._last_cycle is not None:
            gap = now - self._last_cycle
            self.late_cycles += gap > 1.5 * self.dt
            self.max_gap = max(self.max_gap, gap)
        self._last_cycle = now
        self.cycles += 1
        if self._T is None or self._twist is None:
            return  # nothing to work on yet
        stale = [name for name, t in (('platform/pose', self._pose_time),
                                      ('load_cell/wrench', self._wrench_time))
                 if now - t > self.stale_timeout]
        T = self._T
        if stale:
            message = f'stale input: {", ".join(stale)}'
            sol = self.core.hold(message)
        else:
            sol = self.step.solve(T, self._twist, self._wrench_lc)
            message = sol.message
        self._publish(sol, message, stamp_pair(time.time()), t0)

    def _publish(self, sol, message: str, stamp: tuple[int, int], t0: float) -> None:
        if message:
            self._burst.report('preload', message)
        m = PreloadSolutionMsg()
        m.header.stamp.sec, m.header.stamp.nanosec = stamp
        m.header.frame_id = 'base'
        m.status = sol.status  # the message's STATUS_* (tests/test_msgs.py)
        m.solver = self._solver_code
        m.redundant_force = float(sol.forces[6])
        m.actuator_force = sol.forces[:6].tolist()
        p = self.core.params
        m.min_margin = float(np.min(p.sign * sol.forces[:6]) - p.margin)
        m.violated_leg = next((k - 1 for k in sol.violated if k != 7), 6 if sol.violated
                              else -1)
        m.solve_time = time.perf_counter() - t0
        m.message = message
        self.pub.publish(m)
        self.solves += 1

    def close(self) -> None:
        self._burst.flush()


def main(args=None) -> int:
    return run(PreloadOptimiserNode, args)


if __name__ == '__main__':
    sys.exit(main())
