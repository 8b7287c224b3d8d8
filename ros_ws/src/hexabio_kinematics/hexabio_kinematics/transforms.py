"""Poses, twists and wrenches: conversions and frame transforms (pinocchio spatial algebra).

Conventions (REP 103, SI): a pose ``T_a_b`` is the 4x4 homogeneous transform of frame b in
frame a. Spatial vectors are [linear; angular]: a twist is [vx, vy, vz, wx, wy, wz]
(m/s, rad/s), a wrench is [fx, fy, fz, mx, my, mz] (N, N*m). A spatial vector "in frame b"
is taken at b's origin and written in b's axes, as pinocchio's Motion and Force are.
Orientation vectors are X-Y-Z fixed angles (roll about x, then pitch about fixed y, then yaw
about fixed z: R = Rz(rz) @ Ry(ry) @ Rx(rx)), the thesis's convention and pinocchio's rpy.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from scipy.spatial.transform import Rotation

from hexabio_core.arrays import Mat4, Mat6, pose_from_wire, pose_to_wire, Vec6


def pose_from_xyzrpy(x: npt.ArrayLike) -> Mat4:
    """[x, y, z, rx, ry, rz] (m, rad, X-Y-Z fixed angles) -> 4x4 homogeneous transform.

    Parameters
    ----------
    x : (6,) array_like
        Position, m, and X-Y-Z fixed angles, rad, of frame b in frame a.

    Returns
    -------
    Mat4
        T_a_b, with R = Rz(rz) @ Ry(ry) @ Rx(rx).

    Raises
    ------
    ValueError
        When ``x`` is not (6,).
    """
    x = np.asarray(x, dtype=float)
    if x.shape != (6,):
        raise ValueError(f'xyzrpy must have shape (6,), got {x.shape}')
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(x[3], x[4], x[5])
    T[:3, 3] = x[:3]
    return T


def xyzrpy_from_pose(T: npt.ArrayLike) -> Vec6:
    """4x4 homogeneous transform -> [x, y, z, rx, ry, rz] (m, rad, X-Y-Z fixed angles).

    Parameters
    ----------
    T : (4, 4) array_like
        T_a_b, a pose of frame b in frame a.

    Returns
    -------
    Vec6
        Position, m, and X-Y-Z fixed angles, rad (pinocchio's matrixToRpy).

    Raises
    ------
    ValueError
        When ``T`` is not (4, 4).
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f'pose must have shape (4, 4), got {T.shape}')
    return np.concatenate([T[:3, 3], pin.rpy.matrixToRpy(T[:3, :3])])


