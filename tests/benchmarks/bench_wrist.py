"""Per-call cost of the cadaver wrist specimen (target: linearization < 50 us median; the
simulated rig calls it once per 1 ms cycle).

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_wrist.py [--calls 20000]

Poses and twists of a 1 Hz circumduction (40 deg FE, 20 deg RUD, 5 deg PS, 0.2 mm
translation), prepared before the timed loops. Printed: median and p99 of
WristSpecimen.linearization (closed form), .wrench, the base class's central differences
(24 wrench calls, for comparison) and SimRig.write (one 1 ms cycle) with the wrist mounted.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--calls', type=int, default=20000)
    args = ap.parse_args()
    from hexabio_core.hardware import LegCommand, MODE_POSITION
    import hexabio_kinematics as hk
    from hexabio_sim.params import load_sim_params
    from hexabio_sim.sim_rig import SimRig
    from hexabio_sim.specimens import load_specimen
    from hexabio_sim.specimens.base import pose_from_displacement, Specimen
    from hexabio_sim.specimens.wrist import default_wrist_path

    rig = hk.default_rig()
    s = load_specimen(rig, default_wrist_path())
    n = args.calls
    t = np.arange(n) * 1e-3
    ph = 2 * np.pi * t
    d = np.column_stack([2e-4 * np.sin(ph), 2e-4 * np.cos(ph), 1e-4 * np.sin(2 * ph),
                         math.radians(20) * np.cos(ph), math.radians(5) * np.sin(ph),
                         math.radians(40) * np.sin(ph)])
    V = np.gradient(d, 1e-3, axis=0)
    poses = [pose_from_displacement(s.T_base_neutral, x) for x in d]
    s.linearization(poses[0], V[0])  # compile or load the numba cache

    def timed(fn, m=n) -> np.ndarray:
        out = np.empty(m)
        for k in range(m):
            t0 = time.perf_counter_ns()
            fn(k)
            out[k] = time.perf_counter_ns() - t0
        return out / 1e3

    rows = {
        'linearization (closed form)': timed(lambda k: s.linearization(poses[k], V[k])),
        'wrench': timed(lambda k: s.wrench(poses[k], V[k])),
        'central differences (ABC)': timed(lambda k: Specimen.linearization(s, poses[k], V[k]),
                                           min(n, 2000)),
    }
    sim = SimRig(rig, load_sim_params(), s)
    sim.configure()
    L = hk.inverse_kinematics(rig, rig.T_home)
    cmd = LegCommand(stamp=0.0, mode=MODE_POSITION, length=L)
    for k in range(200):  # warm-up
        sim.read(k * 1e-3, 1e-3)
        sim.write(k * 1e-3, 1e-3, cmd)
    rows['SimRig.write (1 ms), wrist'] = timed(
        lambda k: sim.write(sim.sim_time, 1e-3, cmd), min(n, 5000))
    print(f'{n} calls; per call, us:')
    for name, us in rows.items():
        print(f'  {name:<30} median {np.median(us):7.1f}   p99 {np.percentile(us, 99):7.1f}')


if __name__ == '__main__':
    main()
