"""Anatomical frames of the wrist (ISB, Wu et al. 2005), joint angles, cluster fits, helical axes.

Pure numpy/scipy; every function takes one sample (3,) or a stack (N, 3). Positions are in
metres, angles in radians; a pose ``T_a_b`` is the 4x4 homogeneous transform of frame b in
frame a (``lab``: the motion capture's frame, ``ct``: the CT's).

Landmarks (names as in the marker and CT files; thesis Table 5.1, Wu et al. 2005 sec. 3.3):

- RS, US: the most distal points of the radial and ulnar styloids;
- EL, EM: the lateral and medial humeral epicondyles (in vivo), or FA_PROX: the centre of the
  forearm's proximal section (a cadaver forearm cut mid-shaft has no elbow; its long axis
  then runs from FA_PROX to US as the ISB axis runs from the elbow to US);
- MC3H, MC3B: head and base of the 3rd metacarpal; MC2H, MC5H: heads of the 2nd and 5th.

Frames of a right arm in the anatomical position (a left arm is mirrored first, as ISB
recommends, so that the angles keep their signs):

- forearm: origin US; Y from US towards the elbow (mid EL-EM, or FA_PROX); Z perpendicular
  to Y in the plane of US, RS and the elbow, towards RS (radial, to the right); X = Y x Z
  (volar, anterior);
- hand (3rd metacarpal): origin MC3B; Y from MC3H to MC3B (proximal); Z perpendicular to Y
  in the plane of Y and MC5H -> MC2H (radial); X = Y x Z (palmar).

Side: the epicondyles are on the humerus, the styloids on the forearm. In any posture but
full supination the forearm is pronated from the humerus, which puts the lateral
epicondyle EL dorsal (-X) of the forearm frame of a right arm, by the sine of the
pronation; in a mirror image (a left arm read as a right one) it comes out volar (+X).
``arm_side`` reads the side so; near full supination (the anatomical position) it cannot.

Wrist angles (Grood & Suntay joint coordinate system in the ISB order, sec. 4.4.1): e1 the
forearm's Z (flexion +), e3 the hand's Y (pronation-supination), e2 = e3 x e1 floating
(ulnar deviation +). The hand's orientation in the forearm is then
R = Rz(FE) Rx(RUD) Ry(PS), the intrinsic Z-X'-Y'' sequence, so [FE, RUD, PS] =
Rotation.from_matrix(R).as_euler('ZXY'). At 0 deg the MC3 axis is parallel to the forearm's.
"""
from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

FOREARM_LANDMARKS = ('RS', 'US', 'EL', 'EM')
FOREARM_LANDMARKS_CUT = ('RS', 'US', 'FA_PROX')
HAND_LANDMARKS = ('MC3H', 'MC3B', 'MC2H', 'MC5H')
WRIST_ANGLES = ('FE', 'RUD', 'PS')
SEQUENCE = 'ZXY'  # intrinsic: e1 = Z (forearm), e2 floating, e3 = Y (hand)
SIDE_MIN_PRONATION = np.radians(20.0)  # rad: closer to full supination the side is not read
# Segment lengths of adult arms, m (nominal, plausible range): what tells a unit slip of
# a power of ten. Forearm US to mid-epicondyles ~0.25 m; radial to ulnar styloid ~0.055 m;
# 3rd metacarpal ~0.065 m; 2nd to 5th metacarpal head ~0.05 m; the ranges are wide (a
# child's arm to a large adult's) and still a factor 10 apart from their neighbours.
SEGMENT_LENGTHS = {'forearm (US to elbow)': (('US', 'elbow'), 0.25, (0.12, 0.45)),
                   'styloids (RS to US)': (('RS', 'US'), 0.055, (0.025, 0.10)),
                   '3rd metacarpal (MC3B to MC3H)': (('MC3B', 'MC3H'), 0.065, (0.035, 0.11)),
                   'metacarpal heads (MC2H to MC5H)': (('MC2H', 'MC5H'), 0.05, (0.02, 0.10))}


class AnatomyError(ValueError):
    """Landmarks missing or degenerate; the message names them."""


