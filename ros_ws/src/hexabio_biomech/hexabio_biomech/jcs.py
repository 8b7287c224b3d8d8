"""The knee's joint coordinate system (JCS) of Grood & Suntay: frames, coordinates, loads, rates.

Femoral and tibial frames from digitised landmarks, the six JCS coordinates of the tibia
relative to the femur and back, the JCS loads of a wrench on the tibia and back, and the
rate matrix of the coordinates. Pure numpy; every function takes one pose (4, 4) or a stack
(N, 4, 4).

References: Grood E.S., Suntay W.J. (1983) A joint coordinate system for the clinical
description of three-dimensional motions: application to the knee. J Biomech Eng
105:136-144 (the JCS: axes, angles, translations). Wu G. et al. (2002) ISB recommendation
on definitions of joint coordinate system of various joints for the reporting of human
joint motion - part I: ankle, hip, and spine. J Biomech 35:543-548 (the landmarks: the hip
joint centre and femoral epicondyles of its femoral frame, the tibial condyles and malleoli
of its tibial frame; ISB has no knee recommendation of its own beyond Grood & Suntay).

Axes. Ours are the rig's specimen COR axes (REP 103 on the specimen): x anterior, y to the
subject's LEFT, z proximal, for both bones and both sides; not ISB's (Y proximal, Z to the
right, X anterior). The rig's COR frame is the tibial frame of a knee trial, so the tibial
frame here is the frame the rig's poses, twists and wrenches are already written in; with
ISB's axes every rig quantity would need a permutation first. Poses are 4x4 homogeneous
transforms ``T_base_X`` (frame X in the base frame); spatial vectors are [linear; angular],
SI units (m, rad, N, N*m).

Frames (``femur_frame``, ``tibia_frame``; side 'right' or 'left'):

- femur (FHC hip joint centre, FLE/FME lateral/medial epicondyles): origin the FLE-FME
  midpoint; z from the origin towards FHC; y perpendicular to z in the plane of z and the
  epicondylar line, to the subject's left (right knee: FLE -> FME; left knee: FME -> FLE);
  x = y x z (anterior).
- tibia (TLC/TMC the most lateral/medial points of the tibial condyles or the plateau
  compartment centres; LM/MM the lateral/medial malleoli): origin the TLC-TMC midpoint; z
  from the LM-MM midpoint towards the origin; y perpendicular to z in the plane of z and the
  TLC-TMC line, to the left (right knee: TLC -> TMC); x = y x z.

JCS (Grood & Suntay). e1 = the femur's y (the flexion axis, fixed in the femur); e3 = the
tibia's z (fixed in the tibia); e2 = e1 x e3 / |e1 x e3| (the floating axis: the femur's x
after the flexion). The tibia's orientation in the femur is
R = R_femur^T R_tibia = Ry(alpha) Rx(beta) Rz(gamma), the intrinsic Y-X'-Z'' sequence
(scipy: ``Rotation.from_matrix(R).as_euler('YXZ')``), and the relative angular velocity is
omega = e1 d(alpha) + e2 d(beta) + e3 d(gamma). The translation H = p_tibia - p_femur (the
origins, base frame) is decomposed in the non-orthogonal basis: H = S1 e1 + S2 e2 + S3 e3
(e2 is perpendicular to e1 and e3, e1 . e3 = -sin(beta): S1 and S3 are not the projections
of H unless beta = 0).

Coordinates (``JCS_COORDINATES``), with anatomical signs that are the same on both sides
(s = +1 for a right knee, -1 for a left one, whose +y is lateral):

- medial shift = s S1: the tibia moves medially (+y on a right knee);
- anterior drawer = S2: the tibia moves anteriorly (e2 is the femur's x at zero flexion);
- distraction = -S3: the tibia moves distally, away from the femur. H points from the
  femoral (epicondylar) origin to the tibial (plateau) origin, distally, so the natural
  joint has a positive distraction (the origins' separation, ~ 0.02 m); pulling the bones
  apart increases it, compressing the joint decreases it;
- flexion = alpha (both sides): +y turns the distal tibia posteriorly;
- varus = s beta (adduction): the distal tibia moves medially;
- internal rotation = s gamma: the tibial tuberosity turns medially.

Loads (``JCS_LOADS``), of a wrench [f; m] acting ON the tibia at the tibial origin in tibial
axes, with the signs of the coordinates (a positive load pushes its coordinate positive):
[s f.e1, f.e2, -f.e3, m.e1, s m.e2, s m.e3] (f, m in the base frame). The force
projections are the exact generalized forces dual to the translations: the velocity of the
tibial origin per unit rate of S_i (the angles held) is e_i. The moment projections are the
generalized forces dual to the angle rates for the moment's own power, since
m . omega = sum_i (m . e_i) d(angle_i) exactly for every motion (omega as above): for a pure
couple they are the exact generalized forces. A force also does work in the angle rates (the
frames turn and carry the tibial origin along, H = E S with E = [e1 e2 e3] turning), so the
exact generalized forces of flexion and varus are e1 . (m + H x f) (the moment about the
femoral origin) and e2 . (m + S3 e3 x f); that of internal rotation is m . e3 exactly.
The exact generalized forces of all six coordinates are
``np.linalg.solve(jcs_rate_matrix(...).T, wrench)`` (virtual power, with the signs above).

Rates: ``jcs_rate_matrix`` J maps the tibia's body twist [v; w] (at its origin, tibial axes,
the femur fixed) to the coordinate rates; J is singular where e1 is parallel to e3
(|varus| = pi/2), where the translations and the angles are not defined.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
import numpy.typing as npt

from hexabio_biomech.anatomy import AnatomyError, frame_from_axes, landmark, unit_vector

SIDES = ('right', 'left')
FEMUR_LANDMARKS = ('FHC', 'FLE', 'FME')
TIBIA_LANDMARKS = ('TLC', 'TMC', 'LM', 'MM')
SEQUENCE = 'YXZ'  # intrinsic: e1 = y (femur), e2 floating, e3 = z (tibia)
JCS_COORDINATES = ('medial_shift', 'anterior_drawer', 'distraction', 'flexion', 'varus',
                   'internal_rotation')  # m, m, m, rad, rad, rad
JCS_LOADS = ('medial_force', 'anterior_force', 'distraction_force', 'flexion_moment',
             'varus_moment', 'internal_rotation_moment')  # N, N, N, N*m, N*m, N*m
_SIGNS = {'right': np.array([1.0, 1.0, -1.0, 1.0, 1.0, 1.0]),
          'left': np.array([-1.0, 1.0, -1.0, 1.0, -1.0, -1.0])}


def _signs(side: str) -> np.ndarray:
    """(6,) anatomical signs of [S1, S2, S3, alpha, beta, gamma] on side."""
    try:
        return _SIGNS[side]
    except (KeyError, TypeError):
        raise AnatomyError(f"side must be 'right' or 'left', got {side!r}") from None


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _perpendicular(v: np.ndarray, unit: np.ndarray) -> np.ndarray:
    return v - _dot(v, unit)[..., None] * unit


def _frame(origin: np.ndarray, z: np.ndarray, to_left: np.ndarray, what: str,
           z_names: str, line_names: str) -> np.ndarray:
    """Pose(s) (..., 4, 4): z primary, y the part of to_left perpendicular to z, x = y x z."""
    z = unit_vector(z, f'{what} z axis ({z_names})')
    line = unit_vector(to_left, f'{what} {line_names} line')
    y = unit_vector(_perpendicular(line, z),
                    f'{what} y axis (the {line_names} line is parallel to the z axis, {z_names})')
    return frame_from_axes(origin, y, z, what)  # Y = y, Z = z already perpendicular


def femur_frame(landmarks: Mapping[str, npt.ArrayLike], side: str) -> np.ndarray:
    """Femoral frame(s) (..., 4, 4) in the landmarks' frame, from FHC, FLE, FME.

    As in the module docstring: origin the FLE-FME midpoint; z towards FHC; y perpendicular
    to z, to the subject's left; x = y x z (anterior). These are the rig's axes, not ISB's.

    Parameters
    ----------
    landmarks : mapping of str to array_like
        FHC, FLE and FME, each (3,) or a stack (N, 3), m, in one frame a (e.g. ``ct``).
    side : {'right', 'left'}
        The knee's side.

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_a_femur``, the femur's pose in the landmarks' frame.

    Raises
    ------
    AnatomyError
        A landmark is missing or degenerate (the message names it), or ``side`` is not
        'right' or 'left'.
    """
    s = _signs(side)[0]
    fhc, fle, fme = (landmark(landmarks, name) for name in FEMUR_LANDMARKS)
    origin = 0.5 * (fle + fme)
    return _frame(origin, fhc - origin, s * (fme - fle), 'femur', 'FHC - mid FLE-FME',
                  'epicondylar FLE-FME')


def tibia_frame(landmarks: Mapping[str, npt.ArrayLike], side: str) -> np.ndarray:
    """Tibial frame(s) (..., 4, 4) in the landmarks' frame, from TLC, TMC, LM, MM.

    As in the module docstring: origin the TLC-TMC midpoint; z from the LM-MM midpoint
    towards the origin; y perpendicular to z, to the subject's left; x = y x z. These are the
    rig's axes, not ISB's.

    Parameters
    ----------
    landmarks : mapping of str to array_like
        TLC, TMC, LM and MM, each (3,) or a stack (N, 3), m, in one frame a (e.g. ``ct``).
    side : {'right', 'left'}
        The knee's side.

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_a_tibia``, the tibia's pose in the landmarks' frame.

    Raises
    ------
    AnatomyError
        A landmark is missing or degenerate (the message names it), or ``side`` is not
        'right' or 'left'.
    """
    s = _signs(side)[0]
    tlc, tmc, lm, mm = (landmark(landmarks, name) for name in TIBIA_LANDMARKS)
    origin = 0.5 * (tlc + tmc)
    return _frame(origin, origin - 0.5 * (lm + mm), s * (tmc - tlc), 'tibia',
                  'mid TLC-TMC - mid LM-MM', 'condylar TLC-TMC')


def _poses(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike
           ) -> tuple[np.ndarray, np.ndarray]:
    Tf = np.asarray(T_base_femur, dtype=float)
    Tt = np.asarray(T_base_tibia, dtype=float)
    if Tf.shape[-2:] != (4, 4) or Tt.shape[-2:] != (4, 4):
        raise ValueError(f'poses must have shape (..., 4, 4), got {Tf.shape} and {Tt.shape}')
    return Tf, Tt


def _jcs(Tf: np.ndarray, Tt: np.ndarray):
    """Raw JCS of femur and tibia pose(s), computed in femoral axes.

    (e1, e2, e3, d = e1.e3, 1 - d^2, [S1, S2, S3], [alpha, beta, gamma]), the vectors in the
    base frame, the last axis stacked. Computed in femoral axes: R = Rf^T Rt, h = Rf^T H,
    e1 = y, e2 = Ry(alpha) x, e3 = R z.
    """
    Rf = Tf[..., :3, :3]
    RfT = np.swapaxes(Rf, -1, -2)
    R = RfT @ Tt[..., :3, :3]
    h = (RfT @ (Tt[..., :3, 3] - Tf[..., :3, 3])[..., None])[..., 0]
    # R = Ry(a) Rx(b) Rz(c): R02 = sa cb, R22 = ca cb, R12 = -sb, R10 = cb sc, R11 = cb cc
    d = R[..., 1, 2]  # e1 . e3
    alpha = np.arctan2(R[..., 0, 2], R[..., 2, 2])
    beta = np.arctan2(-d, np.hypot(R[..., 1, 0], R[..., 1, 1]))
    gamma = np.arctan2(R[..., 1, 0], R[..., 1, 1])
    ca, sa = np.cos(alpha), np.sin(alpha)
    h1, h3 = h[..., 1], _dot(h, R[..., :, 2])
    cb2 = 1.0 - d * d
    S = np.stack([(h1 - d * h3) / cb2, ca * h[..., 0] - sa * h[..., 2], (h3 - d * h1) / cb2],
                 axis=-1)
    e2 = ca[..., None] * Rf[..., :, 0] - sa[..., None] * Rf[..., :, 2]  # = e1 x e3 / cos(b)
    return (Rf[..., :, 1], e2, Tt[..., :3, 2], d, cb2, S,
            np.stack([alpha, beta, gamma], axis=-1))


def _jcs_single(Tf: np.ndarray, Tt: np.ndarray) -> list[float]:
    """[S1, S2, S3, alpha, beta, gamma] of one pose pair, as ``_jcs`` in scalars.

    The hot path: a few microseconds.
    """
    D = Tt[:3, :].copy()
    D[:, 3] -= Tf[:3, 3]
    r00, r01, r02, h0, r10, r11, r12, h1, r20, r21, r22, h2 = (Tf[:3, :3].T @ D).ravel().tolist()
    alpha = math.atan2(r02, r22)
    beta = math.atan2(-r12, math.hypot(r10, r11))
    gamma = math.atan2(r10, r11)
    ca, sa = math.cos(alpha), math.sin(alpha)
    h3 = h0 * r02 + h1 * r12 + h2 * r22
    cb2 = 1.0 - r12 * r12
    return [(h1 - r12 * h3) / cb2, ca * h0 - sa * h2, (h3 - r12 * h1) / cb2, alpha, beta, gamma]


def _dual(e1: np.ndarray, e3: np.ndarray, d: np.ndarray, cb2: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The rows r1, r3 of E^-1 (E = [e1 e2 e3]; its row 2 is e2): ri . ej = delta_ij."""
    return ((e1 - d[..., None] * e3) / cb2[..., None],
            (e3 - d[..., None] * e1) / cb2[..., None])


