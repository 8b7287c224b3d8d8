"""The knee's Grood & Suntay joint coordinate system (hexabio_biomech.jcs): femoral and
tibial frames from landmarks of a right knee and of its mirror image (a left knee), missing
and degenerate landmarks, coordinates of relative poses built independently (scipy's
intrinsic Y-X-Z angles, translations in the JCS basis) and of hand-checked motions whose
anatomical signs are read off the moved landmarks, round trips, the rate matrix against
finite differences, and the loads: their signs and what virtual power makes exact."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hexabio_biomech import jcs
from hexabio_biomech.anatomy import AnatomyError, mirror

from helpers.rotations import Rx, Ry, Rz

DEG = math.pi / 180
SIDES = ('right', 'left')
# A right knee in its own femoral frame (x anterior, y left = medial, z proximal), m. The
# landmarks are placed so that the frames they define are exactly the identity (femur) and
# a pure 0.02 m distal offset (tibia): FLE-FME and TLC-TMC in the y-z plane, FHC on +z,
# the malleoli's midpoint on the tibia's -z.
FEMUR_LOCAL = {'FHC': [0.0, 0.0, 0.42], 'FLE': [0.0, -0.041, -0.003],
               'FME': [0.0, 0.041, 0.003]}
TIBIA_LOCAL = {'TLC': [0.0, -0.037, 0.002], 'TMC': [0.0, 0.037, -0.002],
               'LM': [0.004, -0.032, -0.38], 'MM': [-0.004, 0.032, -0.38]}
ANKLE = np.array([0.0, 0.0, -0.38])       # tibial frame: the malleoli's midpoint
TUBEROSITY = np.array([0.035, 0.0, -0.04])  # tibial frame: the tibial tuberosity
REST = 0.02  # m: the tibial origin (plateau) below the femoral one (epicondyles)


def rigid(R=np.eye(3), p=np.zeros(3)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def apply(T, p):
    return np.asarray(p, dtype=float) @ T[..., :3, :3].T + T[..., :3, 3]


def random_pose(rng):
    return rigid(Rotation.random(random_state=rng).as_matrix(), rng.normal(scale=0.3, size=3))


LAB = random_pose(np.random.default_rng(7))  # the femur in an arbitrary lab (the digitiser)


def knee(T_femur_tibia, side='right', lab=LAB):
    """(T_lab_femur, T_lab_tibia) built from digitised landmarks: the right knee's landmarks
    with the tibia at T_femur_tibia, moved into the lab; side 'left' mirrors them all
    (anatomy.mirror: through the lab's y-z plane) into a left knee doing the same motion."""
    lm = {k: apply(lab, v) for k, v in FEMUR_LOCAL.items()}
    lm.update({k: apply(lab @ T_femur_tibia, v) for k, v in TIBIA_LOCAL.items()})
    if side == 'left':
        lm = mirror(lm)
    return jcs.femur_frame(lm, side), jcs.tibia_frame(lm, side)


def rest(R=np.eye(3), p=np.zeros(3)):
    """The tibia in the femur: at rest, then turned by R about the tibial origin and moved
    by p (femoral axes)."""
    return rigid(R, np.array([0.0, 0.0, -REST]) + p)


def ankle_in_femur(T_femur_tibia):
    return apply(T_femur_tibia, ANKLE)


def assert_frame(T):
    R = T[..., :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(T[..., 3, :], np.broadcast_to([0, 0, 0, 1.0],
                                                                T[..., 3, :].shape))


def independent_pose(T_f, S, angles):
    """Tibial pose from intrinsic Y-X'-Z'' angles (scipy) and H = S1 e1 + S2 e2 + S3 e3, the
    axes e1 = femoral y, e2 = femoral x turned by the flexion about e1, e3 = tibial z."""
    R_t = T_f[:3, :3] @ Rotation.from_euler('YXZ', angles).as_matrix()
    e1 = T_f[:3, 1]
    e2 = T_f[:3, :3] @ Rotation.from_euler('Y', angles[0]).apply([1.0, 0.0, 0.0])
    e3 = R_t[:, 2]
    return rigid(R_t, T_f[:3, 3] + S[0] * e1 + S[1] * e2 + S[2] * e3)


def random_q(rng, n=None):
    size = (6,) if n is None else (n, 6)
    q = rng.uniform(-1.0, 1.0, size=size)
    q[..., :3] *= 0.03
    q[..., 3] *= math.pi * 0.99
    q[..., 4] *= 1.3  # |varus| < pi / 2
    q[..., 5] *= math.pi * 0.99
    return q


# --- frames ---------------------------------------------------------------------------


def test_frames_of_a_right_knee_are_its_anatomical_axes():
    """Generic landmarks (no axis exactly along the lab's): origins at the midpoints, z to
    FHC (femur) and from the malleoli (tibia), y in the plane of z and the medio-lateral
    line towards the medial landmark (left on a right knee), x anterior, right-handed."""
    lm = {'FHC': [0.03, 0.05, 0.43], 'FLE': [0.006, -0.044, 0.001],
          'FME': [-0.004, 0.039, 0.004], 'TLC': [0.002, -0.036, -0.021],
          'TMC': [-0.003, 0.038, -0.018], 'LM': [-0.012, -0.036, -0.41],
          'MM': [0.006, 0.031, -0.395]}
    lab = {k: apply(LAB, v) for k, v in lm.items()}
    Tf, Tt = jcs.femur_frame(lab, 'right'), jcs.tibia_frame(lab, 'right')
    for T in (Tf, Tt):
        assert_frame(T)
    P = {k: np.array(v) for k, v in lab.items()}
    for T, origin, z_to, line in (
            (Tf, (P['FLE'] + P['FME']) / 2, P['FHC'], P['FME'] - P['FLE']),
            (Tt, (P['TLC'] + P['TMC']) / 2, None, P['TMC'] - P['TLC'])):
        x, y, z = T[:3, 0], T[:3, 1], T[:3, 2]
        np.testing.assert_allclose(T[:3, 3], origin, atol=1e-15)
        if z_to is None:
            z_to = origin + (origin - (P['LM'] + P['MM']) / 2)
        u = (z_to - origin) / np.linalg.norm(z_to - origin)
        np.testing.assert_allclose(z, u, atol=1e-12)
        assert abs(y @ np.cross(z, line)) < 1e-12  # y in the plane of z and the line
        perpendicular = line - (line @ u) * u     # ... towards the medial landmark
        np.testing.assert_allclose(y, perpendicular / np.linalg.norm(perpendicular),
                                   atol=1e-12)
        np.testing.assert_allclose(x, np.cross(y, z), atol=1e-15)
        assert x @ (LAB[:3, :3] @ [1.0, 0.0, 0.0]) > 0.95  # anterior
        assert y @ (LAB[:3, :3] @ [0.0, 1.0, 0.0]) > 0.95  # left (medial)


@pytest.mark.parametrize('which', ['femur', 'tibia'])
def test_a_left_knee_is_the_mirror_image_of_the_right_one(which):
    """Mirrored landmarks read as a left knee: a right-handed frame again, y to the subject's
    left (lateral now), the landmarks' coordinates in it those of the right knee with y
    negated; read as a right knee (the wrong side) y would point right."""
    rng = np.random.default_rng(3)
    T_ft = rest(Rotation.random(random_state=rng).as_matrix(), rng.normal(scale=0.01, size=3))
    lm = {k: apply(LAB, v) for k, v in FEMUR_LOCAL.items()}
    lm.update({k: apply(LAB @ T_ft, v) for k, v in TIBIA_LOCAL.items()})
    frame = jcs.femur_frame if which == 'femur' else jcs.tibia_frame
    names = jcs.FEMUR_LANDMARKS if which == 'femur' else jcs.TIBIA_LANDMARKS
    T_r = frame(lm, 'right')
    left = mirror(lm)
    T_l = frame(left, 'left')
    assert_frame(T_l)
    D = np.diag([1.0, -1.0, 1.0])
    for name in names:
        local_r = np.linalg.solve(T_r[:3, :3], np.asarray(lm[name]) - T_r[:3, 3])
        local_l = np.linalg.solve(T_l[:3, :3], left[name] - T_l[:3, 3])
        np.testing.assert_allclose(local_l, D @ local_r, atol=1e-12, err_msg=name)
    lateral, medial = ('FLE', 'FME') if which == 'femur' else ('TLC', 'TMC')
    assert T_l[:3, 1] @ (left[lateral] - left[medial]) > 0  # y to the left: lateral
    assert T_r[:3, 1] @ (np.asarray(lm[medial]) - lm[lateral]) > 0
    T_wrong = frame(left, 'right')
    np.testing.assert_allclose(T_wrong[:3, 1], -T_l[:3, 1], atol=1e-12)


def test_frames_of_stacked_landmarks_are_the_frames_of_each_sample():
    rng = np.random.default_rng(5)
    poses = [random_pose(rng) for _ in range(4)]
    lm = {k: np.array([apply(T, v) for T in poses]) for k, v in
          {**FEMUR_LOCAL, **TIBIA_LOCAL}.items()}
    for frame in (jcs.femur_frame, jcs.tibia_frame):
        for side in SIDES:
            T = frame(lm, side)
            assert T.shape == (4, 4, 4)
            for i in range(4):
                np.testing.assert_allclose(
                    T[i], frame({k: v[i] for k, v in lm.items()}, side), atol=1e-15)
    # the landmarks were placed so that the femoral frame is the pose they were moved by
    np.testing.assert_allclose(jcs.femur_frame(lm, 'right'), np.array(poses), atol=1e-12)


def _landmarks():
    return {k: np.array(v, dtype=float) for k, v in {**FEMUR_LOCAL, **TIBIA_LOCAL}.items()}


@pytest.mark.parametrize('change, frame, pattern', [
    (lambda lm: lm.pop('FHC'), jcs.femur_frame, "'FHC' missing"),
    (lambda lm: lm.pop('FME'), jcs.femur_frame, "'FME' missing"),
    (lambda lm: lm.pop('MM'), jcs.tibia_frame, "'MM' missing"),
    (lambda lm: lm.update(FLE=[0.0, 0.041, 0.003]), jcs.femur_frame, 'FLE-FME'),
    (lambda lm: lm.update(FHC=[0.0, 0.0, 0.0]), jcs.femur_frame, 'FHC'),
    (lambda lm: lm.update(FHC=[0.0, 0.41, 0.03]), jcs.femur_frame, 'y axis.*FLE-FME'),
    (lambda lm: lm.update(TLC=[0.0, 0.037, -0.002]), jcs.tibia_frame, 'TLC-TMC'),
    (lambda lm: lm.update(LM=[0.0, -0.03, 0.0], MM=[0.0, 0.03, 0.0]), jcs.tibia_frame,
     'LM-MM'),
    (lambda lm: lm.update(TLC=[0.0, 0.0, 0.05], TMC=[0.0, 0.0, -0.05]),
     jcs.tibia_frame, 'y axis.*TLC-TMC'),
    (lambda lm: lm.update(FHC=[0.0, 0.0]), jcs.femur_frame, "'FHC' must have 3"),
])
def test_missing_or_degenerate_landmarks_are_named(change, frame, pattern):
    lm = _landmarks()
    frame(lm, 'right')  # the unchanged landmarks are fine
    change(lm)
    with pytest.raises(AnatomyError, match=pattern):
        frame(lm, 'right')


@pytest.mark.parametrize('side', ['up', 'Right', None, 1])
def test_an_unknown_side_is_refused_by_name(side):
    T = np.eye(4)
    assert issubclass(AnatomyError, ValueError)
    calls = [lambda: jcs.femur_frame(_landmarks(), side),
             lambda: jcs.tibia_frame(_landmarks(), side),
             lambda: jcs.jcs_coordinates(T, T, side),
             lambda: jcs.tibia_pose_from_jcs(T, np.zeros(6), side),
             lambda: jcs.jcs_loads(T, T, np.zeros(6), side),
             lambda: jcs.wrench_from_jcs_loads(T, T, np.zeros(6), side),
             lambda: jcs.jcs_rate_matrix(T, T, side),
             lambda: jcs.twist_from_jcs_rates(T, T, np.zeros(6), side)]
    for call in calls:
        with pytest.raises(ValueError, match='side'):
            call()


# --- coordinates ----------------------------------------------------------------------


def test_coordinates_of_independently_built_poses_on_both_sides():
    """Right knee: the pose from scipy's intrinsic YXZ angles and the JCS-basis translation
    gives [S1, S2, -S3, flexion, b, c]. The same relative pose built from landmarks and
    mirrored into a left knee gives the same anatomical coordinates."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        T_f = random_pose(rng)
        S = rng.normal(scale=0.02, size=3)
        angles = [rng.uniform(-3.1, 3.1), rng.uniform(-1.4, 1.4), rng.uniform(-3.1, 3.1)]
        T_t = independent_pose(T_f, S, angles)
        expected = [S[0], S[1], -S[2], *angles]
        np.testing.assert_allclose(jcs.jcs_coordinates(T_f, T_t, 'right'), expected,
                                   atol=1e-12)
        T_ft = np.linalg.solve(T_f, T_t)  # the same motion, digitised and mirrored
        for side in SIDES:
            np.testing.assert_allclose(jcs.jcs_coordinates(*knee(T_ft, side), side), expected,
                                       atol=1e-12, err_msg=side)


def test_stacked_coordinates_are_those_of_each_pose():
    rng = np.random.default_rng(12)
    T_f = np.array([random_pose(rng) for _ in range(6)])
    q = random_q(rng, 6)
    for side in SIDES:
        T_t = np.array([jcs.tibia_pose_from_jcs(a, b, side) for a, b in zip(T_f, q)])
        one = np.array([jcs.jcs_coordinates(a, b, side) for a, b in zip(T_f, T_t)])
        np.testing.assert_allclose(jcs.jcs_coordinates(T_f, T_t, side), one, atol=1e-14)
        fixed = np.array([jcs.jcs_coordinates(T_f[0], b, side) for b in T_t])
        np.testing.assert_allclose(jcs.jcs_coordinates(T_f[0], T_t, side), fixed, atol=1e-14)
        assert jcs.jcs_coordinates(T_f[0], T_t, side).shape == (6, 6)


def test_hand_checked_motions_of_a_right_knee():
    Tf = np.eye(4)
    np.testing.assert_allclose(jcs.jcs_coordinates(Tf, rest()), [0, 0, REST, 0, 0, 0],
                               atol=1e-15)
    # 30 deg of flexion about the epicondylar axis: the ankle moves posteriorly (-x)
    T = rigid(Ry(30 * DEG)) @ rest()
    assert ankle_in_femur(T)[0] < -0.1
    np.testing.assert_allclose(jcs.jcs_coordinates(Tf, T), [0, 0, REST, 0.5235987755982988,
                                                            0, 0], atol=1e-12)
    # the tibia 5 mm anterior at 0 deg: an anterior drawer
    np.testing.assert_allclose(jcs.jcs_coordinates(Tf, rest(p=[0.005, 0, 0])),
                               [0, 0.005, REST, 0, 0, 0], atol=1e-15)
    # the tibia 3 mm medially (+y), then pulled 4 mm distally: medial shift, distraction
    np.testing.assert_allclose(jcs.jcs_coordinates(Tf, rest(p=[0, 0.003, -0.004])),
                               [0.003, 0, REST + 0.004, 0, 0, 0], atol=1e-15)


@pytest.mark.parametrize('side', SIDES)
def test_anatomical_signs_are_read_off_the_moved_landmarks(side):
    """Each motion is defined by what it does to the (right) knee's landmarks, checked
    here; the left knee is its mirror image. Both read the same positive coordinate."""
    cases = {  # coordinate index: motion of the tibia in the femur
        0: rest(p=[0.0, 0.004, 0.0]),              # medially
        1: rest(p=[0.006, 0.0, 0.0]),              # anteriorly
        2: rest(p=[0.0, 0.0, -0.003]),             # distally
        3: rigid(Ry(40 * DEG)) @ rest(),           # ankle posteriorly
        4: rigid(Rx(6 * DEG)) @ rest(),            # ankle medially
        5: rest(Rz(12 * DEG)),                     # tuberosity medially
    }
    base = ankle_in_femur(rest())
    assert ankle_in_femur(cases[3])[0] < base[0] - 0.1      # posterior
    assert ankle_in_femur(cases[4])[1] > base[1] + 0.03     # medial on a right knee
    assert apply(cases[5], TUBEROSITY)[1] > 0.005           # medial
    expected = np.array([0.004, 0.006, REST + 0.003, 40 * DEG, 6 * DEG, 12 * DEG])
    q0 = jcs.jcs_coordinates(*knee(rest(), side), side)
    for i, T in cases.items():
        q = jcs.jcs_coordinates(*knee(T, side), side)
        want = q0.copy()
        want[i] = expected[i]
        np.testing.assert_allclose(q, want, atol=1e-12,
                                   err_msg=f'{side} {jcs.JCS_COORDINATES[i]}')


def test_translations_are_the_non_orthogonal_components():
    """At 30 deg varus e1 . e3 = -sin(30 deg): a tibia moved along e1 alone has S3 = 0 (a
    projection on e3 would read -0.5 of it as distraction)."""
    T0 = rest(Rx(30 * DEG))
    T = T0.copy()
    T[:3, 3] += 0.01 * np.array([0.0, 1.0, 0.0])  # along e1 = femoral y
    q0, q = jcs.jcs_coordinates(np.eye(4), T0), jcs.jcs_coordinates(np.eye(4), T)
    np.testing.assert_allclose(q - q0, [0.01, 0, 0, 0, 0, 0], atol=1e-15)
    E = jcs.jcs_axes(np.eye(4), T)
    assert abs(E[:, 0] @ E[:, 2] + 0.5) < 1e-12


def test_jcs_axes():
    rng = np.random.default_rng(13)
    T_f = random_pose(rng)
    q = random_q(rng)
    T_t = jcs.tibia_pose_from_jcs(T_f, q)
    E = jcs.jcs_axes(T_f, T_t)
    np.testing.assert_allclose(np.linalg.norm(E, axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(E[:, 0], T_f[:3, 1], atol=1e-15)
    np.testing.assert_allclose(E[:, 2], T_t[:3, 2], atol=1e-15)
    c = np.cross(T_f[:3, 1], T_t[:3, 2])
    np.testing.assert_allclose(E[:, 1], c / np.linalg.norm(c), atol=1e-12)
    np.testing.assert_allclose(E[:, 1], T_f[:3, :3] @ Ry(q[3]) @ [1.0, 0, 0], atol=1e-12)
    stack = jcs.jcs_axes(T_f, np.array([T_t, T_f]))
    assert stack.shape == (2, 3, 3)
    np.testing.assert_allclose(stack[0], E, atol=1e-15)


# --- round trips ----------------------------------------------------------------------


@pytest.mark.parametrize('side', SIDES)
def test_coordinates_and_poses_round_trip(side):
    rng = np.random.default_rng(21)
    for _ in range(100):
        T_f = random_pose(rng)
        q = random_q(rng)
        T_t = jcs.tibia_pose_from_jcs(T_f, q, side)
        assert_frame(T_t)
        np.testing.assert_allclose(jcs.jcs_coordinates(T_f, T_t, side), q, atol=1e-12)
        T_any = random_pose(rng)  # any pose has coordinates that give it back
        back = jcs.tibia_pose_from_jcs(T_f, jcs.jcs_coordinates(T_f, T_any, side), side)
        np.testing.assert_allclose(back, T_any, atol=1e-12)
    T_f = np.array([random_pose(rng) for _ in range(8)])
    q = random_q(rng, 8)
    T_t = jcs.tibia_pose_from_jcs(T_f, q, side)
    assert T_t.shape == (8, 4, 4)
    np.testing.assert_allclose(jcs.jcs_coordinates(T_f, T_t, side), q, atol=1e-12)
    np.testing.assert_allclose(jcs.jcs_coordinates(T_f[0], jcs.tibia_pose_from_jcs(
        T_f[0], q, side), side), q, atol=1e-12)


@pytest.mark.parametrize('side', SIDES)
def test_loads_and_wrenches_round_trip(side):
    rng = np.random.default_rng(22)
    T_f = np.array([random_pose(rng) for _ in range(20)])
    T_t = jcs.tibia_pose_from_jcs(T_f, random_q(rng, 20), side)
    w = rng.normal(scale=[50, 50, 50, 5, 5, 5], size=(20, 6))
    loads = jcs.jcs_loads(T_f, T_t, w, side)
    np.testing.assert_allclose(jcs.wrench_from_jcs_loads(T_f, T_t, loads, side), w,
                               rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(jcs.jcs_loads(T_f, T_t, jcs.wrench_from_jcs_loads(
        T_f, T_t, w, side), side), w, rtol=1e-12, atol=1e-10)
    for i in range(3):  # single poses: the same as the stack
        np.testing.assert_allclose(jcs.jcs_loads(T_f[i], T_t[i], w[i], side), loads[i],
                                   atol=1e-12)


# --- rates ----------------------------------------------------------------------------


def _hat(V):
    X = np.zeros((4, 4))
    X[:3, :3] = [[0, -V[5], V[4]], [V[5], 0, -V[3]], [-V[4], V[3], 0]]
    X[:3, 3] = V[:3]
    return X


@pytest.mark.parametrize('side', SIDES)
def test_rate_matrix_against_finite_differences_of_a_moving_pose(side):
    """The tibia moves along a path whose body twist at t = 0 is V: its origin at
    p0 + t R0 v + t^2 a, its orientation exp(t [R0 w]) R0 (turning about base axes). The
    central difference of the coordinates is J V; also along T0 exp(t V^) (scipy expm)."""
    from scipy.linalg import expm
    rng = np.random.default_rng(31)
    for _ in range(20):
        T_f = random_pose(rng)
        T0 = jcs.tibia_pose_from_jcs(T_f, random_q(rng), side)
        V = rng.normal(size=6) * [0.05, 0.05, 0.05, 1.0, 1.0, 1.0]
        acc = rng.normal(size=3)
        R0, p0 = T0[:3, :3], T0[:3, 3]

        def path(t):
            return rigid(Rotation.from_rotvec(t * R0 @ V[3:]).as_matrix() @ R0,
                         p0 + t * R0 @ V[:3] + t * t * acc)

        J = jcs.jcs_rate_matrix(T_f, T0, side)
        h = 1e-6
        for moved in (path, lambda t: T0 @ expm(t * _hat(V))):
            fd = (jcs.jcs_coordinates(T_f, moved(h), side)
                  - jcs.jcs_coordinates(T_f, moved(-h), side)) / (2 * h)
            np.testing.assert_allclose(J @ V, fd, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize('side', SIDES)
def test_twist_from_rates_inverts_the_rate_matrix(side):
    rng = np.random.default_rng(32)
    T_f = np.array([random_pose(rng) for _ in range(10)])
    T_t = jcs.tibia_pose_from_jcs(T_f, random_q(rng, 10), side)
    qdot = rng.normal(size=(10, 6))
    J = jcs.jcs_rate_matrix(T_f, T_t, side)
    assert J.shape == (10, 6, 6)
    V = jcs.twist_from_jcs_rates(T_f, T_t, qdot, side)
    np.testing.assert_allclose(np.einsum('nij,nj->ni', J, V), qdot, atol=1e-10)
    np.testing.assert_allclose(V, np.linalg.solve(J, qdot[..., None])[..., 0], atol=1e-9)
    np.testing.assert_allclose(jcs.jcs_rate_matrix(T_f[0], T_t[0], side), J[0], atol=1e-15)
    np.testing.assert_allclose(jcs.twist_from_jcs_rates(T_f[0], T_t[0], qdot[0], side),
                               V[0], atol=1e-15)


# --- loads ----------------------------------------------------------------------------


@pytest.mark.parametrize('side', SIDES)
def test_load_signs(side):
    """At 0 deg: a force along the tibia's +x is anterior, along its -z a distraction
    force, along its +y medial on a right knee and lateral on a left one; a moment about
    the femoral y is a flexion moment at 40 deg of flexion; one about +x is a varus moment
    on a right knee (the tibia's +y, its medial side, is where it pushes the ankle)."""
    s = 1.0 if side == 'right' else -1.0
    T_f, T_t = knee(rest(), side)
    cases = [([30.0, 0, 0, 0, 0, 0], [0, 30.0, 0, 0, 0, 0]),
             ([0, 0, -40.0, 0, 0, 0], [0, 0, 40.0, 0, 0, 0]),
             ([0, 20.0, 0, 0, 0, 0], [20.0 * s, 0, 0, 0, 0, 0]),
             ([0, 0, 0, 2.0, 0, 0], [0, 0, 0, 0, 2.0 * s, 0]),
             ([0, 0, 0, 0, 0, 1.5], [0, 0, 0, 0, 0, 1.5 * s])]
    for wrench, loads in cases:
        np.testing.assert_allclose(jcs.jcs_loads(T_f, T_t, wrench, side), loads, atol=1e-12,
                                   err_msg=str(wrench))
    T_f, T_t = knee(rigid(Ry(40 * DEG)) @ rest(), side)
    m = 3.0 * (T_t[:3, :3].T @ T_f[:3, 1])  # about the femur's y, in tibial axes
    np.testing.assert_allclose(jcs.jcs_loads(T_f, T_t, np.r_[0, 0, 0, m], side),
                               [0, 0, 0, 3.0, 0, 0], atol=1e-12)


def _power_setup(rng, side):
    T_f = random_pose(rng)
    q = random_q(rng)
    q[:3] = rng.normal(scale=0.03, size=3)
    T_t = jcs.tibia_pose_from_jcs(T_f, q, side)
    return T_f, T_t, jcs.jcs_rate_matrix(T_f, T_t, side)


@pytest.mark.parametrize('side', SIDES)
def test_virtual_power_of_a_couple_and_of_a_translation_is_exact(side):
    """loads . qdot == wrench . V (qdot = J V) exactly for a pure couple (any motion) and for
    a pure translation of the tibia (any wrench): m . omega = sum (m . e_i) d(angle_i), and
    with the frames still the force's power is f . E dS."""
    rng = np.random.default_rng(41)
    for _ in range(30):
        T_f, T_t, J = _power_setup(rng, side)
        V = rng.normal(size=6)
        couple = np.r_[0, 0, 0, rng.normal(size=3)]
        assert np.isclose(jcs.jcs_loads(T_f, T_t, couple, side) @ (J @ V), couple @ V,
                          rtol=1e-10, atol=1e-12)
        wrench = rng.normal(size=6)
        V[3:] = 0.0
        assert np.isclose(jcs.jcs_loads(T_f, T_t, wrench, side) @ (J @ V), wrench @ V,
                          rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize('side', SIDES)
def test_exact_generalized_forces(side):
    """Q = J^-T wrench (virtual power): the force projections are exact for the three
    translations and m . e3 for internal rotation; flexion and varus also carry the force's
    lever, e1 . (H x f) and e2 . (S3 e3 x f). So a force with the tibia turning breaks the
    plain loads . qdot == wrench . V, by just these terms."""
    s = 1.0 if side == 'right' else -1.0
    rng = np.random.default_rng(42)
    for _ in range(30):
        T_f, T_t, J = _power_setup(rng, side)
        wrench = rng.normal(scale=[50, 50, 50, 5, 5, 5])
        loads = jcs.jcs_loads(T_f, T_t, wrench, side)
        Q = np.linalg.solve(J.T, wrench)
        np.testing.assert_allclose(Q[[0, 1, 2, 5]], loads[[0, 1, 2, 5]], rtol=1e-9,
                                   atol=1e-9)
        e1, e2, e3 = jcs.jcs_axes(T_f, T_t).T
        F = T_t[:3, :3] @ wrench[:3]
        H = T_t[:3, 3] - T_f[:3, 3]
        S3 = -jcs.jcs_coordinates(T_f, T_t, side)[2]  # distraction = -S3
        np.testing.assert_allclose(Q[3], loads[3] + e1 @ np.cross(H, F), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(Q[4], loads[4] + s * S3 * (e2 @ np.cross(e3, F)),
                                   rtol=1e-9, atol=1e-9)
        V = rng.normal(size=6)
        assert abs(loads @ (J @ V) - wrench @ V) > 1e-6  # the plain projections are not Q
        assert np.isclose(Q @ (J @ V), wrench @ V, rtol=1e-10)

