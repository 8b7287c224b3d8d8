"""Kinematics benchmark: prints median and p99 timings of the 1 kHz hot-path calls.

FK warm replays consecutive 1 kHz samples of a 1 mm / 1 deg sinusoid on all six axes, each
solve warm-started from the previous pose, as the sensing-frame estimator does. FK cold
starts every solve from home. Batch FK solves random workspace poses from home on all cores.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numba
import numpy as np

from hexabio_kinematics.kinematics import (
    forward_kinematics,
    forward_kinematics_batch,
    inverse_kinematics,
    inverse_kinematics_batch,
    jacobian,
)
from hexabio_kinematics.rig import default_rig
from hexabio_kinematics.transforms import pose_from_xyzrpy, poses_from_xyzrpy


def _time_calls(fn, args_list) -> np.ndarray:
    """Per-call wall time (s) of fn(*args) over args_list."""
    t = np.empty(len(args_list))
    clock = time.perf_counter_ns
    for i, args in enumerate(args_list):
        t0 = clock()
        fn(*args)
        t[i] = clock() - t0
    return t * 1e-9


def sinusoid_poses(rig, n: int, rate: float = 1000.0, freq: float = 1.0) -> np.ndarray:
    """(n, 4, 4) poses: home + 1 mm / 1 deg sinusoid on every axis, sampled at `rate` Hz.

    Parameters
    ----------
    rig : Rig
        The rig.
    n : int
        Samples.
    rate : float
        Sample rate, Hz.
    freq : float
        Sinusoid frequency, Hz; the axes are pi/3 apart in phase.

    Returns
    -------
    (n, 4, 4) ndarray
        Poses of platform in base, T_home @ pose_from_xyzrpy(offset).
    """
    t = np.arange(n) / rate
    amp = np.array([1e-3] * 3 + [np.radians(1.0)] * 3)
    phase = np.arange(6) * np.pi / 3
    X = np.sin(2 * np.pi * freq * t[:, None] + phase) * amp
    return np.array([rig.T_home @ pose_from_xyzrpy(x) for x in X])


def run(n: int = 20000, batch: int = 1_000_000, seed: int = 0) -> dict:
    """Time the hot-path calls on the default rig (see the module docstring).

    Parameters
    ----------
    n : int
        Samples per single-call benchmark (FK cold uses n // 4).
    batch : int
        Poses in the batch FK run.
    seed : int
        Seed of the batch FK's random poses.

    Returns
    -------
    dict
        Per call ('ik', 'jacobian', 'fk_warm', 'fk_cold'): {'median_us', 'p99_us'};
        'fk_batch': {'poses_per_s', 'poses', 'solved_fraction', 'max_error_m', 'threads'}.
    """
    rig = default_rig()
    poses = sinusoid_poses(rig, n)
    lengths = [inverse_kinematics(rig, T) for T in poses]
    # warm-up (JIT compile or load from cache) outside the timed region
    forward_kinematics(rig, lengths[0], poses[0])
    jacobian(rig, poses[0])
    res = {}
    res['ik'] = _time_calls(lambda T: inverse_kinematics(rig, T), [(T,) for T in poses])
    res['jacobian'] = _time_calls(lambda T: jacobian(rig, T), [(T,) for T in poses])
    res['fk_warm'] = _time_calls(lambda L, G: forward_kinematics(rig, L, G),
                                 [(lengths[i], poses[i - 1]) for i in range(1, n)])
    res['fk_cold'] = _time_calls(lambda L: forward_kinematics(rig, L),
                                 [(L,) for L in lengths[: n // 4]])
    out = {k: {'median_us': float(np.median(v) * 1e6),
               'p99_us': float(np.percentile(v, 99) * 1e6)} for k, v in res.items()}
    rng = np.random.default_rng(seed)
    X = rig.T_home[:3, 3].tolist() + [0.0, 0.0, 0.0]
    span = np.array([0.05, 0.05, 0.04, 0.15, 0.15, 0.2])
    Tb = poses_from_xyzrpy(X + rng.uniform(-1, 1, (batch, 6)) * span)
    Lb = inverse_kinematics_batch(rig, Tb)
    forward_kinematics_batch(rig, Lb[:100])
    t0 = time.perf_counter()
    T_fk, ok = forward_kinematics_batch(rig, Lb)
    dt = time.perf_counter() - t0
    out['fk_batch'] = {'poses_per_s': batch / dt, 'poses': batch,
                       'solved_fraction': float(ok.mean()),
                       'max_error_m': float(np.abs(T_fk[ok] - Tb[ok]).max()),
                       'threads': numba.get_num_threads()}
    return out


TARGETS = {'ik': 10.0, 'fk_warm': 25.0}  # us, issue #2; batch FK >= 200,000 poses/s


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (kinematics_bench) and print the figures against TARGETS.

    Parameters
    ----------
    argv : list of str, optional
        Arguments: -n, --batch, --json FILE; default sys.argv[1:].

    Returns
    -------
    int
        Exit status 0.
    """
    p = argparse.ArgumentParser(prog='kinematics_bench', description=__doc__.split('\n')[0])
    p.add_argument('-n', type=int, default=20000, help='samples per single-call benchmark')
    p.add_argument('--batch', type=int, default=1_000_000, help='poses in the batch FK run')
    p.add_argument('--json', help='also write the figures to this JSON file')
    args = p.parse_args(argv)
    r = run(args.n, args.batch)
    print(f'{"call":>10} {"median us":>10} {"p99 us":>10} {"target":>10}')
    for k in ('ik', 'jacobian', 'fk_warm', 'fk_cold'):
        target = f'<= {TARGETS[k]:g}' if k in TARGETS else ''
        print(f'{k:>10} {r[k]["median_us"]:10.2f} {r[k]["p99_us"]:10.2f} {target:>10}')
    b = r['fk_batch']
    print(f'  fk_batch {b["poses_per_s"]:,.0f} poses/s (target >= 200,000) over {b["poses"]:,} '
          f'poses, {b["threads"]} threads; solved {100 * b["solved_fraction"]:.2f} % '
          f'(rest outside stroke); max pose error {b["max_error_m"]:.2e}')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(r, f, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