def landmark(lm: Mapping[str, npt.ArrayLike], name: str) -> np.ndarray:
    """Return one landmark of a set, checked.

    Parameters
    ----------
    lm : mapping of str to array_like
        Landmarks by name, each (3,) or a stack (N, 3), m, in one frame.
    name : str
        The landmark wanted ('US', 'FHC', ...).

    Returns
    -------
    (3,) or (N, 3) ndarray
        Its position(s), float, in the landmarks' frame.

    Raises
    ------
    AnatomyError
        The landmark is missing (the message lists those present) or is not 3-D.
    """
    if name not in lm:
        raise AnatomyError(f'landmark {name!r} missing (have: {", ".join(sorted(lm))})')
    p = np.asarray(lm[name], dtype=float)
    if p.shape[-1] != 3:
        raise AnatomyError(f'landmark {name!r} must have 3 coordinates, got shape {p.shape}')
    return p


def unit_vector(v: np.ndarray, what: str) -> np.ndarray:
    """Return a direction from landmarks normalised, refusing a degenerate one.

    Parameters
    ----------
    v : (..., 3) ndarray
        Vector(s) between landmarks, m.
    what : str
        What the direction is, for the message ('forearm Y axis').

    Returns
    -------
    (..., 3) ndarray
        ``v`` over its norm, in the same frame.

    Raises
    ------
    AnatomyError
        A norm is below 1 um: the landmarks coincide or are collinear.
    """
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if not np.all(n > 1e-6):  # 1 um: coincident landmarks
        raise AnatomyError(f'{what} is degenerate (landmarks coincide or are collinear)')
    return v / n