def jcs_axes(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike) -> np.ndarray:
    """The JCS axes e1 (femoral y), e2 (floating), e3 (tibial z) as columns, (..., 3, 3).

    Unit vectors in the base frame. The same vectors on both sides (the anatomical signs are
    the coordinates', not the axes').

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    T_base_tibia : (4, 4) or (N, 4, 4) array_like
        The tibial frame's pose in the same base frame, broadcast against ``T_base_femur``.

    Returns
    -------
    (..., 3, 3) ndarray
        Columns e1, e2, e3, in the base frame.

    Raises
    ------
    ValueError
        A pose is not (..., 4, 4).
    """
    Tf, Tt = _poses(T_base_femur, T_base_tibia)
    e1, e2, e3 = _jcs(Tf, Tt)[:3]
    return np.stack(np.broadcast_arrays(e1, e2, e3), axis=-1)


def jcs_coordinates(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike,
                    side: str = 'right') -> np.ndarray:
    """The six JCS coordinates (..., 6) of the tibia relative to the femur.

    Poses (4, 4) or stacks (N, 4, 4), broadcast against each other; the module docstring gives
    the signs.

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    T_base_tibia : (4, 4) or (N, 4, 4) array_like
        The tibial frame's pose in the same base frame, broadcast against ``T_base_femur``.
    side : {'right', 'left'}
        The knee's side, for the anatomical signs; default 'right'.

    Returns
    -------
    (..., 6) ndarray
        [medial shift, anterior drawer, distraction (m), flexion, varus, internal rotation
        (rad)]: ``JCS_COORDINATES``.

    Raises
    ------
    AnatomyError
        ``side`` is not 'right' or 'left'.
    ValueError
        A pose is not (..., 4, 4).
    """
    signs = _signs(side)
    Tf, Tt = _poses(T_base_femur, T_base_tibia)
    if Tf.shape == Tt.shape == (4, 4):
        return np.array(_jcs_single(Tf, Tt)) * signs
    S, angles = _jcs(Tf, Tt)[5:]
    return np.concatenate([S, angles], axis=-1) * signs


