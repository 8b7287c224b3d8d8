"""Compile the preload kernels into numba's on-disk cache (after a build).

``prime`` runs them once in a node before its first cycle.
"""
from __future__ import annotations

from dataclasses import replace
import time

import numpy as np

from hexabio_kinematics import default_rig
from hexabio_preload.dynamics import InverseDynamics
from hexabio_preload.optimizer import PreloadOptimizer, PreloadParams, SOLVERS


def prime(rig, params=None) -> None:
    """Run a throwaway optimiser through a feasible and a non-finite cycle.

    The closed form and params' solver (default: every solver, to fill the cache after a
    build), at the rig's home pose with zero twist, acceleration and wrench, then with a
    non-finite twist.

    Parameters
    ----------
    rig : Rig
        The rig (hexabio_kinematics.rig.Rig), with its redundant leg.
    params : PreloadParams or None, optional
        The node's parameters; None (default): every solver in SOLVERS.
    """
    model = InverseDynamics(rig)
    for solver in SOLVERS if params is None else dict.fromkeys(('closed_form', params.solver)):
        opt = PreloadOptimizer(model, replace(params or PreloadParams(), solver=solver))
        z = np.zeros(6)
        T = np.array(rig.T_home)
        opt.update(T, z, z, z)
        opt.update(T, np.full(6, np.nan), z, z)


def main() -> None:
    """Prime the kernels for the default rig and print how long it took (s)."""
    t0 = time.perf_counter()
    prime(default_rig())
    print(f'hexabio_preload: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
