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

The 1 kHz update is one compiled kernel (FK, log3, filter, left Jacobian, COR twist and
wrench); tests/test_hotpath_estimator.py checks it against the pinocchio/numpy formulation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import numpy.typing as npt

from . import _kernels as K
from .kinematics import FK_MAX_ITER, FK_TOL, fk_error, leg_lengths
from .rig import Rig
from .transforms import force_transform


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


# ctx: the estimator's constants, packed for the kernel (float64, flat; few arguments keep
# numba's per-call dispatch short)
_C_BASE = 0     # (18) sensing base joints B_i in {O}, row per leg
_C_PLAT = 18    # (18) sensing platform joints E_i in {Op}
_C_RHT = 36     # (9) R_home^T, row-major
_C_KPOS = 45    # (6) steady-state gains on the position [t; phi]
_C_KVEL = 51    # (6) ... and on the rate
_C_XCL = 57     # (36) force transform load cell -> COR, row-major
_C_TPC = 93     # (16) T_platform_cor, row-major
_C_LO, _C_HI, _C_DET, _C_GAP = 109, 110, 111, 112  # sensing stroke, det J sign, max_gap
_C_SIZE = 113
# state: T_base_platform (16, row-major), filter position [t; phi] (6) and rate (6)
_S_T, _S_X, _S_XD, _S_SIZE = 0, 16, 22, 28


@nb.njit(cache=True, nogil=True, error_model='numpy')
def _estimate(L, w_lc, state, ctx, out_T, out_v, dt):
    """One estimator cycle: L (6,) sensing lengths (NaN: unusable), w_lc (6,) load-cell
    wrench, state (_S_SIZE,) updated (the pose only on an FK success), dt the time since
    the previous sample, s (NaN for none; the filter restarts unless 0 < dt <= max_gap).
    out_T (2, 4, 4) <- T_base_platform, T_base_cor; out_v (3, 6) <- twist_platform,
    twist_cor, wrench_cor. Returns fk_solve's code * 1000 + iterations."""
    T = state[_S_T:_S_T + 16].reshape((4, 4))
    T_new = T.copy()
    code, iters = K.fk_solve(L, T_new, ctx[_C_BASE:_C_BASE + 18].reshape((6, 3)),
                             ctx[_C_PLAT:_C_PLAT + 18].reshape((6, 3)), ctx[_C_LO],
                             ctx[_C_HI], ctx[_C_DET], FK_TOL, FK_MAX_ITER)
    if code == K.FK_OK:
        T[:, :] = T_new
    # measurement z = [t; log3(R R_home^T)]
    Rht = ctx[_C_RHT:_C_RHT + 9].reshape((3, 3))
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = T[i, 0] * Rht[0, j] + T[i, 1] * Rht[1, j] + T[i, 2] * Rht[2, j]
    z = np.empty(6)
    z[0], z[1], z[2] = T[0, 3], T[1, 3], T[2, 3]
    K.log3(M, z[3:])
    x = state[_S_X:_S_X + 6]
    xd = state[_S_XD:_S_XD + 6]
    if 0.0 < dt <= ctx[_C_GAP]:
        for i in range(6):
            pred = x[i] + dt * xd[i]
            innovation = z[i] - pred
            x[i] = pred + ctx[_C_KPOS + i] * innovation
            xd[i] = xd[i] + ctx[_C_KVEL + i] * innovation
    else:  # first sample, gap or stamp going back: restart at the measurement
        for i in range(6):
            x[i] = z[i]
            xd[i] = 0.0
    # angular velocity w = J_l(phi) dphi/dt, J_l(phi) = Jexp3(-phi)
    w = np.empty(3)
    K.jexp3_times(-x[3:], xd[3:], w)
    T_pc = ctx[_C_TPC:_C_TPC + 16].reshape((4, 4))
    r = np.empty(3)  # platform origin -> COR in base axes
    for i in range(3):
        r[i] = T[i, 0] * T_pc[0, 3] + T[i, 1] * T_pc[1, 3] + T[i, 2] * T_pc[2, 3]
    for i in range(3):
        out_v[0, i] = xd[i]
        out_v[0, 3 + i] = w[i]
        out_v[1, 3 + i] = w[i]
    out_v[1, 0] = xd[0] + (w[1] * r[2] - w[2] * r[1])
    out_v[1, 1] = xd[1] + (w[2] * r[0] - w[0] * r[2])
    out_v[1, 2] = xd[2] + (w[0] * r[1] - w[1] * r[0])
    X = ctx[_C_XCL:_C_XCL + 36].reshape((6, 6))
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += X[i, j] * w_lc[j]
        out_v[2, i] = s
    for i in range(4):
        for j in range(4):
            out_T[0, i, j] = T[i, j]
            out_T[1, i, j] = (T[i, 0] * T_pc[0, j] + T[i, 1] * T_pc[1, j]
                              + T[i, 2] * T_pc[2, j] + T[i, 3] * T_pc[3, j])
    return code * 1000 + iters