def _rotation_yxz(angles: np.ndarray) -> np.ndarray:
    """Ry(a) Rx(b) Rz(c) (..., 3, 3) of [a, b, c] (..., 3)."""
    ca, cb, cc = np.moveaxis(np.cos(angles), -1, 0)
    sa, sb, sc = np.moveaxis(np.sin(angles), -1, 0)
    R = np.empty(angles.shape[:-1] + (3, 3))
    R[..., 0, 0] = ca * cc + sa * sb * sc
    R[..., 0, 1] = -ca * sc + sa * sb * cc
    R[..., 0, 2] = sa * cb
    R[..., 1, 0] = cb * sc
    R[..., 1, 1] = cb * cc
    R[..., 1, 2] = -sb
    R[..., 2, 0] = -sa * cc + ca * sb * sc
    R[..., 2, 1] = sa * sc + ca * sb * cc
    R[..., 2, 2] = ca * cb
    return R


def tibia_pose_from_jcs(T_base_femur: npt.ArrayLike, q: npt.ArrayLike,
                        side: str = 'right') -> np.ndarray:
    """Tibial pose(s) (..., 4, 4) in the base frame at JCS coordinates q (..., 6).

    The inverse of ``jcs_coordinates`` for |varus| < pi/2 and flexion, internal rotation in
    (-pi, pi].

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    q : (..., 6) array_like
        JCS coordinates as ``jcs_coordinates`` returns them: three translations, m, and three
        angles, rad.
    side : {'right', 'left'}
        The knee's side, for the anatomical signs; default 'right'.

    Returns
    -------
    (..., 4, 4) ndarray
        ``T_base_tibia``, the tibial frame's pose in the base frame.

    Raises
    ------
    AnatomyError
        ``side`` is not 'right' or 'left'.
    ValueError
        ``q`` is not (..., 6) or ``T_base_femur`` not (..., 4, 4).
    """
    raw = np.asarray(q, dtype=float) * _signs(side)
    if raw.shape[-1] != 6:
        raise ValueError(f'JCS coordinates must have shape (..., 6), got {raw.shape}')
    Tf = np.asarray(T_base_femur, dtype=float)
    if Tf.shape[-2:] != (4, 4):
        raise ValueError(f'the femoral pose must have shape (..., 4, 4), got {Tf.shape}')
    Rf = Tf[..., :3, :3]
    Rt = Rf @ _rotation_yxz(raw[..., 3:])
    a = raw[..., 3, None]
    e1, e2, e3 = Rf[..., 1], np.cos(a) * Rf[..., 0] - np.sin(a) * Rf[..., 2], Rt[..., 2]
    p = (Tf[..., :3, 3] + raw[..., 0, None] * e1 + raw[..., 1, None] * e2
         + raw[..., 2, None] * e3)
    T = np.zeros(p.shape[:-1] + (4, 4))
    T[..., :3, :3], T[..., :3, 3], T[..., 3, 3] = Rt, p, 1.0
    return T


