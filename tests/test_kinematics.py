"""Kinematics core: property tests over random workspace poses (no ROS)."""
import numpy as np
import pinocchio as pin
import pytest
import yaml

import hexabio_kinematics as hk

LEG_SETS = ('actuator', 'sensing')
SPAN = np.array([0.04, 0.04, 0.03, 0.12, 0.12, 0.15])  # m, rad around home


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def random_poses(rig, n, seed=0, span=SPAN):
    """Poses of the workspace around home that both leg sets can reach."""
    rng = np.random.default_rng(seed)
    X = hk.xyzrpy_from_pose(rig.T_home) + rng.uniform(-1, 1, (4 * n, 6)) * span
    T = hk.poses_from_xyzrpy(X)
    ok = hk.workspace_check_batch(rig, T, 'actuator')['ok']
    ok &= hk.workspace_check_batch(rig, T, 'sensing')['ok']
    assert ok.sum() >= n
    return T[ok][:n]


def ik_pinocchio(rig, T, legs):
    """Independent IK: joint centres moved with pinocchio's SE3."""
    M = hk.transforms.se3(T)
    base, plat = rig.leg_points(legs)
    return np.array([np.linalg.norm(M.act(p) - b) for b, p in zip(base, plat)])


@pytest.mark.parametrize('legs', LEG_SETS)
def test_ik_matches_pinocchio(rig, legs):
    for T in random_poses(rig, 50):
        np.testing.assert_allclose(hk.inverse_kinematics(rig, T, legs),
                                   ik_pinocchio(rig, T, legs), rtol=0, atol=1e-14)


@pytest.mark.parametrize('legs', LEG_SETS)
def test_fk_inverts_ik_cold_and_warm(rig, legs):
    poses = random_poses(rig, 200, seed=1)
    for i, T in enumerate(poses):
        L = hk.inverse_kinematics(rig, T, legs)
        np.testing.assert_allclose(hk.forward_kinematics(rig, L, legs=legs), T, atol=1e-9)
        guess = poses[i - 1]
        np.testing.assert_allclose(hk.forward_kinematics(rig, L, guess, legs=legs), T,
                                   atol=1e-9)


@pytest.mark.parametrize('legs', LEG_SETS)
def test_batch_ik_fk_agree_with_single(rig, legs):
    poses = random_poses(rig, 300, seed=2)
    L = hk.inverse_kinematics_batch(rig, poses, legs)
    np.testing.assert_allclose(L, [hk.inverse_kinematics(rig, T, legs) for T in poses],
                               atol=1e-14)
    T_fk, ok = hk.forward_kinematics_batch(rig, L, legs=legs)
    assert ok.all()
    np.testing.assert_allclose(T_fk, poses, atol=1e-9)


def test_batch_fk_flags_failures_and_keeps_good_rows(rig):
    L = hk.inverse_kinematics_batch(rig, random_poses(rig, 4, seed=3))
    L[1, 2] = np.nan
    L[2, 0] = rig.actuator_stroke[1] + 0.01
    T, ok = hk.forward_kinematics_batch(rig, L)
    assert ok.tolist() == [True, False, False, True]
    assert np.isnan(T[1]).all() and np.isnan(T[2]).all()
    assert np.isfinite(T[[0, 3]]).all()


def _perturb(T, xi):
    """Pose after a small displacement twist xi = [dv; dw] of the platform origin, in {O}."""
    out = T.copy()
    out[:3, :3] = pin.exp3(xi[3:]) @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + xi[:3]
    return out


@pytest.mark.parametrize('legs', LEG_SETS)
def test_jacobian_matches_finite_differences_of_ik(rig, legs):
    h = 1e-6
    for T in random_poses(rig, 30, seed=4):
        J = hk.jacobian(rig, T, legs)
        J_fd = np.empty((6, 6))
        for k in range(6):
            e = np.zeros(6)
            e[k] = h
            J_fd[:, k] = (hk.inverse_kinematics(rig, _perturb(T, e), legs)
                          - hk.inverse_kinematics(rig, _perturb(T, -e), legs)) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-8)


def test_statics_duality_and_power_balance(rig):
    rng = np.random.default_rng(5)
    for T in random_poses(rig, 30, seed=5):
        f = rng.normal(0, 1000, 6)
        twist = rng.normal(0, 0.01, 6)
        J = hk.jacobian(rig, T)
        w = hk.wrench_from_leg_forces(rig, T, f)
        # independent: sum of axial leg forces and their moments about the platform origin
        base, plat = rig.leg_points()
        r = (T[:3, :3] @ plat.T).T
        leg = r + T[:3, 3] - base
        u = leg / np.linalg.norm(leg, axis=1)[:, None]
        w_ref = np.concatenate([(f[:, None] * u).sum(0), np.cross(r, f[:, None] * u).sum(0)])
        np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-9)
        # power: leg force . leg velocity == wrench . twist
        assert f @ (J @ twist) == pytest.approx(w @ twist, rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(hk.leg_forces_from_wrench(rig, T, w), f, atol=1e-7)


def test_pose_xyzrpy_round_trip_and_convention():
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, (100, 6)) * [0.3, 0.3, 0.3, 3.0, 1.5, 3.0]
    for x in X:
        np.testing.assert_allclose(hk.xyzrpy_from_pose(hk.pose_from_xyzrpy(x)), x, atol=1e-12)
    np.testing.assert_allclose(hk.xyzrpy_from_poses(hk.poses_from_xyzrpy(X)), X, atol=1e-12)
    # X-Y-Z fixed angles: R = Rz @ Ry @ Rx
    rx, ry, rz = 0.3, -0.2, 0.7
    Rx = pin.AngleAxis(rx, np.array([1.0, 0, 0])).matrix()
    Ry = pin.AngleAxis(ry, np.array([0, 1.0, 0])).matrix()
    Rz = pin.AngleAxis(rz, np.array([0, 0, 1.0])).matrix()
    np.testing.assert_allclose(hk.pose_from_xyzrpy([0, 0, 0, rx, ry, rz])[:3, :3],
                               Rz @ Ry @ Rx, atol=1e-15)


