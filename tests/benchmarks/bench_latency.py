"""Sensor-to-command latency and late cycles of the 1 kHz loop through the ROS graph, one
process per node and composed, next to the machine's own scheduling floor.

    source tools/env.sh
    python tests/benchmarks/bench_latency.py [--seconds 20] [--controller decoupled]
                                             [--modes processes,composed]

1. Floor: a bare Python loop sleeping to 1 ms deadlines (what any 1 kHz loop on this
   machine gets at best): how late it wakes (p50, p99, share > 1 ms) and the CPU time the
   hypervisor stole meanwhile (/proc/stat 'steal'), both over --seconds.
2. For each mode, the graph sim_rig + sensing_frame_estimator + leg_servo (no recorder, no
   setpoint stream: the servo answers every state with a hold) runs --seconds after it is
   ready; sim_rig's own counters (published on /diagnostics) give the latency from
   publishing a leg state to receiving the command that answers it (p50, p99), the late
   cycles (the command for the previous sample had not arrived when the next sample was
   taken) and the overruns (the rig's own loop woke more than one period late).

The run's late fraction is only meaningful next to the floor: a loop cannot be on time
more often than the machine wakes it on time.
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np


def _steal_jiffies() -> int:
    with open('/proc/stat') as f:
        return int(f.readline().split()[8])


def floor(seconds: float) -> dict[str, float]:
    n = int(seconds * 1000)
    late = np.empty(n)
    hz = 100  # USER_HZ: /proc/stat counts 1/100 s
    s0, t0 = _steal_jiffies(), time.monotonic()
    for k in range(n):
        delay = t0 + k * 1e-3 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late[k] = time.monotonic() - (t0 + k * 1e-3)
    wall = time.monotonic() - t0
    import os
    steal = (_steal_jiffies() - s0) / hz / (wall * os.cpu_count())
    return {'wake_late_p50_us': float(np.median(late) * 1e6),
            'wake_late_p99_us': float(np.percentile(late, 99) * 1e6),
            'wake_late_over_1ms': float((late > 1e-3).mean()),
            'steal_fraction': steal}


def graph(mode: str, seconds: float, controller: str) -> dict[str, float]:
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy

    from hexabio_bringup.graph import default_specs, Graph
    from hexabio_core.nodes.common import (
        BackgroundSpin,
        diagnostics_values,
        make_executor,
        QOS_EVENTS,
    )
    from hexabio_core.streams import TOPICS

    specs = default_specs(controller=controller, clock='realtime')
    last: dict[str, dict[str, str]] = {}
    rclpy.init()
    node = rclpy.create_node('bench_latency')
    node.create_subscription(DiagnosticArray, TOPICS['diagnostics'],
                             lambda m: last.update(diagnostics_values(m)), QOS_EVENTS)
    spin = BackgroundSpin(make_executor())
    spin.executor.add_node(node)
    try:
        with tempfile.TemporaryDirectory() as logs, Graph(specs, logs, mode=mode) as g:
            g.wait_ready(60.0)
            time.sleep(2.0)  # start-up transients out of the window
            start = _sim(last)
            time.sleep(seconds)
            end = _sim(last)
    finally:
        spin.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    cycles = end['cycles'] - start['cycles']
    return {'cycles': cycles,
            'late_fraction': (end['late_cycles'] - start['late_cycles']) / max(cycles, 1),
            'overrun_fraction': (end['overruns'] - start['overruns']) / max(cycles, 1),
            # sim_rig's latency percentiles cover its last 20 000 samples (20 s)
            'latency_p50_us': end['latency_p50_us'], 'latency_p99_us': end['latency_p99_us']}


def _sim(last: dict) -> dict[str, float]:
    deadline = time.monotonic() + 5.0
    while 'sim_rig' not in last and time.monotonic() < deadline:
        time.sleep(0.05)
    if 'sim_rig' not in last:
        raise RuntimeError('no diagnostics from sim_rig')
    return {k: float(v) for k, v in last['sim_rig'].items()
            if k in ('cycles', 'late_cycles', 'overruns', 'latency_p50_us', 'latency_p99_us')}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--controller', default='decoupled')
    ap.add_argument('--modes', default='processes,composed')
    args = ap.parse_args()
    f = floor(args.seconds)
    print(f'floor (bare 1 kHz sleep loop, {args.seconds:g} s): wakes late p50 '
          f'{f["wake_late_p50_us"]:.0f} us, p99 {f["wake_late_p99_us"]:.0f} us, '
          f'{100 * f["wake_late_over_1ms"]:.2f} % over 1 ms; hypervisor steal '
          f'{100 * f["steal_fraction"]:.1f} % of CPU time')
    print(f'{"mode":<10} {"cycles":>7} {"late %":>7} {"overrun %":>9} {"p50 us":>8} '
          f'{"p99 us":>8}')
    for mode in args.modes.split(','):
        r = graph(mode, args.seconds, args.controller)
        print(f'{mode:<10} {r["cycles"]:>7.0f} {100 * r["late_fraction"]:>7.2f} '
              f'{100 * r["overrun_fraction"]:>9.2f} {r["latency_p50_us"]:>8.0f} '
              f'{r["latency_p99_us"]:>8.0f}')


if __name__ == '__main__':
    main()
