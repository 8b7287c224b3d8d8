"""The console's live data: ring buffers of the newest samples, read in decimated batches.

No rclpy: the console node decodes the newest message of each stream ~20 times a second and
appends it here; the page's event stream reads what is new since its cursor ~10 times a
second. Display units (mm, deg) are the page's business: everything here is SI.
"""
from __future__ import annotations

from collections import deque
import threading
from typing import Any

import numpy as np

# series name -> labels of its columns (SI: m, rad, N, N*m)
SERIES = {
    'command': ('x', 'y', 'z', 'rx', 'ry', 'rz'),    # setpoint/pose, COR offset from home
    'measured': ('x', 'y', 'z', 'rx', 'ry', 'rz'),   # platform/pose, COR offset from home
    'wrench': ('fx', 'fy', 'fz', 'mx', 'my', 'mz'),  # specimen/wrench at the COR
    'legs': ('f1', 'f2', 'f3', 'f4', 'f5', 'f6', 'f7'),  # legs/state forces, 7 = redundant
    'preload': ('redundant_force', 'min_margin'),    # preload/solution
    'load_target': ('x', 'y', 'z', 'rx', 'ry', 'rz'),    # load_control/status target
    'load_measured': ('x', 'y', 'z', 'rx', 'ry', 'rz'),  # load_control/status measured
}
LOG_SIZE = 500  # entries of the fault and event log kept


class Ring:
    """A fixed number of the newest samples: stamps (N,) s and values (N, width).

    ``count`` is the number appended since the last clear: a reader's cursor."""

    def __init__(self, width: int, capacity: int = 2400):
        self.t = np.full(capacity, np.nan)
        self.v = np.full((capacity, width), np.nan)
        self.count = 0

    def append(self, stamp: float, values) -> None:
        i = self.count % len(self.t)
        self.t[i] = stamp
        self.v[i] = values
        self.count += 1

    def since(self, cursor: int, max_points: int) -> tuple[int, np.ndarray, np.ndarray]:
        """Samples appended after ``cursor``, oldest first, at most ``max_points`` (evenly
        strided, the newest always among them); returns (new cursor, stamps, values)."""
        n = len(self.t)
        first = max(cursor, self.count - n, 0)
        new = self.count - first
        if new <= 0:
            return self.count, self.t[:0], self.v[:0]
        stride = -(-new // max(max_points, 1))  # ceil
        picks = np.arange(self.count - 1, first - 1, -stride)[::-1] % n
        return self.count, self.t[picks], self.v[picks]


class LiveData:
    """Every live series of one trial, the newest state flags and the fault/event log;
    thread safe (the node's timer writes, the server's threads read)."""

    def __init__(self, capacity: int = 2400):
        self._lock = threading.Lock()
        self._capacity = capacity
        self.clear()

    def clear(self) -> None:
        """Forget everything (a new trial starts)."""
        with getattr(self, '_lock'):
            self.rings = {name: Ring(len(cols), self._capacity) for name, cols in SERIES.items()}
            self.state: dict[str, Any] = {}
            self.log: deque = deque(maxlen=LOG_SIZE)
            self.log_count = 0
            self.generation = getattr(self, 'generation', 0) + 1

    def append(self, series: str, stamp: float, values) -> None:
        with self._lock:
            self.rings[series].append(stamp, values)

    def set_state(self, **values) -> None:
        """Newest flags: leg command mode, rig status, preload status, load control modes,
        the newest stream stamp (s), ..."""
        with self._lock:
            self.state.update(values)

    def add_log(self, entry: dict) -> None:
        """One fault or trial event (a dict the page shows as a line)."""
        with self._lock:
            self.log_count += 1
            self.log.append({**entry, 'seq': self.log_count})

    def batch(self, cursors: dict[str, int] | None, max_points: int = 400) -> dict:
        """What is new since ``cursors`` ({series: count}; None: from the start, or when
        the trial changed since): {'generation', 'cursors', 'series': {name: {'t': [...],
        'v': [[...], ...]}}, 'state', 'log': [entries after the log cursor]}."""
        with self._lock:
            cursors = dict(cursors or {})
            if cursors.get('generation') != self.generation:
                cursors = {'generation': self.generation}
            out_series = {}
            for name, ring in self.rings.items():
                count, t, v = ring.since(cursors.get(name, 0), max_points)
                cursors[name] = count
                if len(t):
                    out_series[name] = {'t': _finite(t), 'v': [_finite(row) for row in v]}
            seen = cursors.get('log', 0)
            log = [e for e in self.log if e['seq'] > seen]
            cursors['log'] = self.log_count
            return {'generation': self.generation, 'cursors': cursors,
                    'series': out_series, 'state': dict(self.state), 'log': log}


def _finite(a: np.ndarray) -> list:
    """Floats for JSON: NaN and inf become None."""
    return [float(x) if np.isfinite(x) else None for x in a]


def progress(stamp: float | None, origin: float | None, total: float,
             wall_rate: float | None) -> dict:
    """How far a trial is: {'t': s into the trial, 'total': s, 'fraction': 0..1,
    'left_wall': wall s left at the recent rate of simulation s per wall s, or None}."""
    if stamp is None or origin is None or not total > 0:
        return {'t': 0.0, 'total': total, 'fraction': 0.0, 'left_wall': None}
    t = min(max(stamp - origin, 0.0), total)
    left = (total - t) / wall_rate if wall_rate and wall_rate > 0 else None
    return {'t': t, 'total': total, 'fraction': t / total, 'left_wall': left}


class RateMeter:
    """Stream seconds per wall second over the last ``window`` wall seconds."""

    def __init__(self, window: float = 5.0):
        self.window = window
        self.samples: deque = deque()

    def add(self, wall: float, stamp: float) -> None:
        self.samples.append((wall, stamp))
        while self.samples and wall - self.samples[0][0] > self.window:
            self.samples.popleft()

    def rate(self) -> float | None:
        if len(self.samples) < 2:
            return None
        (w0, s0), (w1, s1) = self.samples[0], self.samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else None

    def clear(self) -> None:
        self.samples.clear()
