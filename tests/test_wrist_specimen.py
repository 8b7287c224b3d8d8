"""The cadaver wrist specimen (hexabio_sim.specimens.wrist): its closed-form linearization against
central differences, the wrench against the module docstring's equations (built here with
scipy), restoring moments, the fitted ranges of motion (per angle and as the equilibrium
under a pure 2 N*m moment), the offset joint centre, carpal kinematics, bad files naming the
field, random cadaver specimens, and the wrist on the simulated rig."""
import copy
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
import yaml

from hexabio_control.protocol.cor import CorSetpoint
from hexabio_core.hardware import LegCommand, MODE_HOLD, MODE_POSITION, STATUS_HOLDING, STATUS_OK
import hexabio_kinematics as hk
from hexabio_sim.params import load_sim_params
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens import load_specimen, specimen_from_dict
from hexabio_sim.specimens.base import (
    displacement,
    pose_from_displacement,
    Specimen,
    SpecimenError,
)
from hexabio_sim.specimens.wrist import (
    ANGLES,
    BONES,
    carpal_angles,
    default_wrist_path,
    random_wrist_dict,
    WristSpecimen,
    WristSpecimenSpec,
)

DEG = math.pi / 180
# targets of the fit at +-2 N*m (the shipped file's comments: Crisco et al. 2011), deg,
# [negative, positive]: FE [extension, flexion], RUD [radial, ulnar], PS (project choice)
ROM_TARGET = np.array([[55.0, 55.0], [15.0, 30.0], [8.0, 8.0]])
AXIS = (2, 0, 1)  # the COR axis of each JCS angle at the neutral posture: Z, X, Y


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def valid_doc(rig):
    """The shipped file as a clean document (validated, all numbers floats)."""
    return load_specimen(rig, default_wrist_path()).spec.model_dump()


@pytest.fixture(scope='module')
def spec(rig):
    return load_specimen(rig, default_wrist_path())


def edited(doc, path, value):
    """A deep copy of doc with the dotted path set to value (KeyError: deleted)."""
    doc = copy.deepcopy(doc)
    *parents, last = path.split('.')
    node = doc
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if isinstance(node, list):
        last = int(last)
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return doc


def rot_pose(s, rotvec, point=(0.0, 0.0, 0.0)):
    """COR pose of a rotation rotvec (COR axes) about point (COR axes, m) from neutral."""
    R = Rotation.from_rotvec(rotvec).as_matrix()
    p = np.asarray(point, dtype=float)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p - R @ p
    return s.T_base_neutral @ T


# --- the default file; the linearization ------------------------------------------------

def test_default_file_loads_as_a_wrist_specimen(rig, spec):
    assert isinstance(spec, WristSpecimen)
    assert spec.name == 'cadaver-wrist-default'
    np.testing.assert_allclose(spec.T_base_neutral, rig.T_home @ rig.T_platform_cor)
    np.testing.assert_allclose(spec.spec.centre_offset, [0.0, 0.002, 0.0])
    # undeformed at neutral (mount_angles zero): no wrench, whatever the centre offset
    np.testing.assert_allclose(spec.wrench(spec.T_base_neutral, np.zeros(6)), 0.0, atol=1e-12)
    c, K, D = spec.linearization(spec.T_base_neutral, np.zeros(6))
    np.testing.assert_allclose(c, 0.0, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(0.5 * (K + K.T)) > 0)  # stable at neutral
    np.testing.assert_allclose(D, D.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(D) > -1e-12)
    spec.advance(spec.T_base_neutral, np.zeros(6), 1e-3)  # stateless: both are no-ops
    spec.reset()


POSES = {  # [u (m); rotvec (rad)] in COR axes, away from the kinks at theta_i = 0
    'flexion_ulnar': [3e-4, -2e-4, 1e-4, 0.2, 0.15, 0.5],
    'extension_radial': [-2e-4, 4e-4, -3e-4, -0.1, -0.05, -0.7],
    'near_rom': [1e-4, 1e-4, 1e-4, 0.45, 0.1, 0.9],
    'small': [1e-5, -2e-5, 3e-5, 0.01, -0.02, 0.03],
}
TWIST = np.array([2e-3, -1e-3, 3e-3, 0.2, -0.3, 0.5])
MOUNTED = {'mount_angles': [0.2, -0.1, 0.05], 'centre_offset': [0.003, -0.004, 0.002]}


