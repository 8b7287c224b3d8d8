"""Wrist motion reproduction: from wrist angles to platform poses (thesis sec. 5.3.4).

Mounting: the forearm is potted in the fixed reaction mount, the hand (metacarpals) in the
platform's specimen mount, so the hand moves with the platform. The synthetic cadavers are
mounted in the handshake posture (forearm horizontal, radial side up: FE is the platform's
yaw, its largest rotation); any mounting works, the registration measures it.

Registration (``register``): the cadaver's CT gives the anatomical landmarks and the bone-pin
marker clusters in the CT frame; a static capture in the rig sees the rig's fixture markers
(known in the base and platform frames) and the RAD (radius) and MET (3rd metacarpal)
clusters. Cluster fits (anatomy.fit_cluster) carry the ISB forearm and hand frames and the
wrist centre (landmark COR: the head of the capitate) from the CT into the base frame:

    T_base_forearm = T_base_lab T_lab_ct(RAD) T_ct_forearm
    T_platform_hand = T_base_platform^-1 T_base_lab T_lab_ct(MET) T_ct_hand

The rig's specimen COR frame of a wrist trial (``T_platform_cor``) is the forearm's axes at
the wrist centre: protocol offsets [x, y, z, rx, ry, rz] are then about the wrist COR in
forearm axes (X volar, Y proximal, Z radial).

Fixed-COR replay (the thesis's assumption): a command of wrist angles theta(t) turns the
hand from its static posture theta0 about the fixed COR, R_forearm_hand = R(theta), so the
platform moves by the rotation R(theta) R(theta0)^T about the COR and does not translate.
``WristCommand`` is such a time history; ``protocol_dict`` turns it into a protocol file
(the 'table' waveform) that the position loop of issue #3 runs in the graph and offline.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from hexabio_biomech import anatomy
from hexabio_biomech.mocap import MarkerData
from hexabio_control.protocol.spec import AXES
from hexabio_control.protocol.waveforms import quintic
from hexabio_kinematics.kinematics import workspace_check, workspace_check_batch
from hexabio_kinematics.transforms import xyzrpy_from_poses

RIG_MARKERS_BASE = ('BASE1', 'BASE2', 'BASE3', 'BASE4')
RIG_MARKERS_PLATFORM = ('PLAT1', 'PLAT2', 'PLAT3', 'PLAT4')
CLUSTER_MARKERS = 4  # markers per bone-pin cluster: RAD1 .. RAD4


class RegistrationError(ValueError):
    """The CT or the static capture cannot locate the specimen; the message says which."""


def cluster_names(cluster: str, n: int = CLUSTER_MARKERS) -> tuple[str, ...]:
    """The marker names of a bone-pin cluster, e.g. RAD1 .. RAD4.

    Parameters
    ----------
    cluster : str
        The cluster's name ('RAD', 'MET').
    n : int, optional
        Its markers (default CLUSTER_MARKERS).

    Returns
    -------
    tuple of str
        cluster + '1' .. cluster + str(n).
    """
    return tuple(f'{cluster}{k + 1}' for k in range(n))


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _fit(reference: Mapping[str, np.ndarray], data: MarkerData, names: Sequence[str],
         what: str, max_residual: float) -> tuple[np.ndarray, float]:
    """Reference -> lab pose from the mean of a static capture, and its marker rms, m.

    A marker whose own residual exceeds max_residual (m) is named: it moved on its pin, was
    mislabelled, or the reference is wrong.
    """
    missing = [n for n in names if n not in reference]
    if missing:
        raise RegistrationError(f'{what}: markers {missing} are not in the reference file')
    data.require(names)
    ref = np.stack([reference[n] for n in names])
    mean = np.stack([data.marker(n).mean(axis=0) for n in names])
    fit = anatomy.fit_cluster(ref, mean)
    T = fit.T[0]
    residual = np.linalg.norm(ref @ T[:3, :3].T + T[:3, 3] - mean, axis=1)
    worst = int(np.argmax(residual))
    if not residual[worst] <= max_residual:
        raise RegistrationError(f'{what}: marker {names[worst]} is {residual[worst] * 1e3:.2f} '
                                f'mm off the rigid fit (limit {max_residual * 1e3:g} mm): it '
                                f'moved, is mislabelled, or the reference is wrong')
    return T, float(fit.rms[0])


@dataclass(frozen=True)
class WristRegistration:
    """A cadaver wrist located in the rig: what ``register`` measures (the module docstring).

    Attributes
    ----------
    T_base_forearm : (4, 4) ndarray
        ISB forearm frame in base, m.
    T_platform_hand : (4, 4) ndarray
        Hand frame in platform, m.
    cor_base : (3,) ndarray
        Wrist COR in base, m.
    T_base_platform_static : (4, 4) ndarray
        The platform in base at the static capture, m.
    T_base_lab : (4, 4) ndarray
        Motion-capture frame in base, m.
    residuals : dict
        Marker rms per fit (base, platform, RAD, MET), m.
    check : dict
        The platform markers against the rig's pose (platform_markers_position_mm,
        platform_markers_angle_deg).
    """

    T_base_forearm: np.ndarray          # (4, 4) ISB forearm frame in the base frame
    T_platform_hand: np.ndarray         # (4, 4) hand frame in the platform frame
    cor_base: np.ndarray                # (3,) m, wrist COR in the base frame
    T_base_platform_static: np.ndarray  # (4, 4) the platform at the static capture
    T_base_lab: np.ndarray              # (4, 4) motion-capture frame in the base frame
    residuals: dict                     # m, per fit
    check: dict                         # the platform markers against the rig's pose

    @property
    def mount_angles(self) -> np.ndarray:
        """[FE, RUD, PS], rad, of the wrist as mounted (the static capture)."""
        return anatomy.wrist_angles(self.T_base_forearm,
                                    self.T_base_platform_static @ self.T_platform_hand)

    @property
    def T_platform_cor(self) -> np.ndarray:
        """The wrist COR frame (forearm axes at the COR) in the platform frame."""
        return anatomy.invert(self.T_base_platform_static) @ _pose(
            self.T_base_forearm[:3, :3], self.cor_base)

    def rig(self, rig):
        """The rig with its specimen COR at the wrist COR (forearm axes).

        Parameters
        ----------
        rig : hexabio_kinematics.Rig
            The rig the wrist is mounted on.

        Returns
        -------
        hexabio_kinematics.Rig
            The rig, its T_platform_cor this registration's.
        """
        return rig.with_cor(self.T_platform_cor)

    def platform_poses(self, angles: npt.ArrayLike) -> np.ndarray:
        """T_base_platform that puts the hand at wrist angles, by a rotation about the fixed COR.

        The rotation is from the static posture.

        Parameters
        ----------
        angles : (N, 3) array_like
            Wrist angles [FE, RUD, PS], rad.

        Returns
        -------
        (N, 4, 4) ndarray
            T_base_platform, m.
        """
        R_bf = self.T_base_forearm[:3, :3]
        dR = R_bf @ anatomy.wrist_rotation(angles) @ anatomy.wrist_rotation(
            self.mount_angles).T @ R_bf.T
        return anatomy.rotation_about(self.cor_base, dR) @ self.T_base_platform_static

    def offsets(self, rig, angles: npt.ArrayLike) -> np.ndarray:
        """Protocol offsets of the registered rig (``self.rig``) for wrist angles.

        Parameters
        ----------
        rig : hexabio_kinematics.Rig
            The registered rig (``self.rig``): its T_home.
        angles : (N, 3) array_like
            Wrist angles [FE, RUD, PS], rad.

        Returns
        -------
        (N, 6) ndarray
            COR offsets, m and rad.
        """
        T_cor = self.platform_poses(angles) @ self.T_platform_cor
        T_home_cor = rig.T_home @ self.T_platform_cor
        return xyzrpy_from_poses(anatomy.invert(T_home_cor) @ T_cor)

    def check_workspace(self, rig, command: 'WristCommand') -> None:
        """Refuse a command the rig cannot reach, before anything is sent to a leg.

        Parameters
        ----------
        rig : hexabio_kinematics.Rig
            The rig, with its actuator and sensing legs.
        command : WristCommand
            The wrist-angle trajectory.

        Raises
        ------
        ValueError
            At the first sample of command the rig cannot reach (stroke, joint angles,
            singularity).
        """
        T = self.platform_poses(command.angles)
        legs = ('actuator', 'sensing')
        ok = np.array([workspace_check_batch(rig, T, s)['ok'] for s in legs])
        if not ok.all():
            k = int(np.argmin(ok.all(axis=0)))
            why = '; '.join(f'{s} {v}' for s in legs
                            for v in workspace_check(rig, T[k], s).violations)
            a = np.degrees(command.angles[k])
            raise ValueError(f'wrist command {command.name!r} leaves the workspace at '
                             f't = {command.t[k]:.2f} s (FE {a[0]:.1f}, RUD {a[1]:.1f}, '
                             f'PS {a[2]:.1f} deg): {why}')

    def angles_from_platform(self, T_base_platform: npt.ArrayLike) -> np.ndarray:
        """Wrist angles of platform poses (the hand rigid with the platform).

        Parameters
        ----------
        T_base_platform : (N, 4, 4) array_like
            Platform poses in base, m.

        Returns
        -------
        (N, 3) ndarray
            Wrist angles [FE, RUD, PS], rad.
        """
        return anatomy.wrist_angles(self.T_base_forearm,
                                    np.asarray(T_base_platform) @ self.T_platform_hand)

    def summary(self) -> dict:
        """JSON-ready account: mount angles (deg), COR (m), T_platform_cor, fit rms (mm), check.

        Returns
        -------
        dict
            mount_angles_deg, cor_base (m, base), T_platform_cor, fit_rms_mm per fit and the
            ``check`` fields.
        """
        return {'mount_angles_deg': np.degrees(self.mount_angles).tolist(),
                'cor_base': self.cor_base.tolist(),
                'T_platform_cor': self.T_platform_cor.tolist(),
                'fit_rms_mm': {k: v * 1e3 for k, v in self.residuals.items()},
                **self.check}


LAB_FRAMES = ('lab', 'mocap')  # landmark files digitised in the capture's frame


def reference_landmarks(landmarks: Mapping[str, np.ndarray], frame: str,
                        static: MarkerData) -> dict[str, np.ndarray]:
    """The reference set ``register`` takes.

    Landmarks from a CT (frame 'ct') carry the cluster markers as the CT saw them. Landmarks
    digitised with a pointer during the static capture (frame 'lab' or 'mocap') have no
    markers: the capture's mean marker positions then serve as the reference, so the
    clusters' fits are the identity at the capture.

    Parameters
    ----------
    landmarks : mapping of str to (3,) ndarray
        Landmarks (and, from a CT, cluster markers), m.
    frame : str
        'ct', 'lab' or 'mocap'.
    static : MarkerData
        The static capture in the rig.

    Returns
    -------
    dict of str to (3,) ndarray
        The landmarks, and for a lab frame the capture's mean marker positions, m.

    Raises
    ------
    RegistrationError
        An unknown frame.
    """
    ref = {k: np.asarray(v, dtype=float) for k, v in landmarks.items()}
    if frame in LAB_FRAMES:
        for name in static.labels:
            if name not in ref:
                ref[name] = np.nanmean(static.marker(name), axis=0)
    elif frame != 'ct':
        raise RegistrationError(f'landmark frame {frame!r}: expected ct, lab or mocap')
    return ref


def register(ct: Mapping[str, np.ndarray], static: MarkerData,
             rig_markers_base: Mapping[str, np.ndarray],
             rig_markers_platform: Mapping[str, np.ndarray], T_base_platform: np.ndarray,
             max_residual: float = 1.0e-3, max_platform_error: tuple[float, float] = (
                 1.0e-3, np.radians(0.5))) -> WristRegistration:
    """Locate a cadaver wrist in the rig (module docstring).

    Parameters
    ----------
    ct : mapping of str to (3,) ndarray
        Landmarks (the forearm's, the hand's and 'COR') and cluster markers in the CT
        frame, m.
    static : MarkerData
        The static capture in the rig.
    rig_markers_base, rig_markers_platform : mapping of str to (3,) ndarray
        The fixture markers in the base and platform frames, m.
    T_base_platform : (4, 4) ndarray
        The platform pose the rig held during the capture, m (its own measurement; the
        platform markers check it).
    max_residual : float, optional
        Largest marker residual of a cluster fit, m (the capture's noise is ~0.15 mm).
    max_platform_error : (float, float), optional
        (m, rad) the platform markers may disagree with T_base_platform before the
        registration is refused.

    Returns
    -------
    WristRegistration
        The wrist's frames and COR in the rig.

    Raises
    ------
    RegistrationError
        A CT landmark is missing, a fit's marker is beyond max_residual, or the platform
        markers disagree with T_base_platform.
    """
    for name in anatomy.FOREARM_LANDMARKS_CUT + anatomy.HAND_LANDMARKS + ('COR',):
        if name not in ct:
            raise RegistrationError(f'CT landmark {name!r} missing (have: '
                                    f'{", ".join(sorted(ct))})')
    T_lab_base, r_base = _fit(rig_markers_base, static, RIG_MARKERS_BASE, 'rig base markers',
                              max_residual)
    T_lab_platform, r_plat = _fit(rig_markers_platform, static, RIG_MARKERS_PLATFORM,
                                  'rig platform markers', max_residual)
    T_lab_ct_rad, r_rad = _fit(ct, static, cluster_names('RAD'), 'RAD cluster', max_residual)
    T_lab_ct_met, r_met = _fit(ct, static, cluster_names('MET'), 'MET cluster', max_residual)
    T_base_lab = anatomy.invert(T_lab_base)
    T_ct_forearm = anatomy.forearm_frame({k: ct[k] for k in anatomy.FOREARM_LANDMARKS_CUT})
    T_ct_hand = anatomy.hand_frame(ct)
    T_base_platform = np.asarray(T_base_platform, dtype=float)
    seen = T_base_lab @ T_lab_platform  # the platform as the markers see it
    check = {'platform_markers_position_mm': float(
        np.linalg.norm(seen[:3, 3] - T_base_platform[:3, 3]) * 1e3),
        'platform_markers_angle_deg': float(np.degrees(np.linalg.norm(Rotation.from_matrix(
            seen[:3, :3].T @ T_base_platform[:3, :3]).as_rotvec())))}
    if (check['platform_markers_position_mm'] > 1e3 * max_platform_error[0] or
            check['platform_markers_angle_deg'] > np.degrees(max_platform_error[1])):
        raise RegistrationError(
            f'the platform markers put the platform {check["platform_markers_position_mm"]:.2f}'
            f' mm and {check["platform_markers_angle_deg"]:.2f} deg from the pose the rig held '
            f'(limits {1e3 * max_platform_error[0]:g} mm, '
            f'{np.degrees(max_platform_error[1]):g} deg): wrong static pose, or the rig '
            f'markers moved')
    T_base_ct_rad = T_base_lab @ T_lab_ct_rad
    return WristRegistration(
        T_base_forearm=T_base_ct_rad @ T_ct_forearm,
        T_platform_hand=anatomy.invert(T_base_platform) @ T_base_lab @ T_lab_ct_met @ T_ct_hand,
        cor_base=T_base_ct_rad[:3, :3] @ ct['COR'] + T_base_ct_rad[:3, 3],
        T_base_platform_static=T_base_platform, T_base_lab=T_base_lab,
        residuals={'base': r_base, 'platform': r_plat, 'RAD': r_rad, 'MET': r_met},
        check=check)


# --- wrist angle commands -------------------------------------------------------------------

@dataclass(frozen=True)
class WristCommand:
    """A wrist-angle trajectory; the motion is held before t[0] and after t[-1].

    Attributes
    ----------
    name : str
        The command's name.
    t : (N,) ndarray
        Times, s from the trial start.
    angles : (N, 3) ndarray
        Wrist angles [FE, RUD, PS], rad.
    phases : tuple of (str, float, float)
        The repetitions' (name, start, end), s.
    """

    name: str
    t: np.ndarray
    angles: np.ndarray
    phases: tuple[tuple[str, float, float], ...]

    def at(self, t: npt.ArrayLike) -> np.ndarray:
        """Wrist angles at times t, linear between samples, held outside [t[0], t[-1]].

        Parameters
        ----------
        t : array_like
            Times, s from the trial start.

        Returns
        -------
        ndarray
            [FE, RUD, PS], rad, shape t.shape + (3,).
        """
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        return np.stack([np.interp(t, self.t, self.angles[:, i]) for i in range(3)], axis=-1)

    def motion_mask(self, t: npt.ArrayLike) -> np.ndarray:
        """True inside the repetitions (not during positioning or pauses).

        Parameters
        ----------
        t : array_like
            Times, s from the trial start.

        Returns
        -------
        ndarray of bool
            Shape t.shape.
        """
        return self.repetition(t) >= 0

    def repetition(self, t: npt.ArrayLike) -> np.ndarray:
        """Index of the repetition at t (-1 outside one).

        Parameters
        ----------
        t : array_like
            Times, s from the trial start.

        Returns
        -------
        ndarray of int
            Shape t.shape.
        """
        t = np.asarray(t, dtype=float)
        k = np.full(t.shape, -1)
        for i, (_, a, b) in enumerate(self.phases):
            k[(t >= a) & (t < b)] = i
        return k


def assemble(name: str, cycle: np.ndarray, cycle_time: float, repetitions: int = 3,
             pause: float = 2.0, positioning_time: float = 2.0, dt: float = 0.01,
             hold_ps: float | None = 0.0, start: npt.ArrayLike = (0.0, 0.0, 0.0)
             ) -> WristCommand:
    """The robot input of thesis Fig 5.2: a move, repeated cycles with pauses, a move back.

    From ``start`` (rad: the mounted posture) a smooth positioning move to the cycle's first
    sample, then ``repetitions`` cycles of ``cycle_time`` s each followed by a ``pause`` s
    hold, and a move back to ``start``.

    Parameters
    ----------
    name : str
        The command's name.
    cycle : (n, 3) ndarray
        [FE, RUD, PS], rad, over normalised time 0-1, n >= 4 (its drift end-to-start is
        removed linearly so that each repetition ends where it began).
    cycle_time : float
        One cycle, s (>= 4 dt).
    repetitions : int, optional
        Cycles (>= 1).
    pause : float, optional
        The hold after each cycle, s (>= 0).
    positioning_time : float, optional
        Each move, s (>= dt).
    dt : float, optional
        Sample period, s (> 0).
    hold_ps : float or None, optional
        PS held at this value, rad (None: PS follows the cycle).
    start : (3,) array_like, optional
        The mounted posture, rad.

    Returns
    -------
    WristCommand
        The trajectory, its phases the repetitions.

    Raises
    ------
    ValueError
        cycle is not (n >= 4, 3), or an argument is out of its range.
    """
    cycle = np.array(cycle, dtype=float)
    if cycle.ndim != 2 or cycle.shape[1] != 3 or len(cycle) < 4:
        raise ValueError(f'cycle must be (n >= 4, 3), got {cycle.shape}')
    if not (dt > 0 and cycle_time >= 4 * dt and pause >= 0 and positioning_time >= dt
            and repetitions >= 1):
        raise ValueError(f'assemble: need dt > 0, cycle_time >= 4 dt, positioning_time >= dt, '
                         f'pause >= 0, repetitions >= 1 (got dt {dt!r}, cycle_time '
                         f'{cycle_time!r}, positioning_time {positioning_time!r}, pause '
                         f'{pause!r}, repetitions {repetitions!r})')
    u = np.linspace(0.0, 1.0, len(cycle))
    cycle = cycle - np.outer(u, cycle[-1] - cycle[0])
    if hold_ps is not None:
        cycle[:, 2] = hold_ps
    spline = CubicSpline(u, cycle, axis=0, bc_type='periodic')
    n_c = int(round(cycle_time / dt))
    one = spline(np.linspace(0.0, 1.0, n_c + 1))
    q0 = np.array(start, dtype=float)
    n_p = int(round(positioning_time / dt))
    s, _ = quintic(np.linspace(0.0, 1.0, n_p + 1))  # zero rate at both ends
    parts = [q0 + np.outer(s, one[0] - q0)]
    phases, i = [], n_p  # sample counts: the phase bounds are on the time grid
    hold = np.repeat(one[-1:], int(round(pause / dt)), axis=0)
    for r in range(repetitions):
        parts.append(one[1:])
        phases.append((f'repetition_{r + 1}', i * dt, (i + n_c) * dt))
        i += n_c + len(hold)
        parts.append(hold)
    parts.append(one[-1] + np.outer(s[1:], q0 - one[-1]))  # back to the start posture
    angles = np.concatenate(parts)
    return WristCommand(name, np.arange(len(angles)) * dt, angles, tuple(phases))


def pure_motion(axis: str, amplitude: tuple[float, float], cycle_time: float = 6.0,
                n: int = 201, **kw) -> WristCommand:
    """FE or RUD alone: one cycle 0 -> +amplitude[1] -> -amplitude[0] -> 0 (rad).

    A sine per half; the other angles 0.

    Parameters
    ----------
    axis : {'FE', 'RUD'}
        The moving angle.
    amplitude : (float, float)
        The two halves' amplitudes, rad.
    cycle_time : float, optional
        One cycle, s.
    n : int, optional
        Samples of the cycle.
    **kw
        As assemble.

    Returns
    -------
    WristCommand
        ``'pure_' + axis``, assembled.
    """
    i = {'FE': 0, 'RUD': 1}[axis]
    u = np.linspace(0.0, 1.0, n)
    s = np.sin(2 * np.pi * u)
    cycle = np.zeros((n, 3))
    cycle[:, i] = np.where(s >= 0, amplitude[1] * s, amplitude[0] * s)
    return assemble(f'pure_{axis}', cycle, cycle_time, **kw)


def protocol_dict(command: WristCommand, offsets: np.ndarray, move_time: float = 0.0
                  ) -> dict:
    """A protocol document for offsets sampled at command.t (hexabio_control.protocol).

    start_pose is the first offset, and one phase's 'table' axes carry the rest. Axes that
    do not move are left out.

    Parameters
    ----------
    command : WristCommand
        The command, sampled uniformly.
    offsets : (N, 6) ndarray
        COR offsets at command.t, m and rad (WristRegistration.offsets).
    move_time : float, optional
        The protocol's move, s.

    Returns
    -------
    dict
        The protocol document.

    Raises
    ------
    ValueError
        The command is not sampled uniformly, or does not move.
    """
    dt = float(command.t[1] - command.t[0])
    if not np.allclose(np.diff(command.t), dt, rtol=1e-9, atol=1e-12):
        raise ValueError('protocol_dict: the command must be sampled uniformly')
    q0 = offsets[0]
    axes = {}
    for i, a in enumerate(AXES):
        v = offsets[:, i] - q0[i]
        if np.abs(v).max() > 1e-12:
            axes[a] = {'waveform': 'table', 'dt': dt, 'values': [float(x) for x in v]}
    if not axes:
        raise ValueError('protocol_dict: the command does not move')
    return {'schema_version': 1, 'name': command.name,
            'description': f'wrist replay {command.name}: ' + ', '.join(
                f'{n} {a:.3f}-{b:.3f} s' for n, a, b in command.phases),
            'start_pose': [float(x) for x in q0], 'move_time': move_time,
            'phases': [{'name': 'replay', 'cycles': 1, 'pause_after': 1.0, 'axes': axes}]}
