"""Inverse/forward kinematics, Jacobian, statics and workspace checks of a Gough-Stewart rig.

Poses are T_base_platform, the 4x4 pose of platform in base. Leg lengths are joint-centre
distances, m. Twists [v; w] are the velocity of the platform origin and the angular velocity,
both in base; wrenches [f; m] act on the platform at its origin, in base axes. Leg force f_i
(N) is positive when leg i pushes the platform away from its base joint.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from hexabio_kinematics import _kernels as K

if TYPE_CHECKING:  # annotations only: rig.py calls workspace_check to refuse a bad home pose
    from hexabio_kinematics.rig import LegSet, Rig

FK_TOL = 1e-11  # m, length residual at convergence: far below any encoder resolution
FK_MAX_ITER = 25


class KinematicsError(RuntimeError):
    """Forward kinematics found no trustworthy pose (out of stroke, no convergence, ...)."""


def _pose(T: npt.ArrayLike) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f'T_base_platform must have shape (4, 4), got {T.shape}')
    return T


def inverse_kinematics(rig: Rig, T_base_platform: npt.ArrayLike,
                       legs: LegSet = 'actuator') -> np.ndarray:
    """Leg lengths (6,), m, of a leg set at a platform pose.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    (6,) ndarray
        Joint-centre distances, m.

    Raises
    ------
    ValueError
        When the pose is not (4, 4) or ``legs`` names no leg set.
    """
    base, plat = rig.leg_points(legs)
    return K.ik(_pose(T_base_platform), base, plat)


def jacobian(rig: Rig, T_base_platform: npt.ArrayLike, legs: LegSet = 'actuator') -> np.ndarray:
    """Jacobian (6, 6) with dL/dt = J @ [v; w] (row i: [u_i, (R p_i) x u_i]).

    u_i is leg i's unit direction (base joint to platform joint) and R p_i its platform
    joint relative to the platform origin, both in base.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    (6, 6) ndarray
        J, mapping the platform twist [v; w] (its origin's velocity, m/s, and its angular
        velocity, rad/s, in base) to the leg rates, m/s.

    Raises
    ------
    ValueError
        When the pose is not (4, 4) or ``legs`` names no leg set.
    """
    base, plat = rig.leg_points(legs)
    return K.jacobian(_pose(T_base_platform), base, plat)


_FK_FAILURE = {
    K.FK_NOT_CONVERGED: 'Newton-Raphson did not converge',
    K.FK_SINGULAR: 'the Jacobian is singular',
    K.FK_OTHER_ASSEMBLY_MODE: 'it reached another assembly mode (det J changed sign)',
}


def forward_kinematics(rig: Rig, lengths: npt.ArrayLike, T_guess: npt.ArrayLike | None = None,
                       legs: LegSet = 'actuator', tol: float = FK_TOL) -> np.ndarray:
    """Platform pose (4, 4) from leg lengths (6,) by Newton-Raphson on SE(3).

    It never returns a wrong pose: see Raises.

    Parameters
    ----------
    rig : Rig
        The rig.
    lengths : (6,) array_like
        Leg lengths (joint-centre distances), m.
    T_guess : (4, 4) array_like, optional
        Warm start: a pose of platform in base (the previous pose in a control loop);
        default the rig's home.
    legs : {'actuator', 'sensing'}
        The leg set.
    tol : float
        Convergence: every length residual below it, m.

    Returns
    -------
    (4, 4) ndarray
        T_base_platform, the pose of platform in base.

    Raises
    ------
    KinematicsError
        When the lengths are out of stroke or non-finite, when Newton does not converge
        (FK_MAX_ITER iterations), when the Jacobian is singular, or when it lands in
        another assembly mode than the rig's (det J changes sign).
    ValueError
        When ``lengths`` is not (6,), ``T_guess`` not (4, 4) or ``legs`` names no leg set.
    """
    L = leg_lengths(lengths)
    T = np.array(rig.T_home if T_guess is None else _pose(T_guess), dtype=float)
    base, plat = rig.leg_points(legs)
    lo, hi = rig.stroke(legs)
    code, iters = K.fk_solve(L, T, base, plat, lo, hi, rig.det_sign(legs), tol, FK_MAX_ITER)
    if code == K.FK_OK:
        return T
    raise fk_error(rig, L, legs, code, iters)


def leg_lengths(lengths: npt.ArrayLike) -> np.ndarray:
    """Return leg lengths as a float array (6,).

    Parameters
    ----------
    lengths : (6,) array_like
        Leg lengths, m.

    Returns
    -------
    (6,) ndarray
        The lengths, float.

    Raises
    ------
    ValueError
        Naming the shape, when it is not (6,).
    """
    L = np.asarray(lengths, dtype=float)
    if L.shape != (6,):
        raise ValueError(f'lengths must have shape (6,), got {L.shape}')
    return L


def fk_error(rig: Rig, L: np.ndarray, legs: LegSet, code: int, iters: int) -> KinematicsError:
    """The KinematicsError of a failed _kernels.fk_solve (code != FK_OK) on lengths L (6,).

    Parameters
    ----------
    rig : Rig
        The rig.
    L : (6,) ndarray
        The leg lengths solved for, m.
    legs : {'actuator', 'sensing'}
        The leg set.
    code : int
        fk_solve's code, one of FK_OUT_OF_STROKE, FK_NOT_CONVERGED, FK_SINGULAR,
        FK_OTHER_ASSEMBLY_MODE.
    iters : int
        Its iterations.

    Returns
    -------
    KinematicsError
        Naming the legs out of stroke and their lengths, or why Newton failed.
    """
    if code == K.FK_OUT_OF_STROKE:
        lo, hi = rig.stroke(legs)
        bad = [i for i in range(6) if not lo <= L[i] <= hi]
        return KinematicsError(f'{legs} leg lengths out of stroke [{lo}, {hi}] m: '
                               + ', '.join(f'leg {i} = {L[i]!r}' for i in bad))
    return KinematicsError(f'forward kinematics of the {legs} legs failed after {iters} '
                           f'iterations: {_FK_FAILURE[code]}')


def inverse_kinematics_batch(rig: Rig, T_base_platform: npt.ArrayLike,
                             legs: LegSet = 'actuator') -> np.ndarray:
    """Vectorised IK: poses (N, 4, 4) -> lengths (N, 6).

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (N, 4, 4) array_like
        Poses of platform in base.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    (N, 6) ndarray
        Leg lengths, m.
    """
    T = np.asarray(T_base_platform, dtype=float)
    base, plat = rig.leg_points(legs)
    vec = np.einsum('nij,kj->nki', T[:, :3, :3], plat) + T[:, None, :3, 3] - base
    return np.sqrt(np.einsum('nki,nki->nk', vec, vec))


def forward_kinematics_batch(rig: Rig, lengths: npt.ArrayLike,
                             T_guess: npt.ArrayLike | None = None, legs: LegSet = 'actuator',
                             tol: float = FK_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised FK (compiled, multi-threaded): lengths (N, 6) -> (poses (N, 4, 4), ok (N,)).

    Parameters
    ----------
    rig : Rig
        The rig.
    lengths : (N, 6) array_like
        Leg lengths, m.
    T_guess : (4, 4) or (N, 4, 4) array_like, optional
        One warm-start pose of platform in base for all, or one per row; default home.
    legs : {'actuator', 'sensing'}
        The leg set.
    tol : float
        Convergence: every length residual below it, m.

    Returns
    -------
    T_base_platform : (N, 4, 4) ndarray
        Poses of platform in base; a row is NaN where ``ok`` is False.
    ok : (N,) ndarray of bool
        False where forward_kinematics would raise.

    Raises
    ------
    ValueError
        When ``lengths`` is not (N, 6).
    """
    L = np.ascontiguousarray(lengths, dtype=float)
    if L.ndim != 2 or L.shape[1] != 6:
        raise ValueError(f'lengths must have shape (N, 6), got {L.shape}')
    n = L.shape[0]
    guess = np.asarray(rig.T_home if T_guess is None else T_guess, dtype=float)
    guess = np.ascontiguousarray(np.broadcast_to(guess, (n, 4, 4)))
    base, plat = rig.leg_points(legs)
    lo, hi = rig.stroke(legs)
    T = np.empty((n, 4, 4))
    code = np.empty(n, dtype=np.int64)
    K.fk_batch(L, guess, base, plat, lo, hi, rig.det_sign(legs), tol, FK_MAX_ITER, T, code)
    ok = code == K.FK_OK
    T[~ok] = np.nan
    return T, ok


