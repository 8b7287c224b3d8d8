"""The recorder's bag writing at 1 kHz x 14 topics: crash-safe chunks and what fsync costs.

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_bag_chunks.py [--seconds 10] [--repeats 3]

Writes ``--seconds`` of log time of 14 topics at 1 kHz (the graph's recorded streams'
sizes: 100-300 bytes of CDR each), message by message with write_raw in takes of 20 ms
(the recorder's take_period), as the recorder does, with: rosbags' chunking (1 MiB, no
flush), chunk_duration 0.1 s (each chunk handed to the OS), and chunk_duration 0.1 s with
fsync. Prints per run: us per message (CPU of the writer), the chunks written, the mean and
worst time of one chunk's close (write + flush [+ fsync]) and the share of the 1 kHz
budget the writing takes. The machine is shared: compare medians, and runs side by side.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import shutil
import statistics
import tempfile
import time

SIZES = [312, 272, 80, 72, 72, 72, 72, 72, 72, 72, 80, 184, 160, 120]  # bytes of CDR


def run(directory: Path, seconds: float, chunk_duration, fsync: bool) -> dict:
    from hexabio_bringup.record import bag as bagmod
    from hexabio_bringup.record.bag import BagWriter

    closes: list[float] = []
    inner = bagmod._McapStorage._close_chunk

    def timed(self):
        t0 = time.perf_counter()
        inner(self)
        closes.append(time.perf_counter() - t0)

    bagmod._McapStorage._close_chunk = timed
    try:
        path = directory / f'bag_{chunk_duration}_{fsync}'
        payloads = [bytes([0, 1, 0, 0]) + bytes(n - 4) for n in SIZES]
        topics = [f'/hexabio/t{i}' for i in range(len(SIZES))]
        n = int(seconds * 1000)
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        with BagWriter(path, {'bench': 'x'}, chunk_duration=chunk_duration,
                       fsync=fsync) as bag:
            for topic in topics:
                bag.add_topic(topic, 'std_msgs/msg/String')
            for take in range(0, n, 20):
                for topic, data in zip(topics, payloads):
                    for k in range(take, min(take + 20, n)):
                        bag.write_raw(topic, k * 1_000_000, data)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        shutil.rmtree(path)
    finally:
        bagmod._McapStorage._close_chunk = inner
    messages = n * len(topics)
    return {'us_per_message': 1e6 * wall / messages, 'cpu_share': cpu / seconds,
            'chunks': len(closes), 'close_mean_ms': 1e3 * statistics.fmean(closes),
            'close_max_ms': 1e3 * max(closes)}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument('--seconds', type=float, default=10.0)
    p.add_argument('--repeats', type=int, default=3)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for label, chunk_duration, fsync in (('1 MiB chunks (rosbags)', None, False),
                                             ('chunk_duration 0.1 s', 0.1, False),
                                             ('chunk_duration 0.1 s + fsync', 0.1, True)):
            for _ in range(args.repeats):
                r = run(Path(tmp), args.seconds, chunk_duration, fsync)
                print(f'{label:30s}: {r["us_per_message"]:.2f} us/message, writer CPU '
                      f'{100 * r["cpu_share"]:.1f} % of real time, {r["chunks"]} chunks, '
                      f'close {r["close_mean_ms"]:.2f} ms mean, {r["close_max_ms"]:.2f} ms max')


if __name__ == '__main__':
    main()