def _wrench(wrench: npt.ArrayLike) -> np.ndarray:
    w = np.asarray(wrench, dtype=float)
    if w.shape[-1] != 6:
        raise ValueError(f'a wrench or loads must have shape (..., 6), got {w.shape}')
    return w


def jcs_loads(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike,
              wrench_tibia: npt.ArrayLike, side: str = 'right') -> np.ndarray:
    """The JCS loads (..., 6) of a wrench on the tibia: its projections on e1, e2, e3.

    The projections of f and m on e1, e2, e3 with the coordinates' signs. The forces are the
    exact generalized forces of the translations; the moments are those of the angles for a
    pure couple (module docstring).

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    T_base_tibia : (4, 4) or (N, 4, 4) array_like
        The tibial frame's pose in the same base frame, broadcast against ``T_base_femur``.
    wrench_tibia : (..., 6) array_like
        [f; m], N and N*m, acting on the tibia at its origin in tibial axes.
    side : {'right', 'left'}
        The knee's side, for the anatomical signs; default 'right'.

    Returns
    -------
    (..., 6) ndarray
        [medial force, anterior force, distraction force (N), flexion moment, varus moment,
        internal-rotation moment (N*m)]: ``JCS_LOADS``.

    Raises
    ------
    AnatomyError
        ``side`` is not 'right' or 'left'.
    ValueError
        A pose is not (..., 4, 4) or ``wrench_tibia`` not (..., 6).
    """
    signs = _signs(side)
    Tf, Tt = _poses(T_base_femur, T_base_tibia)
    w = _wrench(wrench_tibia)
    e1, e2, e3 = _jcs(Tf, Tt)[:3]
    Rt = Tt[..., :3, :3]
    F = (Rt @ w[..., :3, None])[..., 0]
    M = (Rt @ w[..., 3:, None])[..., 0]
    raw = np.stack([_dot(F, e1), _dot(F, e2), _dot(F, e3),
                    _dot(M, e1), _dot(M, e2), _dot(M, e3)], axis=-1)
    return raw * signs