def _assert_linearizations_agree(s, delta, V):
    T = pose_from_displacement(s.T_base_neutral, delta)
    c, K, D = s.linearization(T, V)
    c_fd, K_fd, D_fd = Specimen.linearization(s, T, V)  # the base class's differences
    # mixed units: scale each entry by the geometric mean of its row's and column's
    # diagonal stiffness, so that the tolerance is relative for every block
    S = np.sqrt(np.outer(np.abs(np.diag(K)), np.abs(np.diag(K))))
    assert np.all(np.abs(K - K_fd) <= 1e-5 * np.abs(K) + 1e-6 * S), np.abs(K - K_fd) / S
    SD = np.sqrt(np.outer(np.abs(np.diag(D)), np.abs(np.diag(D))))
    assert np.all(np.abs(D - D_fd) <= 1e-5 * np.abs(D) + 1e-8 * SD)
    d = displacement(s.T_base_neutral, T)
    scale = np.abs(c - K @ d) + np.abs(K) @ np.abs(d) + 1e-9
    assert np.all(np.abs(c - c_fd) <= 1e-5 * scale), (c, c_fd)
    # the local model reproduces the wrench at the state itself
    np.testing.assert_allclose(c - K @ d - D @ V, s.wrench(T, V), rtol=1e-12, atol=1e-12)
    return c, K, D


@pytest.mark.parametrize('mounted', [False, True])
@pytest.mark.parametrize('pose', sorted(POSES))
def test_closed_form_linearization_agrees_with_central_differences(rig, valid_doc, pose,
                                                                  mounted):
    doc = copy.deepcopy(valid_doc)
    if mounted:
        doc.update(MOUNTED)
    s = specimen_from_dict(rig, doc)
    for V in (np.zeros(6), TWIST, -3 * TWIST[::-1]):
        c, K, D = _assert_linearizations_agree(s, POSES[pose], V)
    assert np.linalg.norm(c) > 0
    # the offset centre couples rotation and translation; the JCS couples the rotations
    assert abs(K[0, 5]) > 1.0 and abs(K[3, 5]) > 1e-3 and abs(D[3, 5]) > 0


def test_linearization_returns_fresh_arrays(spec):
    T1 = pose_from_displacement(spec.T_base_neutral, POSES['flexion_ulnar'])
    T2 = pose_from_displacement(spec.T_base_neutral, POSES['extension_radial'])
    c1, K1, D1 = spec.linearization(T1, TWIST)
    keep = [a.copy() for a in (c1, K1, D1)]
    spec.linearization(T2, TWIST)
    for a, b in zip((c1, K1, D1), keep):
        np.testing.assert_array_equal(a, b)


