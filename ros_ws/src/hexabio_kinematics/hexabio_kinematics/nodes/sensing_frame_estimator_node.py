"""sensing_frame_estimator: sensing-leg FK at 1 kHz -> platform/specimen pose, twist, COR wrench.

Subscribes legs/state (LegStates) and load_cell/wrench (WrenchStamped, load_cell frame);
on every leg state publishes platform/pose, platform/twist (base), specimen/pose (base) and
specimen/wrench (specimen_cor), stamped with the leg state's stamp.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LegStates
import numpy as np
from rclpy.node import Node

from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.estimator import EstimatorParams, SensingFrameEstimator
from hexabio_kinematics.nodes.common import (array_to_twist_stamped, array_to_wrench_stamped,
                                             BurstLog, declare, FRAMES,
                                             matrix_to_pose_stamped, publish_diagnostics,
                                             QOS_EVENTS, QOS_STREAM, run, stamp_to_sec,
                                             TOPICS, wrench_to_array)


class SensingFrameEstimatorNode(Node):

    def __init__(self):
        super().__init__('sensing_frame_estimator')
        rig_file = declare(self, 'rig_file', '', 'rig YAML file; empty = the default rig')
        accel_t = declare(self, 'accel_std_translation', 0.05,
                          'Kalman filter white-noise acceleration, m/s^2')
        accel_r = declare(self, 'accel_std_rotation', 0.5,
                          'Kalman filter white-noise angular acceleration, rad/s^2')
        meas_t = declare(self, 'measurement_std_translation', 1e-7,
                         'sensing-frame position noise, m')
        meas_r = declare(self, 'measurement_std_rotation', 1e-6,
                         'sensing-frame orientation noise, rad')
        self.rig = load_rig(rig_file) if rig_file else default_rig()
        self.core = SensingFrameEstimator(self.rig, EstimatorParams(
            measurement_std=(meas_t, meas_r), accel_std=(accel_t, accel_r)))
        self._wrench = np.zeros(6)
        self._burst = BurstLog(self.get_logger())
        self.pub_platform_pose = self.create_publisher(PoseStamped, TOPICS['platform_pose'],
                                                       QOS_STREAM)
        self.pub_platform_twist = self.create_publisher(TwistStamped, TOPICS['platform_twist'],
                                                        QOS_STREAM)
        self.pub_specimen_pose = self.create_publisher(PoseStamped, TOPICS['specimen_pose'],
                                                       QOS_STREAM)
        self.pub_specimen_wrench = self.create_publisher(
            WrenchStamped, TOPICS['specimen_wrench'], QOS_STREAM)
        self.pub_fault = self.create_publisher(Fault, TOPICS['faults'], QOS_EVENTS)
        self.create_subscription(WrenchStamped, TOPICS['load_cell_wrench'], self._on_wrench,
                                 QOS_STREAM)
        self.create_subscription(LegStates, TOPICS['legs_state'], self._on_legs, QOS_STREAM)
        self.estimates = 0
        publish_diagnostics(self, lambda: {'estimates': self.estimates,
                                           'fk_failures': self.core.fk_failures,
                                           'refused': sum(self._burst.total.values())})
        self.get_logger().info(f'estimating from the sensing legs of rig {self.rig.name!r}')

    def _on_wrench(self, msg: WrenchStamped) -> None:
        w = wrench_to_array(msg.wrench)
        if np.isfinite(w).all():
            self._wrench = w
        elif self._burst.report('load_cell/wrench', 'non-finite wrench refused'):
            self._fault(Fault.FAULT_INVALID_INPUT, 'wrench', 'non-finite load-cell wrench')

    def _on_legs(self, msg: LegStates) -> None:
        est = self.core.update(stamp_to_sec(msg.header.stamp), msg.sensing_length,
                               self._wrench)
        if not est.ok:
            if self._burst.report('sensing FK', est.error):
                self._fault(Fault.FAULT_INVALID_INPUT, 'sensing_length', est.error)
            return  # publish nothing we cannot trust
        stamp = msg.header.stamp
        self.pub_platform_pose.publish(matrix_to_pose_stamped(est.T_base_platform, stamp,
                                                              FRAMES['base']))
        self.pub_specimen_pose.publish(matrix_to_pose_stamped(est.T_base_cor, stamp,
                                                              FRAMES['base']))
        self.pub_specimen_wrench.publish(array_to_wrench_stamped(est.wrench_cor, stamp,
                                                                 FRAMES['specimen_cor']))
        self.pub_platform_twist.publish(array_to_twist_stamped(est.twist_platform, stamp,
                                                               FRAMES['base']))
        self.estimates += 1

    def _fault(self, code: int, field: str, message: str) -> None:
        f = Fault(severity=Fault.SEVERITY_WARN, code=code, source=self.get_name(),
                  field=field, message=message)
        f.header.stamp = self.get_clock().now().to_msg()
        self.pub_fault.publish(f)


def main(args=None) -> int:
    return run(SensingFrameEstimatorNode, args)


if __name__ == '__main__':
    sys.exit(main())
