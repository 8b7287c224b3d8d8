'''In-vivo wrist kinematics: marker trials to wrist angles, cycles, and the subject average.

The pipeline (thesis sec. 5.3.2; every step a function, parameters in InVivoParams):

1. markers: the trial's landmark markers (anatomy.FOREARM_LANDMARKS + HAND_LANDMARKS), gaps
   of at most ``max_gap`` s filled by mocap.fill_gaps (a longer gap is an error), then a
   zero-lag Butterworth low-pass (``cutoff`` Hz, ``order``; scipy.signal.sosfiltfilt);
2. angles: ISB forearm and hand frames per sample, the wrist JCS angles [FE, RUD, PS]; with
   a static trial (the subject's neutral posture) its mean angles are subtracted, which
   removes the bias of marker placement;
3. cycles: a hammering cycle starts at each extension peak (a minimum of FE, found by
   scipy.signal.find_peaks with ``min_prominence`` and ``min_period``); each complete cycle
   is resampled to ``n_points`` samples of normalised time (0-100 %);
4. average: per subject the mean of its cycles, then the mean and SD over subjects.
'''
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, find_peaks, sosfiltfilt

from . import anatomy
from .mocap import MarkerData, MocapError, fill_gaps


@dataclass(frozen=True)
class InVivoParams:
    max_gap: float = 0.1           # s, longest gap filled by a spline
    cutoff: float = 8.0            # Hz, marker low-pass; hammering has content to ~5 Hz
    order: int = 4                 # Butterworth order (applied forwards and backwards)
    min_prominence: float = np.radians(5.0)  # rad of FE between cycles
    min_period: float = 0.3        # s, shortest cycle
    n_points: int = 101            # samples per normalised cycle
    side: str = 'right'

    def __post_init__(self):
        if not (self.cutoff > 0 and self.max_gap >= 0 and self.min_period > 0
                and self.n_points >= 3 and self.order >= 1):
            raise ValueError(f'invalid InVivoParams: {self}')
        if self.side not in ('right', 'left'):
            raise ValueError(f"InVivoParams.side must be 'right' or 'left', got {self.side!r}")


def landmark_names(data: MarkerData) -> tuple[str, ...]:
    '''The landmark markers a trial needs: forearm with EL/EM (in vivo) or FA_PROX.'''
    forearm = (anatomy.FOREARM_LANDMARKS if 'FA_PROX' not in data.labels
               else anatomy.FOREARM_LANDMARKS_CUT)
    return forearm + anatomy.HAND_LANDMARKS


def prepare_markers(data: MarkerData, params: InVivoParams = InVivoParams()) -> MarkerData:
    '''Steps 1 of the module docstring: landmark markers gap-filled and low-pass filtered.'''
    names = landmark_names(data)
    data = data.subset(names)
    if data.n_frames > 1:
        data, _ = fill_gaps(data, params.max_gap)
    data.require(names)
    return lowpass(data, params.cutoff, params.order)


def lowpass(data: MarkerData, cutoff: float, order: int = 4) -> MarkerData:
    '''Zero-lag Butterworth low-pass (scipy.signal.sosfiltfilt) of every marker; gaps must
    be filled first. A trial too short for the filter's edge padding is returned as is.'''
    if cutoff >= 0.5 * data.rate:
        raise MocapError(f'{data.source}: low-pass cutoff {cutoff:g} Hz is not below the '
                         f'Nyquist frequency {0.5 * data.rate:g} Hz')
    if data.n_frames <= 3 * (2 * order + 1):
        return data
    sos = butter(order, cutoff, fs=data.rate, output='sos')
    return data.with_points(sosfiltfilt(sos, data.points, axis=0))


def marker_frames(data: MarkerData, side: str = 'right') -> tuple[np.ndarray, np.ndarray]:
    '''(T_lab_forearm, T_lab_hand), each (N, 4, 4), from a trial's landmark markers.'''
    lm = {name: data.marker(name) for name in data.labels}
    if side == 'left':
        lm = anatomy.mirror(lm)
    return anatomy.forearm_frame(lm), anatomy.hand_frame(lm)


def trial_angles(data: MarkerData, static: MarkerData | None = None,
                 params: InVivoParams = InVivoParams()) -> np.ndarray:
    '''Wrist angles (N, 3) [FE, RUD, PS], rad, of a trial; relative to the static trial's
    mean when one is given (step 2).'''
    angles = anatomy.wrist_angles(*marker_frames(prepare_markers(data, params), params.side))
    if static is not None:
        s = prepare_markers(static, params)
        angles = angles - np.mean(anatomy.wrist_angles(*marker_frames(s, params.side)), axis=0)
    return angles


def cycle_starts(t: np.ndarray, fe: np.ndarray, params: InVivoParams = InVivoParams()
                 ) -> np.ndarray:
    '''Indices of the extension peaks (FE minima) that start the cycles (step 3).'''
    rate = 1.0 / np.median(np.diff(t))
    peaks, _ = find_peaks(-fe, prominence=params.min_prominence,
                          distance=max(1, int(params.min_period * rate)))
    return peaks


def normalise_cycles(t: np.ndarray, angles: np.ndarray, starts: Sequence[int],
                     n_points: int = 101) -> tuple[np.ndarray, np.ndarray]:
    '''(cycles (K, n_points, 3), durations (K,) s): each complete cycle [starts[k],
    starts[k + 1]] resampled by a cubic spline onto normalised time 0 .. 1.'''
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
    name: str
    cycles: np.ndarray     # (K, n_points, 3) rad
    durations: np.ndarray  # (K,) s

    @property
    def mean(self) -> np.ndarray:
        return self.cycles.mean(axis=0)


def subject_cycles(name: str, trials: Sequence[MarkerData], static: MarkerData | None,
                   params: InVivoParams = InVivoParams()) -> SubjectCycles:
    '''All complete hammering cycles of a subject's trials (steps 1-3).'''
    cycles, durations = [], []
    for data in trials:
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
    subjects: tuple[str, ...]
    mean: np.ndarray          # (n_points, 3) rad, mean over subjects of the subject means
    sd: np.ndarray            # (n_points, 3) rad, SD over subjects
    subject_means: np.ndarray  # (S, n_points, 3)
    cycle_time: float         # s, mean cycle duration over subjects
    cycles_per_subject: tuple[int, ...]

    def summary(self) -> dict:
        deg = np.degrees
        return {'subjects': list(self.subjects), 'cycles_per_subject':
                list(self.cycles_per_subject), 'cycle_time': self.cycle_time,
                'range_deg': {a: [float(deg(self.mean[:, i].min())),
                                  float(deg(self.mean[:, i].max()))]
                              for i, a in enumerate(anatomy.WRIST_ANGLES)},
                'mean_sd_deg': {a: float(deg(self.sd[:, i].mean()))
                                for i, a in enumerate(anatomy.WRIST_ANGLES)}}


def average_subjects(subjects: Sequence[SubjectCycles]) -> InVivoAverage:
    '''Step 4: the mean and SD over subjects of each subject's mean cycle.'''
    if not subjects:
        raise ValueError('average_subjects needs at least one subject')
    means = np.array([s.mean for s in subjects])
    sd = means.std(axis=0, ddof=1) if len(subjects) > 1 else np.zeros_like(means[0])
    return InVivoAverage(tuple(s.name for s in subjects), means.mean(axis=0), sd, means,
                         float(np.mean([s.durations.mean() for s in subjects])),
                         tuple(len(s.cycles) for s in subjects))
