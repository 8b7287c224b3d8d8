"""Compile the numba kernels into their on-disk cache (run once after a build).

A node whose first callback compiles a kernel stalls for seconds while its queue fills:
every kernel of the kinematics and the estimator is compiled here, at bootstrap.
"""
from __future__ import annotations

import time

import numpy as np

from .estimator import SensingFrameEstimator
from .kinematics import forward_kinematics, forward_kinematics_batch, inverse_kinematics, jacobian
from .rig import default_rig


def main() -> None:
    t0 = time.perf_counter()
    rig = default_rig()  # compiles ik, jacobian, det6 while validating the home pose
    forward_kinematics(rig, [0.5] * 6)
    jacobian(rig, rig.T_home)
    forward_kinematics_batch(rig, [[0.5] * 6])
    est = SensingFrameEstimator(rig)
    L = inverse_kinematics(rig, rig.T_home, 'sensing')
    for k in range(3):
        est.update(k * 1e-3, L, np.zeros(6))
    print(f'hexabio_kinematics: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
