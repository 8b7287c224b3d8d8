"""Cost of the wrist motion-capture pipeline (issue #6): per 8 s, 100 Hz trial.

    source tools/env.sh
    export PYTHONPATH=$(echo ros_ws/src/hexabio_* | tr ' ' ':'):$PYTHONPATH
    python tests/benchmarks/bench_wrist_pipeline.py [--repeat 20]

Printed (median of --repeat runs, ms): the in-vivo chain of one trial (gap fill, low-pass,
frames, JCS angles), cycle segmentation and normalisation, cluster fits of 1000 frames
(4 markers), helical axes of a trial, and C3D / CSV read and write of one trial.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import statistics
import tempfile
import time

import numpy as np


def timed(f, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repeat', type=int, default=20)
    args = ap.parse_args()
    from hexabio_biomech import anatomy
    from hexabio_biomech.invivo import (
        cycle_starts,
        marker_frames,
        normalise_cycles,
        prepare_markers,
        trial_angles,
    )
    from hexabio_biomech.mocap import read_c3d, read_marker_csv, write_c3d, write_marker_csv
    from hexabio_studies import wrist_data as wd

    rng = np.random.default_rng(1)
    subject = wd.random_subject(rng, 's')
    data = wd.subject_trials(subject, rng, 1)
    trial, static = data['trials'][0], data['static']
    angles = trial_angles(trial, static)
    ref = rng.normal(0.0, 0.02, (4, 3))
    meas = ref[None] + rng.normal(0.0, 1e-4, (1000, 4, 3))
    Tf, Th = marker_frames(prepare_markers(trial))
    T_rel = anatomy.invert(Tf) @ Th
    rows = [('in-vivo trial -> angles', lambda: trial_angles(trial, static)),
            ('cycles: segment + normalise', lambda: normalise_cycles(
                trial.time, angles, cycle_starts(trial.time, angles[:, 0]))),
            ('cluster fits, 1000 frames', lambda: anatomy.fit_cluster(ref, meas)),
            ('helical axes of a trial', lambda: anatomy.helical_axes(T_rel))]
    with tempfile.TemporaryDirectory() as d:
        c3d, csv = Path(d) / 't.c3d', Path(d) / 't.csv'
        rows += [('C3D write', lambda: write_c3d(c3d, trial)),
                 ('C3D read', lambda: read_c3d(c3d)),
                 ('CSV write', lambda: write_marker_csv(csv, trial)),
                 ('CSV read', lambda: read_marker_csv(csv))]
        print(f'{trial.n_frames} frames x {len(trial.labels)} markers, median of '
              f'{args.repeat}:')
        for name, f in rows:
            print(f'  {name:30s} {timed(f, args.repeat):8.2f} ms')


if __name__ == '__main__':
    main()