def _reference_wrench(s, doc, T, V):
    """The wrench from the module docstring's equations with scipy: JCS angles by
    as_euler('ZXY'), the rate map A (theta_dot = A w) by differences of the angles, the
    fitted moment curves from the file's ROM and end stiffness, m_rot = A^T q."""
    d = displacement(s.T_base_neutral, T)
    u, R = d[:3], Rotation.from_rotvec(d[3:]).as_matrix()
    Rm = Rotation.from_euler('ZXY', doc['mount_angles']).as_matrix()
    ang = lambda Rd: Rotation.from_matrix(Rd @ Rm).as_euler('ZXY')  # noqa: E731
    th = ang(R)
    h = 1e-6
    A = np.column_stack([(ang(R @ Rotation.from_rotvec(h * e).as_matrix())
                          - ang(R @ Rotation.from_rotvec(-h * e).as_matrix())) / (2 * h)
                         for e in np.eye(3)])
    v, w = V[:3], V[3:]
    q = np.empty(3)
    for i, a in enumerate(ANGLES):
        ax = doc['angles'][a]
        j = int(th[i] >= 0)
        rom, kend, k0 = ax['range_of_motion'][j], ax['end_stiffness'][j], ax['neutral_stiffness']
        Mr = doc['reference_moment']
        # solve x e^x / (e^x - 1) = (kend - k0) rom / (Mr - k0 rom) by bisection
        r, lo, hi = (kend - k0) * rom / (Mr - k0 * rom), 1e-9, 100.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if mid / (1 - math.exp(-mid)) < r else (lo, mid)
        x = 0.5 * (lo + hi)
        Aamp, tref = (Mr - k0 * rom) / math.expm1(x), rom / x
        M = k0 * th[i] + math.copysign(Aamp * math.expm1(abs(th[i]) / tref), th[i])
        q[i] = -(M + ax['damping'] * (A @ w)[i])
    c0 = np.asarray(doc['centre_offset'])
    uc = u + (R - np.eye(3)) @ c0
    fn = (-np.asarray(doc['translational_stiffness']) * uc
          - np.asarray(doc['translational_damping']) * (R @ (v + np.cross(w, c0))))
    fb = R.T @ fn
    return np.r_[fb, A.T @ q + np.cross(c0, fb)]


@pytest.mark.parametrize('pose', sorted(POSES))
def test_wrench_follows_the_documented_model(rig, valid_doc, pose):
    doc = dict(copy.deepcopy(valid_doc), **MOUNTED)
    s = specimen_from_dict(rig, doc)
    T = pose_from_displacement(s.T_base_neutral, POSES[pose])
    for V in (np.zeros(6), TWIST):
        ref = _reference_wrench(s, doc, T, V)
        np.testing.assert_allclose(s.wrench(T, V), ref, rtol=1e-6,
                                   atol=1e-6 * np.abs(ref).max())


def test_moment_vector_is_the_generalized_force_of_the_jcs_moments(rig, valid_doc):
    """m_rot . w = sum_i q_i theta_dot_i (power), zero offset and damping: the elastic
    moments derive from the potential sum_i int M_i, so m_rot . w = -dU/dt."""
    doc = dict(copy.deepcopy(valid_doc), centre_offset=[0.0, 0.0, 0.0],
               mount_angles=[0.3, 0.1, -0.1])
    s = specimen_from_dict(rig, doc)
    rng = np.random.default_rng(3)
    for _ in range(5):
        rv = rng.uniform(-0.5, 0.5, 3)
        T = rot_pose(s, rv)
        w = rng.normal(size=3)
        h = 1e-6

        def energy(Tx):  # U = sum_i int_0^theta_i M_i
            th = s.wrist_angles(Tx)
            return sum(np.trapezoid(s.elastic_moment(i, np.linspace(0, th[i], 2001)),
                                    np.linspace(0, th[i], 2001)) for i in range(3))
        step = lambda e: T @ np.block([[Rotation.from_rotvec(e * h * w).as_matrix(),  # noqa
                                        np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]])
        dU = (energy(step(1)) - energy(step(-1))) / (2 * h)
        m = s.wrench(T, np.zeros(6))[3:]
        assert m @ w == pytest.approx(-dU, rel=1e-4, abs=1e-6)


def test_wrist_angles_are_the_isb_jcs(spec):
    """Pure rotations about the COR axes at neutral: Z flexion, X ulnar deviation, Y PS."""
    for i, ax in enumerate(AXIS):
        for a in (-0.4, 0.3):
            th = spec.wrist_angles(rot_pose(spec, a * np.eye(3)[ax]))
            np.testing.assert_allclose(th, a * np.eye(3)[i], atol=1e-12)
    # a volar (+X) hand movement is flexion, towards ulnar (-Z) ulnar deviation: the hand
    # points distally (-Y)
    hand = np.array([0.0, -1.0, 0.0])
    assert (Rotation.from_rotvec([0, 0, 0.3]).as_matrix() @ hand)[0] > 0
    assert (Rotation.from_rotvec([0.3, 0, 0]).as_matrix() @ hand)[2] < 0
    # stacks
    T = np.stack([rot_pose(spec, [0.1, 0.2, 0.3]), spec.T_base_neutral])
    assert spec.wrist_angles(T).shape == (2, 3)