def wrench_from_jcs_loads(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike,
                          loads: npt.ArrayLike, side: str = 'right') -> np.ndarray:
    """The wrench (..., 6) on the tibia whose ``jcs_loads`` are loads: their inverse.

    f = E^-T [f.e1, f.e2, f.e3] with E = [e1 e2 e3], the same for m.

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    T_base_tibia : (4, 4) or (N, 4, 4) array_like
        The tibial frame's pose in the same base frame, broadcast against ``T_base_femur``.
    loads : (..., 6) array_like
        JCS loads as ``jcs_loads`` returns them: three forces, N, and three moments, N*m.
    side : {'right', 'left'}
        The knee's side, for the anatomical signs; default 'right'.

    Returns
    -------
    (..., 6) ndarray
        The wrench [f; m], N and N*m, on the tibia at its origin in tibial axes.

    Raises
    ------
    AnatomyError
        ``side`` is not 'right' or 'left'.
    ValueError
        A pose is not (..., 4, 4) or ``loads`` not (..., 6).
    """
    raw = _wrench(loads) * _signs(side)
    Tf, Tt = _poses(T_base_femur, T_base_tibia)
    e1, e2, e3, d, cb2 = _jcs(Tf, Tt)[:5]
    r1, r3 = _dual(e1, e3, d, cb2)
    F = raw[..., 0, None] * r1 + raw[..., 1, None] * e2 + raw[..., 2, None] * r3
    M = raw[..., 3, None] * r1 + raw[..., 4, None] * e2 + raw[..., 5, None] * r3
    RtT = np.swapaxes(Tt[..., :3, :3], -1, -2)
    return np.concatenate([(RtT @ F[..., None])[..., 0], (RtT @ M[..., None])[..., 0]],
                          axis=-1)