def frame_from_axes(origin: np.ndarray, y: np.ndarray, towards_z: np.ndarray,
                    what: str) -> np.ndarray:
    """Pose(s) (..., 4, 4): Y along y, Z the part of towards_z perpendicular to Y, X = Y x Z.

    Parameters
    ----------
    origin : (..., 3) ndarray
        The frame's origin, m, in the frame a of the inputs.
    y : (..., 3) ndarray
        The direction of the Y axis, in a (any length).
    towards_z : (..., 3) ndarray
        A direction in a whose part perpendicular to Y is the Z axis (any length).
    what : str
        The frame's name, for the messages ('forearm').

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_a_f``, the pose of the frame f in a: columns X, Y, Z and the origin.

    Raises
    ------
    AnatomyError
        ``y``, or the part of ``towards_z`` perpendicular to it, is degenerate (``unit_vector``).
    """
    Y = unit_vector(y, f'{what} Y axis')
    Z = unit_vector(towards_z - np.sum(towards_z * Y, axis=-1, keepdims=True) * Y,
                    f'{what} Z axis')
    X = np.cross(Y, Z)
    T = np.zeros(origin.shape[:-1] + (4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = X, Y, Z, origin
    T[..., 3, 3] = 1.0
    return T


def mirror(lm: Mapping[str, npt.ArrayLike]) -> dict[str, np.ndarray]:
    """Landmarks reflected through the lab's y-z plane: a left arm becomes a right one.

    Parameters
    ----------
    lm : mapping of str to array_like
        Landmarks by name, each (3,) or a stack (N, 3), m, in the ``lab`` frame.

    Returns
    -------
    dict of str to ndarray
        The same landmarks, float, with x negated.
    """
    s = np.array([-1.0, 1.0, 1.0])
    return {k: np.asarray(v, dtype=float) * s for k, v in lm.items()}


def forearm_frame(lm: Mapping[str, npt.ArrayLike]) -> np.ndarray:
    """ISB forearm frame(s) (..., 4, 4) in the landmarks' frame (module docstring).

    Origin US; Y from US towards the elbow, the midpoint of EL and EM or, without the
    epicondyles, FA_PROX; Z towards RS, perpendicular to Y; X = Y x Z.

    Parameters
    ----------
    lm : mapping of str to array_like
        Landmarks by name, each (3,) or a stack (N, 3), m, in one frame a (``lab``, ``ct``):
        RS, US and either EL and EM (both, when one is there) or FA_PROX.

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_a_forearm``, the forearm's pose in the landmarks' frame.

    Raises
    ------
    AnatomyError
        A landmark is missing (neither EL and EM nor FA_PROX) or degenerate; the message
        names it.
    """
    us, rs = landmark(lm, 'US'), landmark(lm, 'RS')
    if 'EL' in lm or 'EM' in lm:
        elbow = 0.5 * (landmark(lm, 'EL') + landmark(lm, 'EM'))
    elif 'FA_PROX' in lm:
        elbow = landmark(lm, 'FA_PROX')
    else:
        raise AnatomyError('forearm frame needs EL and EM, or FA_PROX (have: '
                           f'{", ".join(sorted(lm))})')
    return frame_from_axes(us, elbow - us, rs - us, 'forearm')


def hand_frame(lm: Mapping[str, npt.ArrayLike]) -> np.ndarray:
    """ISB 3rd-metacarpal frame(s) (..., 4, 4) in the landmarks' frame.

    Origin MC3B; Y from MC3H to MC3B; Z towards MC2H from MC5H, perpendicular to Y;
    X = Y x Z (module docstring).

    Parameters
    ----------
    lm : mapping of str to array_like
        Landmarks MC3H, MC3B, MC2H and MC5H, each (3,) or a stack (N, 3), m, in one frame a
        (``lab``, ``ct``).

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_a_hand``, the hand's pose in the landmarks' frame.

    Raises
    ------
    AnatomyError
        A landmark is missing or degenerate; the message names it.
    """
    head, base = landmark(lm, 'MC3H'), landmark(lm, 'MC3B')
    return frame_from_axes(base, base - head, landmark(lm, 'MC2H') - landmark(lm, 'MC5H'), 'hand')


def arm_side(lm: Mapping[str, npt.ArrayLike]) -> tuple[str | None, float]:
    """An arm's side, 'right', 'left' or None, from its RS, US, EL, EM (module docstring).

    The forearm frame is built as for a right arm, and the unit EL - EM vector is read along
    its X axis: -sin(pronation) for a right arm, +sin for a left one.

    Parameters
    ----------
    lm : mapping of str to array_like
        Landmarks RS, US, EL and EM, each (3,) or a stack (N, 3), m, in one frame, as
        captured (not mirrored).

    Returns
    -------
    side : {'right', 'left', None}
        None when |s| < sin(SIDE_MIN_PRONATION): the forearm is near full supination.
    s : float
        (-1 .. 1) the median over samples of the unit EL - EM vector along the forearm's X.

    Raises
    ------
    AnatomyError
        A landmark is missing or degenerate; the message names it.
    """
    X = forearm_frame(lm)[..., :3, 0]
    epicondyles = unit_vector(landmark(lm, 'EL') - landmark(lm, 'EM'), 'epicondyle axis EL-EM')
    s = float(np.nanmedian(np.sum(epicondyles * X, axis=-1)))
    if abs(s) < np.sin(SIDE_MIN_PRONATION):
        return None, s
    return ('right' if s < 0 else 'left'), s


def segment_lengths(lm: Mapping[str, npt.ArrayLike]) -> dict[str, float]:
    """Median lengths, m, of the SEGMENT_LENGTHS whose landmarks are in lm.

    The elbow is the midpoint of EL and EM, when both are there.

    Parameters
    ----------
    lm : mapping of str to array_like
        Landmarks by name, each (3,) or a stack (N, 3), m, in one frame.

    Returns
    -------
    dict of str to float
        {segment: median length, m}, the median over samples (NaN samples left out).

    Raises
    ------
    AnatomyError
        EL or EM does not have 3 coordinates.
    """
    points = dict(lm)
    if 'EL' in lm and 'EM' in lm:
        points['elbow'] = 0.5 * (landmark(lm, 'EL') + landmark(lm, 'EM'))
    out = {}
    for name, ((a, b), _, _) in SEGMENT_LENGTHS.items():
        if a in points and b in points:
            d = np.linalg.norm(np.asarray(points[a], float) - np.asarray(points[b], float),
                               axis=-1)
            out[name] = float(np.nanmedian(d))
    return out


def wrist_rotation(angles: npt.ArrayLike) -> np.ndarray:
    """Hand orientation(s) in the forearm (..., 3, 3) at [FE, RUD, PS] (..., 3), rad.

    R = Rz(FE) Rx(RUD) Ry(PS), the intrinsic SEQUENCE 'ZXY' (module docstring); the inverse of
    ``joint_angles``.

    Parameters
    ----------
    angles : (..., 3) array_like
        [FE, RUD, PS], rad.

    Returns
    -------
    (..., 3, 3) ndarray
        ``R_forearm_hand``, the hand's orientation in the forearm frame.
    """
    return Rotation.from_euler(SEQUENCE, np.asarray(angles, dtype=float)).as_matrix()


def joint_angles(R_forearm_hand: npt.ArrayLike) -> np.ndarray:
    """[FE, RUD, PS] (..., 3), rad, of hand orientation(s) in the forearm (..., 3, 3).

    Parameters
    ----------
    R_forearm_hand : (..., 3, 3) array_like
        Rotation matrices: the hand's orientation in the forearm frame.

    Returns
    -------
    (..., 3) ndarray
        [FE, RUD, PS], rad: the intrinsic SEQUENCE 'ZXY' (module docstring).
    """
    return Rotation.from_matrix(np.asarray(R_forearm_hand, dtype=float)).as_euler(SEQUENCE)


def wrist_angles(T_forearm: npt.ArrayLike, T_hand: npt.ArrayLike) -> np.ndarray:
    """[FE, RUD, PS] (..., 3), rad, from forearm and hand poses in one frame.

    Only the orientations are used: R_forearm_hand = R_a_forearm^T R_a_hand.

    Parameters
    ----------
    T_forearm : (..., 4, 4) array_like
        ``T_a_forearm``, the forearm's pose in a frame a (``lab``, ``ct``).
    T_hand : (..., 4, 4) array_like
        ``T_a_hand``, the hand's pose in the same frame a.

    Returns
    -------
    (..., 3) ndarray
        [FE, RUD, PS], rad (``joint_angles``).
    """
    Rf = np.asarray(T_forearm, dtype=float)[..., :3, :3]
    Rh = np.asarray(T_hand, dtype=float)[..., :3, :3]
    return joint_angles(np.swapaxes(Rf, -1, -2) @ Rh)


def invert(T: npt.ArrayLike) -> np.ndarray:
    """Inverse of rigid pose(s) (..., 4, 4).

    Parameters
    ----------
    T : (..., 4, 4) array_like
        ``T_a_b``, translation in m.

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_b_a``.
    """
    T = np.asarray(T, dtype=float)
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def rotation_about(centre: npt.ArrayLike, R: npt.ArrayLike) -> np.ndarray:
    """Rigid motion(s) (..., 4, 4) turning by R (..., 3, 3) about the point centre (3,).

    x -> centre + R (x - centre).

    Parameters
    ----------
    centre : (3,) array_like
        The fixed point, m, in the frame the motion is written in.
    R : (..., 3, 3) array_like
        The rotation(s).

    Returns
    -------
    (..., 4, 4) ndarray
        The motion(s): rotation R, translation centre - R centre, m.
    """
    R = np.asarray(R, dtype=float)
    c = np.asarray(centre, dtype=float)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = c - R @ c
    T[..., 3, 3] = 1.0
    return T


class ClusterFit(NamedTuple):
    """Rigid fits of a marker cluster, one per sample (``fit_cluster``).

    Attributes
    ----------
    T : (N, 4, 4) ndarray
        Reference frame -> measurement frame, per sample: ``T_lab_ref`` (e.g. ``T_lab_ct``),
        translation in m; NaN where fewer than 3 markers were seen.
    rms : (N,) ndarray
        Marker residual, m; NaN where fewer than 3 markers were seen.
    n_markers : (N,) ndarray
        Markers used, int.
    """

    T: np.ndarray         # (N, 4, 4): reference frame -> measurement frame, per sample
    rms: np.ndarray       # (N,) m, marker residual; NaN where fewer than 3 markers were seen
    n_markers: np.ndarray  # (N,) markers used


def fit_cluster(reference: npt.ArrayLike, measured: npt.ArrayLike) -> ClusterFit:
    """Rigid fits (Kabsch/SVD least squares) of a marker cluster, one per sample.

    T maps reference to lab coordinates: a point p_ref is at T[:3, :3] @ p_ref + T[:3, 3].
    Samples with fewer than 3 markers get NaN.

    Parameters
    ----------
    reference : (M, 3) array_like
        The markers in the reference frame (e.g. ``ct``), m.
    measured : (N, M, 3) or (M, 3) array_like
        The same markers in the ``lab`` frame, m, per sample; NaN where a marker is not seen.

    Returns
    -------
    ClusterFit
        T (N, 4, 4) ``T_lab_ref``, rms (N,) m and n_markers (N,) per sample.

    Raises
    ------
    AnatomyError
        ``reference`` is not (M, 3) or ``measured`` not (N, M, 3) for the same M.
    """
    ref = np.asarray(reference, dtype=float)
    meas = np.asarray(measured, dtype=float)
    if meas.ndim == 2:
        meas = meas[None]
    if ref.ndim != 2 or ref.shape[1] != 3 or meas.shape[1:] != ref.shape:
        raise AnatomyError(f'cluster shapes differ: reference {ref.shape}, measured '
                           f'{meas.shape[1:]}')
    seen = np.all(np.isfinite(meas), axis=-1)  # (N, M)
    w = seen.astype(float)
    n = w.sum(axis=1)
    wn = w / np.maximum(n, 1.0)[:, None]
    m = np.where(seen[..., None], meas, 0.0)
    c_ref = wn @ ref  # (N, 3)
    c_meas = np.einsum('nm,nmk->nk', wn, m)
    A = (ref[None] - c_ref[:, None]) * w[..., None]
    B = m - c_meas[:, None]
    H = np.einsum('nmi,nmj->nij', A, B)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)))
    D = np.zeros_like(H)
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.swapaxes(Vt, 1, 2) @ D @ np.swapaxes(U, 1, 2)
    t = c_meas - np.einsum('nij,nj->ni', R, c_ref)
    T = np.zeros((len(meas), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, t, 1.0
    res = np.einsum('nij,mj->nmi', R, ref) + t[:, None] - m
    rms = np.sqrt(np.sum(np.sum(res ** 2, axis=-1) * w, axis=1) / np.maximum(n, 1.0))
    bad = n < 3
    T[bad], rms[bad] = np.nan, np.nan
    return ClusterFit(T, rms, n.astype(int))


class HelicalAxes(NamedTuple):
    """Finite helical axes of a motion (``helical_axes``), in the frame the motion is written in.

    Attributes
    ----------
    direction : (K, 3) ndarray
        Unit axis.
    point : (K, 3) ndarray
        The axis point nearest the origin, m.
    angle : (K,) ndarray
        Rotation about the axis, rad (>= min_angle).
    translation : (K,) ndarray
        Translation along the axis, m.
    index : (K, 2) ndarray
        The sample pair of each axis, int.
    """

    direction: np.ndarray    # (K, 3) unit axis
    point: np.ndarray        # (K, 3) m, the axis point nearest the origin
    angle: np.ndarray        # (K,) rad, rotation about the axis (>= min_angle)
    translation: np.ndarray  # (K,) m, along the axis
    index: np.ndarray        # (K, 2) the sample pair of each axis


def helical_axes(T: npt.ArrayLike, min_angle: float = np.radians(5.0)) -> HelicalAxes:
    """Finite helical axes of a motion T (N, 4, 4) between samples at least min_angle apart.

    The motion is e.g. the hand in the forearm frame (``T_forearm_hand``); only steps of at
    least ``min_angle`` in rotation are taken, since smaller steps amplify marker noise
    (Woltring et al. 1985). Each pair starts at the end of the one before; samples with NaN
    are left out. Axes are in the frame T is expressed in.

    Parameters
    ----------
    T : (N, 4, 4) array_like
        ``T_a_b``: poses of a frame b in a frame a, translation in m.
    min_angle : float
        The smallest rotation between the two samples of an axis, rad; default 5 deg.

    Returns
    -------
    HelicalAxes
        One axis per sample pair, in a; none (K = 0) when no two samples are that far apart.
    """
    T = np.asarray(T, dtype=float)
    valid = np.nonzero(np.isfinite(T).all(axis=(1, 2)))[0]
    R = T[valid, :3, :3]
    pairs, i, chunk = [], 0, 64
    cos_min = np.cos(min_angle)
    while i < len(valid) - 1:
        for j0 in range(i + 1, len(valid), chunk):
            # cos of the angle between R_i and R_j: (trace(R_i^T R_j) - 1) / 2
            cos = 0.5 * (np.einsum('ij,nij->n', R[i], R[j0:j0 + chunk]) - 1.0)
            hit = np.nonzero(cos <= cos_min)[0]
            if hit.size:
                j = j0 + hit[0]
                pairs.append((valid[i], valid[j]))
                i = j
                break
        else:
            break
    if not pairs:
        z = np.zeros((0, 3))
        return HelicalAxes(z, z, np.zeros(0), np.zeros(0), np.zeros((0, 2), int))
    idx = np.array(pairs)
    dT = T[idx[:, 1]] @ invert(T[idx[:, 0]])
    rv = Rotation.from_matrix(dT[:, :3, :3]).as_rotvec()
    phi = np.linalg.norm(rv, axis=1)
    n = rv / phi[:, None]
    t = dT[:, :3, 3]
    along = np.sum(n * t, axis=1)
    t_perp = t - along[:, None] * n
    p = 0.5 * (t_perp + np.cross(n, t_perp) / np.tan(phi / 2)[:, None])
    return HelicalAxes(n, p, phi, along, idx)


def distance_to_axes(point: npt.ArrayLike, axes: HelicalAxes) -> np.ndarray:
    """(K,) m: distance from point (3,) to each helical axis.

    Parameters
    ----------
    point : (3,) array_like
        The point, m, in the axes' frame.
    axes : HelicalAxes
        K axes (``helical_axes``).

    Returns
    -------
    (K,) ndarray
        The distance to each axis, m.
    """
    d = np.asarray(point, dtype=float) - axes.point
    return np.linalg.norm(d - np.sum(d * axes.direction, axis=1)[:, None] * axes.direction,
                          axis=1)


def pivot_point(axes: HelicalAxes, prior: npt.ArrayLike | None = None,
                rcond: float = 0.02) -> np.ndarray:
    """(3,) m: the point nearest all helical axes, weighted by each axis's rotation angle.

    The point nearest all axes in the least-squares sense, each weighted by its rotation
    angle: the optimal fixed centre of rotation of the motion. Along a direction that the
    axes hardly constrain (a nearly planar motion: nearly parallel axes; its weight below
    ``rcond`` of the strongest) the point stays at ``prior``: a truncated pseudo-inverse about
    the prior.

    Parameters
    ----------
    axes : HelicalAxes
        At least two axes (``helical_axes``).
    prior : (3,) array_like, optional
        The point along weakly constrained directions, m, in the axes' frame; default the
        mean of the axis points.
    rcond : float
        The relative weight below which a direction is left at ``prior``; default 0.02.

    Returns
    -------
    (3,) ndarray
        The pivot point, m, in the axes' frame.

    Raises
    ------
    AnatomyError
        Fewer than two axes.
    """
    if len(axes.angle) < 2:
        raise AnatomyError('a pivot point needs at least two helical axes')
    P = np.eye(3)[None] - axes.direction[:, :, None] * axes.direction[:, None, :]
    w = axes.angle[:, None, None]
    A = np.sum(w * P, axis=0)
    b = np.sum(w * P @ axes.point[:, :, None], axis=0)[:, 0]
    c0 = axes.point.mean(axis=0) if prior is None else np.asarray(prior, dtype=float)
    return c0 + np.linalg.pinv(A, rcond=rcond, hermitian=True) @ (b - A @ c0)


def fixed_centre_residual(T: npt.ArrayLike, centre: npt.ArrayLike,
                          T0: npt.ArrayLike | None = None) -> np.ndarray:
    """(N,) m: how far the motion T (N, 4, 4) departs from a rotation about a fixed centre (3,).

    The displacement of the centre under T relative to T0: |T T0^-1 c - c|. Zero for a pure
    rotation about centre; the translation a fixed-COR replay leaves out.

    Parameters
    ----------
    T : (N, 4, 4) array_like
        ``T_a_b``: the motion, poses of a frame b in a frame a, translation in m.
    centre : (3,) array_like
        The centre, m, in a.
    T0 : (4, 4) array_like, optional
        The reference pose ``T_a_b``; default T[0].

    Returns
    -------
    (N,) ndarray
        The displacement of the centre, m.
    """
    T = np.asarray(T, dtype=float)
    T0 = T[0] if T0 is None else np.asarray(T0, dtype=float)
    c = np.append(np.asarray(centre, dtype=float), 1.0)
    moved = (T @ invert(T0) @ c)[:, :3]
    return np.linalg.norm(moved - c[:3], axis=1)
