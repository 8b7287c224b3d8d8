"""Sensing-frame estimator: pose by FK, twist by the Kalman filter, wrench moved to the COR."""
import numpy as np
import pinocchio as pin
import pytest

import hexabio_kinematics as hk
from hexabio_kinematics.estimator import EstimatorParams, SensingFrameEstimator, steady_state_gain


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _lengths(rig, T, resolution=1e-7):
    return np.round(hk.inverse_kinematics(rig, T, 'sensing') / resolution) * resolution


def test_static_pose_is_the_sensing_fk_and_twist_is_zero(rig):
    est = SensingFrameEstimator(rig)
    T = rig.T_home @ hk.pose_from_xyzrpy([2e-3, -1e-3, 3e-3, 0.02, -0.01, 0.03])
    for k in range(200):
        e = est.update(k * 1e-3, _lengths(rig, T, 1e-12), np.zeros(6))
    assert e.ok and e.error == ''
    np.testing.assert_allclose(e.T_base_platform, T, atol=1e-9)
    np.testing.assert_allclose(e.T_base_cor, T @ rig.T_platform_cor, atol=1e-9)
    np.testing.assert_allclose(e.twist_platform, 0.0, atol=1e-6)


def test_twist_tracks_a_tilted_spin_through_the_left_jacobian(rig):
    """Tilted 10 deg about x, spinning about z at 0.5 rad/s: phi is large and not parallel
    to w, so dphi/dt != w; only the SO(3) Jacobian gives the right angular velocity."""
    est = SensingFrameEstimator(rig)
    R0 = pin.rpy.rpyToMatrix(np.radians(10), 0, 0)
    wz, v = 0.5, np.array([0.01, 0.0, 0.0])
    errs = []
    for k in range(600):
        t = k * 1e-3
        T = np.eye(4)
        T[:3, :3] = pin.exp3(np.array([0, 0, wz * t])) @ R0
        T[:3, 3] = rig.T_home[:3, 3] + v * t
        e = est.update(t, _lengths(rig, T), np.zeros(6))
        if k > 300:
            errs.append(e.twist_platform - np.r_[v, 0, 0, wz])
    errs = np.array(errs)
    assert np.abs(errs.mean(axis=0)).max() < 2e-3 * wz
    # and the COR moves with v + w x r
    r = e.T_base_platform[:3, :3] @ rig.T_platform_cor[:3, 3]
    np.testing.assert_allclose(e.twist_cor[:3], e.twist_platform[:3] + np.cross([0, 0, wz], r),
                               atol=2e-4)


def test_velocity_noise_is_filtered_below_raw_differentiation(rig):
    est = SensingFrameEstimator(rig)
    rng = np.random.default_rng(0)
    raw, filt, prev = [], [], None
    for k in range(2000):
        L = hk.inverse_kinematics(rig, rig.T_home, 'sensing') + rng.normal(0, 1e-7, 6)
        e = est.update(k * 1e-3, L, np.zeros(6))
        x = e.T_base_platform[:3, 3]
        if prev is not None and k > 200:
            raw.append((x - prev) / 1e-3)
            filt.append(e.twist_platform[:3])
        prev = x
    assert np.std(filt) < 0.5 * np.std(raw)


def test_wrench_is_moved_from_the_load_cell_to_the_cor(rig):
    est = SensingFrameEstimator(rig)
    w_lc = np.array([100.0, -50.0, -800.0, 2.0, 1.0, -0.5])
    e = est.update(0.0, _lengths(rig, rig.T_home), w_lc)
    T_cor_lc = np.linalg.inv(rig.T_platform_cor) @ rig.T_platform_load_cell
    r = T_cor_lc[:3, 3]  # load-cell origin seen from the COR (rotation-free frames here)
    np.testing.assert_allclose(e.wrench_cor, np.r_[w_lc[:3], w_lc[3:] + np.cross(r, w_lc[:3])],
                               atol=1e-9)


def test_fk_failure_keeps_the_last_pose_and_flags_it(rig):
    est = SensingFrameEstimator(rig)
    T = rig.T_home @ hk.pose_from_xyzrpy([1e-3, 0, 0, 0, 0, 0])
    good = est.update(0.0, _lengths(rig, T), np.zeros(6))
    bad_L = _lengths(rig, T)
    bad_L[4] = np.nan
    bad = est.update(1e-3, bad_L, np.zeros(6))
    assert good.ok and not bad.ok and 'leg 4' in bad.error
    np.testing.assert_allclose(bad.T_base_platform, good.T_base_platform)
    assert est.fk_failures == 1


def test_gain_is_filterpy_steady_state():
    k = steady_state_gain(1e-3, 1e-7, 0.05)
    assert 0 < k[0] < 1 and k[1] > 0
    lower = steady_state_gain(1e-3, 1e-7, 0.02)
    assert lower[0] < k[0]  # less process noise -> lower bandwidth
    assert EstimatorParams().rate == 1000.0
