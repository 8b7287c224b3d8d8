"""Compile the numba kernels into their on-disk cache (run once after a build)."""
from __future__ import annotations

import time

from .kinematics import forward_kinematics, forward_kinematics_batch, jacobian
from .rig import default_rig


def main() -> None:
    t0 = time.perf_counter()
    rig = default_rig()  # compiles ik, jacobian, det6 while validating the home pose
    forward_kinematics(rig, [0.5] * 6)
    jacobian(rig, rig.T_home)
    forward_kinematics_batch(rig, [[0.5] * 6])
    print(f'hexabio_kinematics: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
