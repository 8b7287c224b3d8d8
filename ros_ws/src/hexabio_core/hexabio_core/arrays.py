"""Array types shared by the cores, the float64 fast path, and a pose's wire numbers.

Spatial vectors are [linear; angular] (m, rad; N, N*m); a pose ``T_a_b`` is the 4x4
homogeneous transform of frame b in frame a (REP 103).
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

Vec6 = npt.NDArray[np.float64]  # shape (6,)
Mat4 = npt.NDArray[np.float64]  # shape (4, 4)
Mat6 = npt.NDArray[np.float64]  # shape (6, 6)

F64 = np.dtype(np.float64)


def as_f64(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return ``a`` as a float64 ndarray, without a copy when it already is one.

    Parameters
    ----------
    a : array_like
        Numbers of any shape.

    Returns
    -------
    ndarray of float64
        ``a`` itself when it is a float64 ndarray (the 1 kHz loops' case: ~0.1 us),
        else ``np.asarray(a, dtype=float)`` (~0.3 us more).
    """
    if type(a) is np.ndarray and a.dtype is F64:
        return a
    return np.asarray(a, dtype=np.float64)


def is_f64(a, shape: tuple[int, ...]) -> bool:
    """Whether ``a`` is a float64 ndarray of ``shape`` (the fast path needs no conversion)."""
    return type(a) is np.ndarray and a.dtype is F64 and a.shape == shape


def pose_to_wire(T: npt.ArrayLike) -> tuple[float, ...]:
    """Return the numbers a geometry_msgs/Pose carries for a pose.

    Parameters
    ----------
    T : (4, 4) array_like
        Homogeneous transform, m.

    Returns
    -------
    tuple of 7 float
        (x, y, z, qx, qy, qz, qw): position, m, and unit quaternion.
    """
    q = pin.Quaternion(T[:3, :3])
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), q.x, q.y, q.z, q.w)


def pose_from_wire(v) -> Mat4:
    """Return the pose of a geometry_msgs/Pose's numbers.

    Parameters
    ----------
    v : sequence of 7 float
        (x, y, z, qx, qy, qz, qw), m.

    Returns
    -------
    (4, 4) ndarray
        The homogeneous transform. The quaternion is normalised; a zero or non-finite one
        gives a NaN rotation (the caller refuses it). ``pose_from_wire(pose_to_wire(T))`` is
        what a node receives for T: the offline runner passes poses through it where the
        graph sends them between nodes.
    """
    T = np.eye(4)
    qx, qy, qz, qw = v[3], v[4], v[5], v[6]
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not (n > 0.0 and math.isfinite(n)):
        T[:3, :3] = np.nan
    else:
        T[:3, :3] = pin.Quaternion(qw / n, qx / n, qy / n, qz / n).matrix()
    T[:3, 3] = v[0:3]
    return T
