"""Per-cycle cost of joint load control (issue #5): the controller's 250 Hz update and the
spine specimen's 1 kHz model (linearization + advance), against their budgets (4 ms and
1 ms cycles; a 2-core VM shares them with the rig).

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_joint_load.py [--cycles 5000]

The controller runs the flexion protocol's targets against a spring with load-cell-like
noise (so its filter, adaptation and checks all work); the specimen is driven along a
1 Hz, 3 deg flexion with coupling, hysteresis and viscoelastic states live. Printed:
median and p99 per call, us.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def _stats(name: str, dt: list[float]) -> None:
    a = np.array(dt) * 1e6
    print(f'{name:44s} median {np.median(a):7.1f} us   p99 {np.percentile(a, 99):7.1f} us')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--cycles', type=int, default=5000)
    args = ap.parse_args()
    from hexabio_control.joint_frames import offset_from_cor_pose
    from hexabio_control.joint_load import JointLoadController, load_load_protocol
    from hexabio_control.protocol.cor import CorSetpoint
    from hexabio_kinematics import default_rig
    from hexabio_sim.specimens import load_specimen
    from hexabio_sim.specimens.base import pose_from_displacement
    from hexabio_sim.specimens.spine import default_spine_path

    rig = default_rig()
    lp = load_load_protocol('flexion_ry_7p5Nm')
    ctl = JointLoadController(lp.modes)
    ctl.start(np.zeros(6))
    rng = np.random.default_rng(0)
    k = np.array([1e5, 1e5, 1e6, 100.0, 100.0, 200.0])
    T_home_cor = rig.T_home @ rig.T_platform_cor
    cor_setpoint = CorSetpoint(rig)
    q = np.zeros(6)
    t_update, t_setpoint, t_offset = [], [], []
    for i in range(args.cycles):
        tp = 4.0 + i * ctl.dt
        target, rate = lp.targets.setpoint(tp)
        load = k * q + rng.normal(0, [0.3, 0.3, 0.3, 0.015, 0.015, 0.015])
        t0 = time.perf_counter()
        q_cmd, u = ctl.update(target, rate, load, q)
        t1 = time.perf_counter()
        T_sp, tw = cor_setpoint(q_cmd, u)
        t2 = time.perf_counter()
        offset_from_cor_pose(T_home_cor, T_sp @ rig.T_platform_cor)
        t3 = time.perf_counter()
        t_update.append(t1 - t0)
        t_setpoint.append(t2 - t1)
        t_offset.append(t3 - t2)
        q = q_cmd.copy()
    _stats('JointLoadController.update (250 Hz)', t_update)
    _stats('CorSetpoint of its command', t_setpoint)
    _stats('offset_from_cor_pose (measured COR)', t_offset)
    spec = load_specimen(rig, default_spine_path())
    V = np.zeros(6)
    t_lin, t_adv = [], []
    for i in range(args.cycles):
        d = np.radians(3.0) * np.sin(2 * np.pi * i * 1e-3) * np.array([0, 0, 0, 0.1, 1, 0.05])
        T = pose_from_displacement(spec.T_base_neutral, d)
        t0 = time.perf_counter()
        spec.linearization(T, V)
        t1 = time.perf_counter()
        spec.advance(T, V, 1e-3)
        t2 = time.perf_counter()
        t_lin.append(t1 - t0)
        t_adv.append(t2 - t1)
    _stats('SpineSpecimen.linearization (1 kHz)', t_lin)
    _stats('SpineSpecimen.advance (1 kHz)', t_adv)


if __name__ == '__main__':
    main()