def wrench_from_leg_forces(rig: Rig, T_base_platform: npt.ArrayLike, f: npt.ArrayLike,
                           legs: LegSet = 'actuator') -> np.ndarray:
    """Wrench [f; m] (6,) the legs' axial forces f (6,), N, apply at the platform origin, base.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    f : (6,) array_like
        Axial leg forces, N; + pushes the platform away from the leg's base joint.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    (6,) ndarray
        J^T f: [force N; moment N*m] on the platform at its origin, base axes.
    """
    return jacobian(rig, T_base_platform, legs).T @ np.asarray(f, dtype=float)


def leg_forces_from_wrench(rig: Rig, T_base_platform: npt.ArrayLike, w: npt.ArrayLike,
                           legs: LegSet = 'actuator') -> np.ndarray:
    """Leg forces (6,), N, that apply the wrench w (6,) at the platform origin, base: J^T f = w.

    To carry an external load w_ext the legs must apply -w_ext.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    w : (6,) array_like
        [force N; moment N*m] on the platform at its origin, base axes.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    (6,) ndarray
        Axial leg forces, N; + pushes the platform away from the leg's base joint.

    Raises
    ------
    numpy.linalg.LinAlgError
        When the Jacobian is singular.
    """
    return np.linalg.solve(jacobian(rig, T_base_platform, legs).T, np.asarray(w, dtype=float))


