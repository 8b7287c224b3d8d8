"""Compile the simulated rig's numba kernels into their on-disk cache (after a build)."""
from __future__ import annotations

import time

from hexabio_kinematics import default_rig
from hexabio_sim.hardware import LegCommand, MODE_HOLD
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimen import load_specimen


def main() -> None:
    t0 = time.perf_counter()
    rig = default_rig()
    sim = SimRig(rig, specimen=load_specimen(rig))
    sim.configure()
    sim.read(0.0, 1e-3)
    sim.write(0.0, 1e-3, LegCommand(stamp=0.0, mode=MODE_HOLD))
    print(f'hexabio_sim: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
