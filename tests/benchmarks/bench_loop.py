"""Per-component cost of one offline 1 kHz cycle (what run_offline steps, without recording).

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_loop.py [--cycles 3000] [--repeats 5] [--t0 0]

Each cycle does what the offline runner does, in its order: SimRig.read, the sensing-frame
estimator, Protocol.setpoint + CorSetpoint, LegServo.set_setpoint, LegServo.update,
the LegCommand and SimRig.write. Every component is timed on its own with perf_counter_ns;
the figures are medians per cycle (the machine is shared: repeat and compare medians, not
means). The implied real-time factor is 1 ms over the summed medians (the recorder's cost
comes on top). ``physics step`` is the compiled step alone (inside write), timed warm on a
copy of the state after the loop: the floor under write. The first cycle of a process
loads the kernels from numba's cache (~0.1 s, printed apart): means over a short run would
mostly measure that, hence the warm-up run and the medians.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

COMPONENTS = ('read', 'estimator', 'protocol', 'set_setpoint', 'servo_update', 'leg_command',
              'write')


def run(cycles: int, t0: float, controller: str, protocol: str) -> dict[str, np.ndarray]:
    """Time `cycles` cycles from trial time t0, s; returns ns per cycle per component."""
    from hexabio_control.protocol.cor import CorSetpoint
    from hexabio_control.protocol.files import load_protocol, protocol_path
    from hexabio_control.servo import LegServo, ServoParams
    from hexabio_core.hardware import LegCommand
    import hexabio_kinematics as hk
    from hexabio_kinematics.estimator import SensingFrameEstimator
    from hexabio_sim.params import load_sim_params
    from hexabio_sim.sim_rig import SimRig
    from hexabio_sim.specimens import load_specimen

    rig = hk.default_rig()
    sim = SimRig(rig, load_sim_params(), load_specimen(rig))
    sim.configure()
    est = SensingFrameEstimator(rig)
    servo = LegServo(rig, ServoParams(controller=controller))
    proto = load_protocol(protocol_path(protocol))
    cor_setpoint = CorSetpoint(rig)
    dt = 1e-3
    ns = {name: np.empty(cycles, dtype=np.int64) for name in COMPONENTS}
    c = time.perf_counter_ns
    for k in range(cycles):
        t = t0 + k * dt
        a = c()
        s = sim.read(t, dt)
        b = c()
        ns['read'][k] = b - a
        e = est.update(t, s.sensing_length, s.wrench_load_cell)
        a = c()
        ns['estimator'][k] = a - b
        q, r = proto.setpoint(t)
        T_sp, twist_sp = cor_setpoint(q, r)
        b = c()
        ns['protocol'][k] = b - a
        servo.set_setpoint(T_sp, twist_sp)
        a = c()
        ns['set_setpoint'][k] = a - b
        o = servo.update(s.actuator_length, s.actuator_velocity, e.T_base_platform,
                         e.twist_platform, e.wrench_cor)
        b = c()
        ns['servo_update'][k] = b - a
        cmd = LegCommand(stamp=t, mode=o.mode, length=o.length, velocity=o.velocity,
                         force=o.force)
        a = c()
        ns['leg_command'][k] = a - b
        sim.write(t, dt, cmd)
        b = c()
        ns['write'][k] = b - a
    ns['physics step'] = _physics_step(sim, min(cycles, 2000))
    ns['_holds'] = np.array([servo.counters.holds])
    return ns


def _physics_step(sim, n: int) -> np.ndarray:
    from hexabio_sim import physics as ph

    m = sim._model
    x, inp = sim._x.copy(), sim._inp.copy()
    sub = max(1, round(1e-3 * sim.params.physics.rate))
    out = np.empty(n, dtype=np.int64)
    c = time.perf_counter_ns
    for k in range(n):
        a = c()
        ph.step(sub, 1e-3 / sub, x, m.prm, m.geo, m.mats, m.frames, inp)
        out[k] = c() - a
    return out


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cycles', type=int, default=3000)
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--t0', type=float, default=0.0, help='trial time of the first cycle, s')
    ap.add_argument('--controller', default='decoupled')
    ap.add_argument('--protocol', default='demo')
    args = ap.parse_args(argv)
    warm = run(200, args.t0, args.controller, args.protocol)  # load (or compile) the caches
    first = sum(int(warm[name][0]) for name in COMPONENTS) * 1e-6
    medians: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        ns = run(args.cycles, args.t0, args.controller, args.protocol)
        holds = int(ns.pop('_holds')[0])
        for name, v in ns.items():
            medians.setdefault(name, []).append(float(np.median(v)) * 1e-3)
    print(f'{args.cycles} cycles x {args.repeats} runs, controller {args.controller}, '
          f'protocol {args.protocol} from t = {args.t0:g} s (servo holds in the last run: '
          f'{holds}); median per cycle, us (min .. max over runs):')
    result = {}
    for name, v in medians.items():
        result[name] = float(np.median(v))
        print(f'  {name:14s} {result[name]:7.1f}   ({min(v):.1f} .. {max(v):.1f})')
    per_run = np.sum([medians[name] for name in COMPONENTS], axis=0)
    total = float(np.median(per_run))
    result['total'] = total
    result['real_time_factor'] = 1e3 / total
    print(f'  {"total":14s} {total:7.1f}   ({per_run.min():.1f} .. {per_run.max():.1f})  '
          f'(physics step included in write)')
    print(f'implied offline real-time factor (recording excluded): {1e3 / total:.1f}x')
    print(f'first cycle of the process (numba cache loads, once): {first:.0f} ms')
    return result


if __name__ == '__main__':
    main()