def test_frame_transforms_round_trip_and_preserve_power():
    rng = np.random.default_rng(7)
    for _ in range(50):
        T = hk.pose_from_xyzrpy(rng.uniform(-1, 1, 6))
        w, v = rng.normal(size=6), rng.normal(size=6)
        wa, va = hk.transform_wrench(T, w), hk.transform_twist(T, v)
        np.testing.assert_allclose(hk.transform_wrench(np.linalg.inv(T), wa), w, atol=1e-12)
        np.testing.assert_allclose(hk.transform_twist(np.linalg.inv(T), va), v, atol=1e-12)
        assert wa @ va == pytest.approx(w @ v, rel=1e-10, abs=1e-12)
        np.testing.assert_allclose(hk.force_transform(T) @ w, wa, atol=1e-12)
        np.testing.assert_allclose(hk.motion_transform(T) @ v, va, atol=1e-12)


def test_shift_wrench_and_twist_about_a_point():
    f = np.array([0.0, 0.0, -100.0])
    p_from, p_to = np.array([0.0, 0.0, 0.5]), np.array([0.1, 0.0, 0.0])
    w = hk.shift_wrench(np.r_[f, 0, 0, 0], p_from, p_to)
    np.testing.assert_allclose(w, np.r_[f, np.cross(p_from - p_to, f)], atol=1e-12)
    v = hk.shift_twist(np.r_[0, 0, 0, 0, 0, 2.0], p_from, p_to)
    np.testing.assert_allclose(v[:3], np.cross([0, 0, 2.0], p_to - p_from), atol=1e-12)


def test_fk_fails_loudly_out_of_stroke_and_on_nan(rig):
    L = hk.inverse_kinematics(rig, rig.T_home)
    bad = L.copy()
    bad[3] = rig.actuator_stroke[1] + 1e-3
    with pytest.raises(hk.KinematicsError, match='leg 3'):
        hk.forward_kinematics(rig, bad)
    bad = L.copy()
    bad[0] = np.nan
    with pytest.raises(hk.KinematicsError, match='leg 0'):
        hk.forward_kinematics(rig, bad)
    with pytest.raises(ValueError, match='shape'):
        hk.forward_kinematics(rig, L[:5])


def test_fk_never_returns_a_wrong_pose(rig):
    """Any length set in stroke: FK raises, or returns a pose that reproduces the lengths."""
    rng = np.random.default_rng(8)
    lo, hi = rig.actuator_stroke
    for _ in range(300):
        L = rng.uniform(lo, hi, 6)
        try:
            T = hk.forward_kinematics(rig, L)
        except hk.KinematicsError:
            continue
        np.testing.assert_allclose(hk.inverse_kinematics(rig, T), L, atol=1e-10)
        assert T[2, 3] > 0


def test_fk_rejects_the_mirror_assembly_mode(rig):
    """A guess below the base converges to the mirror pose, which has the same lengths."""
    L = hk.inverse_kinematics(rig, rig.T_home)
    mirror = rig.T_home.copy()
    mirror[2, 3] = -mirror[2, 3]
    np.testing.assert_allclose(hk.inverse_kinematics(rig, mirror), L, atol=1e-12)
    with pytest.raises(hk.KinematicsError, match='assembly mode'):
        hk.forward_kinematics(rig, L, mirror)
    T, ok = hk.forward_kinematics_batch(rig, L[None], mirror)
    assert not ok[0]


def test_workspace_check_names_violations(rig):
    assert hk.workspace_check(rig, rig.T_home).ok
    x = hk.xyzrpy_from_pose(rig.T_home)
    x[2] += 0.2  # far above the stroke
    rep = hk.workspace_check(rig, hk.pose_from_xyzrpy(x))
    assert not rep.ok
    assert any('outside stroke' in v for v in rep.violations)
    data = yaml.safe_load(hk.default_rig_path().read_text())
    data['actuator_legs']['max_base_joint_angle'] = 0.2
    tight = hk.rig_from_dict(data)
    x = hk.xyzrpy_from_pose(rig.T_home)
    x[0] += 0.15  # sideways, inside the stroke: the base joints tilt ~17 deg > 11.5 deg
    assert hk.workspace_check(rig, hk.pose_from_xyzrpy(x)).ok
    rep = hk.workspace_check(tight, hk.pose_from_xyzrpy(x))
    assert not rep.ok
    assert all('base joint angle' in v for v in rep.violations)


def test_condition_number_grows_towards_singularity(rig):
    """Twisting the platform about z drives a 6-6 hexapod towards its rotation singularity."""
    conds = []
    for rz in np.radians([0, 20, 40, 60, 80]):
        x = hk.xyzrpy_from_pose(rig.T_home)
        x[5] = rz
        conds.append(hk.workspace_check_batch(rig, hk.pose_from_xyzrpy(x)[None])
                     ['condition_number'][0])
    assert np.all(np.diff(conds) > 0)
    assert conds[-1] > rig.max_condition_number
