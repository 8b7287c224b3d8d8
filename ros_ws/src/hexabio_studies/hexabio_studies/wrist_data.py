"""Synthetic wrist data, written as the files a lab has (no real recordings ship).

In vivo (thesis sec. 5.3.2): subjects hammering, skin markers on the ISB landmarks, captured
at ``rate``; per subject a static (neutral) trial and hammering trials (C3D, and one as a
CSV marker table). Cadavers (sec. 5.3.3): CT landmarks and bone-pin marker clusters in the
CT frame (CSV), a static capture in the rig (C3D) with the rig's fixture markers, the wrist
specimen model file, and the truth the generator used (truth.yaml, for tests only).

Models (every value a parameter of SyntheticParams, sources in comments):

- the hammering cycle: a path from radial-extension to ulnar-flexion (Leventhal et al.
  2010: the dart-thrower's path). With cycle phase w (warped by ``warp`` so that the strike
  is faster than the wind-up), u = -cos 2 pi w and v = sin 2 pi w, each angle is
  centre + amplitude u + ellipse v. Population centres and amplitudes are set so that 50 %
  of the mean spans FE -11.1 .. +7.1 deg and RUD -4.8 .. +13.6 deg, the ranges of thesis
  Fig 5.10; subjects vary by ``subject_sd``;
- the in-vivo joint: FE about an axis through the centre c, RUD about a parallel-shifted axis
  ``rud_axis_offset`` distal of it (the wrist's FE and RUD axes do not intersect: e.g. Neu
  et al. 2001), so the helical axes wander and the fixed-COR assumption can be checked;
- markers: landmark misplacement (``misplacement`` mm, fixed per subject), soft-tissue
  artefact proportional to the wrist angles (``sta`` m per rad), white noise ``noise``
  (0.5 mm: issue #6), a forearm that moves in the lab (elbow and shoulder).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
import yaml

from hexabio_biomech import anatomy
from hexabio_biomech.mocap import MarkerData, write_c3d, write_landmarks_csv, write_marker_csv
from hexabio_kinematics.transforms import xyzrpy_from_pose
from hexabio_sim.specimens.wrist import random_wrist_dict, wrist_from_spec_dict

D = np.radians
CARPAL_BONES = ('SCA', 'LUN', 'TRI', 'CAP', 'MET')
# the forearm's pronation from the humerus while hammering and in the static trial: the
# hammer is gripped thumb up, near neutral (90 deg from the anatomical position)
FOREARM_PRONATION = D(90.0)
PIN_CLUSTERS = ('RAD',) + CARPAL_BONES


@dataclass(frozen=True)
class SyntheticParams:
    """The generator's parameters (the module docstring's models; sources in the comments).

    Attributes
    ----------
    rate : float
        Motion-capture rate, Hz.
    noise : float
        SD of the skin markers' white noise, m.
    ct_noise : float
        SD of a CT landmark's digitising, m.
    ct_marker_noise : float
        SD of a cluster marker's centroid in the CT, m.
    pin_noise : float
        SD of an in-vitro (bone-pin and rig) marker, m.
    misplacement : float
        SD of a skin marker's offset from its landmark (per axis, fixed per subject), m.
    sta : float
        SD of the soft-tissue artefact's gain, per marker, axis and wrist angle, m/rad.
    fe_centre, fe_amplitude : float
        Population mean of the hammering path's FE centre and amplitude, rad.
    rud_centre, rud_amplitude : float
        The same for RUD, rad.
    fe_ellipse, rud_ellipse : float
        The path's opening (its sin 2 pi w term) in FE and RUD, rad.
    ps_centre, ps_amplitude : float
        Centre and amplitude of pronation-supination, rad.
    subject_sd : float
        Relative SD between subjects of the amplitudes and openings.
    centre_sd : float
        SD between subjects of the path centres, rad.
    period_range : (float, float)
        A subject's hammering cycle period, uniform in this range, s.
    warp_range : (float, float)
        A subject's phase warp (strike faster than the wind-up), uniform in this range.
    rud_axis_offset : float
        Mean distance of the RUD axis distal of the FE axis (SD 1 mm), m.
    platform_drop : float
        The mounting and static pose: home lowered by this, m.
    trial_time : float
        Duration of a hammering trial, s.
    static_time : float
        Duration of a static capture, s.
    """

    rate: float = 100.0               # Hz, motion capture
    noise: float = 0.5e-3             # m, marker noise SD (issue #6)
    ct_noise: float = 0.3e-3          # m, CT landmark digitising SD (0.3-0.6 mm voxels)
    ct_marker_noise: float = 0.1e-3   # m, CT marker centroid SD (a 10 mm sphere, many voxels)
    pin_noise: float = 0.15e-3        # m, in-vitro marker SD (Vicon static error, Merriaux 2017)
    misplacement: float = 2e-3        # m, SD of a skin marker's offset from its landmark
    sta: float = 2e-3                 # m per rad: soft-tissue artefact, per marker and angle
    fe_centre: float = D(-4.0)        # rad, population mean of the hammering path centre
    fe_amplitude: float = D(18.2)     # rad (50 %: -11.1 .. +7.1 deg, thesis Fig 5.10)
    rud_centre: float = D(8.8)        # rad
    rud_amplitude: float = D(18.4)    # rad (50 %: -4.8 .. +13.6 deg)
    fe_ellipse: float = D(3.0)        # rad, opening of the path (a loop, not a line)
    rud_ellipse: float = D(-2.0)      # rad
    ps_centre: float = D(8.0)         # rad (Leventhal 2010: 12 +- 8 deg, forearm-relative)
    ps_amplitude: float = D(2.0)      # rad
    subject_sd: float = 0.12          # relative SD of amplitudes between subjects
    centre_sd: float = D(3.0)         # rad, SD of path centres between subjects
    period_range: tuple[float, float] = (0.55, 0.8)  # s per hammering cycle
    warp_range: tuple[float, float] = (0.3, 0.6)     # strike faster than the wind-up
    rud_axis_offset: float = 4e-3     # m, RUD axis distal of the FE axis (mean)
    platform_drop: float = 0.02       # m below home for wrist work: the default rig then
    #                                   tilts 25.5 deg about x instead of 22.5 deg
    trial_time: float = 8.0           # s per hammering trial
    static_time: float = 2.0          # s


# --- in vivo --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Subject:
    """One synthetic subject of the in-vivo study (random_subject).

    Attributes
    ----------
    name : str
        The subject's name.
    forearm : dict of str to (3,) ndarray
        Forearm landmarks (RS, US, EL, EM, FA_PROX) in the forearm frame, m.
    hand : dict of str to (3,) ndarray
        Hand landmarks (MC3B, MC3H, MC2H, MC5H) in the hand frame, m.
    T_forearm_hand0 : (4, 4) ndarray
        The hand frame at 0 deg in the forearm frame, m.
    centre : (3,) ndarray
        A point of the FE axis in the forearm frame, m.
    rud_offset : (3,) ndarray
        The RUD axis's point minus the FE axis's point, forearm axes, m.
    misplaced : dict of str to (3,) ndarray
        Per skin marker, its offset from its landmark in its bone's frame, m.
    sta : dict of str to (3, 3) ndarray
        Per skin marker, its soft-tissue displacement per [FE, RUD, PS], m/rad.
    pattern : dict of str to float
        The subject's hammering path (hammering_angles): fe_c, fe_a, fe_e, rud_c, rud_a,
        rud_e, ps_c, ps_a (rad) and warp.
    period : float
        The hammering cycle's period, s.
    """

    name: str
    forearm: dict[str, np.ndarray]   # landmarks in the forearm frame, m
    hand: dict[str, np.ndarray]      # landmarks in the hand frame, m
    T_forearm_hand0: np.ndarray      # hand frame at 0 deg, in the forearm frame
    centre: np.ndarray               # FE axis point in the forearm frame, m
    rud_offset: np.ndarray           # RUD axis point minus FE axis point, m
    misplaced: dict[str, np.ndarray]  # skin marker offset from its landmark, m
    sta: dict[str, np.ndarray]       # (3, 3) m/rad: displacement per [FE, RUD, PS]
    pattern: dict[str, float]        # hammering path of this subject
    period: float                    # s


def arm_geometry(rng: np.random.Generator, scale: float) -> tuple[dict, dict, np.ndarray,
                                                                 np.ndarray]:
    """The landmarks, the neutral hand frame and the FE centre of a random right arm.

    Forearm frame: origin US, Y to the elbow, Z radial. Sizes: forearm 0.26 m, styloid
    distance 0.055 m, 3rd metacarpal 0.065 m (adult means), times scale. The epicondyles
    (0.06 m apart) are turned about the forearm's axis by FOREARM_PRONATION: the lateral one
    dorsal (anatomy.arm_side); their midpoint, and so the forearm frame, does not depend
    on it.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator (the centre's 1 mm SD jitter per axis).
    scale : float
        The arm's size relative to the adult means.

    Returns
    -------
    forearm : dict of str to (3,) ndarray
        RS, US, EL, EM and FA_PROX in the forearm frame, m.
    hand : dict of str to (3,) ndarray
        MC3B, MC3H, MC2H and MC5H in the hand frame, m.
    T_forearm_hand0 : (4, 4) ndarray
        The hand frame at 0 deg in the forearm frame (a translation: MC3B 20 mm times scale
        distal of the centre), m.
    centre : (3,) ndarray
        The wrist's FE centre in the forearm frame, m.
    """
    j = lambda sd: rng.normal(0.0, sd, 3)  # noqa: E731
    w = 0.055 * scale
    lateral = 0.030 * np.array([-np.sin(FOREARM_PRONATION), 0.0, np.cos(FOREARM_PRONATION)])
    elbow = np.array([0.0, 0.26 * scale, 0.0])
    forearm = {'US': np.zeros(3), 'RS': np.array([0.0, -0.010 * scale, w]),
               'EL': elbow + lateral, 'EM': elbow - lateral,
               'FA_PROX': np.array([0.0, 0.12 * scale, 0.0])}
    centre = np.array([0.0, -0.018 * scale, 0.55 * w]) + j(1e-3)
    T = np.eye(4)
    T[:3, 3] = centre + np.array([0.0, -0.020 * scale, 0.0])  # MC3 base distal of the capitate
    L = 0.065 * scale
    hand = {'MC3B': np.zeros(3), 'MC3H': np.array([0.0, -L, 0.0]),
            'MC2H': np.array([0.0, -0.96 * L, 0.020 * scale]),
            'MC5H': np.array([0.0, -0.85 * L, -0.030 * scale])}
    return forearm, hand, T, centre


def random_subject(rng: np.random.Generator, name: str,
                   p: SyntheticParams = SyntheticParams()) -> Subject:
    """A random subject: arm size (7 % SD), marker errors, hammering path and period.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator.
    name : str
        The subject's name.
    p : SyntheticParams, optional
        The population's parameters.

    Returns
    -------
    Subject
        The subject.
    """
    forearm, hand, T0, centre = arm_geometry(rng, rng.normal(1.0, 0.07))
    names = anatomy.FOREARM_LANDMARKS + anatomy.HAND_LANDMARKS
    s = lambda: rng.normal(1.0, p.subject_sd)  # noqa: E731
    pattern = {'fe_c': p.fe_centre + rng.normal(0, p.centre_sd), 'fe_a': p.fe_amplitude * s(),
               'rud_c': p.rud_centre + rng.normal(0, p.centre_sd),
               'rud_a': p.rud_amplitude * s(), 'fe_e': p.fe_ellipse * s(),
               'rud_e': p.rud_ellipse * s(), 'ps_c': p.ps_centre + rng.normal(0, p.centre_sd),
               'ps_a': p.ps_amplitude * s(), 'warp': rng.uniform(*p.warp_range)}
    return Subject(
        name, forearm, hand, T0, centre,
        np.array([0.0, -rng.normal(p.rud_axis_offset, 1e-3), 0.0]),
        {n: rng.normal(0.0, p.misplacement, 3) for n in names},
        {n: rng.normal(0.0, p.sta, (3, 3)) for n in names}, pattern,
        rng.uniform(*p.period_range))


def hammering_angles(phase: np.ndarray, pattern: dict[str, float]) -> np.ndarray:
    """The wrist angles of a hammering path at cycle phases (the module docstring's model).

    Parameters
    ----------
    phase : (N,) ndarray
        Cycle phase, in cycles (0: the extension peak, radial-extension).
    pattern : dict of str to float
        A Subject's pattern.

    Returns
    -------
    (N, 3) ndarray
        [FE, RUD, PS], rad.
    """
    w = phase + pattern['warp'] / (2 * np.pi) * np.sin(2 * np.pi * phase)
    u, v = -np.cos(2 * np.pi * w), np.sin(2 * np.pi * w)
    return np.stack([pattern['fe_c'] + pattern['fe_a'] * u + pattern['fe_e'] * v,
                     pattern['rud_c'] + pattern['rud_a'] * u + pattern['rud_e'] * v,
                     pattern['ps_c'] + pattern['ps_a'] * u], axis=-1)


def hand_in_forearm(subject: Subject, angles: np.ndarray) -> np.ndarray:
    """The hand's poses in the forearm of the in-vivo joint at wrist angles.

    FE turns about the forearm's Z axis through subject.centre; RUD and PS turn about axes
    through the parallel-shifted point centre + rud_offset (R = Rz(FE) Rx(RUD) Ry(PS), as
    anatomy.wrist_rotation).

    Parameters
    ----------
    subject : Subject
        The subject (centre, rud_offset, T_forearm_hand0).
    angles : (N, 3) ndarray
        [FE, RUD, PS], rad.

    Returns
    -------
    (N, 4, 4) ndarray
        T_forearm_hand, m.
    """
    n = len(angles)
    R_fe = Rotation.from_euler('Z', angles[:, :1]).as_matrix()
    R_rest = Rotation.from_euler('XY', angles[:, 1:]).as_matrix()
    c, r = subject.centre, subject.centre + subject.rud_offset
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = R_fe @ R_rest
    # x -> c + R_fe (r + R_rest (x - r) - c)
    T[:, :3, 3] = c + np.einsum('nij,j->ni', R_fe, r - c) - np.einsum(
        'nij,j->ni', T[:, :3, :3], r)
    T[:, 3, 3] = 1.0
    return T @ subject.T_forearm_hand0


def forearm_in_lab(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A moving forearm: held horizontal in front of the subject, the elbow and shoulder moving.

    The forearm turns by up to (4, 2, 3) deg and moves by up to (2, 3) cm (lab y, z) at a
    random frequency of 1 to 1.6 Hz, about the hammering rate.

    Parameters
    ----------
    t : (N,) ndarray
        Times, s.
    rng : numpy.random.Generator
        The generator (the frequency).

    Returns
    -------
    (N, 4, 4) ndarray
        T_lab_forearm, m.
    """
    f = rng.uniform(1.0, 1.6)
    base = Rotation.from_euler('xyz', [90.0, 0.0, 90.0], degrees=True)
    wobble = Rotation.from_rotvec(np.outer(np.sin(2 * np.pi * f * t), D([4.0, 2.0, 3.0])))
    T = np.zeros((len(t), 4, 4))
    T[:, :3, :3] = (base * wobble).as_matrix()
    T[:, :3, 3] = np.array([0.2, 0.4, 1.0]) + np.outer(np.sin(2 * np.pi * f * t + 0.5),
                                                      [0.0, 0.02, 0.03])
    T[:, 3, 3] = 1.0
    return T


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.einsum('...ij,j->...i', T[..., :3, :3], p) + T[..., :3, 3]


def subject_markers(subject: Subject, angles: np.ndarray, T_lab_forearm: np.ndarray,
                    rng: np.random.Generator, p: SyntheticParams) -> dict[str, np.ndarray]:
    """Skin markers in the lab: landmark + misplacement + soft-tissue artefact + noise.

    Parameters
    ----------
    subject : Subject
        The subject.
    angles : (N, 3) ndarray
        True wrist angles [FE, RUD, PS], rad.
    T_lab_forearm : (N, 4, 4) ndarray
        The forearm's poses in the lab, m.
    rng : numpy.random.Generator
        The generator (the noise).
    p : SyntheticParams
        Its noise (m).

    Returns
    -------
    dict of str to (N, 3) ndarray
        Per landmark of anatomy.FOREARM_LANDMARKS and anatomy.HAND_LANDMARKS, its marker in
        the lab frame, m.
    """
    T_lab_hand = T_lab_forearm @ hand_in_forearm(subject, angles)
    out = {}
    for name in anatomy.FOREARM_LANDMARKS + anatomy.HAND_LANDMARKS:
        on_hand = name in subject.hand
        T = T_lab_hand if on_hand else T_lab_forearm
        local = (subject.hand if on_hand else subject.forearm)[name] + subject.misplaced[name]
        local = local + angles @ subject.sta[name].T  # (N, 3) in the bone's frame
        out[name] = (np.einsum('nij,nj->ni', T[:, :3, :3], local) + T[:, :3, 3]
                     + rng.normal(0.0, p.noise, (len(angles), 3)))
    return out


def marker_data(markers: dict[str, np.ndarray], rate: float, source: str,
                events: tuple = ()) -> MarkerData:
    """A MarkerData of marker trajectories, labelled in the mapping's order.

    Parameters
    ----------
    markers : dict of str to (N, 3) ndarray
        Per label, its positions, m, lab frame.
    rate : float
        Sample rate, Hz.
    source : str
        Where the data came from, for the messages.
    events : tuple of (str, float), optional
        (label, time s) events.

    Returns
    -------
    MarkerData
        The trajectories.

    Raises
    ------
    hexabio_biomech.mocap.MocapError
        When a label or a sample is not as MarkerData requires.
    """
    labels = tuple(markers)
    return MarkerData(labels, rate, np.stack([markers[k] for k in labels], axis=1),
                      source=source, events=events)


def subject_trials(subject: Subject, rng: np.random.Generator, n_trials: int = 2,
                   p: SyntheticParams = SyntheticParams()) -> dict[str, Any]:
    """A subject's static trial and hammering trials, with the true angles.

    The static trial holds the wrist at 0 deg and the forearm still for p.static_time; each
    hammering trial lasts p.trial_time, starts anywhere in the cycle and jitters the rate.

    Parameters
    ----------
    subject : Subject
        The subject.
    rng : numpy.random.Generator
        The generator.
    n_trials : int, optional
        Hammering trials.
    p : SyntheticParams, optional
        Rates, durations and noise.

    Returns
    -------
    dict
        'static': MarkerData; 'trials': list of MarkerData (sources NAME/hammering_K);
        'angles': per trial the true [FE, RUD, PS] (N, 3), rad.
    """
    dt = 1.0 / p.rate
    t = np.arange(0.0, p.static_time, dt)
    static = subject_markers(subject, np.zeros((len(t), 3)), forearm_in_lab(t * 0.0, rng),
                             rng, p)
    trials, truth = [], []
    for k in range(n_trials):
        t = np.arange(0.0, p.trial_time, dt)
        # cycle-to-cycle jitter of the rate; start anywhere in the cycle
        phase = rng.uniform() + t / subject.period + 0.03 * np.sin(2 * np.pi * t / 5.3)
        angles = hammering_angles(phase, subject.pattern)
        markers = subject_markers(subject, angles, forearm_in_lab(t, rng), rng, p)
        trials.append(marker_data(markers, p.rate, f'{subject.name}/hammering_{k + 1}'))
        truth.append(angles)
    return {'static': marker_data(static, p.rate, f'{subject.name}/static'),
            'trials': trials, 'angles': truth}


def write_invivo(root: Path, n_subjects: int = 12, seed: int = 6,
                 p: SyntheticParams = SyntheticParams(), n_trials: int = 2) -> dict:
    """Write the in-vivo data set under root/invivo.

    Per subject, invivo/subject_XX/: static.c3d, the hammering trials (odd-numbered as
    C3D, even-numbered as CSV marker tables: hammering_1.c3d, hammering_2.csv, ...) and
    truth_angles.npy (the true angles, (n_trials, N, 3) rad); then invivo/manifest.yaml.

    Parameters
    ----------
    root : Path
        The data set's directory.
    n_subjects : int, optional
        Subjects.
    seed : int, optional
        Seed of the generator.
    p : SyntheticParams, optional
        The generator's parameters.
    n_trials : int, optional
        Hammering trials per subject.

    Returns
    -------
    dict
        The manifest: 'subjects', per subject its name, side ('right'), static and trial
        file names, and the generator's truth (period, s; centre_forearm and
        rud_axis_offset, m; the hammering pattern).
    """
    rng = np.random.default_rng(seed)
    manifest = {'subjects': []}
    for i in range(n_subjects):
        name = f'subject_{i + 1:02d}'
        subject = random_subject(rng, name, p)
        data = subject_trials(subject, rng, n_trials, p)
        d = root / 'invivo' / name
        d.mkdir(parents=True, exist_ok=True)
        write_c3d(d / 'static.c3d', data['static'])
        files = []
        for k, trial in enumerate(data['trials']):
            path = d / (f'hammering_{k + 1}.csv' if k % 2 else f'hammering_{k + 1}.c3d')
            (write_marker_csv if k % 2 else write_c3d)(path, trial)
            files.append(path.name)
        np.save(d / 'truth_angles.npy', np.array(data['angles']))
        manifest['subjects'].append({
            'name': name, 'side': 'right', 'static': 'static.c3d', 'trials': files,
            'truth': {'period': float(subject.period),
                      'centre_forearm': subject.centre.tolist(),
                      'rud_axis_offset': subject.rud_offset.tolist(),
                      'pattern': {k: float(v) for k, v in subject.pattern.items()}}})
    (root / 'invivo').mkdir(parents=True, exist_ok=True)
    (root / 'invivo' / 'manifest.yaml').write_text(yaml.safe_dump(manifest, sort_keys=False))
    return manifest


# --- cadavers -------------------------------------------------------------------------------

# Bone-pin clusters (thesis Fig 5.3): four markers on a pin per bone, the pin's bone point in
# the forearm frame at 0 deg (dorsal is -X); sizes of an adult wrist.
PIN_SITES = {'RAD': (0.0, 0.060, 0.030), 'SCA': (0.0, -0.010, 0.040),
             'LUN': (0.0, -0.008, 0.025), 'TRI': (0.0, -0.012, 0.008),
             'CAP': (0.0, -0.025, 0.028), 'MET': (0.0, -0.060, 0.030)}
PIN_LENGTH = 0.05  # m from bone to cluster (dorsal)
CLUSTER_SHAPE = np.array([[0.0, 0.0, 0.0], [0.0, 0.032, 0.006], [0.0, -0.010, 0.028],
                          [-0.020, 0.008, -0.018]])  # m, a marker tree: non-coplanar, asymmetric
RIG_BASE_MARKERS = np.array([[0.30, 0.05, 0.02], [-0.10, 0.28, 0.02], [-0.22, -0.20, 0.02],
                             [0.12, -0.27, 0.05]])
RIG_PLATFORM_MARKERS = np.array([[0.14, 0.02, 0.01], [-0.05, 0.13, 0.01],
                                 [-0.11, -0.09, 0.01], [0.06, -0.12, 0.04]])


@dataclass(frozen=True)
class Cadaver:
    """The generator's truth of one cadaver specimen (frames: F forearm, base, lab).

    Attributes
    ----------
    name : str
        The specimen's name.
    landmarks : dict of str to (3,) ndarray
        Landmarks in F at 0 deg (the forearm's of a cut forearm, the hand's, and COR: the
        wrist centre), m.
    clusters : dict of str to (4, 3) ndarray
        Per bone of PIN_CLUSTERS, its pin's four markers in F at 0 deg, m.
    T_base_forearm : (4, 4) ndarray
        F in base, m.
    mount_angles : (3,) ndarray
        [FE, RUD, PS] of the hand as potted in the platform (at the static pose), rad.
    ct_angles : (3,) ndarray
        [FE, RUD, PS] of the posture in the CT, rad.
    T_ct_forearm : (4, 4) ndarray
        F in the CT frame, m.
    specimen : dict
        The hexabio_sim.specimens.wrist specimen document.
    T_base_platform_static : (4, 4) ndarray
        The platform in base while the hand was potted and captured, m.
    """

    name: str
    landmarks: dict[str, np.ndarray]   # F at 0 deg (hand landmarks too), m; COR included
    clusters: dict[str, np.ndarray]    # (4, 3) per bone, F at 0 deg, m
    T_base_forearm: np.ndarray
    mount_angles: np.ndarray           # rad, the hand as potted in the platform (home)
    ct_angles: np.ndarray              # rad, the posture in the CT
    T_ct_forearm: np.ndarray
    specimen: dict                     # the hexabio_sim.specimens.wrist specimen document
    T_base_platform_static: np.ndarray  # the platform while the hand was potted and captured

    def bone_poses(self, specimen, angles: np.ndarray,
                   T_forearm_hand: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Each pinned bone's motion in F from 0 deg to wrist angles.

        RAD is fixed; the carpal bones and MET (the hand) turn about the COR by the
        specimen's carpal kinematics; MET instead goes where T_forearm_hand puts the hand
        frame when that is given.

        Parameters
        ----------
        specimen : hexabio_sim.specimens.wrist.WristSpecimen
            The specimen (its carpal_angles).
        angles : (N, 3) ndarray
            Wrist angles [FE, RUD, PS], rad.
        T_forearm_hand : (N, 4, 4) ndarray, optional
            The hand frame's poses in F, m.

        Returns
        -------
        dict of str to (N, 4, 4) ndarray
            T_F_bone per bone of PIN_CLUSTERS: a point of the bone at 0 deg (F coordinates)
            to its position at the angles, m.
        """
        c = self.landmarks['COR']
        n = len(angles)
        out = {'RAD': np.broadcast_to(np.eye(4), (n, 4, 4))}
        carpal = specimen.carpal_angles(angles)
        for bone in CARPAL_BONES:
            out[bone] = anatomy.rotation_about(c, anatomy.wrist_rotation(carpal[bone]))
        if T_forearm_hand is not None:
            out['MET'] = T_forearm_hand @ anatomy.invert(_hand_frame0(self))
        return out

    def markers_forearm(self, specimen, angles: np.ndarray, with_landmarks: bool = False,
                        T_forearm_hand: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The pins' cluster markers in F at wrist angles, and optionally the landmarks.

        Parameters
        ----------
        specimen : hexabio_sim.specimens.wrist.WristSpecimen
            The specimen (its carpal_angles).
        angles : (N, 3) ndarray
            Wrist angles [FE, RUD, PS], rad.
        with_landmarks : bool, optional
            Add the landmarks (for the CT): the hand's moved with MET, the others fixed.
        T_forearm_hand : (N, 4, 4) ndarray, optional
            As bone_poses.

        Returns
        -------
        dict of str to (N, 3) ndarray
            Per marker BONEk (k = 1..4; and per landmark, with_landmarks), its position in
            F, m.
        """
        poses = self.bone_poses(specimen, angles, T_forearm_hand)
        out = {}
        for bone, pts in self.clusters.items():
            for k, p in enumerate(pts):
                out[f'{bone}{k + 1}'] = _apply(poses[bone], p)
        if with_landmarks:
            T_h = poses['MET']
            for name, p in self.landmarks.items():
                on_hand = name in anatomy.HAND_LANDMARKS
                out[name] = _apply(T_h, p) if on_hand else np.broadcast_to(p, (len(angles), 3))
        return out

    def T_platform_hand(self) -> np.ndarray:
        """The hand frame's pose in the platform (potted at the mounting posture).

        Returns
        -------
        (4, 4) ndarray
            T_platform_hand, m: the hand at mount_angles about the COR, with the platform
            at T_base_platform_static.
        """
        c = self.landmarks['COR']
        T_F_h = (anatomy.rotation_about(c, anatomy.wrist_rotation(self.mount_angles))
                 @ _hand_frame0(self))
        return anatomy.invert(self.T_base_platform_static) @ self.T_base_forearm @ T_F_h


def _hand_frame0(cad: Cadaver) -> np.ndarray:
    return anatomy.hand_frame({k: cad.landmarks[k] for k in anatomy.HAND_LANDMARKS})


def static_pose(rig, p: SyntheticParams) -> np.ndarray:
    """The platform pose of the mounting and of the static capture: home lowered.

    Parameters
    ----------
    rig : hexabio_kinematics.rig.Rig
        The rig (its T_home).
    p : SyntheticParams
        Its platform_drop, m (along base z).

    Returns
    -------
    (4, 4) ndarray
        T_base_platform, m.
    """
    T = np.array(rig.T_home)
    T[2, 3] -= p.platform_drop
    return T


def random_cadaver(rng: np.random.Generator, name: str, rig, specimen: dict,
                   p: SyntheticParams = SyntheticParams()) -> Cadaver:
    """A cadaver wrist: anatomy, pins, CT pose, mounting in the rig, its specimen.

    The forearm is mounted along the base's axes (the handshake posture) with its wrist
    centre at the rig's COR at the static pose, give or take 1.5 deg and 2 mm (SD); the
    hand is potted at random mount_angles (2 deg SD), the CT posture 3 deg SD.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator.
    name : str
        The specimen's name.
    rig : hexabio_kinematics.rig.Rig
        The rig (its home and COR).
    specimen : dict
        A wrist specimen document (random_wrist_dict); its name and mount_angles are set.
    p : SyntheticParams, optional
        The generator's parameters.

    Returns
    -------
    Cadaver
        The truth.
    """
    forearm, hand, T0, centre = arm_geometry(rng, rng.normal(1.0, 0.07))
    lm = {k: forearm[k] for k in anatomy.FOREARM_LANDMARKS_CUT}
    lm.update({k: _apply(T0, v) for k, v in hand.items()})
    lm['COR'] = centre
    clusters = {}
    for bone, site in PIN_SITES.items():
        R = Rotation.from_rotvec(rng.normal(0.0, 0.3, 3)).as_matrix()
        tip = np.array(site) + np.array([-PIN_LENGTH, 0.0, 0.0])
        clusters[bone] = tip + CLUSTER_SHAPE @ R.T
    # nominal mounting (the handshake posture): forearm horizontal along the base's y axis,
    # radial side up, palm towards +x, so the forearm axes are the base axes. FE, the larger
    # motion, is then the platform's yaw (+-34 deg reach at the default COR) and RUD a tilt
    # about x (+-22.5 deg); a vertical forearm would put both on tilts.
    R_nom = np.eye(3)
    T_static = static_pose(rig, p)
    cor_nom = (T_static @ rig.T_platform_cor)[:3, 3]
    R_err = Rotation.from_rotvec(rng.normal(0.0, np.radians(1.5), 3)).as_matrix()
    R_bf = R_nom @ R_err
    T_bf = np.eye(4)
    T_bf[:3, :3] = R_bf
    T_bf[:3, 3] = cor_nom + rng.normal(0.0, 2e-3, 3) - R_bf @ centre
    T_ct = np.eye(4)
    T_ct[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    T_ct[:3, 3] = rng.uniform(-0.15, 0.15, 3)
    mount = rng.normal(0.0, np.radians(2.0), 3)
    ct_angles = rng.normal(0.0, np.radians(3.0), 3)
    spec = dict(specimen, name=name, mount_angles=[float(a) for a in mount])
    return Cadaver(name, lm, clusters, T_bf, mount, ct_angles, T_ct, spec, T_static)


def ct_landmarks(cad: Cadaver, specimen, rng: np.random.Generator,
                 p: SyntheticParams) -> dict[str, np.ndarray]:
    """Landmarks and cluster markers in the CT frame, at the CT posture, with digitising noise.

    Parameters
    ----------
    cad : Cadaver
        The truth.
    specimen : hexabio_sim.specimens.wrist.WristSpecimen
        Its specimen (the carpal bones' posture).
    rng : numpy.random.Generator
        The generator.
    p : SyntheticParams
        ct_noise (landmarks) and ct_marker_noise (markers), m.

    Returns
    -------
    dict of str to (3,) ndarray
        The landmarks and the markers BONEk, m, in the CT frame.
    """
    pts = cad.markers_forearm(specimen, cad.ct_angles[None], with_landmarks=True)
    return {k: _apply(cad.T_ct_forearm, v[0]) + rng.normal(
        0.0, p.ct_noise if k in cad.landmarks else p.ct_marker_noise, 3)
        for k, v in pts.items()}


def lab_frame(rng: np.random.Generator) -> np.ndarray:
    """Where the motion-capture system's frame puts the rig: a random turn about z.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator (the angle, uniform in 0 to 360 deg).

    Returns
    -------
    (4, 4) ndarray
        T_lab_base, m (the base at (1.2, 0.4, 0.7) m in the lab).
    """
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler('z', rng.uniform(0, 360), degrees=True).as_matrix()
    T[:3, 3] = [1.2, 0.4, 0.7]
    return T


def invitro_capture(cad: Cadaver, specimen, T_lab_base: np.ndarray,
                    T_base_platform: np.ndarray, rng: np.random.Generator,
                    p: SyntheticParams, source: str) -> tuple[MarkerData, np.ndarray]:
    """Motion capture of the rig and the bone pins at platform poses sampled at p.rate.

    The hand moves with the platform; the carpal bones follow the specimen's carpal
    kinematics.

    Parameters
    ----------
    cad : Cadaver
        The truth.
    specimen : hexabio_sim.specimens.wrist.WristSpecimen
        Its specimen.
    T_lab_base : (4, 4) ndarray
        The rig in the lab, m.
    T_base_platform : (N, 4, 4) ndarray
        The platform's poses in base, m.
    rng : numpy.random.Generator
        The generator (the markers' noise, p.pin_noise).
    p : SyntheticParams
        Its rate (Hz) and pin_noise (m).
    source : str
        The data's source name.

    Returns
    -------
    markers : MarkerData
        The pin clusters' markers BONEk, BASE1-4 and PLAT1-4 in the lab frame, m.
    angles : (N, 3) ndarray
        The true wrist angles [FE, RUD, PS], rad.
    """
    T_forearm_hand = anatomy.invert(cad.T_base_forearm) @ T_base_platform @ \
        cad.T_platform_hand()
    angles = anatomy.joint_angles(T_forearm_hand[:, :3, :3])
    T_lab_F = T_lab_base @ cad.T_base_forearm
    # the MET cluster is rigid with the hand, the hand with the platform
    local = cad.markers_forearm(specimen, angles, T_forearm_hand=T_forearm_hand)
    n = len(angles)
    out = {name: pts @ T_lab_F[:3, :3].T + T_lab_F[:3, 3] for name, pts in local.items()}
    for k, q in enumerate(RIG_BASE_MARKERS):
        out[f'BASE{k + 1}'] = np.broadcast_to(_apply(T_lab_base, q), (n, 3))
    for k, q in enumerate(RIG_PLATFORM_MARKERS):
        out[f'PLAT{k + 1}'] = _apply(T_lab_base @ T_base_platform, q)
    out = {k: v + rng.normal(0.0, p.pin_noise, v.shape) for k, v in out.items()}
    return marker_data(out, p.rate, source), angles


def write_rig_markers(root: Path) -> None:
    """Write the rig's fixture markers: rig/rig_markers_base.csv and rig_markers_platform.csv.

    Parameters
    ----------
    root : Path
        The data set's directory.
    """
    d = root / 'rig'
    d.mkdir(parents=True, exist_ok=True)
    write_landmarks_csv(d / 'rig_markers_base.csv', {f'BASE{k + 1}': q for k, q in
                                                     enumerate(RIG_BASE_MARKERS)}, 'base')
    write_landmarks_csv(d / 'rig_markers_platform.csv', {f'PLAT{k + 1}': q for k, q in
                                                         enumerate(RIG_PLATFORM_MARKERS)},
                        'platform')


def write_cadavers(root: Path, rig, n_specimens: int = 8, seed: int = 7,
                   p: SyntheticParams = SyntheticParams()) -> list[Cadaver]:
    """Write the cadaver data set under root.

    rig/: the fixture markers (write_rig_markers) and static_pose.yaml (the static pose,
    xyzrpy m, rad); per specimen, cadaver/specimen_XX/: ct_landmarks.csv, static_rig.c3d,
    specimen.yaml and truth.yaml (cadaver_truth).

    Parameters
    ----------
    root : Path
        The data set's directory.
    rig : hexabio_kinematics.rig.Rig
        The rig the specimens are mounted on.
    n_specimens : int, optional
        Specimens.
    seed : int, optional
        Seed of the generator.
    p : SyntheticParams, optional
        The generator's parameters.

    Returns
    -------
    list of Cadaver
        The specimens' truth.
    """
    rng = np.random.default_rng(seed)
    write_rig_markers(root)
    (root / 'rig' / 'static_pose.yaml').write_text(yaml.safe_dump({
        'description': 'the platform pose T_base_platform the rig held while the specimens '
                       'were potted and captured (its own measurement), xyzrpy m, rad',
        'T_base_platform': [float(v) for v in xyzrpy_from_pose(static_pose(rig, p))]}))
    out = []
    for i in range(n_specimens):
        name = f'specimen_{i + 1:02d}'
        cad = random_cadaver(rng, name, rig, random_wrist_dict(rng), p)
        specimen = wrist_from_spec_dict(rig, cad.specimen, name)
        d = root / 'cadaver' / name
        d.mkdir(parents=True, exist_ok=True)
        write_landmarks_csv(d / 'ct_landmarks.csv', ct_landmarks(cad, specimen, rng, p), 'ct')
        T_lab_base = lab_frame(rng)
        n = int(p.static_time * p.rate)
        static, _ = invitro_capture(cad, specimen, T_lab_base,
                                    np.broadcast_to(cad.T_base_platform_static, (n, 4, 4)),
                                    rng, p,
                                    f'{name}/static_rig')
        write_c3d(d / 'static_rig.c3d', static)
        (d / 'specimen.yaml').write_text(yaml.safe_dump(cad.specimen, sort_keys=False))
        (d / 'truth.yaml').write_text(yaml.safe_dump(cadaver_truth(cad, T_lab_base),
                                                     sort_keys=False))
        out.append(cad)
    return out


def cadaver_truth(cad: Cadaver, T_lab_base: np.ndarray) -> dict:
    """The truth.yaml document of a cadaver (cadaver_from_truth reads it back).

    Parameters
    ----------
    cad : Cadaver
        The truth.
    T_lab_base : (4, 4) ndarray
        The rig in the lab at its capture, m.

    Returns
    -------
    dict
        name, the poses (nested lists, m), mount_angles and ct_angles (rad), and the
        landmarks and clusters in the forearm frame (m), as plain lists.
    """
    return {'name': cad.name, 'T_base_forearm': cad.T_base_forearm.tolist(),
            'mount_angles': cad.mount_angles.tolist(), 'ct_angles': cad.ct_angles.tolist(),
            'T_ct_forearm': cad.T_ct_forearm.tolist(), 'T_lab_base': T_lab_base.tolist(),
            'T_base_platform_static': cad.T_base_platform_static.tolist(),
            'landmarks_forearm': {k: v.tolist() for k, v in cad.landmarks.items()},
            'clusters_forearm': {k: v.tolist() for k, v in cad.clusters.items()}}


def cadaver_from_truth(data: dict, specimen: dict) -> tuple[Cadaver, np.ndarray]:
    """A cadaver's truth back from truth.yaml and specimen.yaml.

    Parameters
    ----------
    data : dict
        The parsed truth.yaml (cadaver_truth's document).
    specimen : dict
        The parsed specimen.yaml.

    Returns
    -------
    cadaver : Cadaver
        The truth.
    T_lab_base : (4, 4) ndarray
        The rig in the lab, m.

    Raises
    ------
    KeyError
        When data lacks a field.
    """
    a = lambda k: np.array(data[k], dtype=float)  # noqa: E731
    return Cadaver(data['name'], {k: np.array(v) for k, v in
                                  data['landmarks_forearm'].items()},
                   {k: np.array(v) for k, v in data['clusters_forearm'].items()},
                   a('T_base_forearm'), a('mount_angles'), a('ct_angles'),
                   a('T_ct_forearm'), specimen, a('T_base_platform_static')), a('T_lab_base')
