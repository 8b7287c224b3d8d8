"""Per-cycle cost of the preload optimiser (issue #4 targets: closed form <= 15 us, OSQP
<= 50 us median and <= 150 us p99 on this machine).

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_preload.py [--cycles 5000]

Each cycle is one 1 kHz sample of a 1 mm / 1 deg, 1 Hz motion under a load that sweeps the
thesis's load cases (240 N shear, 1500 N axial, 60 N*m bending): the structure matrix and
the inverse dynamics, then the solve. Printed: median and p99 per cycle of the model
alone, of the closed-form solve and of the warm-started OSQP solve, and of
PreloadOptimizer.update with each (the compiled model, the solve and the checks together:
the 1 kHz path; the reference rows are the numpy/pinocchio formulation it is tested
against).
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--cycles', type=int, default=5000)
    args = ap.parse_args()
    import hexabio_kinematics as hk
    from hexabio_preload.dynamics import InverseDynamics
    from hexabio_preload.optimizer import (OsqpPreload, PreloadOptimizer, PreloadParams,
                                           PreloadProblem, solve_closed_form)

    rig = hk.default_rig()
    model = InverseDynamics(rig)
    n = args.cycles
    t = np.arange(n) * 1e-3
    s = np.sin(2 * np.pi * t)[:, None]
    X = s * np.array([1e-3, 1e-3, 1e-3, np.radians(1), np.radians(1), np.radians(1)])
    V = np.cos(2 * np.pi * t)[:, None] * 2 * np.pi * X.max(axis=0)
    A = -(2 * np.pi) ** 2 * X
    W = s * np.array([240.0, 240.0, -1500.0, 60.0, 60.0, 40.0])
    poses = [rig.T_home @ hk.pose_from_xyzrpy(x) for x in X]
    problem = PreloadProblem(model, PreloadParams())
    qp = OsqpPreload(problem)

    def timed(fn) -> np.ndarray:
        out = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter_ns()
            fn(k)
            out[k] = time.perf_counter_ns() - t0
        return out / 1e3

    inputs = [(model.structure_matrix(poses[k]),
               model.required_wrench(poses[k], V[k], A[k], W[k])) for k in range(n)]
    rows = {
        'reference model (numpy, pin)': timed(lambda k: (
            model.structure_matrix(poses[k]),
            model.required_wrench(poses[k], V[k], A[k], W[k]))),
        'closed-form solve': timed(lambda k: solve_closed_form(problem, *inputs[k])),
        'OSQP solve (warm)': timed(lambda k: qp.solve(*inputs[k])),
    }
    for solver in ('closed_form', 'osqp'):
        opt = PreloadOptimizer(model, PreloadParams(solver=solver))
        rows[f'update, {solver}'] = timed(lambda k: opt.update(poses[k], V[k], A[k], W[k]))
    print(f'{n} cycles; per cycle, us:')
    for name, us in rows.items():
        print(f'  {name:<30} median {np.median(us):7.1f}   p99 {np.percentile(us, 99):7.1f}')


if __name__ == '__main__':
    main()