# --- moments and range of motion -----------------------------------------------------------

@pytest.mark.parametrize('angle', range(3))
def test_moments_restore_towards_neutral(spec, angle):
    for a in (-0.6, -0.2, -0.02, 0.02, 0.2, 0.6):
        rv = a * np.eye(3)[AXIS[angle]]
        w = spec.wrench(rot_pose(spec, rv, spec.spec.centre_offset), np.zeros(6))
        assert w[3 + AXIS[angle]] * a < 0, (a, w)
        np.testing.assert_allclose(w[:3], 0.0, atol=1e-9)  # about the specimen's centre
    # damping resists the rate
    V = np.zeros(6)
    V[3 + AXIS[angle]] = 1.0
    assert spec.wrench(spec.T_base_neutral, V)[3 + AXIS[angle]] < 0


def test_mounting_posture_loads_the_neutral(rig, valid_doc):
    s = specimen_from_dict(rig, edited(valid_doc, 'mount_angles', [20 * DEG, 0.0, 0.0]))
    w = s.wrench(s.T_base_neutral, np.zeros(6))
    assert w[5] == pytest.approx(-s.elastic_moment(0, 20 * DEG), rel=1e-9)
    np.testing.assert_allclose(s.wrist_angles(s.T_base_neutral), [20 * DEG, 0, 0], atol=1e-12)


def test_fitted_ranges_of_motion_at_two_newton_metres(spec):
    rom = np.degrees(spec.rom_at(2.0))
    np.testing.assert_allclose(rom, ROM_TARGET, atol=0.5)
    assert rom[0].sum() == pytest.approx(110.0, abs=1.0)  # Crisco 2011: max 111.5 +- 10.2
    assert np.all(np.degrees(spec.rom_at(1.0)) < rom)
    # the stiffness at the ROM ends, N*m/deg: FE and RUD within Crisco's 0.15-0.40, RUD
    # stiffer than FE, PS the stiffest; a neutral zone of ~0 moment in the centre
    h = 1e-6
    k_end = np.array([[(spec.elastic_moment(i, s * (r + h)) - spec.elastic_moment(
        i, s * (r - h))) / (2 * h) * s for s, r in zip((-1, 1), spec.rom_at(2.0)[i])]
        for i in range(3)]) * DEG
    assert np.all((0.15 <= k_end[:2]) & (k_end[:2] <= 0.40)), k_end
    assert k_end[1].mean() > k_end[0].mean() and k_end[2].min() > k_end[1].max()
    assert abs(spec.elastic_moment(0, 20 * DEG)) < 0.15
    assert abs(spec.elastic_moment(0, -20 * DEG)) < 0.15
    # monotone and odd in sign
    t = np.linspace(-1.2, 1.2, 241)
    assert np.all(np.diff(spec.elastic_moment(0, t)) > 0)


def _equilibrium(s, load, steps=40, iterations=6):
    """delta (6,) at which the wrench balances load (6,) applied by the platform, all six
    coordinates free: Newton on the closed-form linearization, the load ramped."""
    d = np.zeros(6)
    for k in range(1, steps + 1):
        for _ in range(iterations):
            c, K, _ = s.linearization(pose_from_displacement(s.T_base_neutral, d), np.zeros(6))
            d = np.linalg.solve(K, c + load * k / steps)
    T = pose_from_displacement(s.T_base_neutral, d)
    np.testing.assert_allclose(s.wrench(T, np.zeros(6)), -load, atol=1e-6)
    return d, T


