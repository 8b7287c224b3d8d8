"""Sensing-frame estimator: platform and specimen pose, twist and COR wrench at 1 kHz.

The unloaded sensing legs give the platform pose by forward kinematics (warm-started from
the previous sample). The twist comes from a constant-velocity Kalman filter per DOF on
[x, y, z, phi] where phi = log3(R R_home^T) is the rotation vector from home in {O}; the
angular velocity is w = J_l(phi) dphi/dt (J_l, the left Jacobian of SO(3)). The model is
time-invariant, so its Kalman gain converges; filterpy runs the covariance recursion once at
construction and the 1 kHz update applies the converged (steady-state) gain, which costs
microseconds where filterpy's per-sample predict/update costs ~40 us per DOF. The load-cell
wrench is moved to the specimen COR with a fixed force transform (both frames ride on the
platform).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .kinematics import forward_kinematics, KinematicsError
from .rig import Rig
from .transforms import cross, force_transform


@dataclass(frozen=True)
class EstimatorParams:
    """Noise model of the constant-velocity filter (per DOF, SI).

    measurement_std: pose noise of the sensing frame, m and rad (0.1 um encoders through
    the sensing Jacobian: ~0.1 um and ~1 urad). accel_std: white-noise acceleration of
    the platform, m/s^2 and rad/s^2, which sets the filter bandwidth. 0.05 m/s^2 gave the
    lowest velocity error on a 1 mm, 1 Hz sinusoid with 0.1 um noise (alpha-beta gains
    0.63 / 0.30; 2 m/s^2 amplifies noise 7x, 0.02 m/s^2 lags); rotations scaled alike.
    """

    rate: float = 1000.0
    measurement_std: tuple[float, float] = (1e-7, 1e-6)
    accel_std: tuple[float, float] = (0.05, 0.5)
    max_gap: float = 0.05  # s: a longer gap between samples restarts the filter


@dataclass(frozen=True)
class Estimate:
    """One estimate. Poses 4x4; twists [v; w] in {O} (v of the named point); wrench at the
    COR in specimen_cor axes (N, N*m), the wrench the specimen applies to the platform."""

    stamp: float
    ok: bool
    error: str
    T_base_platform: np.ndarray
    T_base_cor: np.ndarray
    twist_platform: np.ndarray
    twist_cor: np.ndarray
    wrench_cor: np.ndarray


def steady_state_gain(dt: float, measurement_std: float, accel_std: float,
                      tol: float = 1e-12, max_steps: int = 20000) -> np.ndarray:
    """Converged gain (2,) of filterpy's constant-velocity KalmanFilter."""
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F = np.array([[1.0, dt], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=accel_std ** 2)
    kf.R = np.array([[measurement_std ** 2]])
    kf.P = np.diag([measurement_std ** 2, 1.0])
    last = np.zeros(2)
    for _ in range(max_steps):
        kf.predict()
        kf.update(np.zeros(1))
        gain = kf.K.ravel().copy()
        if np.all(np.abs(gain - last) <= tol * np.abs(gain)):
            return gain
        last = gain
    raise RuntimeError('Kalman gain did not converge')


class SensingFrameEstimator:
    """Pose, twist and COR wrench from sensing-leg lengths and the load-cell wrench."""

    def __init__(self, rig: Rig, params: EstimatorParams = EstimatorParams()):
        self.rig = rig
        self.params = params
        self.dt = 1.0 / params.rate
        k_t = steady_state_gain(self.dt, params.measurement_std[0], params.accel_std[0])
        k_r = steady_state_gain(self.dt, params.measurement_std[1], params.accel_std[1])
        self._k_pos = np.repeat([k_t[0], k_r[0]], 3)
        self._k_vel = np.repeat([k_t[1], k_r[1]], 3)
        self._X_cor_lc = force_transform(np.linalg.inv(rig.T_platform_cor)
                                         @ rig.T_platform_load_cell)
        self._R_home_T = rig.T_home[:3, :3].T.copy()
        self._p_cor = rig.T_platform_cor[:3, 3].copy()
        self.reset()

    def reset(self) -> None:
        self._T = np.array(self.rig.T_home)
        self._x = None  # filter position [t; phi]
        self._xd = np.zeros(6)
        self._stamp = None
        self.fk_failures = 0

    def _measure(self, T: np.ndarray) -> np.ndarray:
        return np.concatenate((T[:3, 3], pin.log3(T[:3, :3] @ self._R_home_T)))

    def update(self, stamp: float, sensing_length: npt.ArrayLike,
               wrench_load_cell: npt.ArrayLike) -> Estimate:
        """Fuse one sample (s, (6,) m, (6,) N/N*m in load-cell frame) into an Estimate.

        On a forward-kinematics failure the previous pose is kept and ok is False.
        """
        ok, error = True, ''
        try:
            self._T = forward_kinematics(self.rig, sensing_length, self._T, legs='sensing')
        except (KinematicsError, ValueError) as err:
            ok, error = False, str(err)
            self.fk_failures += 1
        z = self._measure(self._T)
        if self._x is None or self._stamp is None or not (
                0.0 < stamp - self._stamp <= self.params.max_gap):
            self._x, self._xd = z, np.zeros(6)
        else:
            dt = stamp - self._stamp
            pred = self._x + dt * self._xd
            innovation = z - pred
            self._x = pred + self._k_pos * innovation
            self._xd = self._xd + self._k_vel * innovation
        self._stamp = stamp
        phi = self._x[3:]
        w = pin.Jexp3(-phi) @ self._xd[3:]  # left Jacobian: J_l(phi) = J_r(-phi)
        twist_platform = np.concatenate((self._xd[:3], w))
        T = self._T
        r_cor = T[:3, :3] @ self._p_cor
        twist_cor = np.concatenate((self._xd[:3] + cross(w, r_cor), w))
        wrench_cor = self._X_cor_lc @ np.asarray(wrench_load_cell, dtype=float)
        return Estimate(stamp=stamp, ok=ok, error=error, T_base_platform=T.copy(),
                        T_base_cor=T @ self.rig.T_platform_cor, twist_platform=twist_platform,
                        twist_cor=twist_cor, wrench_cor=wrench_cor)
