"""Compile the numba kernels into their on-disk cache (run once after a build).

A node whose first callback compiles a kernel stalls for seconds while its queue fills:
every kernel of the kinematics and the estimator is compiled here, at bootstrap.
"""
from __future__ import annotations

import time

import numpy as np

from hexabio_kinematics.estimator import SensingFrameEstimator
from hexabio_kinematics.kinematics import (
    forward_kinematics,
    forward_kinematics_batch,
    inverse_kinematics,
    jacobian,
)
from hexabio_kinematics.rig import default_rig


def prime_estimator(rig, params=None) -> None:
    """Run a throwaway estimator through a few samples, to load its kernels at start-up.

    A node calls this at start-up, so that loading its kernels from the cache (~20 ms at
    the first update) does not stall its first 1 kHz callbacks.

    Parameters
    ----------
    rig : Rig
        The rig the node estimates.
    params : optional
        The estimator's parameters; default its own.
    """
    est = SensingFrameEstimator(rig) if params is None else SensingFrameEstimator(rig, params)
    L = inverse_kinematics(rig, rig.T_home, 'sensing')
    for k in range(3):
        est.update(k * 1e-3, L.copy(), np.zeros(6))


def main() -> None:
    """Compile every kernel into the on-disk cache and print how long it took."""
    t0 = time.perf_counter()
    rig = default_rig()  # compiles ik, jacobian, det6 while validating the home pose
    forward_kinematics(rig, [0.5] * 6)
    jacobian(rig, rig.T_home)
    forward_kinematics_batch(rig, [[0.5] * 6])
    prime_estimator(rig)
    print(f'hexabio_kinematics: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
