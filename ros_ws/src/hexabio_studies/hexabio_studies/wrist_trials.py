"""Reproducing in-vivo wrist kinematics on cadaver wrists (thesis chapter 5, issue #6).

``hexabio wrist-data OUT``: write the synthetic data set (hexabio_studies.wrist_data): 12
subjects hammering (C3D and CSV), 8 cadavers (CT landmarks, static capture in the rig).

``hexabio wrist-study DATA --out OUT``: the whole chain, offline or through the ROS graph:

1. in vivo: every subject's trials -> wrist angles -> cycles -> the average over subjects
   (hexabio_biomech.invivo), and how far the wrist's helical axes wander from a fixed
   centre (the thesis's fixed-COR assumption);
2. robot input: 50 % of the average, assembled as thesis Fig 5.2, plus pure flexion-
   extension and pure radio-ulnar deviation (hexabio_control.wrist_replay);
3. per cadaver: registration from its CT and static capture, the rig's COR at the wrist
   centre, each motion replayed by the position loop of issue #3 (``hexabio trial``), the
   bone pins captured in vitro (a C3D per trial) and analysed back to wrist and carpal
   angles;
4. results: Table 5.2 (RMS angle errors over time, repetitions and specimens), the 6-DOF
   load response at the wrist COR (Fig 5.8), carpal-to-wrist rotation ratios with R^2
   (Figs 5.9, 5.10) and the figures, in OUT/report.json, OUT/table52.txt and PNGs.

Every replay is a trial of the study, so every one must be valid (hexabio_bringup.report.validity,
the rule of ``hexabio trial``): an invalid one is marked in Table 5.2, listed in
report.json's ``invalid_trials``, leaves the target unmet, and the command exits 1 with its
reasons on the last line.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
import json
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np
from scipy.stats import linregress
import yaml

from hexabio_biomech import anatomy
from hexabio_biomech.invivo import (
    average_subjects,
    InVivoParams,
    lowpass,
    marker_frames,
    prepare_markers,
    resolve_side,
    subject_cycles,
)
from hexabio_biomech.mocap import (
    fill_gaps,
    MarkerData,
    MocapError,
    read_c3d,
    read_landmarks_csv,
    read_marker_csv,
    write_c3d,
)
from hexabio_bringup import trial as trial_cli
from hexabio_bringup.record.bag import read_series
from hexabio_bringup.report import validity
from hexabio_bringup.report.trial_report import (
    EVENTS,
    json_ready,
    MEASURED,
    seconds_since,
    SETPOINT,
    trial_start,
    TRUE,
)
from hexabio_control.wrist_replay import (
    assemble,
    cluster_names,
    protocol_dict,
    pure_motion,
    reference_landmarks,
    register,
)
from hexabio_core.schema import read_yaml
from hexabio_core.streams import TOPICS
import hexabio_kinematics as hk
from hexabio_kinematics import rig_from_dict
from hexabio_kinematics.transforms import pose_from_xyzrpy, poses_from_xyzrpy, xyzrpy_from_pose
from hexabio_sim.specimens.wrist import wrist_from_spec_dict
from hexabio_studies import wrist_plots
from hexabio_studies.wrist_data import (
    cadaver_from_truth,
    invitro_capture,
    SyntheticParams,
    write_cadavers,
    write_invivo,
)

MOTIONS = ('fe', 'rud', 'hammering')
CARPAL = ('SCA', 'LUN', 'TRI', 'CAP')  # the carpal bones with pins (MET: the hand)
WRENCH = TOPICS['specimen_wrench']  # the load at the COR, COR axes
D = np.radians


@dataclass(frozen=True)
class StudyParams:
    """Robot input and analysis of the wrist study (thesis Fig 5.2).

    Values the thesis body would give are choices, marked in the comments.

    Attributes
    ----------
    scale : float
        The hammering input's fraction of the in-vivo average (thesis Fig 5.2: 0.5).
    hammering_cycle_time : float
        Duration of one robot hammering repetition, s (a quasi-static replay; in vivo
        ~0.7 s).
    pure_cycle_time : float
        Duration of one pure FE or RUD cycle, s.
    fe_range : (float, float)
        Pure FE's extension and flexion amplitudes, rad.
    rud_range : (float, float)
        Pure RUD's radial and ulnar amplitudes, rad.
    rud_window, fe_window : float
        Fig 5.9's RUD and FE windows: 0 to this either way, rad.
    repetitions : int
        Repetitions of each motion, >= 1.
    pause : float
        Hold between repetitions, s, >= 0.
    positioning_time : float
        The move from the mounted posture to the first sample and back, s.
    dt : float
        Time between the protocol's samples, s.
    capture_rate : float
        In-vitro motion-capture rate, Hz.
    capture_cutoff : float
        Low-pass of the in-vitro markers, Hz, below half capture_rate.
    max_gap : float
        Longest marker gap filled, s (mocap.fill_gaps).
    hold_ps : float
        PS held at this constant, rad (thesis Fig 5.2).
    helical_min_angle : float
        Least rotation between the two poses of a finite helical axis, rad.
    carpal_min_amplitude : float
        A bone that turns less than this over a window gets no ratio, rad.
    n_points : int
        Samples of the normalised time of a repetition.

    Raises
    ------
    ValueError
        When scale, the cycle and positioning times, dt, capture_rate or capture_cutoff is
        not finite and > 0, repetitions is not an integer >= 1, pause is not finite and
        >= 0, or capture_cutoff is not below half capture_rate.
    """

    scale: float = 0.5                 # of the in-vivo average (thesis Fig 5.2)
    hammering_cycle_time: float = 3.0  # s per robot repetition (choice: quasi-static
    #                                    replay; in vivo ~0.7 s)
    pure_cycle_time: float = 6.0       # s per FE or RUD cycle (choice)
    fe_range: tuple[float, float] = (D(20.0), D(20.0))   # rad extension, flexion (choice:
    #                                   covers the 0-15 deg windows of Fig 5.9)
    rud_range: tuple[float, float] = (D(18.0), D(18.0))  # rad radial, ulnar: the default
    #                                   rig tilts 22.5 deg at most about the COR's X axis and
    #                                   the mounting posture takes up to ~3 deg of that
    rud_window: float = D(15.0)        # rad: Fig 5.9's RUD windows (the thesis: 20 deg)
    fe_window: float = D(15.0)         # rad: Fig 5.9's FE windows (as the thesis)
    repetitions: int = 3
    pause: float = 2.0                 # s between repetitions
    positioning_time: float = 2.0      # s
    dt: float = 0.01                   # s between the protocol's samples
    capture_rate: float = 100.0        # Hz, in-vitro motion capture
    capture_cutoff: float = 4.0        # Hz, low-pass of the in-vitro markers (the replay's
    #                                    content is below 2 Hz)
    max_gap: float = 0.1               # s, longest marker gap filled (mocap.fill_gaps)
    hold_ps: float = 0.0               # rad, PS held constant (thesis Fig 5.2)
    helical_min_angle: float = D(5.0)  # rad between the poses of a finite helical axis
    carpal_min_amplitude: float = D(2.0)  # rad: smaller bone rotations get no ratio
    n_points: int = 101                # normalised time samples

    def __post_init__(self):
        for name in ('scale', 'hammering_cycle_time', 'pure_cycle_time', 'positioning_time',
                     'dt', 'capture_rate', 'capture_cutoff'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f'StudyParams.{name} must be > 0, got {v!r}')
        if not (isinstance(self.repetitions, int) and self.repetitions >= 1):
            raise ValueError(f'StudyParams.repetitions must be an integer >= 1, got '
                             f'{self.repetitions!r}')
        if not (np.isfinite(self.pause) and self.pause >= 0):
            raise ValueError(f'StudyParams.pause must be >= 0, got {self.pause!r}')
        if self.capture_cutoff >= 0.5 * self.capture_rate:
            raise ValueError('StudyParams.capture_cutoff must be below half capture_rate')


# --- data files -----------------------------------------------------------------------------

def read_markers(path: Path, subject: str | None = None) -> MarkerData:
    """A marker trial from a .c3d (ezc3d) or .csv (hexabio marker table) file.

    Parameters
    ----------
    path : Path
        The file; its suffix (any case) picks the reader.
    subject : str, optional
        The subject whose prefixed labels (Vicon's 'Sub01:RS') to read when the file holds
        several.

    Returns
    -------
    MarkerData
        The trial, m.

    Raises
    ------
    MocapError
        When the suffix is neither, or the file cannot be read.
    """
    if path.suffix.lower() == '.c3d':
        return read_c3d(path, subject=subject)
    if path.suffix.lower() == '.csv':
        return read_marker_csv(path, subject=subject)
    raise MocapError(f'{path}: unknown marker file type (expected .c3d or .csv)')


def _yaml(path: Path) -> Any:
    return read_yaml(path, MocapError, 'wrist data file')


def _manifest(root: Path) -> dict:
    path = root / 'invivo' / 'manifest.yaml'
    doc = _yaml(path)
    if not isinstance(doc, dict) or not isinstance(doc.get('subjects'), list):
        raise MocapError(f'{path}: expected a mapping with a list "subjects"')
    return doc


# --- 1. in vivo -----------------------------------------------------------------------------

def helical_wander(T_forearm_hand: np.ndarray, min_angle: float,
                   centre: np.ndarray | None = None) -> dict:
    """How far a motion's finite helical axes wander from a fixed centre.

    The motion is the hand in the forearm frame; the centres are its best fixed centre (the
    pivot point) and, if given, ``centre`` (the fixed COR the replay assumed).
    fixed_centre_residual: how far the motion moves that centre (0 for a rotation about it).

    Parameters
    ----------
    T_forearm_hand : (N, 4, 4) ndarray
        The hand's poses in the forearm frame, m.
    min_angle : float
        Least rotation between the two poses of an axis, rad (anatomy.helical_axes).
    centre : (3,) ndarray, optional
        The assumed COR in the forearm frame, m (also the pivot point's prior).

    Returns
    -------
    dict
        axes: the number of axes; with two or more, also pivot_forearm (m),
        axis_distance_mean and _max (the axes' distance from the pivot, m) and
        fixed_centre_residual_rms and _max (m); with centre, also centre_to_pivot,
        centre_axis_distance_mean and _max and centre_residual_rms and _max (m).
    """
    axes = anatomy.helical_axes(T_forearm_hand, min_angle)
    if len(axes.angle) < 2:
        return {'axes': int(len(axes.angle))}
    pivot = anatomy.pivot_point(axes, centre)
    dist = anatomy.distance_to_axes(pivot, axes)
    resid = anatomy.fixed_centre_residual(T_forearm_hand, pivot)
    out = {'axes': int(len(axes.angle)), 'pivot_forearm': pivot.tolist(),
           'axis_distance_mean': float(dist.mean()), 'axis_distance_max': float(dist.max()),
           'fixed_centre_residual_rms': float(np.sqrt(np.mean(resid ** 2))),
           'fixed_centre_residual_max': float(resid.max())}
    if centre is not None:
        d = anatomy.distance_to_axes(centre, axes)
        r = anatomy.fixed_centre_residual(T_forearm_hand, centre)
        out.update(centre_to_pivot=float(np.linalg.norm(pivot - centre)),
                   centre_axis_distance_mean=float(d.mean()),
                   centre_axis_distance_max=float(d.max()),
                   centre_residual_rms=float(np.sqrt(np.mean(r ** 2))),
                   centre_residual_max=float(r.max()))
    return out


def invivo_study(root: Path, params: InVivoParams = InVivoParams(),
                 study: StudyParams = StudyParams(), subject: str | None = None
                 ) -> dict[str, Any]:
    """Step 1: the average over subjects and the helical-axis wander, per subject.

    The subjects are those of DATA/invivo/manifest.yaml; the wander is that of each
    subject's first trial.

    Parameters
    ----------
    root : Path
        The data set.
    params : InVivoParams, optional
        The in-vivo pipeline's parameters; a manifest entry's 'side:' wins over params.side.
    study : StudyParams, optional
        Its helical_min_angle.
    subject : str, optional
        The capture software's subject name to read from files that hold several (a
        manifest entry's 'subject:' wins).

    Returns
    -------
    dict
        'average': the InVivoAverage; 'subjects': the SubjectCycles; 'wander': per subject
        helical_wander's result.

    Raises
    ------
    MocapError
        When the manifest or a marker file cannot be read or is invalid.
    ValueError
        When the markers fail the pipeline's checks or no subject is listed.
    """
    subjects, wander = [], {}
    for entry in _manifest(root)['subjects']:
        d = root / 'invivo' / entry['name']
        p = InVivoParams(**{**asdict(params), 'side': entry.get('side', params.side)})
        who = entry.get('subject', subject)
        static = read_markers(d / entry['static'], who) if entry.get('static') else None
        trials = [read_markers(d / f, who) for f in entry['trials']]
        subjects.append(subject_cycles(entry['name'], trials, static, p))
        prepared = prepare_markers(trials[0], p)
        Tf, Th = marker_frames(prepared, resolve_side(prepared, p.side))
        wander[entry['name']] = helical_wander(anatomy.invert(Tf) @ Th,
                                               study.helical_min_angle)
    return {'average': average_subjects(subjects), 'subjects': subjects, 'wander': wander}


# --- 2. robot input -------------------------------------------------------------------------

def commands(average_cycle: np.ndarray, start: np.ndarray, s: StudyParams) -> dict:
    """The three robot inputs (thesis Fig 5.2), starting from the mounted posture.

    Parameters
    ----------
    average_cycle : (n, 3) ndarray
        The in-vivo average hammering cycle [FE, RUD, PS], rad (scaled by s.scale).
    start : (3,) ndarray
        The mounted posture [FE, RUD, PS], rad.
    s : StudyParams
        The inputs' timing, ranges and repetitions.

    Returns
    -------
    dict of str to WristCommand
        'hammering', 'fe' and 'rud'.
    """
    kw = dict(repetitions=s.repetitions, pause=s.pause, positioning_time=s.positioning_time,
              dt=s.dt, hold_ps=s.hold_ps, start=start)
    return {'hammering': assemble('hammering', s.scale * average_cycle,
                                  s.hammering_cycle_time, **kw),
            'fe': pure_motion('FE', s.fe_range, s.pure_cycle_time, **kw),
            'rud': pure_motion('RUD', s.rud_range, s.pure_cycle_time, **kw)}


# --- 3. per cadaver -------------------------------------------------------------------------

@dataclass
class Cadaver:
    """A cadaver's files, its registration and, for synthetic data, the ground truth.

    Attributes
    ----------
    name : str
        The specimen's name (its directory's).
    dir : Path
        DATA/cadaver/NAME.
    ct : dict of str to (3,) ndarray
        The reference landmarks and cluster markers (wrist_replay.reference_landmarks), m.
    registration : hexabio_control.wrist_replay.WristRegistration
        The wrist located in the rig.
    rig : hexabio_kinematics.rig.Rig
        The trial rig: home at the static pose, COR at the wrist centre (forearm axes).
    rig_doc : dict
        Its rig file.
    truth : hexabio_studies.wrist_data.Cadaver or None
        The simulation's ground truth (truth.yaml); None for data without it.
    T_lab_base : (4, 4) ndarray or None
        The rig in the lab (truth.yaml), m.
    specimen_doc : dict
        The wrist specimen the simulated rig mounts (simulated_specimen); empty without a
        truth.
    """

    name: str
    dir: Path
    ct: dict
    registration: Any
    rig: Any             # the trial rig: home at the static pose, COR at the wrist centre
    rig_doc: dict        # its rig file
    truth: Any = None    # hexabio_studies.wrist_data.Cadaver (the simulation's ground truth)
    T_lab_base: Any = None
    specimen_doc: dict = field(default_factory=dict)


def load_cadaver(root: Path, name: str, rig, subject: str | None = None) -> Cadaver:
    """Read a cadaver's files, register it, and make its trial rig.

    The trial rig is ``rig`` with its home at the static capture's platform pose
    (rig/static_pose.yaml) and its COR at the wrist. Landmarks: ct_landmarks.csv (CT frame,
    with the pin markers) or landmarks.csv (digitised in the capture's frame, 'lab').

    Parameters
    ----------
    root : Path
        The data set.
    name : str
        The cadaver (DATA/cadaver/NAME).
    rig : hexabio_kinematics.rig.Rig
        The rig; its file (rig.source) is the trial rig's base.
    subject : str, optional
        As read_markers.

    Returns
    -------
    Cadaver
        The cadaver; with truth.yaml, its truth, T_lab_base and specimen_doc.

    Raises
    ------
    MocapError
        When a file is missing or cannot be read.
    hexabio_control.wrist_replay.RegistrationError
        When the registration fails (wrist_replay.register).
    hexabio_kinematics.rig.RigError
        When the trial rig is invalid.
    """
    d = root / 'cadaver' / name
    static = read_c3d(d / 'static_rig.c3d', subject=subject)
    lm_file = next((d / n for n in ('ct_landmarks.csv', 'landmarks.csv') if (d / n).exists()),
                   d / 'ct_landmarks.csv')
    ct = reference_landmarks(*read_landmarks_csv(lm_file), static)
    base, _ = read_landmarks_csv(root / 'rig' / 'rig_markers_base.csv')
    plat, _ = read_landmarks_csv(root / 'rig' / 'rig_markers_platform.csv')
    static_pose = _yaml(root / 'rig' / 'static_pose.yaml')['T_base_platform']
    reg = register(ct, static, base, plat, pose_from_xyzrpy(static_pose))
    doc = read_yaml(rig.source, MocapError, 'rig file')
    doc['name'] = f'{doc.get("name", "rig")}-{name}'
    doc['home_pose'] = [float(v) for v in static_pose]
    doc['frames']['T_platform_cor'] = [float(v) for v in xyzrpy_from_pose(reg.T_platform_cor)]
    cad = Cadaver(name, d, ct, reg, rig_from_dict(doc, f'{rig.source} ({name})'), doc)
    if (d / 'truth.yaml').exists():  # synthetic data: the simulation's specimen and capture
        cad.truth, cad.T_lab_base = cadaver_from_truth(_yaml(d / 'truth.yaml'),
                                                       _yaml(d / 'specimen.yaml'))
        cad.specimen_doc = simulated_specimen(cad, _yaml(d / 'specimen.yaml'))
    return cad


def simulated_specimen(cad: Cadaver, spec: dict) -> dict:
    """The wrist specimen the simulated rig mounts, its joint centre where the truth has it.

    The file's model, its centre_offset moved by the registration's error: the true wrist
    centre minus the registered COR, in COR axes (the registered forearm's), m.

    Parameters
    ----------
    cad : Cadaver
        The cadaver, with its truth.
    spec : dict
        The parsed specimen.yaml.

    Returns
    -------
    dict
        The specimen document, its centre_offset (m, COR axes) shifted.
    """
    T_bf = cad.truth.T_base_forearm
    cor_true = T_bf[:3, :3] @ cad.truth.landmarks['COR'] + T_bf[:3, 3]
    R_cor = cad.registration.T_base_forearm[:3, :3]
    shift = R_cor.T @ (cor_true - cad.registration.cor_base)
    return dict(spec, centre_offset=[float(a + b) for a, b in
                                     zip(spec.get('centre_offset', [0.0] * 3), shift)])


def write_trial_files(cad: Cadaver, command, out: Path) -> dict[str, Path]:
    """Write rig.yaml (COR at the wrist centre), specimen.yaml and protocol.yaml for a trial.

    Parameters
    ----------
    cad : Cadaver
        The cadaver (its rig_doc, specimen_doc and registration).
    command : WristCommand
        The wrist-angle command (protocol.yaml: its COR offsets on the trial rig).
    out : Path
        The directory to write to (created if needed).

    Returns
    -------
    dict of str to Path
        'rig', 'specimen' and 'protocol': the files written.
    """
    out.mkdir(parents=True, exist_ok=True)
    files = {'rig': out / 'rig.yaml', 'specimen': out / 'specimen.yaml',
             'protocol': out / 'protocol.yaml'}
    files['rig'].write_text(yaml.safe_dump(cad.rig_doc, sort_keys=False))
    files['specimen'].write_text(yaml.safe_dump(cad.specimen_doc, sort_keys=False))
    proto = protocol_dict(command, cad.registration.offsets(cad.rig, command.angles))
    files['protocol'].write_text(yaml.safe_dump(proto, sort_keys=False))
    return files


def _resample_poses(t_src: np.ndarray, T: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses at times t by nearest sample (the source is 1 kHz, the capture 100 Hz)."""
    i = np.clip(np.searchsorted(t_src, t), 0, len(t_src) - 1)
    return T[i]


def run_trial(cad: Cadaver, motion: str, command, out: Path, offline: bool = True,
              quiet: bool = True, seed: int = 0, study: StudyParams = StudyParams(),
              extra_args: list[str] | None = None) -> dict[str, Any]:
    """Replay one command on one cadaver (``hexabio trial``), capture the pins, analyse it.

    The trial runs with the decoupled controller and no preload into out/trial; the true
    COR poses of its bag, resampled at study.capture_rate, drive the simulated in-vitro
    capture (out/invitro_MOTION.c3d).

    Parameters
    ----------
    cad : Cadaver
        The cadaver, with its truth (synthetic data).
    motion : str
        One of MOTIONS.
    command : WristCommand
        Its wrist-angle command.
    out : Path
        The trial's directory.
    offline : bool, optional
        Run offline; False: through the ROS graph.
    quiet : bool, optional
        No progress output.
    seed : int, optional
        Seed of the capture's noise.
    study : StudyParams, optional
        The capture and analysis parameters.
    extra_args : list of str, optional
        More ``hexabio trial`` arguments.

    Returns
    -------
    dict
        analyse_trial's result with tracking_rms (the trial's RMS tracking error per
        axis, m and rad), run (sim_time, wall_time, realtime_factor, servo_holds, clock),
        valid and invalid_reasons; also written to out/wrist.json.

    Raises
    ------
    ValueError
        When the cadaver has no truth, the command leaves the workspace, or the trial's
        inputs are invalid.
    FileExistsError
        When out/trial/bag exists.
    """
    if cad.truth is None:
        raise ValueError(f'{cad.dir}: no truth.yaml: a simulated trial needs the synthetic '
                         f'specimen and its truth (hexabio wrist-data)')
    cad.registration.check_workspace(cad.rig, command)
    files = write_trial_files(cad, command, out)
    argv = ['--protocol', str(files['protocol']), '--rig', str(files['rig']),
            '--specimen', str(files['specimen']), '--out', str(out / 'trial'),
            '--controller', 'decoupled'] + (['--offline'] if offline else []) + \
        (['--quiet'] if quiet else []) + (extra_args or [])
    args = trial_cli.build_parser().parse_args(argv)
    args.preload_mode = 'none'
    loaded = trial_cli.load_inputs(args)
    report = trial_cli.run_one(args, loaded, args.controller, out / 'trial')
    bag = out / 'trial' / 'bag'
    series = read_series(bag, [TRUE, MEASURED, WRENCH, EVENTS, SETPOINT])
    t0, _ = trial_start(series)
    true = series[TRUE]
    t_true = seconds_since(true['stamp_ns'], t0)
    t_cap = np.arange(0.0, command.t[-1], 1.0 / study.capture_rate)
    T_cor = _resample_poses(t_true, poses_from_xyzrpy(true['xyzrpy']), t_cap)
    T_plat = T_cor @ anatomy.invert(cad.registration.T_platform_cor)
    capture, true_angles = capture_invitro(cad, T_plat, out / f'invitro_{motion}.c3d', seed,
                                           study)
    result = analyse_trial(cad, motion, command, read_c3d(capture), t_cap, true_angles,
                           series, t0, study)
    result['tracking_rms'] = report['rms_tracking_error']
    result['run'] = {k: report['run'].get(k) for k in ('sim_time', 'wall_time',
                                                       'realtime_factor', 'servo_holds',
                                                       'clock')}
    validity.mark(result, report['invalid_reasons'])
    (out / 'wrist.json').write_text(json.dumps(json_ready(result), indent=1))
    return result


def capture_invitro(cad: Cadaver, T_base_platform: np.ndarray, path: Path, seed: int,
                    study: StudyParams) -> tuple[Path, np.ndarray]:
    """The simulated motion capture of the bone pins during a trial, written as C3D.

    Parameters
    ----------
    cad : Cadaver
        The cadaver, with its truth.
    T_base_platform : (N, 4, 4) ndarray
        The platform's true poses at the capture's samples, m.
    path : Path
        The C3D to write.
    seed : int
        Seed of the markers' noise.
    study : StudyParams
        Its capture_rate, Hz.

    Returns
    -------
    path : Path
        As given.
    angles : (N, 3) ndarray
        The true wrist angles [FE, RUD, PS], rad.
    """
    specimen = wrist_from_spec_dict(cad.rig, cad.specimen_doc, cad.name)
    p = SyntheticParams(rate=study.capture_rate)
    data, angles = invitro_capture(cad.truth, specimen, cad.T_lab_base,
                                   T_base_platform, np.random.default_rng(seed), p,
                                   f'{cad.name}/{path.stem}')
    write_c3d(path, data)
    return path, angles


def _cor_forearm(cad: Cadaver) -> np.ndarray:
    """The CT's wrist centre (landmark COR) in the forearm frame, m."""
    T = anatomy.invert(anatomy.forearm_frame({k: cad.ct[k]
                                              for k in anatomy.FOREARM_LANDMARKS_CUT}))
    return T[:3, :3] @ cad.ct['COR'] + T[:3, 3]


def cluster_poses(cad: Cadaver, data: MarkerData, cluster: str) -> np.ndarray:
    """The pose of a bone-pin cluster per frame: the CT's coordinates to the lab's.

    Parameters
    ----------
    cad : Cadaver
        The cadaver (its CT markers).
    data : MarkerData
        The in-vitro capture.
    cluster : str
        The bone (wrist_replay.cluster_names gives its markers).

    Returns
    -------
    (N, 4, 4) ndarray
        T_lab_ct of the cluster, m; NaN where fewer than 3 of its markers are seen.
    """
    names = cluster_names(cluster)
    return anatomy.fit_cluster(np.stack([cad.ct[n] for n in names]),
                               np.stack([data.marker(n) for n in names], axis=1)).T


def measured_frames(cad: Cadaver, data: MarkerData) -> dict[str, np.ndarray]:
    """The lab poses of the forearm and hand frames and of each carpal bone's frame.

    The RAD and MET clusters carry the CT's anatomical frames; each carpal bone's cluster
    carries the CT's forearm frame, so that its angles are 0 at the CT posture.

    Parameters
    ----------
    cad : Cadaver
        The cadaver (its CT landmarks and markers).
    data : MarkerData
        The in-vitro capture.

    Returns
    -------
    dict of str to (N, 4, 4) ndarray
        'forearm', 'hand' and one per bone of CARPAL: poses in the lab, m.
    """
    T_ct_f = anatomy.forearm_frame({k: cad.ct[k] for k in anatomy.FOREARM_LANDMARKS_CUT})
    out = {'forearm': cluster_poses(cad, data, 'RAD') @ T_ct_f,
           'hand': cluster_poses(cad, data, 'MET') @ anatomy.hand_frame(cad.ct)}
    for bone in CARPAL:
        out[bone] = cluster_poses(cad, data, bone) @ T_ct_f
    return out


def carpal_ratios(wrist: np.ndarray, bones: dict[str, np.ndarray], windows: dict,
                  min_amplitude: float) -> dict:
    """Per window and bone: the bone's rotation per wrist rotation, and the fit's R^2.

    Parameters
    ----------
    wrist : (N, 3) ndarray
        Wrist angles [FE, RUD, PS], rad.
    bones : dict of str to (N, 3) ndarray
        Per bone, its angles, rad.
    windows : dict of str to (int, float, float)
        Per window, (angle index, lo, hi): the samples whose wrist angle is in [lo, hi],
        rad.
    min_amplitude : float
        Least rotation of a bone over a window (|slope| * (hi - lo)), rad.

    Returns
    -------
    dict
        Per window and bone: ratio (the slope of the linear fit of the bone's angle
        against the wrist's, rad/rad), r2 and amplitude (rad); None when the bone turns
        less than min_amplitude over the window or the window has fewer than 10 samples.
    """
    out = {}
    for wname, (i, lo, hi) in windows.items():
        m = (wrist[:, i] >= lo) & (wrist[:, i] <= hi)
        out[wname] = {}
        for bone, a in bones.items():
            if m.sum() < 10:
                out[wname][bone] = None
                continue
            fit = linregress(wrist[m, i], a[m, i])
            amplitude = abs(fit.slope) * (hi - lo)
            out[wname][bone] = None if amplitude < min_amplitude else {
                'ratio': float(fit.slope), 'r2': float(fit.rvalue ** 2),
                'amplitude': float(amplitude)}
    return out


def carpal_windows(motion: str, command, s: StudyParams) -> dict:
    """The angle windows of thesis Figs 5.9 and 5.10 for a motion.

    Parameters
    ----------
    motion : str
        'fe', 'rud' or 'hammering'.
    command : WristCommand
        The motion's command (hammering: its extremes within the repetitions).
    s : StudyParams
        Its fe_window and rud_window.

    Returns
    -------
    dict of str to (int, float, float)
        Per window (flexion, extension for fe; ulnar, radial for rud; all four for
        hammering), (angle index, lo, hi), rad: 0 to fe_window or rud_window for the pure
        motions, 0 to the input's extremes for hammering.
    """
    if motion == 'fe':
        return {'flexion': (0, 0.0, s.fe_window), 'extension': (0, -s.fe_window, 0.0)}
    if motion == 'rud':
        return {'ulnar': (1, 0.0, s.rud_window), 'radial': (1, -s.rud_window, 0.0)}
    a = command.angles[command.motion_mask(command.t)]
    return {'flexion': (0, 0.0, float(a[:, 0].max())),
            'extension': (0, float(a[:, 0].min()), 0.0),
            'ulnar': (1, 0.0, float(a[:, 1].max())),
            'radial': (1, float(a[:, 1].min()), 0.0)}


def _per_repetition(t: np.ndarray, command, values: np.ndarray, n: int) -> np.ndarray:
    """(R, n, k): values (N, k) at times t resampled onto normalised time per repetition."""
    u = np.linspace(0.0, 1.0, n)
    out = []
    for _, a, b in command.phases:
        ts = a + u * (b - a)
        out.append(np.stack([np.interp(ts, t, values[:, j]) for j in range(values.shape[1])],
                            axis=-1))
    return np.array(out)


def analyse_trial(cad: Cadaver, motion: str, command, capture: MarkerData, t_cap, true_angles,
                  series: dict, t0: int, s: StudyParams) -> dict:
    """Angles, errors, loads and carpal ratios of one trial (thesis sec. 5.4).

    Parameters
    ----------
    cad : Cadaver
        The cadaver.
    motion : str
        One of MOTIONS.
    command : WristCommand
        Its command.
    capture : MarkerData
        The in-vitro capture (gaps filled up to s.max_gap, low-passed at s.capture_cutoff).
    t_cap : (N,) ndarray
        The capture's sample times, s from the trial start.
    true_angles : (N, 3) ndarray
        The true wrist angles at t_cap, rad.
    series : dict
        The bag's series (read_series): the estimator's COR pose and the specimen wrench.
    t0 : int
        The trial start, ns (trial_start).
    s : StudyParams
        The analysis parameters.

    Returns
    -------
    dict
        specimen, motion; rms_error_deg (measured - command within the repetitions, per
        angle), rms_error_per_repetition_deg, rig_estimate_rms_error_deg (the rig's
        estimated pose against the command), capture_rms_error_deg (measured - truth),
        all deg; angles_per_repetition and command_per_repetition ((R, n_points, 3) rad),
        load_per_repetition ((R, n_points, 6) N and N*m at the COR); carpal
        (carpal_ratios); helical_wander (about the CT's wrist centre); registration (its
        summary).
    """
    frames = measured_frames(cad, lowpass(fill_gaps(capture, s.max_gap)[0], s.capture_cutoff))
    measured = anatomy.wrist_angles(frames['forearm'], frames['hand'])
    cmd = command.at(t_cap)
    inside = command.motion_mask(t_cap)
    rep = command.repetition(t_cap)
    err = measured - cmd
    rms_rep = [np.sqrt(np.mean(err[rep == k] ** 2, axis=0)) for k in range(len(command.phases))]
    # the rig's own view: its estimated COR pose
    est = series[MEASURED]
    t_est = seconds_since(est['stamp_ns'], t0)
    T_plat = poses_from_xyzrpy(est['xyzrpy']) @ anatomy.invert(cad.registration.T_platform_cor)
    rig_angles = cad.registration.angles_from_platform(T_plat)
    m_est = command.motion_mask(t_est)
    rig_err = rig_angles[m_est] - command.at(t_est[m_est])
    w = series[WRENCH]
    t_w = seconds_since(w['stamp_ns'], t0)
    loads = _per_repetition(t_w, command, w['wrench'], s.n_points)
    bones = {b: anatomy.wrist_angles(frames['forearm'], frames[b]) for b in CARPAL}
    bones['MET'] = measured
    ratios = carpal_ratios(measured[inside], {b: a[inside] for b, a in bones.items()},
                           carpal_windows(motion, command, s), s.carpal_min_amplitude)
    truth_err = measured - true_angles
    return {'specimen': cad.name, 'motion': motion,
            'rms_error_deg': np.degrees(np.sqrt(np.mean(err[inside] ** 2, axis=0))),
            'rms_error_per_repetition_deg': np.degrees(rms_rep),
            'rig_estimate_rms_error_deg': np.degrees(np.sqrt(np.mean(rig_err ** 2, axis=0))),
            'capture_rms_error_deg': np.degrees(np.sqrt(np.mean(truth_err[inside] ** 2,
                                                                axis=0))),
            'angles_per_repetition': _per_repetition(t_cap, command, measured, s.n_points),
            'command_per_repetition': _per_repetition(t_cap, command, cmd, s.n_points),
            'load_per_repetition': loads, 'carpal': ratios,
            'helical_wander': helical_wander(
                anatomy.invert(frames['forearm'][inside]) @ frames['hand'][inside],
                s.helical_min_angle, _cor_forearm(cad)),
            'registration': cad.registration.summary()}


# --- 4. results -----------------------------------------------------------------------------

def table52(results: dict[str, list[dict]]) -> dict:
    """Table 5.2: the RMS error between command and measured angle, deg.

    Parameters
    ----------
    results : dict of str to list of dict
        Per motion, analyse_trial's result per specimen (with invalid_reasons).

    Returns
    -------
    dict
        Per 'MOTION/ANGLE' of the angle(s) the motion moves: specimens, invalid_specimens,
        mean, sd_over_specimens and max over specimens (each the RMS over time and
        repetitions), per_repetition_mean (a list) and sd_over_repetitions (the mean over
        specimens of the SD over repetitions), deg.
    """
    moved = {'fe': (0,), 'rud': (1,), 'hammering': (0, 1)}
    out = {}
    for motion, rows in results.items():
        per_spec = np.array([r['rms_error_deg'] for r in rows])
        per_rep = np.array([r['rms_error_per_repetition_deg'] for r in rows])  # (S, R, 3)
        invalid = [r['specimen'] for r in rows if r.get('invalid_reasons')]
        for i in moved[motion]:
            a = anatomy.WRIST_ANGLES[i]
            out[f'{motion}/{a}'] = {
                'specimens': len(rows), 'invalid_specimens': invalid,
                'mean': float(per_spec[:, i].mean()),
                'sd_over_specimens': float(per_spec[:, i].std(ddof=1)) if len(rows) > 1
                else 0.0,
                'max': float(per_spec[:, i].max()),
                'per_repetition_mean': per_rep[:, :, i].mean(axis=0).tolist(),
                'sd_over_repetitions': float(per_rep[:, :, i].std(axis=1, ddof=1).mean())
                if per_rep.shape[1] > 1 else 0.0}
    return out


def format_table52(t: dict) -> str:
    """Table 5.2 as text, invalid rows marked and footnoted.

    Parameters
    ----------
    t : dict
        table52's result.

    Returns
    -------
    str
        A title, a header and one line per motion and angle, deg.
    """
    lines = ['Table 5.2: RMS error between command and measured wrist angle (deg)',
             f'{"motion/angle":18s} {"mean":>6s} {"SD spec":>8s} {"max":>6s} '
             f'{"SD reps":>8s}  per repetition']
    notes = {}
    for k, v in t.items():
        reps = ' '.join(f'{x:.3f}' for x in v['per_repetition_mean'])
        invalid = v.get('invalid_specimens') or []
        lines.append(f'{k:18s} {v["mean"]:6.3f} {v["sd_over_specimens"]:8.3f} '
                     f'{v["max"]:6.3f} {v["sd_over_repetitions"]:8.3f}  {reps}'
                     + (f'  {validity.INVALID_MARK}' if invalid else ''))
        if invalid:
            notes[k.split('/')[0]] = invalid
    lines += [f'{validity.INVALID_MARK} {motion}: invalid trials of {", ".join(names)} '
              '(their reasons in report.json): the row is not a result'
              for motion, names in notes.items()]
    return '\n'.join(lines)


def load_response(rows: list[dict]) -> dict:
    """Fig 5.8: the 6-DOF load at the COR over normalised hammering time.

    Parameters
    ----------
    rows : list of dict
        analyse_trial's results of the hammering trials, at least one.

    Returns
    -------
    dict
        mean and sd over specimens of each specimen's mean over repetitions, (n_points, 6),
        and peak_abs_mean, the largest |mean| per DOF (6,), N and N*m.
    """
    per = np.array([np.mean(r['load_per_repetition'], axis=0) for r in rows])  # (S, n, 6)
    return {'mean': per.mean(axis=0), 'sd': per.std(axis=0, ddof=1) if len(per) > 1
            else np.zeros_like(per[0]),
            'peak_abs_mean': np.abs(per.mean(axis=0)).max(axis=0)}


def carpal_summary(rows: list[dict]) -> dict:
    """Figs 5.9 / 5.10: per window and bone, the ratio's mean and SD over specimens.

    A specimen whose bone has no ratio in a window (negligible rotation) is left out of
    that bone's figures; ``specimens`` counts those that have one.

    Parameters
    ----------
    rows : list of dict
        analyse_trial's results of one motion, at least one.

    Returns
    -------
    dict
        Per window and bone: ratio_mean, ratio_sd (rad/rad), r2_mean and specimens; None
        when no specimen has a ratio.
    """
    out = {}
    for wname in rows[0]['carpal']:
        out[wname] = {}
        for bone in rows[0]['carpal'][wname]:
            vals = [r['carpal'][wname][bone] for r in rows if r['carpal'][wname][bone]]
            if not vals:
                out[wname][bone] = None
                continue
            ratio = np.array([v['ratio'] for v in vals])
            out[wname][bone] = {'ratio_mean': float(ratio.mean()),
                                'ratio_sd': float(ratio.std(ddof=1)) if len(ratio) > 1
                                else 0.0,
                                'r2_mean': float(np.mean([v['r2'] for v in vals])),
                                'specimens': len(vals)}
    return out


def run_study(root: Path, out: Path, specimens: list[str] | None = None,
              motions: tuple[str, ...] = MOTIONS, offline: bool = True,
              study: StudyParams = StudyParams(), quiet: bool = True,
              extra_args: list[str] | None = None, subject: str | None = None) -> dict:
    """The whole study: in vivo, robot input, every trial on every cadaver, the results.

    Writes per cadaver and motion OUT/NAME/MOTION (run_trial), the figures, report.json
    and table52.txt.

    Parameters
    ----------
    root : Path
        The data set (hexabio wrist-data).
    out : Path
        The output directory (created if needed).
    specimens : list of str, optional
        The cadavers (default: every directory of DATA/cadaver).
    motions : tuple of str, optional
        Of MOTIONS.
    offline : bool, optional
        Run offline; False: through the ROS graph.
    study : StudyParams, optional
        The input and analysis parameters.
    quiet : bool, optional
        No progress output from the trials.
    extra_args : list of str, optional
        More ``hexabio trial`` arguments.
    subject : str, optional
        As read_markers.

    Returns
    -------
    dict
        The report: data, mode, specimens, motions, params, invivo (the average's summary),
        helical_wander_invivo (wander_summary) and helical_wander, table52, valid,
        invalid_trials, targets (RMS error <= 1 deg on every row, met by valid trials
        only), carpal (carpal_summary per motion), wall_time (s) and, with hammering,
        load_response_hammering.

    Raises
    ------
    MocapError, ValueError, OSError
        From the data (invivo_study, load_cadaver) and the trials (run_trial).
    """
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.monotonic()
    vivo = invivo_study(root, study=study, subject=subject)
    avg = vivo['average']
    rig = hk.default_rig()
    names = specimens or sorted(p.name for p in (root / 'cadaver').iterdir() if p.is_dir())
    results: dict[str, list[dict]] = {m: [] for m in motions}
    cmds = {}
    for k, name in enumerate(names):
        cad = load_cadaver(root, name, rig, subject)
        cmds = commands(avg.mean, cad.registration.mount_angles, study)
        for motion in motions:
            print(f'wrist-study: {name} {motion} ({cmds[motion].t[-1]:.1f} s)', file=sys.stderr)
            results[motion].append(run_trial(cad, motion, cmds[motion], out / name / motion,
                                             offline, quiet, seed=1000 * k + MOTIONS.index(
                                                 motion), study=study,
                                             extra_args=extra_args))
    t52 = table52(results)
    invalid = [{'specimen': r['specimen'], 'motion': r['motion'],
                'invalid_reasons': r['invalid_reasons']}
               for rows in results.values() for r in rows if r.get('invalid_reasons')]
    report = {'data': str(root), 'mode': 'offline' if offline else 'graph',
              'specimens': names, 'motions': list(motions), 'params': asdict(study),
              'invivo': avg.summary(), 'helical_wander_invivo': wander_summary(vivo['wander']),
              'helical_wander': vivo['wander'], 'table52': t52,
              'valid': not invalid, 'invalid_trials': invalid,
              'targets': {'rms_error_deg_max': 1.0,  # met by valid trials only
                          'met': not invalid and all(v['max'] <= 1.0 for v in t52.values())},
              'carpal': {m: carpal_summary(r) for m, r in results.items()},
              'wall_time': time.monotonic() - wall0}
    if 'hammering' in results:
        report['load_response_hammering'] = load_response(results['hammering'])
    wrist_plots.all_figures(out, avg, cmds, results, report)
    (out / 'report.json').write_text(json.dumps(json_ready(report), indent=1))
    (out / 'table52.txt').write_text(format_table52(t52) + '\n')
    return report


def wander_summary(wander: dict) -> dict:
    """The helical-axis wander over subjects: mean and max of each figure, mm.

    Parameters
    ----------
    wander : dict
        Per subject, helical_wander's result.

    Returns
    -------
    dict
        Per figure (axis_distance_mean, axis_distance_max, fixed_centre_residual_rms,
        fixed_centre_residual_max), mean_mm and max_mm over the subjects that have it;
        empty when none has.
    """
    rows = [w for w in wander.values() if 'axis_distance_mean' in w]
    keys = ('axis_distance_mean', 'axis_distance_max', 'fixed_centre_residual_rms',
            'fixed_centre_residual_max')
    return {k: {'mean_mm': 1e3 * float(np.mean([w[k] for w in rows])),
                'max_mm': 1e3 * float(np.max([w[k] for w in rows]))} for k in keys} \
        if rows else {}


# --- commands -------------------------------------------------------------------------------

def data_main(argv: list[str] | None = None) -> int:
    """``hexabio wrist-data OUT``: write the synthetic data set (write_invivo, write_cadavers).

    The cadavers' seed is --seed + 1.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio wrist-data`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0.
    """
    p = argparse.ArgumentParser(prog='hexabio wrist-data',
                                description='write the synthetic wrist data set')
    p.add_argument('out', type=Path)
    p.add_argument('--subjects', type=int, default=12)
    p.add_argument('--specimens', type=int, default=8)
    p.add_argument('--seed', type=int, default=6)
    args = p.parse_args(argv)
    write_invivo(args.out, args.subjects, args.seed)
    write_cadavers(args.out, hk.default_rig(), args.specimens, args.seed + 1)
    print(f'wrist data: {args.subjects} subjects, {args.specimens} cadavers in {args.out}')
    return 0


def study_main(argv: list[str] | None = None) -> int:
    """``hexabio wrist-study DATA --out OUT``: run the study, print Table 5.2.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio wrist-study`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0 when every replay is valid; 1 when any is not (the reasons last on stderr); 2
        for bad arguments or data.
    """
    p = argparse.ArgumentParser(
        prog='hexabio wrist-study', description=__doc__.split('\n')[0],
        epilog='Exit status: 1 when any replay is invalid (hexabio trial\'s rule: it aborted, '
               'leg_servo held, the rig faulted, a node failed, the timing failed ...): every '
               'replay is a trial of the study; the invalid ones are marked in Table 5.2, '
               'their reasons in report.json and on the last line. 2 for bad arguments or '
               'data.')
    p.add_argument('data', type=Path, help='data set (hexabio wrist-data)')
    p.add_argument('--out', type=Path, required=True)
    p.add_argument('--specimens', help='comma-separated names (default: all)')
    p.add_argument('--motions', default=','.join(MOTIONS))
    p.add_argument('--graph', action='store_true',
                   help='replay through the ROS graph (default: offline)')
    p.add_argument('--repetitions', type=int, default=StudyParams.repetitions)
    p.add_argument('--hammering-cycle-time', type=float,
                   default=StudyParams.hammering_cycle_time)
    p.add_argument('--pure-cycle-time', type=float, default=StudyParams.pure_cycle_time)
    p.add_argument('--pause', type=float, default=StudyParams.pause)
    p.add_argument('--watchdog', type=float, help='graph: the rig watchdog, s')
    p.add_argument('--subject', help="the subject (label prefix 'NAME:RS', as Vicon Nexus "
                   'writes it) to read from marker files that hold several; files of one '
                   'subject are read without --subject')
    args = p.parse_args(argv)
    motions = tuple(m for m in args.motions.split(',') if m)
    bad = [m for m in motions if m not in MOTIONS]
    if bad:
        print(f'hexabio wrist-study: --motions: unknown {bad}; choose from {MOTIONS}',
              file=sys.stderr)
        return 2
    try:
        study = StudyParams(repetitions=args.repetitions, pause=args.pause,
                            hammering_cycle_time=args.hammering_cycle_time,
                            pure_cycle_time=args.pure_cycle_time)
    except ValueError as err:
        print(f'hexabio wrist-study: {err}', file=sys.stderr)
        return 2
    extra = ['--watchdog', str(args.watchdog)] if args.watchdog else []
    try:
        report = run_study(args.data, args.out, args.specimens.split(',') if args.specimens
                           else None, motions, not args.graph, study, extra_args=extra,
                           subject=args.subject)
    except (MocapError, ValueError, OSError) as err:
        print(f'hexabio wrist-study: {err}', file=sys.stderr)
        return 2
    print(format_table52(report['table52']))
    w = report['helical_wander_invivo']
    if w:
        print(f'in-vivo helical axes: {w["axis_distance_mean"]["mean_mm"]:.1f} mm mean '
              f'distance from the best fixed centre; fixed-centre residual '
              f'{w["fixed_centre_residual_rms"]["mean_mm"]:.2f} mm RMS')
    print(f'report: {args.out / "report.json"}')
    return validity.exit_status('hexabio wrist-study', {
        f'{t["specimen"]} {t["motion"]}': t['invalid_reasons']
        for t in report['invalid_trials']})