def _skew(v: np.ndarray) -> np.ndarray:
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return K


def jcs_rate_matrix(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike,
                    side: str = 'right') -> np.ndarray:
    """(..., 6, 6) J: dq/dt = J @ V for the tibia's body twist V and q = ``jcs_coordinates``.

    V = [v; w] is the tibia's body twist at its origin, in tibial axes, the femur fixed.
    Analytic: with E = [e1 e2 e3], omega = Rt w = E d[alpha, beta, gamma] and
    d(H)/dt = Rt v = E dS/dt + d(alpha) S2 e1 x e2 + S3 omega x e3 (e1 fixed in the femur, e2
    turning with the flexion, e3 with the tibia). J is singular where e1 is parallel to e3
    (|varus| = pi/2).

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    T_base_tibia : (4, 4) or (N, 4, 4) array_like
        The tibial frame's pose in the same base frame, broadcast against ``T_base_femur``.
    side : {'right', 'left'}
        The knee's side, for the anatomical signs; default 'right'.

    Returns
    -------
    (..., 6, 6) ndarray
        J, from V (m/s, rad/s) to the rates of ``JCS_COORDINATES`` (m/s, rad/s).

    Raises
    ------
    AnatomyError
        ``side`` is not 'right' or 'left'.
    ValueError
        A pose is not (..., 4, 4).
    """
    signs = _signs(side)
    Tf, Tt = _poses(T_base_femur, T_base_tibia)
    e1, e2, e3, d, cb2, S = _jcs(Tf, Tt)[:6]
    r1, r3 = _dual(e1, e3, d, cb2)
    e1, e2, e3, r1, r3 = np.broadcast_arrays(e1, e2, e3, r1, r3)
    Einv = np.stack([r1, e2, r3], axis=-2)
    Rt = Tt[..., :3, :3]
    A = Einv @ Rt
    # dS/dt = E^-1 (Rt v + (S3 [e3]x - S2 (e1 x e2) r1^T) omega)
    C = (S[..., 2, None, None] * _skew(e3)
         - S[..., 1, None, None] * np.cross(e1, e2)[..., :, None] * r1[..., None, :])
    J = np.zeros(A.shape[:-2] + (6, 6))
    J[..., :3, :3] = A
    J[..., :3, 3:] = Einv @ C @ Rt
    J[..., 3:, 3:] = A
    return J * signs[:, None]


