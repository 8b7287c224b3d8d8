"""Offline trial runner with every cycle recorded: loop, bag and real-time factor.

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_offline.py [--protocol demo] [--repeats 3]

Runs the protocol as ``hexabio trial --offline`` does (trial.run_one's OfflineConfig: default
rig, sim parameters and linear specimen, decoupled controller, 0.5 s settle, record_every 1)
and prints, per run: simulated time, the loop's wall time (run stats 'loop_wall_time'), the
bag's wall time (everything after the loop: encoding, writing, close), messages written, us
per message and the overall real-time factor (simulated time over loop + bag). The bag time
is split into its parts by wrapping, in this process only, the calls run_offline makes:
CDR encoding (FixedLayout.encode_rows, with the quaternions of _pose), writing
(BagWriter.write_block, write_columns and write_raw, less the encoding inside them) and
BagWriter.__init__ + close; the rest of the bag time is the columns' assembly in
offline._Recording.write and the events. The compiled kernels are loaded first (numba
caches, not counted) and each run's bag is deleted after it (a page cache full of earlier
bags was measured to slow the next one's writes several-fold). The machine is shared:
compare medians over repeats, and only runs made side by side.
"""
from __future__ import annotations

import argparse
import functools
from pathlib import Path
import shutil
import tempfile
import time

import numpy as np

PARTS = ('encode', 'write', 'open+close')


def _timed(owner, name: str, acc: dict[str, float], part: str, stack: list[str]) -> None:
    """Wrap owner.name (if it has one) so that its wall time adds to acc[part], less the
    time of timed calls inside it (those count for their own parts)."""
    inner = getattr(owner, name, None)
    if inner is None:
        return

    @functools.wraps(inner)
    def wrapper(*args, **kwargs):
        stack.append(part)
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            dt = time.perf_counter() - t0
            stack.pop()
            acc[part] += dt
            if stack:
                acc[stack[-1]] -= dt
    setattr(owner, name, wrapper)


def _instrument() -> dict[str, float]:
    from hexabio_bringup import offline
    from hexabio_bringup.record import bag as bag_mod
    from hexabio_bringup.record import cdr

    acc = dict.fromkeys(PARTS, 0.0)
    stack: list[str] = []
    for owner, name, part in (
            (cdr.FixedLayout, 'encode_rows', 'encode'),
            (offline, '_pose', 'encode'),  # quaternions from the rotation matrices (scipy)
            (bag_mod.BagWriter, 'write_block', 'write'),
            (bag_mod.BagWriter, 'write_columns', 'write'),  # encodes inside: 'encode'
            (bag_mod.BagWriter, 'write_raw', 'write'),
            (bag_mod.BagWriter, '__init__', 'open+close'),
            (bag_mod.BagWriter, 'close', 'open+close')):
        _timed(owner, name, acc, part, stack)
    return acc


def _message_count(bag: Path) -> int:
    from mcap.reader import make_reader

    with open(bag / 'bag.mcap', 'rb') as f:
        return make_reader(f).get_summary().statistics.message_count


def run(protocol_name: str, out: Path, controller: str = 'decoupled') -> dict[str, float]:
    """One offline trial into out/bag; returns its figures (s, counts)."""
    from hexabio_bringup.offline import OfflineConfig, run_offline
    from hexabio_control.protocol.files import load_protocol, protocol_path
    from hexabio_control.servo import ServoParams
    import hexabio_kinematics as hk
    from hexabio_sim.params import load_sim_params
    from hexabio_sim.specimens import load_specimen

    rig = hk.default_rig()
    protocol = load_protocol(protocol_path(protocol_name))
    cfg = OfflineConfig(rig=rig, sim_params=load_sim_params(), specimen=load_specimen(rig),
                        servo=ServoParams(controller=controller), settle_time=0.5,
                        record_every=1)
    metadata = {'trial_id': 'bench', 'protocol': protocol.name, 'rig': rig.name,
                'controller': controller, 'mode': 'offline'}
    t0 = time.perf_counter()
    stats = run_offline(cfg, protocol, out / 'bag', metadata)
    total = time.perf_counter() - t0
    return {'sim': stats['sim_time'], 'loop': stats['loop_wall_time'],
            'bag': stats['wall_time'] - stats['loop_wall_time'], 'total': total,
            'messages': _message_count(out / 'bag'),
            'bytes': (out / 'bag' / 'bag.mcap').stat().st_size}


def _warm_up() -> None:
    """Load the compiled kernels (numba caches) of the rig and the estimator, untimed."""
    import hexabio_kinematics as hk
    from hexabio_kinematics.estimator import SensingFrameEstimator
    from hexabio_sim.params import load_sim_params
    from hexabio_sim.sim_rig import SimRig
    from hexabio_sim.specimens import load_specimen

    rig = hk.default_rig()
    sim = SimRig(rig, load_sim_params(), load_specimen(rig))
    sim.configure()
    s = sim.read(0.0, 1e-3)
    SensingFrameEstimator(rig).update(0.0, s.sensing_length, s.wrench_load_cell)
    sim.write(0.0, 1e-3, None)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--protocol', default='demo')
    ap.add_argument('--controller', default='decoupled')
    ap.add_argument('--repeats', type=int, default=3)
    args = ap.parse_args(argv)
    acc = _instrument()
    _warm_up()
    with tempfile.TemporaryDirectory(prefix='bench-offline-') as tmp:
        rows = []
        for r in range(args.repeats):
            for part in PARTS:
                acc[part] = 0.0
            out = Path(tmp) / f'run{r}'
            out.mkdir()
            fig = run(args.protocol, out, args.controller)
            shutil.rmtree(out)
            fig.update(acc)
            fig['other'] = fig['bag'] - sum(acc.values())
            rows.append(fig)
            n = fig['messages']
            print(f'run {r}: simulated {fig["sim"]:.2f} s; loop {fig["loop"]:.3f} s '
                  f'({fig["sim"] / fig["loop"]:.1f}x); bag {fig["bag"]:.3f} s '
                  f'(encode {fig["encode"]:.3f}, write {fig["write"]:.3f}, '
                  f'open+close {fig["open+close"]:.3f}, other {fig["other"]:.3f}); '
                  f'{n} messages, '
                  f'{fig["bag"] / n * 1e6:.2f} us per message, '
                  f'{fig["bytes"] / 2**20:.1f} MiB; '
                  f'real-time factor {fig["sim"] / (fig["loop"] + fig["bag"]):.1f}x')
    med = {k: float(np.median([f[k] for f in rows])) for k in rows[0]}
    n = med['messages']
    print(f'median of {args.repeats}: protocol {args.protocol}, controller {args.controller}')
    print(f'  simulated time       {med["sim"]:8.2f} s')
    print(f'  loop wall time       {med["loop"]:8.3f} s   ({med["sim"] / med["loop"]:.1f}x)')
    print(f'  bag write wall time  {med["bag"]:8.3f} s   (encode {med["encode"]:.3f}, '
          f'write {med["write"]:.3f}, open+close {med["open+close"]:.3f}, '
          f'other {med["other"]:.3f})')
    print(f'  messages written     {n:8.0f}')
    print(f'  us per message       {med["bag"] / n * 1e6:8.2f}   (bag wall time / messages)')
    print(f'  bag size             {med["bytes"] / 2**20:8.1f} MiB')
    print(f'  real-time factor     {med["sim"] / (med["loop"] + med["bag"]):8.1f}x  '
          f'(simulated / (loop + bag))')


if __name__ == '__main__':
    main()