@dataclass(frozen=True)
class WorkspaceReport:
    """Workspace status of one pose for one leg set.

    Attributes
    ----------
    ok : bool
        Every limit holds (see workspace_check_batch).
    lengths : (6,) ndarray
        Leg lengths, m.
    stroke_margin : (6,) ndarray
        Distance to the nearer stroke end, m; < 0 outside the stroke.
    base_joint_angle, platform_joint_angle : (6,) ndarray
        Joint angles from the joints' neutral axes, rad.
    condition_number : float
        Condition number of the scaled Jacobian.
    violations : tuple of str
        What is violated, human-readable; empty when ok.
    """

    ok: bool
    lengths: np.ndarray
    stroke_margin: np.ndarray
    base_joint_angle: np.ndarray
    platform_joint_angle: np.ndarray
    condition_number: float
    violations: tuple[str, ...]


def workspace_check_batch(rig: Rig, T_base_platform: npt.ArrayLike,
                          legs: LegSet = 'actuator') -> dict[str, np.ndarray]:
    """Vectorised workspace check of poses (N, 4, 4) for one leg set.

    A pose is ok when all lengths are within stroke, all joint angles within their limits
    and the scaled Jacobian's condition number is below the rig's max_condition_number
    (distance to singularity). The scaled Jacobian has its angular columns divided by
    ``rig.characteristic_length``.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (N, 4, 4) array_like
        Poses of platform in base.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    dict of str to ndarray
        ``ok`` (N,) bool; ``lengths`` (N, 6), m; ``stroke_margin`` (N, 6), m, distance to
        the nearer stroke end (< 0 outside); ``base_joint_angle``, ``platform_joint_angle``
        (N, 6), rad from the joints' neutral axes; ``condition_number`` (N,) (inf where
        the Jacobian is singular).
    """
    T = np.asarray(T_base_platform, dtype=float)
    base, plat = rig.leg_points(legs)
    R = T[:, :3, :3]
    Rp = np.einsum('nij,kj->nki', R, plat)
    vec = Rp + T[:, None, :3, 3] - base
    L = np.linalg.norm(vec, axis=2)
    u = vec / L[..., None]
    lo, hi = rig.stroke(legs)
    margin = np.minimum(L - lo, hi - L)
    n_base, n_plat = rig.neutral_axes(legs)
    base_angle = np.arccos(np.clip(np.einsum('nki,ki->nk', u, n_base), -1.0, 1.0))
    u_plat = np.einsum('nji,nkj->nki', R, u)  # R^T u, leg direction in platform
    plat_angle = np.arccos(np.clip(np.einsum('nki,ki->nk', u_plat, n_plat), -1.0, 1.0))
    J = np.concatenate([u, np.cross(Rp, u) / rig.characteristic_length], axis=2)
    s = np.linalg.svd(J, compute_uv=False)
    with np.errstate(divide='ignore'):
        cond = np.where(s[:, -1] > 0, s[:, 0] / s[:, -1], np.inf)
    max_b, max_p = rig.max_joint_angle(legs)
    ok = ((margin >= 0).all(axis=1) & (base_angle <= max_b).all(axis=1)
          & (plat_angle <= max_p).all(axis=1) & (cond <= rig.max_condition_number))
    return dict(ok=ok, lengths=L, stroke_margin=margin, base_joint_angle=base_angle,
                platform_joint_angle=plat_angle, condition_number=cond)


def workspace_check(rig: Rig, T_base_platform: npt.ArrayLike,
                    legs: LegSet = 'actuator') -> WorkspaceReport:
    """Workspace check of one pose, with a readable list of what is violated.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    legs : {'actuator', 'sensing'}
        The leg set.

    Returns
    -------
    WorkspaceReport
        The limits of workspace_check_batch at this pose, and ``violations``.

    Raises
    ------
    ValueError
        When the pose is not (4, 4) or ``legs`` names no leg set.
    """
    r = {k: v[0] for k, v in workspace_check_batch(rig, _pose(T_base_platform)[None],
                                                   legs).items()}
    lo, hi = rig.stroke(legs)
    max_b, max_p = rig.max_joint_angle(legs)
    v = []
    for i in range(6):
        if r['stroke_margin'][i] < 0:
            v.append(f'leg {i} length {r["lengths"][i]:.4f} m outside stroke [{lo}, {hi}] m')
        if r['base_joint_angle'][i] > max_b:
            v.append(f'leg {i} base joint angle {r["base_joint_angle"][i]:.3f} rad > {max_b}')
        if r['platform_joint_angle'][i] > max_p:
            v.append(f'leg {i} platform joint angle {r["platform_joint_angle"][i]:.3f} rad '
                     f'> {max_p}')
    if not r['condition_number'] <= rig.max_condition_number:
        v.append(f'Jacobian near singular: condition number {r["condition_number"]:.3g} > '
                 f'max {rig.max_condition_number}')
    return WorkspaceReport(ok=bool(r['ok']), lengths=r['lengths'],
                           stroke_margin=r['stroke_margin'],
                           base_joint_angle=r['base_joint_angle'],
                           platform_joint_angle=r['platform_joint_angle'],
                           condition_number=float(r['condition_number']),
                           violations=tuple(v))
