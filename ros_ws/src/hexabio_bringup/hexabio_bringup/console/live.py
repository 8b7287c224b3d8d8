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
    """A fixed number of the newest samples of one series: stamps and values.

    Parameters
    ----------
    width : int
        Values per sample (the series' columns).
    capacity : int
        Samples kept: an append beyond them overwrites the oldest.

    Attributes
    ----------
    t : (capacity,) ndarray
        The stamps, s, a circular buffer (NaN where nothing was written yet).
    v : (capacity, width) ndarray
        The values, SI, a row per stamp.
    count : int
        Samples appended since the ring was made (LiveData.clear makes new ones): a
        reader's cursor.
    """

    def __init__(self, width: int, capacity: int = 2400):
        self.t = np.full(capacity, np.nan)
        self.v = np.full((capacity, width), np.nan)
        self.count = 0

    def append(self, stamp: float, values) -> None:
        """Append one sample, over the oldest when the ring is full.

        Parameters
        ----------
        stamp : float
            The sample's stamp, s.
        values : (width,) array_like
            Its values, SI.
        """
        i = self.count % len(self.t)
        self.t[i] = stamp
        self.v[i] = values
        self.count += 1

    def since(self, cursor: int, max_points: int) -> tuple[int, np.ndarray, np.ndarray]:
        """Samples appended after ``cursor``, oldest first, at most ``max_points``.

        More new samples than ``max_points`` are thinned to an even stride, the newest
        always among them; those already overwritten are gone.

        Parameters
        ----------
        cursor : int
            ``count`` as the reader last saw it (0: everything kept).
        max_points : int
            The most samples returned (1 when below 1).

        Returns
        -------
        count : int
            The new cursor, ``count`` now.
        t : (n,) ndarray
            The samples' stamps, s.
        v : (n, width) ndarray
            Their values.
        """
        n = len(self.t)
        first = max(cursor, self.count - n, 0)
        new = self.count - first
        if new <= 0:
            return self.count, self.t[:0], self.v[:0]
        stride = -(-new // max(max_points, 1))  # ceil
        picks = np.arange(self.count - 1, first - 1, -stride)[::-1] % n
        return self.count, self.t[picks], self.v[picks]


class LiveData:
    """Every live series of one trial, the newest state flags and the fault/event log.

    Thread safe: the node's timer and callbacks write, the server's threads read.

    Parameters
    ----------
    capacity : int
        Samples kept per series (Ring).

    Attributes
    ----------
    rings : dict of str to Ring
        One per SERIES name.
    state : dict
        The newest flags (``set_state``).
    log : deque of dict
        The newest LOG_SIZE fault and event entries, each with its ``seq``.
    log_count : int
        Entries logged since the last clear: the newest ``seq``.
    generation : int
        Counts the clears: a reader's cursors of another generation are void.
    """

    def __init__(self, capacity: int = 2400):
        self._lock = threading.Lock()
        self._capacity = capacity
        self.clear()

    def clear(self) -> None:
        """Forget everything (a new trial starts): new rings, state and log, a new generation."""
        with getattr(self, '_lock'):
            self.rings = {name: Ring(len(cols), self._capacity) for name, cols in SERIES.items()}
            self.state: dict[str, Any] = {}
            self.log: deque = deque(maxlen=LOG_SIZE)
            self.log_count = 0
            self.generation = getattr(self, 'generation', 0) + 1

    def append(self, series: str, stamp: float, values) -> None:
        """Append one sample to a series.

        Parameters
        ----------
        series : str
            A SERIES name.
        stamp : float
            The sample's stamp, s.
        values : array_like
            A value per column of the series, SI.

        Raises
        ------
        KeyError
            When ``series`` is not one of SERIES.
        """
        with self._lock:
            self.rings[series].append(stamp, values)

    def set_state(self, **values) -> None:
        """Update the newest flags.

        Parameters
        ----------
        **values
            The flags by name: leg command mode, rig status, preload status, load control
            modes, the newest stream stamp (s), ...
        """
        with self._lock:
            self.state.update(values)

    def add_log(self, entry: dict) -> None:
        """Log one fault or trial event.

        Parameters
        ----------
        entry : dict
            What the page shows as a line (kind, source, message, stamp s, ...); kept as a
            copy with the next ``seq`` added.
        """
        with self._lock:
            self.log_count += 1
            self.log.append({**entry, 'seq': self.log_count})

    def batch(self, cursors: dict[str, int] | None, max_points: int = 400) -> dict:
        """What is new since ``cursors``: one batch of the page's event stream.

        Parameters
        ----------
        cursors : dict or None
            The previous batch's ``cursors`` ({'generation', series name: count, 'log':
            seq}); None, or cursors of another generation (the trial changed since): from
            the start.
        max_points : int
            The most samples per series (``Ring.since``).

        Returns
        -------
        dict
            {'generation', 'cursors' (to hand back next time), 'series': {name: {'t': [s,
            ...], 'v': [[...], ...]}} of the series with new samples (NaN and inf as None),
            'state': a copy of the flags, 'log': the entries after the log cursor that are
            still kept}.
        """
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
    """How far a trial is.

    Parameters
    ----------
    stamp : float or None
        The newest stream stamp, s (None: nothing streamed yet).
    origin : float or None
        The stamp the trial started at, s (None: not known yet).
    total : float
        The trial's length, s.
    wall_rate : float or None
        The recent rate, stream s per wall s (RateMeter.rate; None: unknown).

    Returns
    -------
    dict
        {'t': s into the trial, within [0, total], 'total': s, 'fraction': 0..1,
        'left_wall': wall s left at ``wall_rate``, or None}; t 0 while the stamp or the
        origin is unknown or total is not positive.
    """
    if stamp is None or origin is None or not total > 0:
        return {'t': 0.0, 'total': total, 'fraction': 0.0, 'left_wall': None}
    t = min(max(stamp - origin, 0.0), total)
    left = (total - t) / wall_rate if wall_rate and wall_rate > 0 else None
    return {'t': t, 'total': total, 'fraction': t / total, 'left_wall': left}


class RateMeter:
    """Stream seconds per wall second over the last ``window`` wall seconds.

    Parameters
    ----------
    window : float
        The span of wall time the rate is taken over, s.

    Attributes
    ----------
    window : float
        As given.
    samples : deque of (float, float)
        (wall time s, stream stamp s) of the observations in the window, oldest first.
    """

    def __init__(self, window: float = 5.0):
        self.window = window
        self.samples: deque = deque()

    def add(self, wall: float, stamp: float) -> None:
        """Add one observation and drop those older than the window.

        Parameters
        ----------
        wall : float
            When it was seen, wall time (time.monotonic), s.
        stamp : float
            The stream's stamp then, s.
        """
        self.samples.append((wall, stamp))
        while self.samples and wall - self.samples[0][0] > self.window:
            self.samples.popleft()

    def rate(self) -> float | None:
        """Stream s per wall s from the window's oldest to its newest observation.

        Returns
        -------
        float or None
            The rate; None with fewer than two observations or no wall time between them.
        """
        if len(self.samples) < 2:
            return None
        (w0, s0), (w1, s1) = self.samples[0], self.samples[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else None

    def clear(self) -> None:
        """Forget every observation (a new trial starts)."""
        self.samples.clear()
