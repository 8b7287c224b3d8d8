"""Per-cycle cost of the preload optimiser's solvers on the Table 3.5 stream (issue #18 aims:
the QP path <= 30 us median and <= 100 us p99 per solve, next to the closed form).

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_preload.py [--seconds S] [--smoothing 0,1e3,1e6]

The stream: the six protocols of Table 3.5 (hexabio preload-trials), each sampled at
1 kHz from its setpoints (SetpointStream, as the trial runner makes them) over its whole
duration or its first S seconds; the default specimen's wrench at each setpoint through
the simulated load cell (its noise and filter); every twist feeds PreloadStep's
acceleration filter and every 4th state is a solve, as the preload_optimiser node runs
at 250 Hz. Each row times PreloadOptimizer.update (the compiled model, the solve and the
checks: the node's cycle less the message conversion) per solve, as the thread's CPU time
(what a shared, loaded host's preemption does not inflate) and wall time, and counts the solves
that were inexact (a QP not converged: the nearest feasible tension held), infeasible,
and the largest tension difference to the closed form. No asserts: the figures are
printed (tests/test_preload.py checks the behaviour).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

PROTOCOLS = ('shear_x_1mm', 'shear_y_1mm', 'compression_z_0p4mm', 'bending_x_6deg',
             'bending_y_6deg', 'twist_z_6deg')


def table35_stream(rig, seconds: float | None, seed: int = 1):
    """Per protocol: (poses (n, 4, 4), twists (n, 6), accels (n, 6), external wrenches
    (n, 6)) of the 250 Hz solves, the accelerations from every 1 kHz twist."""
    from hexabio_control.protocol.files import load_protocol, protocol_path
    from hexabio_control.protocol.timeline import SetpointStream
    from hexabio_core.lockstep import PRELOAD_SOLUTION, StepClock
    from hexabio_preload.dynamics import platform_wrench_from_load_cell
    from hexabio_preload.optimizer import PreloadStep
    from hexabio_sim.params import load_sim_params
    from hexabio_sim.sensors import LoadCell
    from hexabio_sim.specimens import load_specimen

    clock = StepClock()
    specimen = load_specimen(rig)
    T_lc_cor = np.linalg.inv(rig.T_platform_load_cell) @ rig.T_platform_cor
    out = {}
    for name in PROTOCOLS:
        protocol = load_protocol(protocol_path(name))
        duration = protocol.duration if seconds is None else min(seconds, protocol.duration)
        load_cell = LoadCell(load_sim_params().load_cell, T_lc_cor,
                             np.random.default_rng(seed))
        setpoints = SetpointStream(rig, protocol, clock, 0.0)
        accel = PreloadStep(rig)  # only its acceleration filter
        rows = []
        for k in range(clock.steps(duration)):
            T, twist = setpoints.at(k)
            _, rate_cor = setpoints.offset_and_rate(k)
            wrench_lc = load_cell.sample(specimen.wrench(T @ rig.T_platform_cor, rate_cor))
            accel.observe_twist(clock.time(k), twist)
            if PRELOAD_SOLUTION.due(k):
                rows.append((T, twist, accel.accel.copy(),
                             platform_wrench_from_load_cell(rig, T, wrench_lc)))
        out[name] = tuple(np.array(c) for c in zip(*rows))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=None,
                    help='of each protocol (default: all of it, 154-304 s)')
    ap.add_argument('--smoothing', default='0,1e3,1e6', help='values of rho to run')
    ap.add_argument('--solvers', default='closed_form,proxsuite,osqp')
    args = ap.parse_args()
    import hexabio_kinematics as hk
    from hexabio_preload.dynamics import InverseDynamics
    from hexabio_preload.optimizer import PreloadOptimizer, PreloadParams

    rig = hk.default_rig()
    model = InverseDynamics(rig)
    t0 = time.perf_counter()
    stream = table35_stream(rig, args.seconds)
    n = sum(len(s[0]) for s in stream.values())
    print(f'Table 3.5 stream: {n} solves at 250 Hz over {len(stream)} protocols '
          f'(made in {time.perf_counter() - t0:.0f} s; load average '
          f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs); per solve, us: CPU time of '
          f'the thread (not counting preemption), and wall time')
    print('  rho    solver       cpu median p99   max   wall median  p99')
    for rho in (float(r) for r in args.smoothing.split(',')):
        tension = {}
        for solver in args.solvers.split(','):
            wall, cpu, t_all, inexact, infeasible = [], [], [], 0, 0
            T, V, A, W = next(iter(stream.values()))
            PreloadOptimizer(model, PreloadParams(solver=solver)).update(T[0], V[0], A[0],
                                                                         W[0])  # imports
            for T, V, A, W in stream.values():  # each protocol from a fresh optimiser
                opt = PreloadOptimizer(model, PreloadParams(smoothing=rho, solver=solver))
                for k in range(len(T)):
                    a, b = time.perf_counter_ns(), time.thread_time_ns()
                    sol = opt.update(T[k], V[k], A[k], W[k])
                    cpu.append(time.thread_time_ns() - b)
                    wall.append(time.perf_counter_ns() - a)
                    t_all.append(sol.tension)
                inexact += opt.inexact_count
                infeasible += opt.infeasible_count
            tension[solver] = t_all = np.array(t_all)
            wall, cpu = np.array(wall) / 1e3, np.array(cpu) / 1e3
            ref = tension.get('closed_form')
            diff = '' if ref is None or solver == 'closed_form' else \
                f'  |t - closed form| max {np.max(np.abs(t_all - ref)):.2g} N'
            print(f'  {rho:<6g} {solver:<12} {np.median(cpu):6.1f} {np.percentile(cpu, 99):6.1f}'
                  f' {cpu.max():7.0f}   {np.median(wall):6.1f} {np.percentile(wall, 99):7.1f}'
                  f'   inexact {inexact}  infeasible {infeasible}{diff}')


if __name__ == '__main__':
    main()
