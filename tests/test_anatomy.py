"""Wrist anatomy (hexabio_biomech.anatomy): the ISB frames and the signs of the wrist
angles on a right arm built by hand in the anatomical position, the Z-X-Y angle sequence by
explicit matrices, mirrored left arms, degenerate and missing landmarks, rigid cluster fits
(gaps, noise, planar clusters, no reflections), finite helical axes, the pivot point and the
fixed-centre residual."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hexabio_biomech import anatomy
from hexabio_biomech.anatomy import AnatomyError

from helpers.rotations import Rx, Ry, Rz

DEG = math.pi / 180
# Lab: x right (lateral for a right arm), y anterior, z up. A right arm hanging in the
# anatomical position (palm anterior, thumb lateral), m; the elbow mid-point straight above
# US, so the ISB axes are exactly lab axes.
RIGHT_ARM = {
    'US': np.array([0.0, 0.0, 0.0]), 'RS': np.array([0.055, 0.0, -0.010]),
    'EL': np.array([0.035, 0.0, 0.260]), 'EM': np.array([-0.035, 0.0, 0.260]),
    'MC3B': np.array([0.030, 0.0, -0.040]), 'MC3H': np.array([0.030, 0.0, -0.105]),
    'MC2H': np.array([0.050, 0.0, -0.102]), 'MC5H': np.array([0.000, 0.0, -0.095]),
}
WRIST = np.array([0.030, 0.0, -0.020])  # the capitate head: the centre of the wrist's turns
HAND = anatomy.HAND_LANDMARKS


def rigid(R, p=np.zeros(3)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def about(centre, R):
    """Rotation R about the point centre, as a pose."""
    return rigid(R, centre - R @ centre)


def apply(T, p):
    return np.asarray(p) @ T[:3, :3].T + T[:3, 3]


def moved_hand(arm, T):
    """The arm with its hand landmarks moved by the lab pose T (the forearm stays)."""
    return {k: apply(T, v) if k in HAND else v for k, v in arm.items()}


def hand_at(a, arm=RIGHT_ARM):
    """The arm with its hand turned about WRIST to wrist angles a: R_forearm_hand = R(a) is
    R_F R(a) R_F^T in the lab."""
    R_F = anatomy.forearm_frame(arm)[:3, :3]
    return moved_hand(arm, about(WRIST, R_F @ anatomy.wrist_rotation(a) @ R_F.T))


def angles_of(arm):
    return anatomy.wrist_angles(anatomy.forearm_frame(arm), anatomy.hand_frame(arm))


def rotation_angle(R):
    return np.linalg.norm(Rotation.from_matrix(R).as_rotvec(), axis=-1)


# --- ISB conventions ------------------------------------------------------------------------

def test_isb_frames_of_a_right_arm_in_the_anatomical_position():
    F = anatomy.forearm_frame(RIGHT_ARM)
    H = anatomy.hand_frame(RIGHT_ARM)
    lab_x, lab_y, lab_z = np.eye(3)
    # forearm: X volar (anterior), Y up to the elbow, Z towards RS (lateral); origin US
    np.testing.assert_allclose(F[:3, :3], np.column_stack([lab_y, lab_z, lab_x]), atol=1e-12)
    np.testing.assert_allclose(F[:3, 3], RIGHT_ARM['US'], atol=0)
    np.testing.assert_allclose(F[3], [0, 0, 0, 1], atol=0)
    # hand: the same axes at neutral, origin MC3B
    np.testing.assert_allclose(H[:3, :3], F[:3, :3], atol=1e-12)
    np.testing.assert_allclose(H[:3, 3], RIGHT_ARM['MC3B'], atol=0)
    np.testing.assert_allclose(angles_of(RIGHT_ARM), 0.0, atol=1e-12)


@pytest.mark.parametrize('deg', [5.0, 30.0, 60.0])
def test_flexion_is_positive(deg):
    # fingers swing anterior (+y) about a medio-lateral axis through the wrist
    arm = moved_hand(RIGHT_ARM, about(WRIST, Rotation.from_rotvec([deg * DEG, 0, 0])
                                      .as_matrix()))
    assert arm['MC3H'][1] > 0.05 * math.sin(deg * DEG)  # the fingers did move anterior
    np.testing.assert_allclose(angles_of(arm), [deg * DEG, 0.0, 0.0], atol=1e-12)
    extended = moved_hand(RIGHT_ARM, about(WRIST, Rx(-deg * DEG)))
    assert extended['MC3H'][1] < 0
    np.testing.assert_allclose(angles_of(extended), [-deg * DEG, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize('deg', [5.0, 20.0, 40.0])
def test_ulnar_deviation_is_positive(deg):
    # fingers swing medially (-x, towards the ulna) about an antero-posterior axis
    arm = moved_hand(RIGHT_ARM, about(WRIST, Rotation.from_rotvec([0, deg * DEG, 0])
                                      .as_matrix()))
    assert arm['MC3H'][0] < WRIST[0] - 0.05 * math.sin(deg * DEG)  # medial of the wrist
    np.testing.assert_allclose(angles_of(arm), [0.0, deg * DEG, 0.0], atol=1e-12)
    radial = moved_hand(RIGHT_ARM, about(WRIST, Ry(-deg * DEG)))
    assert radial['MC3H'][0] > WRIST[0]
    np.testing.assert_allclose(angles_of(radial), [0.0, -deg * DEG, 0.0], atol=1e-12)


def test_angles_do_not_depend_on_where_the_arm_is_in_the_lab():
    arm = moved_hand(RIGHT_ARM, about(WRIST, Rx(0.3) @ Ry(0.2) @ Rz(-0.1)))
    T = rigid(Rotation.from_rotvec([0.4, -1.1, 2.0]).as_matrix(), [0.3, -0.2, 1.1])
    moved = {k: apply(T, v) for k, v in arm.items()}
    np.testing.assert_allclose(angles_of(moved), angles_of(arm), atol=1e-12)
    assert np.abs(angles_of(arm)).max() > 0.1


def test_frames_of_stacked_samples():
    rng = np.random.default_rng(5)
    a = rng.uniform(-0.5, 0.5, (7, 3))
    arms = [hand_at(x) for x in a]
    stacked = {k: np.stack([arm[k] for arm in arms]) for k in RIGHT_ARM}
    F, H = anatomy.forearm_frame(stacked), anatomy.hand_frame(stacked)
    assert F.shape == H.shape == (7, 4, 4)
    np.testing.assert_allclose(anatomy.wrist_angles(F, H), a, atol=1e-12)


# --- angle sequence -------------------------------------------------------------------------

def test_wrist_rotation_is_rz_rx_ry_by_explicit_matrices():
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(-60, 60, 50), rng.uniform(-80, 80, 50),
                         rng.uniform(-60, 60, 50)]) * DEG
    R = anatomy.wrist_rotation(a)
    assert R.shape == (50, 3, 3)
    for (fe, rud, ps), Ri in zip(a, R):
        np.testing.assert_allclose(Ri, Rz(fe) @ Rx(rud) @ Ry(ps), atol=1e-14)
    np.testing.assert_allclose(anatomy.joint_angles(R), a, atol=1e-12)
    np.testing.assert_allclose(anatomy.joint_angles(R[3]), a[3], atol=1e-12)
    # the sequence matters: the reverse order gives other matrices
    assert np.abs(R[0] - Ry(a[0, 2]) @ Rx(a[0, 1]) @ Rz(a[0, 0])).max() > 1e-3


def test_wrist_angles_of_random_hand_poses_round_trip():
    rng = np.random.default_rng(1)
    a = np.column_stack([rng.uniform(-60, 60, 30), rng.uniform(-80, 80, 30),
                         rng.uniform(-60, 60, 30)]) * DEG
    F = rigid(Rotation.from_rotvec([0.3, 0.5, -2.0]).as_matrix(), [0.1, 0.2, 0.3])
    H = np.stack([F @ rigid(anatomy.wrist_rotation(x), [0.0, -0.03, 0.02]) for x in a])
    np.testing.assert_allclose(anatomy.wrist_angles(F, H), a, atol=1e-12)


# --- left arms ------------------------------------------------------------------------------

def test_a_mirrored_left_arm_has_the_right_arms_angles():
    a = np.array([25.0, -12.0, 15.0]) * DEG
    right = hand_at(a)
    np.testing.assert_allclose(angles_of(right), a, atol=1e-12)
    # the left arm in the lab: a reflection of the right one, then anywhere in the lab
    S = np.diag([-1.0, 1.0, 1.0])
    T = rigid(Rotation.from_rotvec([0.2, -0.4, 0.9]).as_matrix(), [0.5, 0.1, 0.9])
    left = {k: apply(T, S @ v) for k, v in right.items()}
    mirrored = anatomy.mirror(left)
    assert set(mirrored) == set(left)
    np.testing.assert_allclose(angles_of(mirrored), a, atol=1e-12)
    # without the mirror FE and PS change sign (X = Y x Z flips with the reflection)
    np.testing.assert_allclose(angles_of(left), a * [-1, 1, -1], atol=1e-12)
    # mirror() is the reflection x -> -x, and does not touch its input
    np.testing.assert_array_equal(mirrored['RS'], left['RS'] * [-1, 1, 1])
    np.testing.assert_array_equal(anatomy.mirror({'P': [1.0, 2.0, 3.0]})['P'], [-1, 2, 3])


# --- bad landmarks --------------------------------------------------------------------------

@pytest.mark.parametrize('frame, name', [
    (anatomy.forearm_frame, 'US'), (anatomy.forearm_frame, 'RS'),
    (anatomy.forearm_frame, 'EM'), (anatomy.forearm_frame, 'EL'),
    (anatomy.hand_frame, 'MC3H'), (anatomy.hand_frame, 'MC3B'),
    (anatomy.hand_frame, 'MC2H'), (anatomy.hand_frame, 'MC5H')])
def test_a_missing_landmark_is_named(frame, name):
    lm = {k: v for k, v in RIGHT_ARM.items() if k != name}
    with pytest.raises(AnatomyError, match=f"landmark '{name}' missing"):
        frame(lm)


def test_a_forearm_without_an_elbow_is_refused():
    lm = {k: RIGHT_ARM[k] for k in ('US', 'RS')}
    with pytest.raises(AnatomyError, match='EL and EM, or FA_PROX'):
        anatomy.forearm_frame(lm)
    with pytest.raises(AnatomyError, match='3 coordinates'):
        anatomy.forearm_frame(dict(RIGHT_ARM, RS=[0.05, 0.0]))


@pytest.mark.parametrize('change, frame, what', [
    ({'RS': RIGHT_ARM['US']}, anatomy.forearm_frame, 'forearm Z axis'),
    ({'RS': np.array([0.0, 0.0, -0.02])}, anatomy.forearm_frame, 'forearm Z axis'),  # on Y
    ({'EL': np.zeros(3), 'EM': np.zeros(3)}, anatomy.forearm_frame, 'forearm Y axis'),
    ({'MC3H': RIGHT_ARM['MC3B']}, anatomy.hand_frame, 'hand Y axis'),
    ({'MC2H': RIGHT_ARM['MC5H']}, anatomy.hand_frame, 'hand Z axis')])
def test_coincident_or_collinear_landmarks_are_refused(change, frame, what):
    with pytest.raises(AnatomyError, match=f'{what} is degenerate'):
        frame(dict(RIGHT_ARM, **change))


def test_forearm_frame_of_a_cut_forearm_uses_fa_prox():
    cut = {k: RIGHT_ARM[k] for k in ('US', 'RS')}
    cut['FA_PROX'] = np.array([0.0, 0.0, 0.12])  # mid-shaft, on the US-elbow line
    np.testing.assert_allclose(anatomy.forearm_frame(cut), anatomy.forearm_frame(RIGHT_ARM),
                               atol=1e-12)
    # FA_PROX really is the Y target: tilted 10 deg towards anterior, Y follows it
    cut['FA_PROX'] = 0.12 * np.array([0.0, math.sin(10 * DEG), math.cos(10 * DEG)])
    F = anatomy.forearm_frame(cut)
    np.testing.assert_allclose(F[:3, 1], cut['FA_PROX'] / 0.12, atol=1e-12)
    np.testing.assert_allclose(F[:3, :3].T @ F[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(F[:3, :3]) == pytest.approx(1.0, abs=1e-12)
    assert F[0, 2] > 0.99  # Z still towards RS


# --- cluster fits ---------------------------------------------------------------------------

CLUSTER = np.array([[0.0, 0.0, 0.0], [0.0, 0.032, 0.006], [0.0, -0.010, 0.028],
                    [-0.020, 0.008, -0.018]]) + [0.01, 0.2, -0.05]


def random_poses(rng, n):
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    T[:, :3, 3] = rng.uniform(-1.0, 1.0, (n, 3))
    T[:, 3, 3] = 1.0
    return T


def seen_by(T, ref):
    return np.einsum('nij,mj->nmi', T[:, :3, :3], ref) + T[:, None, :3, 3]


def test_fit_cluster_recovers_rigid_transforms():
    rng = np.random.default_rng(2)
    T = random_poses(rng, 40)
    fit = anatomy.fit_cluster(CLUSTER, seen_by(T, CLUSTER))
    np.testing.assert_allclose(fit.T, T, atol=1e-9)
    np.testing.assert_allclose(fit.rms, 0.0, atol=1e-9)
    np.testing.assert_array_equal(fit.n_markers, 4)
    one = anatomy.fit_cluster(CLUSTER, seen_by(T, CLUSTER)[0])  # a single sample (M, 3)
    assert one.T.shape == (1, 4, 4)
    np.testing.assert_allclose(one.T[0], T[0], atol=1e-9)


def test_fit_cluster_uses_the_markers_it_sees():
    rng = np.random.default_rng(3)
    T = random_poses(rng, 30)
    meas = seen_by(T, CLUSTER)
    meas[::3, 1] = np.nan       # one marker gone: 3 left
    meas[1::3, 2:] = np.nan     # two gone: 2 left
    fit = anatomy.fit_cluster(CLUSTER, meas)
    three, two, four = np.arange(0, 30, 3), np.arange(1, 30, 3), np.arange(2, 30, 3)
    np.testing.assert_array_equal(fit.n_markers[three], 3)
    np.testing.assert_array_equal(fit.n_markers[two], 2)
    np.testing.assert_array_equal(fit.n_markers[four], 4)
    np.testing.assert_allclose(fit.T[three], T[three], atol=1e-9)
    np.testing.assert_allclose(fit.rms[three], 0.0, atol=1e-9)
    np.testing.assert_allclose(fit.T[four], T[four], atol=1e-9)
    assert np.isnan(fit.T[two]).all() and np.isnan(fit.rms[two]).all()
    empty = anatomy.fit_cluster(CLUSTER, np.full((2, 4, 3), np.nan))
    assert np.isnan(empty.T).all() and np.isnan(empty.rms).all()
    np.testing.assert_array_equal(empty.n_markers, 0)


def test_fit_cluster_rms_is_the_marker_noise():
    rng = np.random.default_rng(4)
    sd, n = 0.5e-3, 3000
    ref = np.vstack([CLUSTER, [[0.03, -0.02, 0.01], [-0.01, 0.04, 0.03]]])  # 6 markers
    T = random_poses(rng, n)
    fit = anatomy.fit_cluster(ref, seen_by(T, ref) + rng.normal(0.0, sd, (n, len(ref), 3)))
    # 3M coordinates, 6 fitted: E[rms^2] = sd^2 (3M - 6) / M
    M = len(ref)
    assert np.mean(fit.rms ** 2) == pytest.approx(sd ** 2 * (3 * M - 6) / M, rel=0.05)
    # and the poses are close: the position error of the cluster centre ~ sd / sqrt(M)
    centre = ref.mean(axis=0)
    err = np.linalg.norm(apply_each(fit.T, centre) - apply_each(T, centre), axis=1)
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(sd * math.sqrt(3 / M), rel=0.1)


def apply_each(T, p):
    return np.einsum('nij,j->ni', T[:, :3, :3], p) + T[:, :3, 3]


def test_fit_cluster_never_returns_a_reflection():
    rng = np.random.default_rng(5)
    T = random_poses(rng, 200)
    planar = np.array([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.01, 0.03, 0.0],
                       [-0.02, 0.02, 0.0]])
    fit = anatomy.fit_cluster(planar, seen_by(T, planar))
    np.testing.assert_allclose(np.linalg.det(fit.T[:, :3, :3]), 1.0, atol=1e-12)
    np.testing.assert_allclose(fit.T, T, atol=1e-9)  # unique for 4 non-collinear points
    # three markers of a tree are always planar
    three = anatomy.fit_cluster(CLUSTER[:3], seen_by(T, CLUSTER[:3]))
    np.testing.assert_allclose(np.linalg.det(three.T[:, :3, :3]), 1.0, atol=1e-12)
    np.testing.assert_allclose(three.T, T, atol=1e-9)
    # a mirror image of a 3-D cluster cannot be fitted: a rotation and a clear residual
    mirrored = seen_by(T, CLUSTER * [-1, 1, 1])
    fit = anatomy.fit_cluster(CLUSTER, mirrored)
    np.testing.assert_allclose(np.linalg.det(fit.T[:, :3, :3]), 1.0, atol=1e-12)
    assert fit.rms.min() > 1e-3


def test_fit_cluster_refuses_mismatched_shapes():
    with pytest.raises(AnatomyError, match='cluster shapes differ'):
        anatomy.fit_cluster(CLUSTER, np.zeros((5, 3, 3)))
    with pytest.raises(AnatomyError, match='cluster shapes differ'):
        anatomy.fit_cluster(CLUSTER[:, :2], np.zeros((5, 4, 2)))


# --- helical axes ---------------------------------------------------------------------------

AXIS_N = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
AXIS_C = np.array([0.05, -0.02, 0.11])


def screw(angle, pitch=0.0, n=AXIS_N, c=AXIS_C):
    """Rotation by angle about the axis (n through c) and pitch * angle along it."""
    T = about(c, Rotation.from_rotvec(angle * n).as_matrix())
    T[:3, 3] += pitch * angle * n
    return T


T_START = rigid(Rotation.from_rotvec([0.3, -0.7, 0.2]).as_matrix(), [0.02, 0.1, -0.04])


def motion(angles, pitch=0.0, **kw):
    return np.stack([screw(a, pitch, **kw) @ T_START for a in angles])


def test_helical_axes_of_a_rotation_about_a_known_axis():
    steps = np.arange(0.0, 60.0, 0.7) * DEG
    axes = anatomy.helical_axes(motion(steps))
    # 86 samples 0.7 deg apart: pairs 8 samples (5.6 deg >= 5 deg) apart, 0 -> 80
    assert len(axes.angle) == 10
    np.testing.assert_allclose(axes.direction, np.broadcast_to(AXIS_N, (10, 3)), atol=1e-9)
    nearest = AXIS_C - AXIS_C @ AXIS_N * AXIS_N  # the axis point nearest the origin
    np.testing.assert_allclose(axes.point, np.broadcast_to(nearest, (10, 3)), atol=1e-9)
    np.testing.assert_allclose(anatomy.distance_to_axes(AXIS_C, axes), 0.0, atol=1e-9)
    np.testing.assert_allclose(anatomy.distance_to_axes(AXIS_C + 0.01 * AXIS_N, axes), 0.0,
                               atol=1e-9)
    off = np.cross(AXIS_N, [0.0, 0.0, 1.0])
    off *= 0.003 / np.linalg.norm(off)
    np.testing.assert_allclose(anatomy.distance_to_axes(AXIS_C + off, axes), 0.003, rtol=1e-6)
    np.testing.assert_allclose(axes.angle, 8 * 0.7 * DEG, rtol=1e-9)
    np.testing.assert_allclose(axes.translation, 0.0, atol=1e-12)
    np.testing.assert_array_equal(axes.index[:3], [[0, 8], [8, 16], [16, 24]])
    # turning back: the axis flips, the angle stays positive
    back = anatomy.helical_axes(motion(steps[::-1]))
    np.testing.assert_allclose(back.direction, -np.broadcast_to(AXIS_N, (10, 3)), atol=1e-9)


def test_helical_axes_of_a_screw_motion():
    pitch = 0.004  # m per rad along the axis
    axes = anatomy.helical_axes(motion(np.arange(0.0, 45.0, 1.3) * DEG, pitch))
    assert len(axes.angle) >= 5
    np.testing.assert_allclose(axes.translation, pitch * axes.angle, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(anatomy.distance_to_axes(AXIS_C, axes), 0.0, atol=1e-9)
    np.testing.assert_allclose(axes.direction @ AXIS_N, 1.0, atol=1e-12)


@pytest.mark.parametrize('min_deg', [2.0, 5.0, 13.0])
def test_helical_axes_respect_min_angle(min_deg):
    rng = np.random.default_rng(int(min_deg))
    # an irregular motion: varying axis and speed
    rv = np.cumsum(rng.normal(0.0, 0.6 * DEG, (400, 3)) + [0.5 * DEG, 0.0, 0.2 * DEG], axis=0)
    T = np.zeros((400, 4, 4))
    T[:, :3, :3] = Rotation.from_rotvec(rv).as_matrix()
    T[:, :3, 3] = np.cumsum(rng.normal(0.0, 1e-4, (400, 3)), axis=0)
    T[:, 3, 3] = 1.0
    axes = anatomy.helical_axes(T, min_angle=min_deg * DEG)
    assert len(axes.angle) >= 5
    assert axes.angle.min() >= min_deg * DEG
    R = T[:, :3, :3]
    for (i, j), phi in zip(axes.index, axes.angle):
        assert phi == pytest.approx(rotation_angle(R[j] @ R[i].T), abs=1e-12)
        # the first sample that far: the one before is closer
        assert rotation_angle(R[j - 1] @ R[i].T) < min_deg * DEG
    np.testing.assert_array_equal(axes.index[1:, 0], axes.index[:-1, 1])  # chained
    total = rotation_angle(R @ R[0].T).max()
    assert anatomy.helical_axes(T, min_angle=total + 1e-6).angle.size == 0


def test_helical_axes_skip_nan_poses():
    steps = np.arange(0.0, 60.0, 0.7) * DEG
    T = motion(steps)
    T[[0, 9, 30, 31]] = np.nan
    axes = anatomy.helical_axes(T)
    assert len(axes.angle) == 10
    assert not np.isin(axes.index, [0, 9, 30, 31]).any()
    assert axes.index[0, 0] == 1 and axes.index[1, 0] == 10  # 8 steps from 1, not 9
    assert axes.angle.min() >= 5 * DEG
    np.testing.assert_allclose(axes.direction @ AXIS_N, 1.0, atol=1e-12)
    np.testing.assert_allclose(anatomy.distance_to_axes(AXIS_C, axes), 0.0, atol=1e-9)
    none = anatomy.helical_axes(np.full((5, 4, 4), np.nan))
    assert none.direction.shape == (0, 3) and none.index.shape == (0, 2)


# --- pivot point and fixed centre -----------------------------------------------------------

def axes_about_one_point(c, seed=6, n=12):
    rng = np.random.default_rng(seed)
    T = np.stack([about(c, Rotation.from_rotvec(v).as_matrix()) @ T_START
                  for v in rng.normal(0.0, 0.4, (n, 3))])
    axes = anatomy.helical_axes(T)
    assert len(axes.angle) >= 8
    assert np.linalg.svd(axes.direction, compute_uv=False)[-1] > 0.3  # many directions
    return axes


def test_pivot_point_is_the_least_squares_centre():
    c = np.array([0.12, -0.05, 0.30])
    axes = axes_about_one_point(c)
    np.testing.assert_allclose(anatomy.distance_to_axes(c, axes), 0.0, atol=1e-12)
    np.testing.assert_allclose(anatomy.pivot_point(axes, rcond=1e-12), c, atol=1e-9)
    np.testing.assert_allclose(anatomy.pivot_point(axes, prior=c), c, atol=1e-9)
    with pytest.raises(AnatomyError, match='two helical axes'):
        anatomy.pivot_point(axes._replace(**{k: v[:1] for k, v in axes._asdict().items()}))


def test_pivot_point_weights_the_axes_by_their_angle():
    # two skew axes: x through the origin (turned 0.3 rad), y through (0, 0, 0.01) (0.1 rad);
    # minimising sum(angle * distance^2) puts the point at z = 0.01 * 0.1 / 0.4
    axes = anatomy.HelicalAxes(np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                               np.array([[0, 0, 0], [0, 0, 0.01]]), np.array([0.3, 0.1]),
                               np.zeros(2), np.array([[0, 1], [1, 2]]))
    np.testing.assert_allclose(anatomy.pivot_point(axes, rcond=1e-12),
                               [0.0, 0.0, 0.0025], atol=1e-15)


def test_pivot_point_of_axes_through_one_point_with_the_default_pull():
    c = np.array([0.12, -0.05, 0.30])
    axes = axes_about_one_point(c)
    np.testing.assert_allclose(anatomy.pivot_point(axes), c, atol=1e-9)


def test_pivot_point_of_a_planar_motion():
    # every axis the same line (parallel axes): along it only the prior decides
    axes = anatomy.helical_axes(motion(np.arange(0.0, 50.0, 0.9) * DEG))
    u = np.cross(AXIS_N, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    for along, aside in ((0.03, 0.0), (-0.02, 0.002)):
        prior = AXIS_C + along * AXIS_N + aside * u
        p = anatomy.pivot_point(axes, prior=prior)
        assert (p - AXIS_C) @ AXIS_N == pytest.approx(along, abs=1e-12)  # the prior's
        assert anatomy.distance_to_axes(p, axes).max() <= 2e-3 * aside + 1e-12  # on the axis
    default = anatomy.pivot_point(axes)  # prior: the mean axis point, on the axis
    np.testing.assert_allclose(default, AXIS_C - AXIS_C @ AXIS_N * AXIS_N, atol=1e-12)


def test_fixed_centre_residual():
    steps = np.arange(0.0, 40.0, 2.0) * DEG
    T = motion(steps)  # starts at T_START, not the identity
    np.testing.assert_allclose(anatomy.fixed_centre_residual(T, AXIS_C), 0.0, atol=1e-15)
    d = np.array([0.004, -0.002, 0.003])
    R_rel = T[:, :3, :3] @ T[0, :3, :3].T
    expected = np.linalg.norm((R_rel - np.eye(3)) @ d, axis=1)
    res = anatomy.fixed_centre_residual(T, AXIS_C + d)
    np.testing.assert_allclose(res, expected, rtol=1e-9, atol=1e-15)
    assert res[-1] > 1e-3
    # relative to another reference pose
    T0 = T[5]
    R_rel = T[:, :3, :3] @ T0[:3, :3].T
    np.testing.assert_allclose(anatomy.fixed_centre_residual(T, AXIS_C + d, T0),
                               np.linalg.norm((R_rel - np.eye(3)) @ d, axis=1), rtol=1e-9,
                               atol=1e-15)
    # a screw: the centre slides along the axis, the residual is that translation
    pitch = 0.005
    res = anatomy.fixed_centre_residual(motion(steps, pitch), AXIS_C)
    np.testing.assert_allclose(res, pitch * steps, rtol=1e-9, atol=1e-15)


def test_rotation_about_keeps_its_centre_fixed():
    c = np.array([0.02, -0.01, 0.15])
    R = Rotation.from_rotvec(np.random.default_rng(3).normal(0.0, 0.5, (5, 3))).as_matrix()
    T = anatomy.rotation_about(c, R)
    np.testing.assert_allclose(T[:, :3, :3] @ c + T[:, :3, 3], np.broadcast_to(c, (5, 3)),
                               atol=1e-15)
    np.testing.assert_allclose(T, np.stack([about(c, r) for r in R]), atol=1e-15)
