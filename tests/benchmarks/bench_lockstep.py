"""Real-time factor of the lockstep graph and of the offline runner, and where a lockstep
step's time goes (issue #13).

    source tools/env.sh
    python tests/benchmarks/bench_lockstep.py [--protocol demo] [--controller decoupled]
                                              [--runs 1]

Runs ``hexabio trial`` (lockstep: sim_rig, sensing_frame_estimator, leg_servo, recorder and
the trial runner, one process each) and ``hexabio trial --offline`` on the same protocol and
prints, from their report.json:
- the real-time factor (simulated s per wall s of the stepping; the graph's start-up is
  not in it, the offline bag is) and whether the two reports agree (compare.py, 1e-9);
- per step: the wall time, the round trip sim_rig waits for (state out -> leg_servo's
  command in: p50, p99, from sim_rig's counters) and each process's CPU time (from its
  diagnostics): the critical path is sim_rig's own work plus that round trip; the
  estimator, the recorder and the runner run beside it on the second core.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import subprocess
import tempfile


def trial(protocol: str, controller: str, out: Path, offline: bool) -> dict:
    cmd = ['hexabio', 'trial', '--protocol', protocol, '--controller', controller, '--quiet',
           '--out', str(out)] + (['--offline'] if offline else [])
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f'{" ".join(cmd)} failed ({r.returncode}):\n{r.stderr[-2000:]}')
    return json.loads((out / 'report.json').read_text())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--protocol', default='demo')
    p.add_argument('--controller', default='decoupled')
    p.add_argument('--runs', type=int, default=1, help='lockstep graph runs')
    args = p.parse_args()
    from hexabio_bringup.report.compare import largest_relative_difference

    with tempfile.TemporaryDirectory() as tmp:
        offline = trial(args.protocol, args.controller, Path(tmp) / 'offline', True)
        o = offline['run']
        print(f'offline: {o["cycles"]} steps, {o["realtime_factor"]:.2f}x real time '
              f'(loop {o["sim_time"] / o["loop_wall_time"]:.2f}x; bag '
              f'{o["wall_time"] - o["loop_wall_time"]:.2f} s of {o["wall_time"]:.2f} s)')
        for k in range(args.runs):
            g = trial(args.protocol, args.controller, Path(tmp) / f'graph{k}', False)
            run = g['run']
            steps = run['steps']
            wall_us = run['stream_wall_time'] / steps * 1e6
            rig = run['diagnostics']['sim_rig']
            diff = largest_relative_difference(offline, g)
            print(f'lockstep run {k + 1}: {steps} steps, {run["realtime_factor"]:.2f}x real '
                  f'time, {wall_us:.0f} us per step; largest relative difference from '
                  f'offline {diff:.1e}')
            print(f'  round trip sim_rig -> leg_servo -> sim_rig: p50 '
                  f'{float(rig["latency_p50_us"]):.0f} us, p99 '
                  f'{float(rig["latency_p99_us"]):.0f} us, longest '
                  f'{float(rig["answer_wait_max_ms"]):.1f} ms')
            cpu = run.get('cpu_time_s', {})
            for node, seconds in sorted(cpu.items(), key=lambda kv: -(kv[1] or 0)):
                if seconds:  # includes start-up (imports, kernels: ~1-2 s per process)
                    print(f'  {node:24s} {seconds:7.1f} s CPU, {seconds / steps * 1e6:6.0f} '
                          f'us per step')


if __name__ == '__main__':
    main()
