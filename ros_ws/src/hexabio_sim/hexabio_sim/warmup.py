"""Compile the simulated rig's numba kernels into their on-disk cache (after a build)."""
from __future__ import annotations

import time

import numpy as np

from hexabio_core.hardware import LegCommand, MODE_HOLD, MODE_POSITION
from hexabio_kinematics import default_rig, inverse_kinematics
from hexabio_sim.redundant_leg import RedundantLegModel
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.knee import default_knee_path


def prime(rig, params=None, specimen=None) -> None:
    """Run a throwaway SimRig through a hold and a position command.

    A node calls this at start-up: the first command then finds its kernels loaded. With a
    redundant leg, a throwaway RedundantLegModel steps once too.

    Parameters
    ----------
    rig : Rig
        The rig (hexabio_kinematics.rig.Rig).
    params : SimParams or None, optional
        The simulation's parameters (None: SimRig's default).
    specimen : Specimen or None, optional
        The specimen (None: the rig's, load_specimen(rig)).
    """
    sim = SimRig(rig, params, specimen or load_specimen(rig))
    sim.configure()
    L = inverse_kinematics(rig, rig.T_home)
    for k, mode in enumerate((MODE_HOLD, MODE_POSITION, MODE_POSITION)):
        sim.read(k * 1e-3, 1e-3)
        sim.write(k * 1e-3, 1e-3, LegCommand(stamp=k * 1e-3, mode=mode, length=L.copy(),
                                             velocity=np.zeros(6), force=np.zeros(6)))
    if rig.redundant_leg is not None:
        leg = RedundantLegModel(rig.redundant_leg)
        leg.configure(0.43, -500.0)
        leg.step(1e-3, 0.43, 0.0, leg.drive_position, 0.0)


def main() -> None:
    """Prime the default rig's kernels and the knee's, and print how long it took (s)."""
    t0 = time.perf_counter()
    rig = default_rig()
    prime(rig)
    knee = load_specimen(rig, default_knee_path())  # the knee's kernels (_knee_kernel)
    knee.linearization(knee.T_base_neutral, np.zeros(6))
    knee.contacts(knee.T_base_neutral)
    print(f'hexabio_sim: kernels ready in {time.perf_counter() - t0:.1f} s')


if __name__ == '__main__':
    main()