@pytest.mark.parametrize('angle', range(3))
def test_pure_moment_reaches_the_fitted_rom(spec, angle):
    """The whole model (JCS map, offset centre, translation free) under a pure +-2 N*m
    moment about the angle's COR axis reaches the file's ROM in that angle only."""
    for j, sign in enumerate((-1.0, 1.0)):
        load = np.zeros(6)
        load[3 + AXIS[angle]] = sign * 2.0
        d, T = _equilibrium(spec, load)
        th = np.degrees(spec.wrist_angles(T))
        assert th[angle] == pytest.approx(sign * ROM_TARGET[angle, j], abs=1.0)
        assert np.all(np.abs(np.delete(th, angle)) < 1e-6)
        assert np.linalg.norm(d[:3]) < 2e-3  # the 2 mm offset centre swings with the hand


# --- the offset joint centre --------------------------------------------------------------

def test_rotation_about_the_specimen_centre_gives_no_force(rig, valid_doc):
    off = np.array([0.0, 0.005, 0.0])
    s = specimen_from_dict(rig, edited(valid_doc, 'centre_offset', off.tolist()))
    k = np.asarray(valid_doc['translational_stiffness'])
    for ax in range(3):
        a = 10 * DEG
        rv = a * np.eye(3)[ax]
        w = s.wrench(rot_pose(s, rv, off), np.zeros(6))
        np.testing.assert_allclose(w[:3], 0.0, atol=1e-9)
        # about the rig COR, 5 mm from the centre: the centre moves by ~|c| a
        w = s.wrench(rot_pose(s, rv), np.zeros(6))
        R = Rotation.from_rotvec(rv).as_matrix()
        uc = (R - np.eye(3)) @ off
        np.testing.assert_allclose(w[:3], R.T @ (-k * uc), rtol=1e-9)
        if ax != 1:  # rotating about Y does not move a point on Y
            assert np.linalg.norm(w[:3]) == pytest.approx(
                k[2 - ax] * 0.005 * a, rel=0.1)  # X rotation moves it along Z, Z along X
            # the force acts at the centre: its moment about the rig COR adds r x f
            m0 = specimen_from_dict(rig, valid_doc | {'centre_offset': [0, 0, 0]}).wrench(
                rot_pose(s, rv), np.zeros(6))[3:]
            np.testing.assert_allclose(w[3:] - m0, np.cross(off, w[:3]), rtol=1e-9,
                                       atol=1e-12)
        else:
            np.testing.assert_allclose(w[:3], 0.0, atol=1e-9)


# --- carpal kinematics --------------------------------------------------------------------

def test_carpal_angles_follow_the_configured_ratios(spec):
    rng = np.random.default_rng(0)
    th = rng.uniform([-55, -15, -8], [55, 30, 8], (200, 3)) * DEG
    out = spec.carpal_angles(th)
    assert set(out) == set(BONES)
    np.testing.assert_array_equal(out['MET'], th)  # the wrist angle itself
    for b in BONES:
        assert out[b].shape == (200, 3)
    single = spec.carpal_angles(th[7])
    for b in BONES:
        np.testing.assert_allclose(single[b], out[b][7], rtol=1e-15)
    # FE ratios in pure FE at +-40 deg: the literature ranges
    ranges = {'SCA': (0.7, 0.9), 'LUN': (0.5, 0.6), 'TRI': (0.55, 0.65), 'CAP': (0.95, 1.0)}
    for a in (-40 * DEG, 40 * DEG):
        fe = spec.carpal_angles([a, 0.0, 0.0])
        for b, (lo, hi) in ranges.items():
            assert lo <= fe[b][0] / a <= hi, (b, a, fe[b][0] / a)
            np.testing.assert_allclose(fe[b][1:], 0.0, atol=1e-15)
    # RUD ratios: proximal row 0.3-0.5, capitate ~0.9
    for a in (-15 * DEG, 25 * DEG):
        r = spec.carpal_angles([0.0, a, 0.0])
        for b in ('SCA', 'LUN', 'TRI'):
            assert 0.3 <= r[b][1] / a <= 0.5 + 0.05
        assert 0.85 <= r['CAP'][1] / a <= 0.95
    # coupling: the proximal row flexes in radial and extends in ulnar deviation
    rad, uln = spec.carpal_angles([0.0, -15 * DEG, 0.0]), spec.carpal_angles([0.0, 25 * DEG, 0])
    for b in ('SCA', 'LUN', 'TRI'):
        assert rad[b][0] > 1 * DEG and uln[b][0] < -1 * DEG
    assert rad['CAP'][0] == 0.0
    # the module-level function defaults to the shipped file's bones
    for b in BONES:
        np.testing.assert_array_equal(carpal_angles(th)[b], out[b])
    with pytest.raises(ValueError, match='shape'):
        carpal_angles(np.zeros((4, 2)))


