"""The estimator's compiled 1 kHz update against its pinocchio/numpy formulation."""
import numpy as np
import pinocchio as pin
import pytest

import hexabio_kinematics as hk
from hexabio_kinematics.estimator import Estimate, SensingFrameEstimator
from hexabio_kinematics.kinematics import forward_kinematics, KinematicsError
from hexabio_kinematics.transforms import cross

FIELDS = ('T_base_platform', 'T_base_cor', 'twist_platform', 'twist_cor', 'wrench_cor')


class ReferenceEstimator(SensingFrameEstimator):
    """The estimator as pinocchio and numpy write it (the formulation the kernel replaces)."""

    def reset(self):
        super().reset()
        self._x = None
        self._xd = np.zeros(6)

    def update(self, stamp, sensing_length, wrench_load_cell):
        ok, error = True, ''
        try:
            self._T = forward_kinematics(self.rig, sensing_length, self._T, legs='sensing')
        except (KinematicsError, ValueError) as err:
            ok, error = False, str(err)
            self.fk_failures += 1
        z = np.concatenate((self._T[:3, 3], pin.log3(self._T[:3, :3] @ self._R_home_T)))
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
        w = pin.Jexp3(-phi) @ self._xd[3:]
        twist_platform = np.concatenate((self._xd[:3], w))
        T = self._T
        r_cor = T[:3, :3] @ self._p_cor
        twist_cor = np.concatenate((self._xd[:3] + cross(w, r_cor), w))
        wrench_cor = self._X_cor_lc @ np.asarray(wrench_load_cell, dtype=float)
        return Estimate(stamp=stamp, ok=ok, error=error, T_base_platform=T.copy(),
                        T_base_cor=T @ self.rig.T_platform_cor, twist_platform=twist_platform,
                        twist_cor=twist_cor, wrench_cor=wrench_cor)

    @property
    def _p_cor(self):
        return self.rig.T_platform_cor[:3, 3]


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _assert_same(e, ref, what=''):
    assert (e.stamp, e.ok, e.error) == (ref.stamp, ref.ok, ref.error), what
    for name in FIELDS:
        a, b = getattr(e, name), getattr(ref, name)
        assert a.shape == b.shape, (what, name)
        # relative to the vector's size; the rates differentiate the pose at 1 kHz, which
        # turns its ~1e-16 rounding differences into ~1e-13 of the twist
        scale = np.abs(b).max(initial=0.0)
        atol = (1e-12 if name.startswith('twist') else 1e-15) * scale
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=atol, err_msg=f'{what} {name}')


def _trajectory(rig, n=1500, seed=0):
    """Sensing lengths of a tilted spin with translation, quantised like the encoders, with
    NaN, out-of-stroke and wrongly shaped samples, stamp gaps and a repeated stamp."""
    rng = np.random.default_rng(seed)
    R0 = pin.rpy.rpyToMatrix(np.radians(10), np.radians(-4), 0.3)
    for k in range(n):
        t = k * 1e-3
        if k >= 700:
            t += 0.2  # a gap beyond max_gap: the filter restarts
        if k == 900:
            t -= 1e-3  # stamp going back: restart too
        T = np.eye(4)
        T[:3, :3] = pin.exp3(np.array([0.1, -0.05, 0.5]) * t) @ R0
        T[:3, 3] = rig.T_home[:3, 3] + np.array([0.01, -0.004, 0.002]) * np.sin(3 * t)
        L = np.round(hk.inverse_kinematics(rig, T, 'sensing') / 1e-7) * 1e-7
        w = rng.normal(scale=[200, 200, 800, 5, 5, 2])
        if k == 100:
            L[3] = np.nan
        if k == 200:
            L[1] = 10.0
        if k == 300:
            L = L[:5]
        if k == 400:
            L = list(L)  # any sequence of six numbers is fine
        if k == 500:
            w = list(w)
        yield t, L, w


def test_compiled_update_is_the_reference_formulation(rig):
    est, ref = SensingFrameEstimator(rig), ReferenceEstimator(rig)
    for k, (t, L, w) in enumerate(_trajectory(rig)):
        _assert_same(est.update(t, L, w), ref.update(t, L, w), f'sample {k}')
    assert est.fk_failures == ref.fk_failures == 3


def test_failures_name_the_cause_like_forward_kinematics(rig):
    est = SensingFrameEstimator(rig)
    L = hk.inverse_kinematics(rig, rig.T_home, 'sensing')
    good = est.update(0.0, L, np.zeros(6))
    for bad, words in ((np.r_[L[:5], np.nan], 'leg 5 ='),
                       (np.r_[L[:5], 9.0], 'out of stroke'),
                       (L[:4], 'shape (6,), got (4,)'),
                       ('abcdef', 'could not convert')):
        e = est.update(1e-3, bad, np.zeros(6))
        assert not e.ok and words in e.error
        np.testing.assert_array_equal(e.T_base_platform, good.T_base_platform)
    assert est.fk_failures == 4


def test_estimates_own_their_arrays(rig):
    est = SensingFrameEstimator(rig)
    L = hk.inverse_kinematics(rig, rig.T_home, 'sensing')
    a = est.update(0.0, L, np.ones(6))
    T0 = a.T_base_platform.copy()
    b = est.update(1e-3, hk.inverse_kinematics(
        rig, rig.T_home @ hk.pose_from_xyzrpy([1e-3, 0, 0, 0, 0, 0]), 'sensing'), np.ones(6))
    np.testing.assert_array_equal(a.T_base_platform, T0)  # not overwritten by the next one
    assert not np.shares_memory(a.T_base_platform, b.T_base_platform)
    a.T_base_platform[0, 3] = 99.0  # a caller scribbling on an estimate changes nothing
    assert est.update(2e-3, L, np.ones(6)).T_base_platform[0, 3] != 99.0
    with pytest.raises(AttributeError):
        a.ok = False  # still a frozen dataclass


def test_a_wrench_of_the_wrong_shape_still_raises(rig):
    est, ref = SensingFrameEstimator(rig), ReferenceEstimator(rig)
    L = hk.inverse_kinematics(rig, rig.T_home, 'sensing')
    with pytest.raises(ValueError) as want:
        ref.update(0.0, L, np.zeros(5))
    with pytest.raises(ValueError) as got:
        est.update(0.0, L, np.zeros(5))
    assert str(got.value) == str(want.value)
