"""Motion-capture marker data: C3D files (via ezc3d), CSV marker tables and landmark files.

In memory everything is SI. ``MarkerData.points[i, j]`` is marker ``labels[j]`` in metres at
time ``i / rate`` s (frame i, t = 0 at the first frame held); a marker not seen in a frame is
NaN in all three coordinates. Frame numbers in messages and in ``gaps`` are these indices i.
Bad input raises ``MocapError`` naming the file, the marker and, for gaps, frames and times.
Marker points are in the motion capture's ``lab`` frame; a landmark file names its frame
(e.g. ``ct``).

Marker table CSV (``read_marker_csv``, ``write_marker_csv``)::

    # hexabio marker table v1
    # rate_hz: 100
    # units: mm
    # first_frame: 0
    # event: cycle, 1.25
    frame,time,RS_x,RS_y,RS_z,US_x,US_y,US_z
    0,0.000000,12.500000,-3.000000,101.250000,,,
    1,0.010000,12.510000,-3.010000,101.260000,40.000000,2.000000,99.000000

The first line is exactly the ``# hexabio marker table v1`` tag. Then ``# key: value``
comments: ``rate_hz`` (> 0) and ``units`` (mm, cm or m) are required, ``first_frame`` (the C3D
frame number of frame 0, default 0) is optional, ``event: label, time`` (s since frame 0) may
repeat; other comments are ignored. The header row is ``frame,time`` then NAME_x,NAME_y,NAME_z
per marker. Each row: frame = 0, 1, 2, ...; time = frame / rate within 1 us + 1 % of a frame
period; a marker is seen (x, y, z given) or not (all three cells empty). Cells are plain text,
without quoting. The writer writes 1 nm resolution.

Landmark CSV (``read_landmarks_csv``, ``write_landmarks_csv``): named points in one frame::

    # hexabio landmarks v1
    # frame: ct
    # units: mm
    name,x,y,z
    L4_sup_ant,12.5,-3.25,101.0

Unit check (C3D and marker tables): data whose coordinates, in metres, exceed 20 m, or data
labelled mm lying entirely within 20 mm of the origin (metres labelled mm), is refused as
mislabelled. Landmarks get the 20 m check only. Smaller slips (mm labelled cm) pass here: the
segment lengths of the in-vivo pipeline catch them (invivo.check_markers).

Lab exports (C3D and marker tables): a sample exactly at (0, 0, 0) is a gap (several
exporters write a gap so, in C3D with residual 0), never data. Labels with a subject prefix
(``Sub01:RS``, as Vicon Nexus writes them) are read without it (``select_subject``);
``subject`` chooses one subject when the file holds several whose marker names collide.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
import math
import operator
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline, UnivariateSpline

UNIT_SCALE = {'mm': 1e-3, 'cm': 1e-2, 'm': 1.0}
_DIGITS = {'mm': 6, 'cm': 7, 'm': 9}  # decimals for 1 nm in the file's unit
MAX_COORDINATE = 20.0  # m: beyond this a coordinate is no lab coordinate
MIN_MM_EXTENT = 0.02  # m: mm data all this close to the origin is metres labelled mm
MARKER_TAG = '# hexabio marker table v1'
LANDMARK_TAG = '# hexabio landmarks v1'
SUBJECT_SEPARATOR = ':'  # Vicon Nexus: 'Subject:Marker'
GAP_FILL_WINDOW = 0.5  # s of seen samples each side of a gap that the smoothing spline fits

Gaps = dict[str, list[tuple[int, int]]]


class MocapError(ValueError):
    """Marker data or a mocap file is malformed; the message names the file and the marker."""


def _is_label(s: object) -> bool:
    return isinstance(s, str) and s != '' and s == s.strip() and '\n' not in s and '\r' not in s


def _names(names: str | Iterable[str]) -> tuple[str, ...]:
    return (names,) if isinstance(names, str) else tuple(names)


def _frames(start: int, stop: int, rate: float) -> str:
    """"frames 10-14 (0.1-0.14 s)" for the frame range [start, stop)."""
    if stop - start == 1:
        return f'frame {start} ({start / rate:g} s)'
    return f'frames {start}-{stop - 1} ({start / rate:g}-{(stop - 1) / rate:g} s)'


@dataclass(frozen=True, eq=False)
class MarkerData:
    """Marker trajectories: ``points[i, j]`` (m) is marker ``labels[j]`` at ``time[i] = i / rate``.

    A sample is seen (3 finite coordinates) or not (3 NaN); ``points`` is a read-only float
    copy. ``first_frame`` is the C3D frame number (0-based, as ezc3d counts) of ``points[0]``
    and does not shift ``time``. ``events`` are (label, time s on the clock of ``time``).
    ``units`` is the unit the file's numbers were in ('' when not read from a file): the
    points are in metres whatever it says; it is kept to name a mislabelled unit.

    Attributes
    ----------
    labels : tuple of str
        Marker names: non-empty one-line strings without surrounding spaces, none repeated.
    rate : float
        Sample rate, Hz, finite and > 0.
    points : (n_frames, n_markers, 3) ndarray
        Marker positions, m, in the ``lab`` frame; read-only, NaN where not seen.
    first_frame : int
        The C3D frame number (>= 0) of ``points[0]``; default 0.
    source : str
        Where the data came from (a file name), for the messages; default '<memory>'.
    events : tuple of (str, float)
        (label, time s on the clock of ``time``): a non-empty one-line label, a finite time.
    units : str
        '', 'mm', 'cm' or 'm': the unit of the file's numbers, not of ``points``.

    Raises
    ------
    MocapError
        On construction, when a field is not as above; the message names the source and, for
        a bad sample, the marker and frame.
    """

    labels: tuple[str, ...]
    rate: float
    points: npt.NDArray[np.float64]
    first_frame: int = 0
    source: str = '<memory>'
    events: tuple[tuple[str, float], ...] = ()
    units: str = ''

    def __post_init__(self):
        src = str(self.source)
        labels = tuple(self.labels)
        bad = [label for label in labels if not _is_label(label)]
        if bad:
            raise MocapError(f'{src}: marker labels must be non-empty one-line strings without '
                             f'surrounding spaces: {bad!r}')
        repeated = sorted({label for label in labels if labels.count(label) > 1})
        if repeated:
            raise MocapError(f'{src}: marker labels repeated: {", ".join(repeated)}')
        try:
            rate = float(self.rate)
        except (TypeError, ValueError):
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0):
            raise MocapError(f'{src}: rate must be finite and > 0 Hz, got {self.rate!r}')
        try:
            points = np.array(self.points, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise MocapError(f'{src}: points are not numbers ({e})') from None
        if points.ndim != 3 or points.shape[1:] != (len(labels), 3):
            raise MocapError(f'{src}: points must be (n_frames, {len(labels)}, 3), '
                             f'got {points.shape}')
        nan = np.isnan(points)
        bad_sample = np.isinf(points).any(axis=2) | (nan.any(axis=2) & ~nan.all(axis=2))
        if bad_sample.any():
            i, j = np.argwhere(bad_sample)[0]
            raise MocapError(f'{src}: marker {labels[j]!r} {_frames(i, i + 1, rate)}: x, y, z '
                             f'must be all finite or all NaN, got {points[i, j].tolist()}')
        points.flags.writeable = False
        try:
            first_frame = operator.index(self.first_frame)
        except TypeError:
            first_frame = -1
        if first_frame < 0:
            raise MocapError(f'{src}: first_frame must be an integer >= 0, '
                             f'got {self.first_frame!r}')
        events = []
        for event in self.events:
            try:
                label, t = event
                t = float(t)
            except (TypeError, ValueError):
                label, t = None, math.nan
            if not _is_label(label) or not math.isfinite(t):
                raise MocapError(f'{src}: event {event!r}: needs a non-empty one-line label '
                                 'and a finite time')
            events.append((label, t))
        if self.units not in ('',) + tuple(UNIT_SCALE):
            raise MocapError(f'{src}: units {self.units!r} not one of {", ".join(UNIT_SCALE)}')
        for name, value in (('labels', labels), ('rate', rate), ('points', points),
                            ('first_frame', first_frame), ('source', src),
                            ('events', tuple(events))):
            object.__setattr__(self, name, value)

    @property
    def n_frames(self) -> int:
        """Number of frames, the first axis of ``points``."""
        return self.points.shape[0]

    @property
    def time(self) -> npt.NDArray[np.float64]:
        """(n_frames,) s: i / rate, 0 at ``points[0]``."""
        return np.arange(self.n_frames) / self.rate

    def _index(self, name: str) -> int:
        try:
            return self.labels.index(name)
        except ValueError:
            raise MocapError(f'marker {name!r} not in {self.source} '
                             f'(has: {", ".join(self.labels) or "no markers"})') from None

    def marker(self, name: str) -> npt.NDArray[np.float64]:
        """(n_frames, 3) m of marker ``name`` (read-only).

        Parameters
        ----------
        name : str
            The marker's label.

        Returns
        -------
        (n_frames, 3) ndarray
            Its positions, m, in the ``lab`` frame; NaN where not seen; read-only.

        Raises
        ------
        MocapError
            There is no marker ``name`` (the message lists those present).
        """
        return self.points[:, self._index(name)]

    def require(self, names: str | Iterable[str]) -> None:
        """Check that every marker of ``names`` is present and seen in every frame.

        Parameters
        ----------
        names : str or iterable of str
            The markers needed.

        Raises
        ------
        MocapError
            Unless every marker is present and seen in every frame. The message names each
            missing marker and, per gappy marker, its first gap.
        """
        names = _names(names)
        problems = []
        missing = [name for name in names if name not in self.labels]
        if missing:
            problems.append(f'missing marker(s) {", ".join(map(repr, missing))} '
                            f'(has: {", ".join(self.labels) or "no markers"})')
        gaps = self.gaps()
        for name in names:
            if runs := gaps.get(name):
                more = f' and {len(runs) - 1} more gap(s)' if len(runs) > 1 else ''
                problems.append(f'marker {name!r} not seen in {_frames(*runs[0], self.rate)}'
                                f'{more}')
        if problems:
            raise MocapError(f'{self.source}: ' + '; '.join(problems))

    def subset(self, names: str | Iterable[str]) -> MarkerData:
        """The markers ``names``, in that order.

        Parameters
        ----------
        names : str or iterable of str
            The markers kept.

        Returns
        -------
        MarkerData
            Those markers; rate, first_frame, source, events and units as they were.

        Raises
        ------
        MocapError
            A marker of ``names`` is not in the data.
        """
        names = _names(names)
        return replace(self, labels=names, points=self.points[:, [self._index(n) for n in names]])

    def gaps(self) -> Gaps:
        """The [start, stop) frame ranges where each marker is not seen.

        Returns
        -------
        Gaps
            {marker: [(start, stop), ...]}, frame indices i of ``points``. Only markers with gaps
            are listed.
        """
        missing = np.isnan(self.points[:, :, 0])
        out: Gaps = {}
        for j in np.flatnonzero(missing.any(axis=0)):
            edges = np.flatnonzero(np.diff(np.r_[False, missing[:, j], False].astype(np.int8)))
            out[self.labels[j]] = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
        return out

    def with_points(self, points: npt.ArrayLike) -> MarkerData:
        """The same markers, rate, events and source with other ``points`` (validated).

        Parameters
        ----------
        points : (n_frames, n_markers, 3) array_like
            Marker positions, m, in the ``lab`` frame; NaN where not seen.

        Returns
        -------
        MarkerData
            A copy with the new points.

        Raises
        ------
        MocapError
            ``points`` is not as ``MarkerData`` requires.
        """
        return replace(self, points=points)


def marker_noise(data: MarkerData) -> npt.NDArray[np.float64]:
    """(n_markers, 3) m: each coordinate's white-noise SD, estimated from its second differences.

    For white noise of SD sigma the second difference x[i+1] - 2 x[i] + x[i-1] has SD
    sqrt(6) sigma; its median absolute deviation (x 1.4826, robust to the few differences a
    fast movement or a spike makes large) over every three consecutive seen samples gives
    sigma. The motion's own curvature adds little at lab rates (measured on synthetic
    hammering at 100 Hz, 0.4 mm noise: 0.99-1.02 times the true SD over 4 trials).

    Parameters
    ----------
    data : MarkerData
        The trial.

    Returns
    -------
    (n_markers, 3) ndarray
        sigma, m, per marker and ``lab`` axis; NaN for a coordinate with fewer than 3 such
        triples.
    """
    d2 = np.diff(data.points, 2, axis=0)
    out = np.full((len(data.labels), 3), np.nan)
    for j in range(len(data.labels)):
        seen = d2[:, j][np.isfinite(d2[:, j, 0])]
        if len(seen) >= 3:
            mad = np.median(np.abs(seen - np.median(seen, axis=0)), axis=0)
            out[j] = 1.4826 * mad / math.sqrt(6.0)
    return out


def fill_gaps(data: MarkerData, max_gap: float = 0.1,
              names: str | Iterable[str] | None = None,
              method: str = 'smoothing') -> tuple[MarkerData, Gaps]:
    """Fill the interior gaps of at most ``max_gap`` s; return the filled data and the gaps filled.

    A gap of k missing frames lasts k / rate s. ``method`` 'smoothing' (default): each
    coordinate of a gap is filled from a cubic smoothing spline
    (``scipy.interpolate.UnivariateSpline``) through the marker's seen samples within
    ``GAP_FILL_WINDOW`` s (at least 3 gap lengths) either side, with the smoothing factor
    s = m sigma^2 (m samples, sigma from ``marker_noise``): FITPACK's smoothest spline whose
    residual is no more than the noise, so the fill follows the path, not the noise of the
    samples next to the gap (measured on hammering at 0.4 mm noise, 0.1 s gaps: median
    0.8 mm off the true path against 2.2 mm for the exact spline). Noise-free data (sigma
    0) are interpolated exactly. 'cubic': the exact not-a-knot cubic spline
    (``CubicSpline``) through all seen samples, as before. Seen samples are never changed.

    Parameters
    ----------
    data : MarkerData
        The trial.
    max_gap : float
        The longest gap filled, s (finite, >= 0); default 0.1.
    names : str or iterable of str, optional
        The markers to fill (default all); the others are left as they are.
    method : {'smoothing', 'cubic'}
        The spline, as above; default 'smoothing'.

    Returns
    -------
    filled : MarkerData
        The data with the gaps filled.
    gaps : Gaps
        The gaps filled, {marker: [(start, stop), ...]}, as ``MarkerData.gaps``.

    Raises
    ------
    MocapError
        A longer gap, or one touching the first or last frame (nothing to interpolate from),
        naming each such marker, its frames and times; nothing is filled then. Also for a
        ``max_gap`` or ``method`` not as above, or a name that is no marker.
    """
    max_gap = float(max_gap)
    if not (math.isfinite(max_gap) and max_gap >= 0):
        raise MocapError(f'fill_gaps: max_gap must be finite and >= 0 s, got {max_gap!r}')
    if method not in ('smoothing', 'cubic'):
        raise MocapError(f"fill_gaps: method must be 'smoothing' or 'cubic', got {method!r}")
    names = data.labels if names is None else _names(names)
    for name in names:
        data._index(name)
    gaps = {name: runs for name, runs in data.gaps().items() if name in names}
    problems = []
    for name, runs in gaps.items():
        for start, stop in runs:
            where = f'marker {name!r} not seen in {_frames(start, stop, data.rate)}'
            if start == 0 or stop == data.n_frames:
                edge = 'first' if start == 0 else 'last'
                problems.append(f'{where}: the gap touches the {edge} frame, cannot interpolate')
            elif (stop - start) / data.rate > max_gap * (1 + 1e-9):
                problems.append(f'{where}: {(stop - start) / data.rate:g} s is longer than '
                                f'max_gap {max_gap:g} s')
    if problems:
        raise MocapError(f'{data.source}: cannot fill gaps: ' + '; '.join(problems))
    points, t = data.points.copy(), data.time
    sigma = marker_noise(data) if method == 'smoothing' else None
    for name in gaps:
        j = data.labels.index(name)
        seen = ~np.isnan(points[:, j, 0])
        if method == 'cubic':
            points[~seen, j] = CubicSpline(t[seen], points[seen, j], axis=0)(t[~seen])
            continue
        for start, stop in gaps[name]:
            reach = max(round(GAP_FILL_WINDOW * data.rate), 3 * (stop - start))
            near = np.zeros(data.n_frames, dtype=bool)
            near[max(0, start - reach):stop + reach] = True
            near &= seen
            for axis in range(3):
                noise = sigma[j, axis] if np.isfinite(sigma[j, axis]) else 0.0
                spline = UnivariateSpline(t[near], points[near, j, axis], k=3,
                                          s=near.sum() * noise ** 2)
                points[start:stop, j, axis] = spline(t[start:stop])
    return data.with_points(points), gaps


# m: skin markers on one segment keep their distances to a few mm (the synthetic soft-tissue
# artefact, 2 mm/rad, moves them up to 7.2 mm against each other in hammering, 24 trials);
# the swaps it must see move them 11-19 mm (MC2H/MC5H, RS/US); bone pins keep 1 mm
SEGMENT_TOLERANCE = 8e-3


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.r_[False, mask, False].astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _distances(points: np.ndarray) -> np.ndarray:
    """(..., m, m) m: the distances between the m markers of points (..., m, 3)."""
    return np.linalg.norm(points[..., :, None, :] - points[..., None, :, :], axis=-1)


def _handedness(points: np.ndarray) -> np.ndarray:
    """(...,) signed volume of the first four markers (..., m >= 4, 3), m^3."""
    e = points[..., 1:4, :] - points[..., :1, :]
    return np.linalg.det(e)


def check_segments(data: MarkerData, reference: MarkerData,
                   segments: Mapping[str, Sequence[str]],
                   tolerance: float = SEGMENT_TOLERANCE) -> None:
    """Check that each segment's markers keep the geometry of the reference trial.

    The markers of a segment (``segments``: {name: marker names}) move as one body: their
    distances to each other in every frame of ``data`` stay within ``tolerance`` (m) of the
    reference's (the median over its frames: the static trial), and so does the
    handedness of the first four (the sign of their triple product, which a swap of two
    flips where they are out of plane by more than the tolerance). Per deviating frame the
    cause is named: two markers swapped (their exchange restores the reference geometry),
    one marker moved (the others keep theirs), or the segment deformed. A marker missing
    in either trial, or a frame where one is not seen, is left out; a segment with fewer
    than 3 markers in both trials is not checked.

    It refuses rather than warns: a swapped pair turns the wrist angles by 26-186 deg and a
    warning among the trials of a study is not read; the message names the markers and
    frames so that the lab relabels them in its own tool.

    Parameters
    ----------
    data : MarkerData
        The trial checked.
    reference : MarkerData
        The reference trial (the static trial).
    segments : mapping of str to sequence of str
        {segment name: its marker names}.
    tolerance : float
        The largest change of a distance, m (> 0); default ``SEGMENT_TOLERANCE``, 8 mm.
        ``tolerance`` math.inf turns the check off.

    Raises
    ------
    MocapError
        A segment's markers do not keep the reference geometry (the message names the
        segment, the cause, the frames and the deviation), or ``tolerance`` is not > 0.
    """
    tolerance = float(tolerance)
    if not tolerance > 0:
        raise MocapError(f'check_segments: tolerance must be > 0 m, got {tolerance!r}')
    problems = []
    for segment, names in segments.items():
        names = [n for n in names if n in data.labels and n in reference.labels]
        if len(names) < 3:
            continue
        ref_points = reference.subset(names).points
        d_ref = np.nanmedian(_distances(ref_points), axis=0)
        d = _distances(data.subset(names).points)  # (N, m, m)
        m = len(names)
        deviation = np.abs(d - d_ref)
        worst = np.max(deviation, axis=(1, 2), initial=0.0, where=np.isfinite(deviation))
        bad = worst > tolerance
        chiral = None
        if m >= 4:
            centred = ref_points[:, :4] - np.nanmean(ref_points[:, :4], axis=1, keepdims=True)
            flat = np.nanmedian(np.linalg.svd(np.nan_to_num(centred), compute_uv=False)[:, 2])
            if flat / 2.0 > tolerance:  # the 4th singular value of 4 points: ~2x off-plane
                chiral = np.sign(np.nanmedian(_handedness(ref_points)))
                bad |= np.sign(_handedness(data.subset(names).points)) == -chiral
        if not bad.any():
            continue
        # name the cause per deviating frame: the transposition that restores the reference
        swaps = [(i, k) for i in range(m) for k in range(i + 1, m)]
        causes: dict[str, np.ndarray] = {}
        left = bad.copy()
        for i, k in swaps:
            order = list(range(m))
            order[i], order[k] = k, i
            dev = np.abs(d[:, order][:, :, order] - d_ref)
            fits = np.max(dev, axis=(1, 2), initial=0.0, where=np.isfinite(dev)) <= tolerance
            if chiral is not None:
                fits &= np.sign(_handedness(data.subset(names).points[:, order])) == chiral
            hit = left & fits
            if hit.any():
                causes[f'markers {names[i]} and {names[k]} look swapped'] = hit
                left &= ~hit
        for i in range(m):
            others = [k for k in range(m) if k != i]
            dev = deviation[:, others][:, :, others]
            hit = left & (np.max(dev, axis=(1, 2), initial=0.0,
                                 where=np.isfinite(dev)) <= tolerance)
            if hit.any():
                causes[f'marker {names[i]} moved on the segment'] = hit
                left &= ~hit
        if left.any():
            causes['the segment deformed (more than one marker off)'] = left
        for cause, hit in causes.items():
            runs = _runs(hit)
            more = f' and {len(runs) - 1} more run(s)' if len(runs) > 1 else ''
            size = float(np.max(worst[hit]))
            how = (f'distances differ from {reference.source}\'s by up to {size * 1e3:.1f} mm'
                   if size > tolerance else f'the markers form the mirror image of '
                   f'{reference.source}\'s (distances within {size * 1e3:.1f} mm)')
            problems.append(f'segment {segment}: {cause} in {_frames(*runs[0], data.rate)}'
                            f'{more} ({int(hit.sum())} frames): {how} (tolerance '
                            f'{tolerance * 1e3:g} mm)')
    if problems:
        raise MocapError(f'{data.source}: marker geometry does not match the static trial: '
                         + '; '.join(problems) + '; relabel the markers in the capture '
                         'software, or raise the tolerance if the cluster is not that rigid')


def _subject_of(label: str) -> tuple[str, str]:
    """('Sub01', 'RS') of 'Sub01:RS'; ('', label) without a prefix."""
    subject, sep, name = label.partition(SUBJECT_SEPARATOR)
    return (subject, name) if sep and subject and name else ('', label)


def subjects(labels: Iterable[str]) -> tuple[str, ...]:
    """The subject prefixes of marker labels ('Sub01' of 'Sub01:RS'), in order of appearance.

    Parameters
    ----------
    labels : iterable of str
        Marker labels.

    Returns
    -------
    tuple of str
        Each prefix once.
    """
    return tuple(dict.fromkeys(s for s, _ in map(_subject_of, labels) if s))


def select_subject(data: MarkerData, subject: str | None = None) -> MarkerData:
    """The markers without their subject prefix ('Sub01:RS' -> 'RS', as Vicon Nexus labels them).

    Data without prefixes are returned as they are.

    Parameters
    ----------
    data : MarkerData
        The markers as read.
    subject : str, optional
        None: every prefix is dropped when that leaves no two markers with one name (one
        subject, or a subject and a rig with their own marker names). Given: that subject's
        markers and the unprefixed ones; the other subjects' are left out.

    Returns
    -------
    MarkerData
        The markers kept, without their prefix.

    Raises
    ------
    MocapError
        ``subject`` None and several subjects share marker names (the message names the
        subjects and asks for one); the file has prefixes but not ``subject``; or a name
        appears both with and without the prefix.
    """
    found = subjects(data.labels)
    if not found:
        return data
    if subject is not None and subject not in found:
        raise MocapError(f'{data.source}: subject {subject!r} not in the file (its subjects: '
                         f'{", ".join(found)})')
    keep = [k for k, label in enumerate(data.labels)
            if subject is None or _subject_of(label)[0] in ('', subject)]
    names = [_subject_of(data.labels[k])[1] for k in keep]
    if clash := sorted({n for n in names if names.count(n) > 1}):
        if subject is None and len(found) > 1:
            raise MocapError(f'{data.source}: markers of several subjects ({", ".join(found)}) '
                             f'share names ({", ".join(clash)}): choose one with subject= '
                             '(hexabio wrist-study --subject NAME)')
        raise MocapError(f'{data.source}: marker names {", ".join(clash)} appear both with '
                         f'and without the subject prefix {subject or found[0]!r}')
    return replace(data, labels=tuple(names), points=data.points[:, keep])


def _scale(units: str, where: str) -> float:
    if units not in UNIT_SCALE:
        raise MocapError(f'{where}: units {units!r} not one of {", ".join(UNIT_SCALE)}')
    return UNIT_SCALE[units]


def _check_units(points: np.ndarray, units: str, field: str, src: str,
                 lower: bool = True) -> None:
    """Refuse coordinates (m) that look like a wrong unit label ``units`` (named ``field``)."""
    seen = np.abs(points[np.isfinite(points)])
    if seen.size == 0:
        return
    biggest = float(seen.max())
    if biggest > MAX_COORDINATE:
        raise MocapError(f'{src}: coordinates reach {biggest:.4g} m with {field} {units!r}: the '
                         f'values look like mm or another smaller unit; check {field}')
    if lower and units == 'mm' and biggest < MIN_MM_EXTENT:
        raise MocapError(f'{src}: all coordinates lie within {biggest * 1e3:.4g} mm of the '
                         f'origin with {field} {units!r}: the values look like metres labelled '
                         f'mm; check {field}')


def read_c3d(path: str | os.PathLike, units: str | None = None,
             subject: str | None = None) -> MarkerData:
    """Read the markers of a C3D file with ezc3d, in metres.

    Labels from POINT:LABELS (LABELS2, ... too; stripped), rate from POINT:RATE, units from
    POINT:UNITS. Samples with a negative residual, NaN coordinates or all three exactly 0 (a
    gap as some exporters write it, with residual 0) are not seen (NaN). Subject prefixes are
    dropped (``select_subject``). ``first_frame`` is the header's (0-based). Events come from
    EVENT:LABELS and EVENT:TIMES ((minutes, seconds) since the start of the capture, i.e. C3D
    frame 1) as (label, 60 min + s - first_frame / rate); EVENT:CONTEXTS is not kept.

    Parameters
    ----------
    path : str or os.PathLike
        The C3D file.
    units : {'mm', 'cm', 'm'}, optional
        Reads a file whose POINT:UNITS is missing or unknown, and must agree with it
        otherwise.
    subject : str, optional
        Chooses one subject (``select_subject``).

    Returns
    -------
    MarkerData
        The markers, m, in the ``lab`` frame, with the file's rate (Hz), first frame, events
        and units.

    Raises
    ------
    FileNotFoundError
        There is no file ``path``.
    MocapError
        The file is not a readable C3D file, its labels, rate, units or events are missing or
        do not agree, its coordinates fail the unit check (module docstring), or the subject
        is not as ``select_subject`` needs.
    """
    import ezc3d  # ~0.2 s, on use: only C3D files need it (CSV and landmark files do not)

    src = str(path)
    if units is not None:
        _scale(units, src)
    if not Path(path).is_file():
        raise FileNotFoundError(f'no C3D file {src}')
    try:
        c3d = ezc3d.c3d(src)
    except (OSError, RuntimeError) as e:
        raise MocapError(f'{src}: not a readable C3D file ({e})') from None
    point = c3d['parameters']['POINT']
    labels, k = [], 1
    while (key := 'LABELS' if k == 1 else f'LABELS{k}') in point:
        labels += [label.strip() for label in point[key]['value']]
        k += 1
    raw = np.asarray(c3d['data']['points'], dtype=np.float64)  # (4, n_markers, n_frames)
    if len(labels) < raw.shape[1]:
        raise MocapError(f'{src}: POINT:LABELS has {len(labels)} labels for {raw.shape[1]} points')
    labels = labels[:raw.shape[1]]
    rate_value = np.ravel(point['RATE']['value']) if 'RATE' in point else ()
    if len(rate_value) == 0:
        raise MocapError(f'{src}: no POINT:RATE')
    rate = float(rate_value[0])

    header = [u.strip() for u in point['UNITS']['value']] if 'UNITS' in point else []
    header_units = header[0].lower() if header else ''
    found = repr(header[0]) if header else 'missing'
    if header_units in UNIT_SCALE:
        if units is not None and units != header_units:
            raise MocapError(f'{src}: units={units!r} disagrees with POINT:UNITS {found}')
        units = header_units
    elif units is None:
        raise MocapError(f'{src}: POINT:UNITS is {found}, not one of {", ".join(UNIT_SCALE)}: '
                         "pass units='mm' (or 'cm', 'm') to say what the coordinates are in")

    points = raw[:3].transpose(2, 1, 0) * UNIT_SCALE[units]
    residuals = np.asarray(c3d['data']['meta_points']['residuals'])
    if residuals.shape == (1,) + raw.shape[1:]:
        points[residuals[0].T < 0] = np.nan
    points[(points == 0.0).all(axis=2)] = np.nan
    points[np.isnan(points).any(axis=2)] = np.nan
    field = 'POINT:UNITS' if header_units == units else f'units={units!r} (POINT:UNITS {found})'
    _check_units(points, units, field, src)

    first_frame = int(c3d['header']['points']['first_frame'])
    events = []
    group = c3d['parameters'].get('EVENT', {})
    if 'LABELS' in group and 'TIMES' in group:
        names = [label.strip() for label in group['LABELS']['value']]
        used = int(np.ravel(group['USED']['value'])[0]) if 'USED' in group else len(names)
        times = np.asarray(group['TIMES']['value'], dtype=np.float64)
        if used > len(names) or times.ndim != 2 or times.shape[0] != 2 or times.shape[1] < used:
            raise MocapError(f'{src}: EVENT:TIMES {times.shape} and EVENT:LABELS ({len(names)}) '
                             f'do not hold EVENT:USED = {used} events')
        for name, (minutes, seconds) in zip(names[:used], times.T):
            events.append((name, 60.0 * minutes + seconds - first_frame / rate))
    return select_subject(MarkerData(tuple(labels), rate, points, first_frame, src,
                                     tuple(events), units), subject)


def write_c3d(path: str | os.PathLike, data: MarkerData, units: str = 'mm') -> None:
    """Write ``data`` to a C3D file with ezc3d, coordinates in ``units`` (POINT:UNITS).

    Coordinates are float32 (POINT:SCALE -1). Seen samples get residual 0; samples not seen
    are written as 0 with residual -1 (``read_c3d`` gives NaN back). Events go to the EVENT
    group (USED, LABELS, TIMES, CONTEXTS 'General', ...) as in ``read_c3d``. The file is
    written to a temporary name beside ``path`` and renamed (ezc3d appends '.c3d' otherwise).

    Parameters
    ----------
    path : str or os.PathLike
        The C3D file written.
    data : MarkerData
        The markers, m.
    units : {'mm', 'cm', 'm'}
        The file's unit; default 'mm'.

    Raises
    ------
    MocapError
        ``units`` is not one of UNIT_SCALE, or ``data`` has no frames.
    """
    import ezc3d  # ~0.2 s, on use: only C3D files need it (CSV and landmark files do not)

    path = Path(path)
    scale = _scale(units, str(path))
    if data.n_frames == 0:  # ezc3d 1.7 divides by the frame count
        raise MocapError(f'{path}: cannot write a C3D file without frames ({data.source})')
    c3d = ezc3d.c3d()
    point = c3d['parameters']['POINT']
    point['RATE']['value'] = [data.rate]
    point['LABELS']['value'] = list(data.labels)
    point['UNITS']['value'] = [units]
    c3d['header']['points']['first_frame'] = data.first_frame
    seen = ~np.isnan(data.points[:, :, 0])
    coords = np.where(seen[:, :, None], data.points / scale, 0.0)
    c3d['data']['points'] = np.concatenate(
        [coords.transpose(2, 1, 0), np.ones((1, data.points.shape[1], data.n_frames))])
    c3d['data']['meta_points']['residuals'] = np.where(seen, 0.0, -1.0).T[None]
    for label, t in data.events:
        t_file = t + data.first_frame / data.rate
        minutes = math.floor(t_file / 60.0)
        c3d.add_event([minutes, t_file - 60.0 * minutes], context='General', label=label)
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp.c3d')
    try:
        c3d.write(str(tmp))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _split(path: str | os.PathLike, tag: str):
    """(source, {key: [(line no., value)]}, header line index, lines) of a hexabio CSV."""
    src = str(path)
    lines = Path(path).read_text(encoding='utf-8-sig').splitlines()
    if not lines or lines[0].strip() != tag:
        got = repr(lines[0][:60]) if lines else 'an empty file'
        raise MocapError(f'{src}: line 1: expected {tag!r}, got {got}')
    meta: dict[str, list[tuple[int, str]]] = {}
    h = 1
    while h < len(lines) and lines[h].lstrip().startswith('#'):
        key, sep, value = lines[h].lstrip()[1:].partition(':')
        if sep:
            meta.setdefault(key.strip().lower(), []).append((h + 1, value.strip()))
        h += 1
    if h == len(lines):
        raise MocapError(f'{src}: no header row after the comment lines')
    while lines and not lines[-1].strip():
        lines.pop()
    return src, meta, h, lines


def _one(meta: Mapping[str, list[tuple[int, str]]], key: str, src: str,
         example: str, required: bool = True) -> tuple[int, str] | None:
    entries = meta.get(key, [])
    if len(entries) > 1:
        raise MocapError(f"{src}: line {entries[1][0]}: a second '# {key}:' line "
                         f'(first on line {entries[0][0]})')
    if not entries and required:
        raise MocapError(f"{src}: no '# {key}: ...' line before the header "
                         f"(e.g. '# {key}: {example}')")
    return entries[0] if entries else None


def _units_line(meta, src: str) -> tuple[int, str]:
    line, units = _one(meta, 'units', src, 'mm')
    _scale(units, f'{src}: line {line}')
    return line, units


def _cell(text: str) -> float:
    """A finite number, NaN for an empty cell; ValueError otherwise."""
    text = text.strip()
    if not text:
        return math.nan
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return value


def _row(cells: list[str], header: list[str], src: str, line: int,
         skip: int = 0) -> list[float]:
    """The numbers of ``cells``, columns ``skip + 1, ...`` of ``header``."""
    try:
        return [_cell(c) for c in cells]
    except ValueError:
        for k, c in enumerate(cells):
            try:
                _cell(c)
            except ValueError:
                raise MocapError(f'{src}: line {line}, column {skip + k + 1} '
                                 f'({header[skip + k]}): {c.strip()!r} is not a finite number'
                                 ) from None
        raise


def read_marker_csv(path: str | os.PathLike, subject: str | None = None) -> MarkerData:
    """Read a hexabio marker table (see the module docstring), in metres.

    A sample whose x, y and z are all 0 is not seen (a gap as some exporters write it).
    Subject prefixes are dropped (``select_subject``).

    Parameters
    ----------
    path : str or os.PathLike
        The marker table.
    subject : str, optional
        Chooses one subject (``select_subject``).

    Returns
    -------
    MarkerData
        The markers, m, in the ``lab`` frame, with the file's rate (Hz), first frame, events
        and units.

    Raises
    ------
    MocapError
        The file is not a marker table as the module docstring gives it (the message names
        the line and column), its coordinates fail the unit check, or the subject is not as
        ``select_subject`` needs.
    """
    src, meta, h, lines = _split(path, MARKER_TAG)
    rate_line, text = _one(meta, 'rate_hz', src, '100')
    try:
        rate = float(text)
    except ValueError:
        rate = math.nan
    if not (math.isfinite(rate) and rate > 0):
        raise MocapError(f'{src}: line {rate_line}: rate_hz {text!r} is not a number > 0')
    units_line, units = _units_line(meta, src)
    first_frame = 0
    if entry := _one(meta, 'first_frame', src, '0', required=False):
        try:
            first_frame = int(entry[1])
        except ValueError:
            first_frame = -1
        if first_frame < 0:
            raise MocapError(f'{src}: line {entry[0]}: first_frame {entry[1]!r} is not an '
                             'integer >= 0')
    events = []
    for line, text in meta.get('event', []):
        label, _, t = text.rpartition(',')
        try:
            time = float(t)
        except ValueError:
            time = math.nan
        if not label.strip() or not math.isfinite(time):
            raise MocapError(f"{src}: line {line}: expected '# event: label, time s', "
                             f'got {text!r}')
        events.append((label.strip(), time))

    header = [c.strip() for c in lines[h].split(',')]
    if header[:2] != ['frame', 'time']:
        raise MocapError(f'{src}: line {h + 1}: the header must start with frame,time, '
                         f'got {",".join(header[:2])!r}')
    labels: list[str] = []
    for k in range(2, len(header), 3):
        name = header[k][:-2] if header[k].endswith('_x') else ''
        for axis, col in zip('xyz', range(k, k + 3)):
            got = header[col] if col < len(header) else None
            if not name or got != f'{name}_{axis}':
                want = f'{name}_{axis}' if name else 'NAME_x'
                raise MocapError(f'{src}: line {h + 1}, column {col + 1}: expected {want!r}, got '
                                 f'{got if got is not None else "no column"!r} (marker columns '
                                 'come as NAME_x,NAME_y,NAME_z)')
        if name in labels:
            raise MocapError(f'{src}: line {h + 1}, column {k + 1}: marker {name!r} repeated')
        labels.append(name)

    rows = lines[h + 1:]
    values = np.empty((len(rows), len(header)))
    for i, text in enumerate(rows):
        cells = text.split(',')
        if len(cells) != len(header):
            raise MocapError(f'{src}: line {h + 2 + i}: {len(cells)} cells, the header has '
                             f'{len(header)}')
        values[i] = _row(cells, header, src, h + 2 + i)
    n = len(rows)
    if (bad := np.flatnonzero(values[:, 0] != np.arange(n))).size:
        raise MocapError(f'{src}: line {h + 2 + bad[0]}: frame {values[bad[0], 0]:g}, expected '
                         f'{bad[0]} (frames count 0, 1, 2, ...)')
    error = np.abs(values[:, 1] - values[:, 0] / rate)
    if (bad := np.flatnonzero(~(error <= 1e-6 + 0.01 / rate))).size:
        i = bad[0]
        raise MocapError(f'{src}: line {h + 2 + i}: time {float(values[i, 1])!r} s is not '
                         f'frame / rate = {float(i / rate)!r} s (rate_hz {rate:g} on line '
                         f'{rate_line})')
    points = values[:, 2:].reshape(n, len(labels), 3)
    nan = np.isnan(points)
    if (partial := nan.any(axis=2) & ~nan.all(axis=2)).any():
        i, j = np.argwhere(partial)[0]
        raise MocapError(f'{src}: line {h + 2 + i}: marker {labels[j]!r} has only some of x, y, z;'
                         ' leave all three empty when it is not seen')
    points[(points == 0.0).all(axis=2)] = np.nan
    points = points * UNIT_SCALE[units]
    _check_units(points, units, f"'# units:' (line {units_line})", src)
    return select_subject(MarkerData(tuple(labels), rate, points, first_frame, src,
                                     tuple(events), units), subject)


def write_marker_csv(path: str | os.PathLike, data: MarkerData, units: str = 'mm') -> None:
    """Write ``data`` as a hexabio marker table (see the module docstring), 1 nm resolution.

    Parameters
    ----------
    path : str or os.PathLike
        The marker table written.
    data : MarkerData
        The markers, m.
    units : {'mm', 'cm', 'm'}
        The file's unit; default 'mm'.

    Raises
    ------
    MocapError
        ``units`` is not one of UNIT_SCALE, or a marker label holds a comma.
    """
    scale = _scale(units, str(path))
    if bad := [label for label in data.labels if ',' in label]:
        raise MocapError(f'{path}: marker labels with a comma cannot go into CSV: {bad!r}')
    digits = _DIGITS[units]
    lines = [MARKER_TAG, f'# rate_hz: {data.rate!r}', f'# units: {units}',
             f'# first_frame: {data.first_frame}']
    lines += [f'# event: {label}, {t!r}' for label, t in data.events]
    lines.append(','.join(['frame', 'time'] + [f'{m}_{a}' for m in data.labels for a in 'xyz']))
    values = data.points.reshape(data.n_frames, 3 * len(data.labels)) / scale
    for i, row in enumerate(values.tolist()):
        cells = ['' if math.isnan(v) else f'{v:.{digits}f}' for v in row]
        lines.append(','.join([str(i), f'{i / data.rate:.6f}'] + cells))
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')


def read_landmarks_csv(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], str]:
    """Read a hexabio landmark file: ({name: (3,) m}, frame name).

    Parameters
    ----------
    path : str or os.PathLike
        The landmark file.

    Returns
    -------
    landmarks : dict of str to ndarray
        {name: (3,) position, m}, in the file's frame.
    frame : str
        The file's frame, one word (e.g. 'ct').

    Raises
    ------
    MocapError
        The file is not a landmark file as the module docstring gives it (the message names
        the line), or its coordinates exceed the 20 m unit check.
    """
    src, meta, h, lines = _split(path, LANDMARK_TAG)
    frame_line, frame = _one(meta, 'frame', src, 'ct')
    if not frame or len(frame.split()) != 1:
        raise MocapError(f'{src}: line {frame_line}: the frame must be one word, got {frame!r}')
    units_line, units = _units_line(meta, src)
    header = [c.strip() for c in lines[h].split(',')]
    if header != ['name', 'x', 'y', 'z']:
        raise MocapError(f'{src}: line {h + 1}: the header must be name,x,y,z, got {lines[h]!r}')
    landmarks: dict[str, np.ndarray] = {}
    first: dict[str, int] = {}
    for line, text in enumerate(lines[h + 1:], h + 2):
        cells = [c.strip() for c in text.split(',')]
        if len(cells) != 4:
            raise MocapError(f'{src}: line {line}: {len(cells)} cells, expected name,x,y,z')
        name = cells[0]
        if not name:
            raise MocapError(f'{src}: line {line}: landmark without a name')
        if name in landmarks:
            raise MocapError(f'{src}: line {line}: landmark {name!r} repeated (first on line '
                             f'{first[name]})')
        xyz = _row(cells[1:], header, src, line, skip=1)
        if empty := [a for a, v in zip('xyz', xyz) if math.isnan(v)]:
            raise MocapError(f'{src}: line {line}: landmark {name!r} has no {", ".join(empty)}')
        landmarks[name] = np.array(xyz) * UNIT_SCALE[units]
        first[name] = line
    if landmarks:
        _check_units(np.array(list(landmarks.values())), units,
                     f"'# units:' (line {units_line})", src, lower=False)
    return landmarks, frame


def write_landmarks_csv(path: str | os.PathLike, landmarks: Mapping[str, npt.ArrayLike],
                        frame: str, units: str = 'mm') -> None:
    """Write a hexabio landmark file: ``landmarks`` {name: (3,) m} in frame ``frame``.

    Parameters
    ----------
    path : str or os.PathLike
        The landmark file written.
    landmarks : mapping of str to array_like
        {name: (3,) position, m}; names non-empty, one line, without commas or surrounding
        spaces; coordinates finite.
    frame : str
        The landmarks' frame, one word (e.g. 'ct').
    units : {'mm', 'cm', 'm'}
        The file's unit; default 'mm'.

    Raises
    ------
    MocapError
        ``units`` is not one of UNIT_SCALE, ``frame`` is not one word, or a landmark's name
        or coordinates are not as above.
    """
    src = str(path)
    scale = _scale(units, src)
    if not isinstance(frame, str) or len(frame.split()) != 1 or frame != frame.strip():
        raise MocapError(f'{src}: the frame must be one word, got {frame!r}')
    digits = _DIGITS[units]
    lines = [LANDMARK_TAG, f'# frame: {frame}', f'# units: {units}', 'name,x,y,z']
    for name, value in landmarks.items():
        xyz = np.asarray(value, dtype=np.float64)
        if not _is_label(name) or ',' in name:
            raise MocapError(f'{src}: landmark name {name!r}: needs a non-empty one-line name '
                             'without commas or surrounding spaces')
        if xyz.shape != (3,) or not np.isfinite(xyz).all():
            raise MocapError(f'{src}: landmark {name!r}: needs 3 finite coordinates, got '
                             f'{xyz.tolist()}')
        lines.append(','.join([name] + [f'{v:.{digits}f}' for v in (xyz / scale).tolist()]))
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')
