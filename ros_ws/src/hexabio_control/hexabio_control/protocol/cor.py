"""The platform setpoint of a COR offset: the pose and twist leg_servo takes for a protocol.

A protocol offset q = [x, y, z, rx, ry, rz] (m, rad; X-Y-Z fixed angles) puts the specimen
COR at T_base_cor = T_home @ T_platform_cor @ pose_from_xyzrpy(q), hence the platform at

    T_base_platform = T_home @ T_platform_cor @ pose_from_xyzrpy(q) @ inv(T_platform_cor).

``CorSetpoint(rig)`` is built once per rig by whoever streams setpoints (SetpointStream, the
joint load controller's CorCoordinates, the trial runner's real-time loop, the warm-up) and
called at each step: one compiled kernel (hexabio_kinematics._kernels.cor_setpoint) on the
rig's frames, read when it is built. ``_platform_setpoint_pin`` is the pinocchio reference it
is tested against (and what odd-shaped input goes through, to fail as the reference does).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from hexabio_core.arrays import as_f64


class CorSetpoint:
    """The platform setpoint of COR offsets on one rig (see the module docstring).

    The rig's frames (``T_home``, ``T_platform_cor``, (4, 4) in base and platform) are read
    once, here: a rig is immutable, and one whose frames change needs a new CorSetpoint.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig or any object with T_home and T_platform_cor
        The rig whose platform is commanded.

    Attributes
    ----------
    rig : hexabio_kinematics.Rig or any object with T_home and T_platform_cor
        The rig given.
    """

    def __init__(self, rig: Any):
        # numba dispatcher: hexabio_kinematics loads on the first setpoint, not with protocols
        from hexabio_kinematics._kernels import cor_setpoint

        self.rig = rig
        T_pc = np.ascontiguousarray(rig.T_platform_cor, dtype=float)
        T_home = np.asarray(rig.T_home, dtype=float)
        if T_pc.shape == (4, 4) and T_home.shape == (4, 4):
            self._kernel, self._T_home_cor, self._T_pc = cor_setpoint, T_home @ T_pc, T_pc
        else:  # the reference refuses such frames
            self._kernel = None

    def __call__(self, offset: npt.ArrayLike,
                 rate: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Return the platform pose and twist for a COR offset and its rate.

        The twist is [v; w]: v of the platform origin and w, both in base axes, as the leg
        servo takes it. With R(q) = Rz Ry Rx of the offset's angles, the COR's angular
        velocity in the home COR axes is w = drx Rz Ry e_x + dry Rz e_y + drz e_z.

        Parameters
        ----------
        offset : (6,) array_like
            COR offset from its home pose, m and rad (position in home COR axes, X-Y-Z
            fixed angles).
        rate : (6,) array_like
            Its time derivative, m/s and rad/s (coordinate rates, not a twist).

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            Platform pose in base, m (a new array at each call).
        twist : (6,) ndarray
            Platform twist [v; w] in base axes, m/s and rad/s (a new array).
        """
        q, dq = as_f64(offset), as_f64(rate)
        if self._kernel is None or q.shape != (6,) or dq.shape != (6,):
            return _platform_setpoint_pin(self.rig, offset, rate)
        T = np.empty((4, 4))
        twist = np.empty(6)
        self._kernel(q, dq, self._T_home_cor, self._T_pc, T, twist)
        return T, twist

    def pose(self, offset: npt.ArrayLike) -> np.ndarray:
        """Return the platform pose that puts the COR at an offset.

        Parameters
        ----------
        offset : (6,) array_like
            COR offset from its home pose, m and rad.

        Returns
        -------
        T_base_platform : (4, 4) ndarray
            Platform pose in base, m: T_home @ T_platform_cor @ pose_from_xyzrpy(offset)
            @ inv(T_platform_cor).
        """
        q = np.asarray(offset, dtype=float)
        if self._kernel is None or q.shape != (6,):
            return _T_base_platform_setpoint_pin(self.rig, offset)
        T = np.empty((4, 4))
        self._kernel(q, np.zeros(6), self._T_home_cor, self._T_pc, T, np.empty(6))
        return T


def _T_base_platform_setpoint_pin(rig: Any, offset: npt.ArrayLike) -> np.ndarray:
    """CorSetpoint.pose with pinocchio (the reference; also any odd-shaped input)."""
    # hexabio_kinematics (numba) loads on use, as in CorSetpoint
    from hexabio_kinematics.transforms import pose_from_xyzrpy

    T_pc = np.asarray(rig.T_platform_cor)
    return np.asarray(rig.T_home) @ T_pc @ pose_from_xyzrpy(offset) @ np.linalg.inv(T_pc)


def _platform_setpoint_pin(rig: Any, offset: npt.ArrayLike,
                           rate: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """CorSetpoint's pose and twist with pinocchio (the reference; also odd-shaped input)."""
    q = np.asarray(offset, dtype=float)
    dq = np.asarray(rate, dtype=float)
    T_home_cor = np.asarray(rig.T_home) @ np.asarray(rig.T_platform_cor)
    Rz = pin.rpy.rpyToMatrix(0.0, 0.0, q[5])
    Ry = pin.rpy.rpyToMatrix(0.0, q[4], 0.0)
    Rzy = Rz @ Ry
    R_q = Rzy @ pin.rpy.rpyToMatrix(q[3], 0.0, 0.0)
    R_cor = T_home_cor[:3, :3] @ R_q                      # COR axes in base
    p_cor = T_home_cor[:3, :3] @ q[:3] + T_home_cor[:3, 3]
    R_pc = np.asarray(rig.T_platform_cor)[:3, :3]
    R = R_cor @ R_pc.T                                    # platform axes in base
    r = R @ np.asarray(rig.T_platform_cor)[:3, 3]         # platform origin -> COR, base axes
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p_cor - r
    w_local = dq[3] * Rzy[:, 0] + dq[4] * Rz[:, 1]
    w_local[2] += dq[5]
    w = T_home_cor[:3, :3] @ w_local
    v_cor = T_home_cor[:3, :3] @ dq[:3]
    return T, np.concatenate((v_cor - pin.skew(w) @ r, w))