def test_carpal_nonlinearity_is_small_and_the_documented_one(spec):
    c = spec.spec.carpal.SCA
    fe = 50 * DEG
    got = spec.carpal_angles([fe, 0.0, 0.0])['SCA'][0]
    assert got == pytest.approx(c.fe_ratio[1] * fe + c.fe_quadratic * fe ** 2, rel=1e-12)
    assert 0 < abs(c.fe_quadratic * fe ** 2) < 5 * DEG


# --- bad files ---------------------------------------------------------------------------

@pytest.mark.parametrize('path, value, field', [
    ('translational_stiffness.1', -2.0e5, 'translational_stiffness.1'),
    ('translational_stiffness', [5e4, 2e5], 'translational_stiffness'),
    ('translational_damping.0', -1.0, 'translational_damping.0'),
    ('centre_offset', [0.0, 0.1, 0.0], 'centre_offset'),
    ('centre_offset.2', math.nan, 'centre_offset.2'),
    ('mount_angles.1', 1.5, 'mount_angles.1'),
    ('reference_moment', 0.0, 'reference_moment'),
    ('angles.fe.range_of_motion', [0.96], 'angles.fe.range_of_motion'),
    ('angles.rud.end_stiffness.0', 2.0, 'angles.rud.end_stiffness.0'),  # below secant
    ('angles.ps.end_stiffness.1', -1.0, 'angles.ps.end_stiffness.1'),
    ('angles.fe.neutral_stiffness', 3.0, 'angles.fe.neutral_stiffness'),  # no stiffening
    ('angles.fe.damping', 'lots', 'angles.fe.damping'),
    ('angles.ps', KeyError, 'angles.ps'),
    ('carpal.SCA.fe_ratio.1', -0.7, 'carpal.SCA.fe_ratio.1'),
    ('carpal.LUN.knob', 1.0, 'carpal.LUN.knob'),
    ('carpal.MET', {'fe_ratio': [1, 1], 'rud_ratio': [1, 1], 'ps_ratio': 1}, 'carpal.MET'),
    ('schema_version', 2, 'schema_version'),
])
def test_malformed_wrist_files_are_refused_naming_the_field(tmp_path, rig, valid_doc, path,
                                                            value, field):
    file = tmp_path / 'wrist.yaml'
    file.write_text(yaml.safe_dump(edited(valid_doc, path, value)))
    with pytest.raises(SpecimenError) as err:
        load_specimen(rig, file)
    assert field in str(err.value), str(err.value)
    assert str(file) in str(err.value)
    with pytest.raises(SpecimenError) as err:
        specimen_from_dict(rig, edited(valid_doc, path, value), 'doc')
    assert field in str(err.value), str(err.value)


# --- random specimens --------------------------------------------------------------------

