"""In-vivo wrist kinematics: marker trials to wrist angles, cycles, and the subject average.

The pipeline (thesis sec. 5.3.2; every step a function, parameters in InVivoParams):

1. markers: the trial's landmark markers (anatomy.FOREARM_LANDMARKS + HAND_LANDMARKS), gaps
   of at most ``max_gap`` s filled by mocap.fill_gaps (a smoothing spline; a longer gap is
   an error), then a zero-lag Butterworth low-pass (``cutoff`` Hz, ``order``;
   scipy.signal.sosfiltfilt);
2. checks (``check_markers``), each a MocapError naming the file and markers: segment
   lengths that are a power of ten off an arm's (a unit slip), a hand whose radial axis
   points against the forearm's (RS/US or MC2H/MC5H swapped), markers whose distances on
   their segment differ from the static trial's (mocap.check_segments: swapped or moved
   markers), and an arm whose side (anatomy.arm_side) contradicts ``side``;
3. angles: ISB forearm and hand frames per sample, the wrist JCS angles [FE, RUD, PS]; with
   a static trial (the subject's neutral posture) its mean angles are subtracted, which
   removes the bias of marker placement;
4. cycles: a hammering cycle starts at each extension peak (a minimum of FE, found by
   scipy.signal.find_peaks with ``min_prominence`` and ``min_period``); each complete cycle
   is resampled to ``n_points`` samples of normalised time (0-100 %);
5. average: per subject the mean of its cycles, then the mean and SD over subjects.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, find_peaks, sosfiltfilt

from hexabio_biomech import anatomy
from hexabio_biomech.mocap import (
    check_segments,
    fill_gaps,
    MarkerData,
    MocapError,
    SEGMENT_TOLERANCE,
)

SIDES = ('auto', 'right', 'left')
SEGMENTS = {'forearm': anatomy.FOREARM_LANDMARKS, 'forearm (cut)': anatomy.FOREARM_LANDMARKS_CUT,
            'hand': anatomy.HAND_LANDMARKS}


@dataclass(frozen=True)
class InVivoParams:
    """Parameters of the in-vivo pipeline (module docstring), checked on construction.

    Attributes
    ----------
    max_gap : float
        Longest gap filled by a spline, s; default 0.1.
    cutoff : float
        Marker low-pass cutoff, Hz; hammering has content to ~5 Hz; default 8.
    order : int
        Butterworth order (applied forwards and backwards); default 4.
    min_prominence : float
        Prominence of the FE extension peaks between cycles, rad; default 5 deg.
    min_period : float
        Shortest cycle, s; default 0.3.
    n_points : int
        Samples per normalised cycle; default 101.
    side : {'right', 'left', 'auto'}
        'right', 'left' (checked against the data), or 'auto': read from the data (an EL/EM
        swap then reads as the other side, which a stated side refuses instead); default
        'right'.
    marker_tolerance : float
        Tolerance of ``mocap.check_segments``, m; default ``SEGMENT_TOLERANCE``.

    Raises
    ------
    ValueError
        Unless cutoff > 0, max_gap >= 0, min_period > 0, n_points >= 3, order >= 1 and
        marker_tolerance > 0, and side is one of SIDES.
    """

    max_gap: float = 0.1           # s, longest gap filled by a spline
    cutoff: float = 8.0            # Hz, marker low-pass; hammering has content to ~5 Hz
    order: int = 4                 # Butterworth order (applied forwards and backwards)
    min_prominence: float = np.radians(5.0)  # rad of FE between cycles
    min_period: float = 0.3        # s, shortest cycle
    n_points: int = 101            # samples per normalised cycle
    side: str = 'right'            # 'right', 'left' (checked against the data), or 'auto':
    #                                read from the data (an EL/EM swap then reads as the other
    #                                side, which a stated side refuses instead)
    marker_tolerance: float = SEGMENT_TOLERANCE  # m, mocap.check_segments

    def __post_init__(self):
        if not (self.cutoff > 0 and self.max_gap >= 0 and self.min_period > 0
                and self.n_points >= 3 and self.order >= 1 and self.marker_tolerance > 0):
            raise ValueError(f'invalid InVivoParams: {self}')
        if self.side not in SIDES:
            raise ValueError(f'InVivoParams.side must be one of {", ".join(SIDES)}, got '
                             f'{self.side!r}')


def landmark_names(data: MarkerData) -> tuple[str, ...]:
    """The landmark markers a trial needs: forearm with EL/EM (in vivo) or FA_PROX.

    Parameters
    ----------
    data : MarkerData
        The trial; the forearm of a cut specimen when it has FA_PROX.

    Returns
    -------
    tuple of str
        ``anatomy.FOREARM_LANDMARKS`` (or ``FOREARM_LANDMARKS_CUT``), then
        ``anatomy.HAND_LANDMARKS``.
    """
    forearm = (anatomy.FOREARM_LANDMARKS if 'FA_PROX' not in data.labels
               else anatomy.FOREARM_LANDMARKS_CUT)
    return forearm + anatomy.HAND_LANDMARKS


def prepare_markers(data: MarkerData, params: InVivoParams = InVivoParams()) -> MarkerData:
    """Step 1 of the module docstring: landmark markers gap-filled and low-pass filtered.

    Parameters
    ----------
    data : MarkerData
        The trial as read, m, in the ``lab`` frame.
    params : InVivoParams
        The pipeline's parameters (max_gap, cutoff, order); default ``InVivoParams()``.

    Returns
    -------
    MarkerData
        The landmark markers (``landmark_names``) only, gap-filled (``mocap.fill_gaps``, for
        more than one frame) and filtered (``lowpass``).

    Raises
    ------
    MocapError
        A landmark marker is missing, a gap cannot be filled (longer than max_gap, or at the
        first or last frame), or the cutoff is not below the Nyquist frequency.
    """
    names = landmark_names(data)
    data = data.subset(names)
    if data.n_frames > 1:
        data, _ = fill_gaps(data, params.max_gap)
    data.require(names)
    return lowpass(data, params.cutoff, params.order)


def lowpass(data: MarkerData, cutoff: float, order: int = 4) -> MarkerData:
    """Zero-lag Butterworth low-pass (scipy.signal.sosfiltfilt) of every marker.

    Gaps must be filled first. A trial too short for the filter's edge padding is returned as
    is.

    Parameters
    ----------
    data : MarkerData
        The markers, without gaps.
    cutoff : float
        Cutoff frequency, Hz, below the Nyquist frequency rate / 2.
    order : int
        Butterworth order (applied forwards and backwards); default 4.

    Returns
    -------
    MarkerData
        The filtered markers, m.

    Raises
    ------
    MocapError
        ``cutoff`` is not below the Nyquist frequency.
    """
    if cutoff >= 0.5 * data.rate:
        raise MocapError(f'{data.source}: low-pass cutoff {cutoff:g} Hz is not below the '
                         f'Nyquist frequency {0.5 * data.rate:g} Hz')
    if data.n_frames <= 3 * (2 * order + 1):
        return data
    sos = butter(order, cutoff, fs=data.rate, output='sos')
    return data.with_points(sosfiltfilt(sos, data.points, axis=0))


def _landmarks(data: MarkerData) -> dict[str, np.ndarray]:
    return {name: data.marker(name) for name in data.labels}


def check_units(data: MarkerData) -> None:
    """Check that the arm's segment lengths are not a power of ten off an adult arm's.

    ``anatomy.SEGMENT_LENGTHS`` gives each length a nominal value and a plausible range;
    when none is in its range and all are 10^k times their nominal (k = round(log10) the
    same for all, k != 0), the unit is named: mm labelled cm reads 10 times too long.

    Parameters
    ----------
    data : MarkerData
        The trial's landmark markers, m. Without the landmarks of any segment nothing is
        checked.

    Raises
    ------
    MocapError
        A segment length is out of its range: the message lists the lengths and, when all
        are 10^k times their nominal, names the unit; otherwise it names the segments off.
    """
    lengths = anatomy.segment_lengths(_landmarks(data))
    if not lengths:
        return
    table = anatomy.SEGMENT_LENGTHS
    off = {n: v for n, v in lengths.items() if not table[n][2][0] <= v <= table[n][2][1]}
    if not off:
        return
    powers = {int(round(float(np.log10(v / table[n][1])))) for n, v in lengths.items()}
    listed = '; '.join(f'{n} {v:.4g} m (an arm: {table[n][2][0]:g}-{table[n][2][1]:g} m)'
                       for n, v in lengths.items())
    if len(off) == len(lengths) and len(powers) == 1 and (k := powers.pop()) != 0:
        unit = f" (the file says {data.units!r})" if data.units else ''
        guess = {('cm', 1): 'mm', ('m', 2): 'cm', ('m', 3): 'mm', ('mm', -1): 'cm',
                 ('mm', -3): 'm', ('cm', -2): 'm'}.get((data.units, k))
        like = f': the numbers look like {guess}' if guess else ''
        raise MocapError(f'{data.source}: segment lengths are 10^{k} times an arm\'s{unit}'
                         f'{like}: {listed}; check the units')
    raise MocapError(f'{data.source}: segment lengths no arm has: {listed}; check the '
                     f'markers ({", ".join(off)}) and the units')


def resolve_side(data: MarkerData, side: str) -> str:
    """'right' or 'left': ``side`` checked against the data's (anatomy.arm_side), or read.

    A cut forearm (FA_PROX) has no epicondyles: ``side`` is taken as given, as it is when the
    forearm is near full supination.

    Parameters
    ----------
    data : MarkerData
        The trial's landmark markers, m.
    side : {'right', 'left', 'auto'}
        The side stated, or 'auto' to read it.

    Returns
    -------
    str
        'right' or 'left'.

    Raises
    ------
    MocapError
        The stated side and the data's contradict (a left arm read as right comes back with
        FE and PS sign-flipped) or, for 'auto', the data cannot tell (no EL/EM, or the
        forearm near full supination).
    """
    if not {'EL', 'EM'} <= set(data.labels):
        if side == 'auto':
            raise MocapError(f'{data.source}: cannot read the arm\'s side without EL and EM: '
                             "pass side='right' or 'left'")
        return side
    found, s = anatomy.arm_side(_landmarks(data))
    if found is None:
        if side == 'auto':
            raise MocapError(f'{data.source}: cannot read the arm\'s side: the epicondyle axis '
                             f'EL-EM lies within {np.degrees(np.arcsin(abs(s))):.0f} deg of the '
                             "styloids' plane (full supination): pass side='right' or 'left'")
        return side
    if side not in ('auto', found):
        where = 'volar' if found == 'left' else 'dorsal'
        raise MocapError(f'{data.source}: side={side!r}, but the markers are those of a '
                         f'{found} arm (EL lies {where} of the forearm, {abs(s):.2f} of the '
                         f"EL-EM axis): pass side='{found}' (a manifest's 'side:'), or EL and "
                         'EM are swapped')
    return found


def check_markers(data: MarkerData, static: MarkerData | None = None,
                  params: InVivoParams = InVivoParams()) -> str:
    """Step 2 of the module docstring on prepared markers; returns the arm's side.

    Order: units; the trial against the static trial (check_segments); the hand's radial
    axis against the forearm's in every frame (of the static trial and of the trial: no
    wrist turns them more than 90 deg apart, which RS/US or MC2H/MC5H swapped in both
    trials does); the side of each, which must agree.

    Parameters
    ----------
    data : MarkerData
        The trial, prepared (``prepare_markers``).
    static : MarkerData, optional
        The static trial, prepared the same way.
    params : InVivoParams
        The pipeline's parameters (side, marker_tolerance); default ``InVivoParams()``.

    Returns
    -------
    str
        The arm's side, 'right' or 'left'.

    Raises
    ------
    MocapError
        A check fails; the message names the file and the markers.
    """
    check_units(data)
    if static is not None:
        check_units(static)
        check_segments(data, static, {k: v for k, v in SEGMENTS.items()
                                      if set(v) <= set(data.labels)},
                       params.marker_tolerance)
    sides = []
    for trial in ([static] if static is not None else []) + [data]:
        try:
            side = resolve_side(trial, params.side)
        except MocapError as side_error:
            side = None
            error = side_error
        Tf, Th = marker_frames(trial, side or 'right')
        apart = np.sum(Tf[:, :3, 2] * Th[:, :3, 2], axis=-1) < 0.0
        if apart.any():
            i = np.flatnonzero(apart)
            likely = ('RS and US (the elbow markers say the other side too)'
                      if side is None else 'MC2H and MC5H, or RS and US')
            raise MocapError(f'{trial.source}: the hand\'s radial axis (MC5H to MC2H) points '
                             f'more than 90 deg from the forearm\'s (US to RS) in {len(i)} '
                             f'frames from frame {i[0]}: no wrist turns so; {likely} look '
                             'swapped')
        if side is None:
            raise error
        sides.append(side)
    if len(set(sides)) > 1:
        raise MocapError(f'{data.source}: a {sides[1]} arm, but its static trial '
                         f'{static.source} is of a {sides[0]} arm')
    return sides[-1]


def marker_frames(data: MarkerData, side: str = 'right') -> tuple[np.ndarray, np.ndarray]:
    """(T_lab_forearm, T_lab_hand), each (N, 4, 4), from a trial's landmark markers.

    ``side`` 'auto' is read from the markers (``resolve_side``). A left arm's markers are
    mirrored first (``anatomy.mirror``): its poses are those of its mirror image in the lab.

    Parameters
    ----------
    data : MarkerData
        The trial's landmark markers, m, in the ``lab`` frame.
    side : {'right', 'left', 'auto'}
        The arm's side; default 'right'.

    Returns
    -------
    T_lab_forearm : (N, 4, 4) ndarray
        The ISB forearm frame's pose in the lab (``anatomy.forearm_frame``).
    T_lab_hand : (N, 4, 4) ndarray
        The ISB hand frame's pose in the lab (``anatomy.hand_frame``).

    Raises
    ------
    MocapError
        ``side`` 'auto' and the markers cannot tell (``resolve_side``).
    AnatomyError
        A landmark is missing or degenerate.
    """
    lm = _landmarks(data)
    if side == 'auto':
        side = resolve_side(data, side)
    if side == 'left':
        lm = anatomy.mirror(lm)
    return anatomy.forearm_frame(lm), anatomy.hand_frame(lm)


def trial_angles(data: MarkerData, static: MarkerData | None = None,
                 params: InVivoParams = InVivoParams()) -> np.ndarray:
    """Wrist angles (N, 3) [FE, RUD, PS], rad, of a trial (steps 1-3).

    Relative to the static trial's mean when one is given.

    Parameters
    ----------
    data : MarkerData
        The trial as read, m.
    static : MarkerData, optional
        The static trial (the subject's neutral posture) as read.
    params : InVivoParams
        The pipeline's parameters; default ``InVivoParams()``.

    Returns
    -------
    (N, 3) ndarray
        [FE, RUD, PS], rad, per frame.

    Raises
    ------
    MocapError
        Step 1 or 2 fails (``prepare_markers``, ``check_markers``).
    """
    trial = prepare_markers(data, params)
    neutral = prepare_markers(static, params) if static is not None else None
    side = check_markers(trial, neutral, params)
    angles = anatomy.wrist_angles(*marker_frames(trial, side))
    if neutral is not None:
        angles = angles - np.mean(anatomy.wrist_angles(*marker_frames(neutral, side)), axis=0)
    return angles


def cycle_starts(t: np.ndarray, fe: np.ndarray, params: InVivoParams = InVivoParams()
                 ) -> np.ndarray:
    """Indices of the extension peaks (FE minima) that start the cycles (step 4).

    Parameters
    ----------
    t : (N,) ndarray
        Sample times, s.
    fe : (N,) ndarray
        Flexion-extension, rad.
    params : InVivoParams
        The pipeline's parameters (min_prominence, min_period); default ``InVivoParams()``.

    Returns
    -------
    ndarray of int
        The peaks' sample indices (``scipy.signal.find_peaks``).
    """
    rate = 1.0 / np.median(np.diff(t))
    peaks, _ = find_peaks(-fe, prominence=params.min_prominence,
                          distance=max(1, int(params.min_period * rate)))
    return peaks


def normalise_cycles(t: np.ndarray, angles: np.ndarray, starts: Sequence[int],
                     n_points: int = 101) -> tuple[np.ndarray, np.ndarray]:
    """Each complete cycle [starts[k], starts[k + 1]] resampled onto normalised time 0 .. 1.

    The resampling is a cubic spline.

    Parameters
    ----------
    t : (N,) ndarray
        Sample times, s.
    angles : (N, 3) ndarray
        [FE, RUD, PS], rad.
    starts : sequence of int
        Sample indices of the cycle starts (``cycle_starts``).
    n_points : int
        Samples per normalised cycle; default 101.

    Returns
    -------
    cycles : (K, n_points, 3) ndarray
        The K = len(starts) - 1 cycles, rad.
    durations : (K,) ndarray
        Their durations, s.
    """
    out, dur = [], []
    u = np.linspace(0.0, 1.0, n_points)
    for a, b in zip(starts[:-1], starts[1:]):
        tc = t[a:b + 1]
        spline = CubicSpline((tc - tc[0]) / (tc[-1] - tc[0]), angles[a:b + 1], axis=0)
        out.append(spline(u))
        dur.append(tc[-1] - tc[0])
    return np.array(out).reshape(-1, n_points, 3), np.array(dur)


@dataclass(frozen=True)
class SubjectCycles:
    """The complete hammering cycles of one subject (``subject_cycles``).

    Attributes
    ----------
    name : str
        The subject.
    cycles : (K, n_points, 3) ndarray
        [FE, RUD, PS], rad, of each cycle on normalised time.
    durations : (K,) ndarray
        Duration of each cycle, s.
    """

    name: str
    cycles: np.ndarray     # (K, n_points, 3) rad
    durations: np.ndarray  # (K,) s

    @property
    def mean(self) -> np.ndarray:
        """(n_points, 3) rad: the subject's mean cycle, the mean over its cycles."""
        return self.cycles.mean(axis=0)


def subject_cycles(name: str, trials: Sequence[MarkerData], static: MarkerData | None,
                   params: InVivoParams = InVivoParams()) -> SubjectCycles:
    """All complete hammering cycles of a subject's trials (steps 1-4).

    Each trial's side is checked against ``params.side`` and the static trial's.

    Parameters
    ----------
    name : str
        The subject.
    trials : sequence of MarkerData
        The subject's trials as read, m.
    static : MarkerData or None
        The subject's static trial as read, or None.
    params : InVivoParams
        The pipeline's parameters; default ``InVivoParams()``.

    Returns
    -------
    SubjectCycles
        The cycles of all trials.

    Raises
    ------
    MocapError
        A trial has no complete hammering cycle (fewer than two extension peaks), or one of
        steps 1-2 fails.
    """
    cycles, durations = [], []
    for data in trials:  # each trial's side is checked against params.side and the static's
        angles = trial_angles(data, static, params)
        starts = cycle_starts(data.time, angles[:, 0], params)
        if len(starts) < 2:
            raise MocapError(f'{data.source}: no complete hammering cycle found (extension '
                             f'peaks of prominence >= {np.degrees(params.min_prominence):g} '
                             f'deg: {len(starts)})')
        c, d = normalise_cycles(data.time, angles, starts, params.n_points)
        cycles.append(c)
        durations.append(d)
    return SubjectCycles(name, np.concatenate(cycles), np.concatenate(durations))


@dataclass(frozen=True)
class InVivoAverage:
    """The in-vivo average over subjects (``average_subjects``).

    Attributes
    ----------
    subjects : tuple of str
        The subjects' names.
    mean : (n_points, 3) ndarray
        [FE, RUD, PS], rad: the mean over subjects of the subject means.
    sd : (n_points, 3) ndarray
        The SD over subjects, rad.
    subject_means : (S, n_points, 3) ndarray
        Each subject's mean cycle, rad.
    cycle_time : float
        Mean cycle duration over subjects, s.
    cycles_per_subject : tuple of int
        The number of cycles of each subject.
    """

    subjects: tuple[str, ...]
    mean: np.ndarray          # (n_points, 3) rad, mean over subjects of the subject means
    sd: np.ndarray            # (n_points, 3) rad, SD over subjects
    subject_means: np.ndarray  # (S, n_points, 3)
    cycle_time: float         # s, mean cycle duration over subjects
    cycles_per_subject: tuple[int, ...]

    def summary(self) -> dict:
        """The average's figures as plain Python values, angles in degrees.

        Returns
        -------
        dict
            'subjects', 'cycles_per_subject', 'cycle_time' (s); 'range_deg': {angle: [min, max]
            of the mean cycle, deg}; 'mean_sd_deg': {angle: the SD's mean over the cycle, deg};
            angles named as ``anatomy.WRIST_ANGLES``.
        """
        deg = np.degrees
        return {'subjects': list(self.subjects), 'cycles_per_subject':
                list(self.cycles_per_subject), 'cycle_time': self.cycle_time,
                'range_deg': {a: [float(deg(self.mean[:, i].min())),
                                  float(deg(self.mean[:, i].max()))]
                              for i, a in enumerate(anatomy.WRIST_ANGLES)},
                'mean_sd_deg': {a: float(deg(self.sd[:, i].mean()))
                                for i, a in enumerate(anatomy.WRIST_ANGLES)}}


def average_subjects(subjects: Sequence[SubjectCycles]) -> InVivoAverage:
    """Step 5: the mean and SD over subjects of each subject's mean cycle.

    The SD is the sample SD (ddof 1), zero for a single subject.

    Parameters
    ----------
    subjects : sequence of SubjectCycles
        At least one subject, all with the same ``n_points``.

    Returns
    -------
    InVivoAverage
        The average.

    Raises
    ------
    ValueError
        ``subjects`` is empty.
    """
    if not subjects:
        raise ValueError('average_subjects needs at least one subject')
    means = np.array([s.mean for s in subjects])
    sd = means.std(axis=0, ddof=1) if len(subjects) > 1 else np.zeros_like(means[0])
    return InVivoAverage(tuple(s.name for s in subjects), means.mean(axis=0), sd, means,
                         float(np.mean([s.durations.mean() for s in subjects])),
                         tuple(len(s.cycles) for s in subjects))
