"""The sensing-frame estimator's ROS parameters, for every node that runs its core."""
from __future__ import annotations

from rclpy.node import Node

from hexabio_core.nodes.common import declare
from hexabio_kinematics.estimator import EstimatorParams


def estimator_parameters(node: Node):
    """Declare the sensing-frame estimator's parameters; returns its EstimatorParams.
    Every node that runs the estimator core declares the same ones."""
    d = EstimatorParams()
    std = (1e-12, 1e3)  # a standard deviation: positive (the filter divides by it)
    accel_t = declare(node, 'accel_std_translation', d.accel_std[0],
                      'Kalman filter white-noise acceleration, m/s^2', bounds=std)
    accel_r = declare(node, 'accel_std_rotation', d.accel_std[1],
                      'Kalman filter white-noise angular acceleration, rad/s^2', bounds=std)
    meas_t = declare(node, 'measurement_std_translation', d.measurement_std[0],
                     'sensing-frame position noise, m', bounds=std)
    meas_r = declare(node, 'measurement_std_rotation', d.measurement_std[1],
                     'sensing-frame orientation noise, rad', bounds=std)
    return EstimatorParams(measurement_std=(meas_t, meas_r), accel_std=(accel_t, accel_r))
