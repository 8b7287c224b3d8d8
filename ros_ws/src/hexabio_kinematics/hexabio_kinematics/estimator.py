"""Sensing-frame estimator: platform and specimen pose, twist and COR wrench at 1 kHz.

The unloaded sensing legs give the platform pose by forward kinematics (warm-started from
the previous sample). The twist comes from a constant-velocity Kalman filter per DOF on
[x, y, z, phi] where phi = log3(R R_home^T) is the rotation vector from home in base; the
angular velocity is w = J_l(phi) dphi/dt (J_l, the left Jacobian of SO(3)). The model is
time-invariant, so its Kalman gain converges; filterpy runs the covariance recursion once at
construction and the 1 kHz update applies the converged (steady-state) gain, which costs
microseconds where filterpy's per-sample predict/update costs ~40 us per DOF. The load-cell
wrench is moved to the specimen COR with a fixed force transform (both frames ride on the
platform).

The 1 kHz update is one compiled kernel, _kernels.estimator_step (FK, log3, filter, left
Jacobian, COR twist and wrench); tests/test_hotpath_estimator.py checks it against the
pinocchio/numpy formulation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hexabio_core.arrays import is_f64
from hexabio_core.params import check_fields, check_positive, check_vector, Param, Table
from hexabio_kinematics import _kernels as K
from hexabio_kinematics.kinematics import fk_error, FK_MAX_ITER, FK_TOL, leg_lengths
from hexabio_kinematics.rig import Rig
from hexabio_kinematics.transforms import force_transform


@dataclass(frozen=True)
class EstimatorParams:
    """Noise model of the constant-velocity filter (per DOF, SI).

    The translation value applies to each of x, y, z, the rotation value to each component
    of phi (the rotation vector from home, base axes).

    Attributes
    ----------
    rate : float
        The sample rate the filter's gain is computed for, Hz.
    measurement_std : tuple of 2 float
        Pose noise of the sensing frame, (translation m, rotation rad): 0.1 um encoders
        through the sensing Jacobian give ~0.1 um and ~1 urad.
    accel_std : tuple of 2 float
        White-noise acceleration of the platform, (m/s^2, rad/s^2), which sets the filter
        bandwidth. 0.05 m/s^2 gave the lowest velocity error on a 1 mm, 1 Hz sinusoid with
        0.1 um noise (alpha-beta gains 0.63 / 0.30; 2 m/s^2 amplifies noise 7x, 0.02 m/s^2
        lags); rotations scaled alike.
    max_gap : float
        A longer gap between two samples' stamps restarts the filter at the measurement, s.

    Raises
    ------
    ValueError
        When rate or max_gap is not a positive finite number, measurement_std or accel_std
        is not two positive finite numbers, or a field is outside the range its node
        parameter declares (ESTIMATOR_PARAMS).
    """

    rate: float = 1000.0  # Hz
    measurement_std: tuple[float, float] = (1e-7, 1e-6)
    accel_std: tuple[float, float] = (0.05, 0.5)
    max_gap: float = 0.05  # s: a longer gap between samples restarts the filter

    def __post_init__(self):
        check_positive(self, 'rate', 'max_gap')
        check_vector(self, 'measurement_std', 2, positive=True)  # the filter divides by them
        check_vector(self, 'accel_std', 2, positive=True)
        check_fields(self, ESTIMATOR_PARAMS)


# the parameters of every node that runs the estimator core (sensing_frame_estimator,
# leg_servo): a standard deviation is positive (the filter divides by it)
_STD = (1e-12, 1e3)
ESTIMATOR_PARAMS: Table = (
    Param('accel_std_translation', EstimatorParams.accel_std[0],
          'Kalman filter white-noise acceleration', 'm/s^2', _STD,
          field='accel_std', index=0),
    Param('accel_std_rotation', EstimatorParams.accel_std[1],
          'Kalman filter white-noise angular acceleration', 'rad/s^2', _STD,
          field='accel_std', index=1),
    Param('measurement_std_translation', EstimatorParams.measurement_std[0],
          'sensing-frame position noise', 'm', _STD, field='measurement_std', index=0),
    Param('measurement_std_rotation', EstimatorParams.measurement_std[1],
          'sensing-frame orientation noise', 'rad', _STD, field='measurement_std', index=1),
)


@dataclass(frozen=True)
class Estimate:
    """One estimate of the sensing frame.

    Attributes
    ----------
    stamp : float
        The sample's stamp, s, as given to ``SensingFrameEstimator.update``.
    ok : bool
        False when forward kinematics failed (or the lengths were unusable): the poses are
        then the previous sample's.
    error : str
        '' when ok; else why not (the lengths' ValueError or the KinematicsError).
    T_base_platform : (4, 4) ndarray
        Pose of the platform in base, m.
    T_base_cor : (4, 4) ndarray
        Pose of the specimen COR (specimen_cor) in base, m.
    twist_platform : (6,) ndarray
        [v; w] of the platform origin, base axes, m/s and rad/s (filtered).
    twist_cor : (6,) ndarray
        [v; w] of the COR, base axes, m/s and rad/s (the platform's, v moved to the COR).
    wrench_cor : (6,) ndarray
        [f; m] the specimen applies to the platform, at the COR in specimen_cor axes, N and
        N*m.
    """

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
    """Converged gain (2,) of filterpy's constant-velocity KalmanFilter.

    The filter (state [position, velocity], position measured) is stepped on zero
    measurements until its gain settles.

    Parameters
    ----------
    dt : float
        The sample period, s.
    measurement_std : float
        Standard deviation of the position measurement (m or rad).
    accel_std : float
        Standard deviation of the white-noise acceleration (m/s^2 or rad/s^2).
    tol : float
        Relative change of each gain component between two steps below which it has
        converged.
    max_steps : int
        Steps before giving up.

    Returns
    -------
    (2,) ndarray
        The gain [k_position, k_velocity]: the position and the velocity (1/s) correction
        per unit innovation.

    Raises
    ------
    RuntimeError
        When the gain has not converged within max_steps.
    """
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


_new = object.__new__
_set = object.__setattr__


def _new_estimate(stamp, ok, error, T_base_platform, T_base_cor, twist_platform, twist_cor,
                  wrench_cor) -> Estimate:
    """Build an Estimate without the frozen dataclass's __init__.

    That __init__ sets each field through object.__setattr__ (~2 us of the 1 kHz budget):
    this is the same object, built in one step.
    """
    e = _new(Estimate)
    _set(e, '__dict__', {'stamp': stamp, 'ok': ok, 'error': error,
                         'T_base_platform': T_base_platform, 'T_base_cor': T_base_cor,
                         'twist_platform': twist_platform, 'twist_cor': twist_cor,
                         'wrench_cor': wrench_cor})
    return e


# stand-ins for unusable inputs; writable like the usual ones, so that the kernel has one
# signature (a read-only array would compile another, ~10 s at the first bad sample)
_NAN6 = np.full(6, np.nan)
_ZERO6 = np.zeros(6)
_SHAPE6 = (6,)
_NAN = float('nan')


class SensingFrameEstimator:
    """Pose, twist and COR wrench from sensing-leg lengths and the load-cell wrench.

    Parameters
    ----------
    rig : Rig
        The rig: sensing legs, home pose, platform -> COR and platform -> load-cell poses.
    params : EstimatorParams
        The filter's noise model and rate.

    Attributes
    ----------
    rig, params
        As given.
    dt : float
        The sample period the gains are computed for, 1 / params.rate, s.
    fk_failures : int
        Samples whose forward kinematics failed since the last ``reset``.
    """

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
        ctx = np.empty(K.EC_SIZE)
        base, plat = rig.leg_points('sensing')
        ctx[K.EC_BASE:K.EC_BASE + 18] = base.ravel()
        ctx[K.EC_PLAT:K.EC_PLAT + 18] = plat.ravel()
        ctx[K.EC_RHT:K.EC_RHT + 9] = self._R_home_T.ravel()
        ctx[K.EC_KPOS:K.EC_KPOS + 6] = self._k_pos
        ctx[K.EC_KVEL:K.EC_KVEL + 6] = self._k_vel
        ctx[K.EC_XCL:K.EC_XCL + 36] = self._X_cor_lc.ravel()
        ctx[K.EC_TPC:K.EC_TPC + 16] = np.asarray(rig.T_platform_cor, dtype=float).ravel()
        ctx[K.EC_LO], ctx[K.EC_HI] = rig.stroke('sensing')
        ctx[K.EC_DET] = rig.det_sign('sensing')
        ctx[K.EC_GAP] = params.max_gap
        ctx[K.EC_TOL], ctx[K.EC_MAXIT] = FK_TOL, FK_MAX_ITER
        self._ctx = ctx
        self.reset()

    def reset(self) -> None:
        """Restart at home: the pose back to rig.T_home, the next sample restarts the filter.

        fk_failures is set back to 0.
        """
        self._state = np.zeros(K.ES_SIZE)
        self._T = self._state[K.ES_T:K.ES_T + 16].reshape(4, 4)  # a view: the kernel updates it
        self._T[:] = self.rig.T_home
        self._stamp = None
        self.fk_failures = 0

    def update(self, stamp: float, sensing_length: npt.ArrayLike,
               wrench_load_cell: npt.ArrayLike) -> Estimate:
        """Fuse one sample into an Estimate.

        Forward kinematics (warm-started from the previous pose) gives the pose; the filter
        steps by the time since the previous sample, and restarts at the measurement with
        zero velocity on the first sample, after a gap above params.max_gap or when the
        stamp does not advance. On a forward-kinematics failure (or unusable lengths) the
        previous pose is kept, ok is False, error says why and fk_failures counts it.

        Parameters
        ----------
        stamp : float
            The sample's time, s.
        sensing_length : (6,) array_like
            Sensing leg lengths, m.
        wrench_load_cell : (6,) array_like
            Load-cell wrench [f; m], N and N*m, load_cell axes.

        Returns
        -------
        Estimate
            The pose, twist and COR wrench at ``stamp``.
        """
        error = ''
        L = sensing_length
        if not is_f64(L, _SHAPE6):
            try:
                L = leg_lengths(L)
            except ValueError as err:
                L, error = _NAN6, str(err)
        w = wrench_load_cell
        w_fast = is_f64(w, _SHAPE6)
        dt = _NAN if self._stamp is None else float(stamp - self._stamp)
        self._stamp = stamp
        out_T = np.empty((2, 4, 4))
        out_v = np.empty((3, 6))
        code, iters = divmod(K.estimator_step(L, w if w_fast else _ZERO6, self._state,
                                              self._ctx, out_T, out_v, dt), 1000)
        ok = code == K.FK_OK
        if not ok:
            if not error:
                error = str(fk_error(self.rig, L, 'sensing', code, iters))
            self.fk_failures += 1
        wrench_cor = out_v[2] if w_fast else self._X_cor_lc @ np.asarray(w, dtype=float)
        return _new_estimate(stamp, ok, error, out_T[0], out_T[1], out_v[0], out_v[1],
                             wrench_cor)