def test_random_specimens_validate_and_differ(rig, valid_doc):
    base = copy.deepcopy(valid_doc)
    docs = [random_wrist_dict(np.random.default_rng(seed), base) for seed in range(8)]
    assert base == valid_doc  # not modified
    roms = []
    for doc in docs:
        s = specimen_from_dict(rig, doc, 'random')
        assert isinstance(s, WristSpecimen) and s.name == 'cadaver-wrist-default-random'
        roms.append(np.degrees(s.rom_at(2.0)))
        assert np.all(np.abs(np.subtract(doc['centre_offset'], base['centre_offset']))
                      <= 3e-3)
        for a in ANGLES:
            kf = np.divide(doc['angles'][a]['end_stiffness'], base['angles'][a]['end_stiffness'])
            assert np.all((0.6 <= kf) & (kf <= 1.6)) and kf[0] == pytest.approx(kf[1])
        for b in ('SCA', 'LUN', 'TRI', 'CAP'):
            f = np.divide(doc['carpal'][b]['fe_ratio'], base['carpal'][b]['fe_ratio'])
            assert np.all((0.85 <= f) & (f <= 1.15))
        assert doc['mount_angles'] == base['mount_angles']
    roms = np.array(roms)
    # every pair of the 8 specimens differs in ROM by more than 0.5 deg somewhere
    for i in range(8):
        for j in range(i):
            assert np.abs(roms[i] - roms[j]).max() > 0.5
    # plausible cadavers: FE total 75-150 deg, ulnar > radial on average
    assert np.all((75 < roms[:, 0].sum(axis=1)) & (roms[:, 0].sum(axis=1) < 150))
    assert roms[:, 1, 1].mean() > roms[:, 1, 0].mean()
    # reproducible per seed; default base = the shipped file
    assert random_wrist_dict(np.random.default_rng(3)) == docs[3]
    assert random_wrist_dict(np.random.default_rng(3), name='w3')['name'] == 'w3'


def test_random_specimens_stay_stiffening_over_many_seeds(rig, valid_doc):
    for seed in range(100):
        WristSpecimenSpec.model_validate(random_wrist_dict(np.random.default_rng(seed),
                                                           valid_doc))


# --- on the simulated rig ----------------------------------------------------------------

def test_sim_rig_runs_the_wrist_specimen(rig, valid_doc):
    s = specimen_from_dict(rig, edited(valid_doc, 'centre_offset', [0.001, 0.002, -0.001]))
    sim = SimRig(rig, load_sim_params(), s)
    sim.configure()
    dt = 1e-3
    state = sim.read(0.0, dt)

    def cycle(command):
        sim.write(sim.sim_time, dt, command)
        return sim.read(sim.sim_time, dt)

    for _ in range(50):
        state = cycle(LegCommand(sim.sim_time, MODE_HOLD, length=state.actuator_length))
        assert state.status == STATUS_HOLDING and state.fault == '', state.fault
    np.testing.assert_allclose(sim.true_specimen_wrench(), 0.0, atol=1e-3)
    # 0.3 s: in 0.15 s to 6 deg of flexion and 3 deg of ulnar deviation about the rig COR
    # (COR Z and X; the pose interpolated, then each cycle's leg lengths), then held (the
    # rig's translation lags by mm during the move and settles in the hold)
    target = np.array([0.0, 0.0, 0.0, 3 * DEG, 0.0, 6 * DEG])
    wrenches = []
    for k in range(300):
        sc = 0.5 - 0.5 * math.cos(math.pi * min(1.0, (k + 1) / 150))
        L = hk.inverse_kinematics(rig, CorSetpoint(rig).pose(sc * target))
        state = cycle(LegCommand(sim.sim_time, MODE_POSITION, length=L))
        assert state.status == STATUS_OK and state.fault == '', state.fault
        wrenches.append(sim.true_specimen_wrench())
    w = np.array(wrenches)
    assert np.isfinite(w).all() and np.isfinite(state.wrench_load_cell).all()
    th = np.degrees(s.wrist_angles(sim.true_specimen_pose()))
    assert 5.5 < th[0] < 6.5 and 2.5 < th[1] < 3.5, th
    T = sim.true_specimen_pose()
    expected = s.wrench(T, np.zeros(6))
    # restoring: the moment opposes the rotation (the elastic JCS moments and the offset
    # centre's force both), and the rig holds the COR within 0.1 mm of neutral
    delta = displacement(s.T_base_neutral, T)
    assert expected[3:] @ delta[3:] < -0.003 and np.abs(delta[:3]).max() < 1e-4
    # settled in the hold: the last 40 ms steady
    assert np.ptp(w[-40:], axis=0).max() < 0.05 * np.abs(w[-1]).max() + 1e-3
    np.testing.assert_allclose(sim.true_specimen_wrench(), expected, rtol=1e-2,
                               atol=2e-2 * np.abs(expected).max())