def poses_from_xyzrpy(X: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Vectorised pose_from_xyzrpy: (N, 6) -> (N, 4, 4).

    Parameters
    ----------
    X : (N, 6) array_like
        Rows [x, y, z, rx, ry, rz], m and rad (X-Y-Z fixed angles).

    Returns
    -------
    (N, 4, 4) ndarray
        The poses.

    Raises
    ------
    ValueError
        When ``X`` is not (N, 6).
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != 6:
        raise ValueError(f'xyzrpy batch must have shape (N, 6), got {X.shape}')
    T = np.zeros((X.shape[0], 4, 4))
    T[:, :3, :3] = Rotation.from_euler('xyz', X[:, 3:]).as_matrix()
    T[:, :3, 3] = X[:, :3]
    T[:, 3, 3] = 1.0
    return T


def xyzrpy_from_poses(T: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Vectorised xyzrpy_from_pose: (N, 4, 4) -> (N, 6).

    Parameters
    ----------
    T : (N, 4, 4) array_like
        Poses.

    Returns
    -------
    (N, 6) ndarray
        Rows [x, y, z, rx, ry, rz], m and rad (X-Y-Z fixed angles).
    """
    T = np.asarray(T, dtype=float)
    angles = Rotation.from_matrix(T[:, :3, :3]).as_euler('xyz')
    return np.concatenate([T[:, :3, 3], angles], axis=1)


def cross(a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """Cross product a x b of 3-vectors; ~20x faster than np.cross on single vectors (hot loops).

    Parameters
    ----------
    a, b : (3,) array_like
        The vectors.

    Returns
    -------
    (3,) ndarray
        a x b.
    """
    return pin.skew(np.asarray(a, dtype=float)) @ b


def se3(T: npt.ArrayLike) -> pin.SE3:
    """4x4 homogeneous transform -> pinocchio SE3.

    Parameters
    ----------
    T : (4, 4) array_like
        T_a_b.

    Returns
    -------
    pinocchio.SE3
        The same placement (its rotation and translation copied).
    """
    T = np.asarray(T, dtype=float)
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


def transform_wrench(T_a_b: npt.ArrayLike, w_b: npt.ArrayLike) -> Vec6:
    """Wrench in frame b (at b's origin, b's axes) -> the same wrench in frame a.

    Parameters
    ----------
    T_a_b : (4, 4) array_like
        Pose of frame b in frame a.
    w_b : (6,) array_like
        [force N; moment N*m] in b.

    Returns
    -------
    Vec6
        The wrench in a (at a's origin, a's axes), N and N*m.
    """
    return se3(T_a_b).act(pin.Force(np.asarray(w_b, dtype=float))).vector


def transform_twist(T_a_b: npt.ArrayLike, v_b: npt.ArrayLike) -> Vec6:
    """Twist in frame b (at b's origin, b's axes) -> the same twist in frame a.

    Parameters
    ----------
    T_a_b : (4, 4) array_like
        Pose of frame b in frame a.
    v_b : (6,) array_like
        [linear m/s; angular rad/s] in b.

    Returns
    -------
    Vec6
        The twist in a (at a's origin, a's axes), m/s and rad/s.
    """
    return se3(T_a_b).act(pin.Motion(np.asarray(v_b, dtype=float))).vector


def shift_wrench(w: npt.ArrayLike, from_point: npt.ArrayLike, to_point: npt.ArrayLike) -> Vec6:
    """Move a wrench's reference point, keeping its axes: m_to = m_from + (from - to) x f.

    Parameters
    ----------
    w : (6,) array_like
        [force N; moment N*m] at ``from_point``.
    from_point, to_point : (3,) array_like
        The old and the new reference point, m, in the wrench's axes.

    Returns
    -------
    Vec6
        The wrench at ``to_point``, same axes.
    """
    r = np.asarray(from_point, dtype=float) - np.asarray(to_point, dtype=float)
    return transform_wrench(pin.SE3(np.eye(3), r).homogeneous, w)


def shift_twist(v: npt.ArrayLike, from_point: npt.ArrayLike, to_point: npt.ArrayLike) -> Vec6:
    """Move a twist's reference point, keeping its axes: v_to = v_from + w x (to - from).

    Parameters
    ----------
    v : (6,) array_like
        [linear m/s; angular rad/s] at ``from_point``.
    from_point, to_point : (3,) array_like
        The old and the new reference point, m, in the twist's axes.

    Returns
    -------
    Vec6
        The twist at ``to_point``, same axes.
    """
    r = np.asarray(from_point, dtype=float) - np.asarray(to_point, dtype=float)
    return transform_twist(pin.SE3(np.eye(3), r).homogeneous, v)


def motion_transform(T_a_b: npt.ArrayLike) -> Mat6:
    """6x6 matrix X with twist_a = X @ twist_b (pinocchio's SE3.action).

    Parameters
    ----------
    T_a_b : (4, 4) array_like
        Pose of frame b in frame a.

    Returns
    -------
    Mat6
        X, for twists [linear; angular] in b to the same twists in a.
    """
    return se3(T_a_b).action


def force_transform(T_a_b: npt.ArrayLike) -> Mat6:
    """6x6 matrix X* with wrench_a = X* @ wrench_b; X* = inv(X).T (power is preserved).

    Parameters
    ----------
    T_a_b : (4, 4) array_like
        Pose of frame b in frame a.

    Returns
    -------
    Mat6
        X*, for wrenches [force; moment] in b to the same wrenches in a (pinocchio's
        SE3.dualAction).
    """
    return se3(T_a_b).dualAction


def through_wire(T: npt.ArrayLike) -> Mat4:
    """The pose a node receives when T is sent as a geometry_msgs/Pose.

    Parameters
    ----------
    T : (4, 4) array_like
        The pose sent.

    Returns
    -------
    Mat4
        T after the round trip through the message's position and quaternion.
    """
    return pose_from_wire(pose_to_wire(T))
