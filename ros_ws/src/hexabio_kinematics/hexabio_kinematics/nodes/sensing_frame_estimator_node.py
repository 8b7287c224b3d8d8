"""sensing_frame_estimator: sensing-leg FK at 1 kHz -> platform/specimen pose, twist, COR wrench.

Subscribes legs/state (LegStates) and load_cell/wrench (WrenchStamped, load_cell frame);
on every leg state publishes platform/pose, platform/twist (base), specimen/pose (base) and
specimen/wrench (specimen_cor), stamped with the leg state's stamp. In lockstep
(use_sim_time) it takes every state in order and pairs it with the load-cell wrench of the
same stamp; otherwise it uses the newest wrench.
"""
from __future__ import annotations

from collections import deque
import sys

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LegStates
import numpy as np
from rclpy.node import Node

from hexabio_core.health import ALIVE, Rule
from hexabio_core.nodes.common import (
    BurstLog,
    lockstep_enabled,
    publish_diagnostics,
    QOS_CONTROL,
    QOS_LOCKSTEP,
    run,
    stream_qos,
)
from hexabio_core.nodes.faults import FaultPublisher
from hexabio_core.nodes.parameters import declare_table
from hexabio_core.nodes.wire import (
    LegStatesView,
    pose_bytes,
    read_spatial,
    stamp_ns,
    twist_bytes,
    WireError,
    wrench_bytes,
)
from hexabio_core.params import RIG_FILE
from hexabio_core.streams import FRAMES, NAMES
from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.estimator import ESTIMATOR_PARAMS, EstimatorParams, SensingFrameEstimator
from hexabio_kinematics.warmup import prime_estimator


class SensingFrameEstimatorNode(Node):

    def __init__(self):
        super().__init__('sensing_frame_estimator')
        rig_file = declare_table(self, (RIG_FILE,))['rig_file']
        params = declare_table(self, ESTIMATOR_PARAMS, EstimatorParams)
        self.rig = load_rig(rig_file) if rig_file else default_rig()
        self.core = SensingFrameEstimator(self.rig, params)
        prime_estimator(self.rig, params)  # kernels loaded before the first sample
        self._wrench = np.zeros(6)
        self.lockstep = lockstep_enabled(self)
        self._states: deque = deque()  # lockstep: states waiting for their wrench
        self._wrenches: dict[int, np.ndarray] = {}
        qos = QOS_LOCKSTEP if self.lockstep else QOS_CONTROL
        self._burst = BurstLog(self.get_logger())
        self.qos_stream = stream_qos(self.lockstep)
        self.pub_platform_pose = self.create_publisher(PoseStamped, NAMES['platform_pose'],
                                                       self.qos_stream)
        self.pub_platform_twist = self.create_publisher(TwistStamped, NAMES['platform_twist'],
                                                        self.qos_stream)
        self.pub_specimen_pose = self.create_publisher(PoseStamped, NAMES['specimen_pose'],
                                                       self.qos_stream)
        self.pub_specimen_wrench = self.create_publisher(
            WrenchStamped, NAMES['specimen_wrench'], self.qos_stream)
        self.faults = FaultPublisher(self)
        self.create_subscription(WrenchStamped, NAMES['load_cell_wrench'], self._on_wrench,
                                 qos, raw=True)
        self.create_subscription(LegStates, NAMES['legs_state'], self._on_legs, qos,
                                 raw=True)
        self.estimates = 0
        publish_diagnostics(self, lambda: {'estimates': self.estimates,
                                           'fk_failures': self.core.fk_failures,
                                           'refused': sum(self._burst.total.values())},
                            rules=(Rule('estimates', 'leg state estimated', ALIVE),
                                   Rule('fk_failures', 'sensing FK failures'),
                                   Rule('refused', 'refused inputs')),
                            hardware_id=self.rig.name)
        self.get_logger().info(f'estimating from the sensing legs of rig {self.rig.name!r}')

    def _on_wrench(self, data: bytes) -> None:
        try:
            _, w = read_spatial(data, WrenchStamped)
        except WireError as err:
            w, why = None, str(err)
        else:
            why = 'non-finite wrench refused'
        if w is not None and np.isfinite(w).all():
            self._wrench = w
        elif self._burst.report('load_cell/wrench', why):
            self.faults.publish(Fault.FAULT_INVALID_INPUT, why, field='load_cell/wrench')
        if self.lockstep and w is not None:
            self._wrenches[stamp_ns(data)] = self._wrench  # a refused one: the last good
            self._run_ready()

    def _on_legs(self, data: bytes) -> None:
        try:
            legs = LegStatesView(data)
        except WireError as err:
            if self._burst.report('legs/state', str(err)):
                self.faults.publish(Fault.FAULT_INVALID_INPUT, str(err), field='legs/state')
            return
        if self.lockstep:
            self._states.append(legs)
            self._run_ready()
        else:
            self._estimate(legs, self._wrench)

    def _run_ready(self) -> None:
        while self._states:
            legs = self._states[0]
            w = self._wrenches.pop(legs.stamp_ns, None)
            if w is None:
                if not any(ns > legs.stamp_ns for ns in self._wrenches):
                    return  # not here yet
                # a later one came first: this one is lost (reliable streams keep order)
                w = self._wrench
                self.faults.publish(
                    Fault.FAULT_INVALID_INPUT, f'lockstep: the wrench of step stamped '
                    f'{legs.stamp_ns} ns was lost; the last one used', field='load_cell/wrench',
                    severity=Fault.SEVERITY_FAULT)
            self._states.popleft()
            self._estimate(legs, w)

    def _estimate(self, legs, wrench) -> None:
        est = self.core.update(legs.stamp, legs.sensing_length, wrench)
        if not est.ok:
            if self._burst.report('sensing FK', est.error):
                self.faults.publish(Fault.FAULT_INVALID_INPUT, est.error, field='sensing_length')
            return  # publish nothing we cannot trust
        stamp, base = legs.stamp_pair, FRAMES['base']
        self.pub_platform_pose.publish(pose_bytes(est.T_base_platform, stamp, base))
        self.pub_specimen_pose.publish(pose_bytes(est.T_base_cor, stamp, base))
        self.pub_specimen_wrench.publish(wrench_bytes(est.wrench_cor, stamp,
                                                      FRAMES['specimen_cor']))
        self.pub_platform_twist.publish(twist_bytes(est.twist_platform, stamp, base))
        self.estimates += 1


def main(args=None) -> int:
    return run(SensingFrameEstimatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