def twist_from_jcs_rates(T_base_femur: npt.ArrayLike, T_base_tibia: npt.ArrayLike,
                         qdot: npt.ArrayLike, side: str = 'right') -> np.ndarray:
    """The tibia's body twist (..., 6) at JCS rates qdot: the solution of J @ V = qdot.

    V = [v; w] at the tibia's origin, in tibial axes, the femur fixed: the solution of
    ``jcs_rate_matrix(...) @ V = qdot``, in closed form.

    Parameters
    ----------
    T_base_femur : (4, 4) or (N, 4, 4) array_like
        The femoral frame's pose in the base frame, translation in m.
    T_base_tibia : (4, 4) or (N, 4, 4) array_like
        The tibial frame's pose in the same base frame, broadcast against ``T_base_femur``.
    qdot : (..., 6) array_like
        Rates of the ``JCS_COORDINATES``, m/s and rad/s.
    side : {'right', 'left'}
        The knee's side, for the anatomical signs; default 'right'.

    Returns
    -------
    (..., 6) ndarray
        [v; w], m/s and rad/s, at the tibia's origin in tibial axes.

    Raises
    ------
    AnatomyError
        ``side`` is not 'right' or 'left'.
    ValueError
        A pose is not (..., 4, 4) or ``qdot`` not (..., 6).
    """
    raw = _wrench(qdot) * _signs(side)
    Tf, Tt = _poses(T_base_femur, T_base_tibia)
    e1, e2, e3, _, _, S = _jcs(Tf, Tt)[:6]
    ad, bd, cd = raw[..., 3, None], raw[..., 4, None], raw[..., 5, None]
    omega = ad * e1 + bd * e2 + cd * e3
    Hdot = (raw[..., 0, None] * e1 + raw[..., 1, None] * e2 + raw[..., 2, None] * e3
            + ad * np.cross(e1, S[..., 1, None] * e2 + S[..., 2, None] * e3)
            + bd * S[..., 2, None] * np.cross(e2, e3))
    RtT = np.swapaxes(Tt[..., :3, :3], -1, -2)
    return np.concatenate([(RtT @ Hdot[..., None])[..., 0], (RtT @ omega[..., None])[..., 0]],
                          axis=-1)