_new = object.__new__
_set = object.__setattr__


def _new_estimate(stamp, ok, error, T_base_platform, T_base_cor, twist_platform, twist_cor,
                  wrench_cor) -> Estimate:
    """Estimate(...) without the frozen dataclass __init__, which sets each field through
    object.__setattr__ (~2 us of the 1 kHz budget): the same object, built in one step."""
    e = _new(Estimate)
    _set(e, '__dict__', {'stamp': stamp, 'ok': ok, 'error': error,
                         'T_base_platform': T_base_platform, 'T_base_cor': T_base_cor,
                         'twist_platform': twist_platform, 'twist_cor': twist_cor,
                         'wrench_cor': wrench_cor})
    return e


_NAN6 = np.full(6, np.nan)
_NAN6.setflags(write=False)
_ZERO6 = np.zeros(6)
_ZERO6.setflags(write=False)
_NDARRAY, _FLOAT64, _SHAPE6 = np.ndarray, np.dtype(np.float64), (6,)
_NAN = float('nan')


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
        ctx = np.empty(_C_SIZE)
        base, plat = rig.leg_points('sensing')
        ctx[_C_BASE:_C_BASE + 18] = base.ravel()
        ctx[_C_PLAT:_C_PLAT + 18] = plat.ravel()
        ctx[_C_RHT:_C_RHT + 9] = self._R_home_T.ravel()
        ctx[_C_KPOS:_C_KPOS + 6] = self._k_pos
        ctx[_C_KVEL:_C_KVEL + 6] = self._k_vel
        ctx[_C_XCL:_C_XCL + 36] = self._X_cor_lc.ravel()
        ctx[_C_TPC:_C_TPC + 16] = np.asarray(rig.T_platform_cor, dtype=float).ravel()
        ctx[_C_LO], ctx[_C_HI] = rig.stroke('sensing')
        ctx[_C_DET] = rig.det_sign('sensing')
        ctx[_C_GAP] = params.max_gap
        self._ctx = ctx
        self.reset()

    def reset(self) -> None:
        self._state = np.zeros(_S_SIZE)
        self._T = self._state[_S_T:_S_T + 16].reshape(4, 4)  # a view: the kernel updates it
        self._T[:] = self.rig.T_home
        self._stamp = None
        self.fk_failures = 0

    def update(self, stamp: float, sensing_length: npt.ArrayLike,
               wrench_load_cell: npt.ArrayLike) -> Estimate:
        """Fuse one sample (s, (6,) m, (6,) N/N*m in load-cell frame) into an Estimate.

        On a forward-kinematics failure the previous pose is kept and ok is False.
        """
        error = ''
        L = sensing_length
        if type(L) is not _NDARRAY or L.dtype != _FLOAT64 or L.shape != _SHAPE6:
            try:
                L = leg_lengths(L)
            except ValueError as err:
                L, error = _NAN6, str(err)
        w = wrench_load_cell
        w_fast = type(w) is _NDARRAY and w.dtype == _FLOAT64 and w.shape == _SHAPE6
        dt = _NAN if self._stamp is None else float(stamp - self._stamp)
        self._stamp = stamp
        out_T = np.empty((2, 4, 4))
        out_v = np.empty((3, 6))
        code, iters = divmod(_estimate(L, w if w_fast else _ZERO6, self._state, self._ctx,
                                       out_T, out_v, dt), 1000)
        ok = code == K.FK_OK
        if not ok:
            if not error:
                error = str(fk_error(self.rig, L, 'sensing', code, iters))
            self.fk_failures += 1
        wrench_cor = out_v[2] if w_fast else self._X_cor_lc @ np.asarray(w, dtype=float)
        return _new_estimate(stamp, ok, error, out_T[0], out_T[1], out_v[0], out_v[1],
                             wrench_cor)
