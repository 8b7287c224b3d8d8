"""The knee specimen (hexabio_sim.specimens.knee): home equilibrium, its linear model
against finite differences, laxities against the published cadaver ranges, screw-home, the
mirrored left knee, the tray's lift-off against the rigid plate on a tensionless
foundation, random knees, bad files, and the knee in the simulated rig."""
import copy
import math

import numpy as np
import pytest

from hexabio_core.hardware import LegCommand, MODE_POSITION, STATUS_OK
import hexabio_kinematics as hk
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens import specimen_from_dict
from hexabio_sim.specimens.base import Specimen, SpecimenError
from hexabio_sim.specimens.knee import (
    _ry,
    default_knee_path,
    KneeSpecimen,
    random_knee_dict,
    read_knee_dict,
    tray_knee_path,
    tray_seat,
    TraySpec,
)


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def knee(rig):
    return specimen_from_dict(rig, read_knee_dict(), 'default knee')


def _solve(knee, flexion_deg, load):
    fl = math.radians(flexion_deg)
    guess = np.r_[_ry(fl) @ -knee._touching_offset(), 0.0, 0.0]
    return knee.equilibrium(fl, load, guess=guess)


def test_the_home_pose_is_the_knee_at_its_mount_flexion_in_equilibrium(knee):
    assert isinstance(knee, KneeSpecimen)
    flexion, varus, internal = knee.angles(knee.T_base_neutral)
    assert flexion == pytest.approx(knee.spec.mount_flexion, abs=1e-9)
    w = knee.wrench(knee.T_base_neutral, np.zeros(6))
    # the five free coordinates balance home_compression; only a flexion moment is left
    np.testing.assert_allclose(w[:3], [0.0, 0.0, -knee.spec.home_compression], atol=1e-6)
    assert abs(w[5]) < 1e-6 and abs(w[4]) < 1.0  # |flexion moment| < 1 N*m
    assert 0.0 < internal < knee.spec.screw_home  # part of the screw-home at 15 deg


def test_the_linear_model_is_the_wrench_s_derivative(knee):
    """The compiled linearisation against specimen.py's generic central differences, at a
    loaded pose away from home and a moving tibia."""
    x = _solve(knee, 20.0, [30.0, -20.0, 800.0, 2.0, 1.0, 0.5])
    T = knee.T_base_femur @ knee._pose_in_femur(math.radians(20.0), x)
    V = np.array([1e-3, -2e-3, 5e-4, 0.02, -0.01, 0.03])
    c, K, D = knee.linearization(T, V)
    c_ref, K_ref, D_ref = Specimen.linearization(knee, T, V)
    np.testing.assert_allclose(K, K_ref, rtol=1e-4, atol=1e-4 * np.abs(K_ref).max())
    np.testing.assert_allclose(D, D_ref, rtol=1e-4, atol=1e-4 * np.abs(D_ref).max())
    np.testing.assert_allclose(c, c_ref, rtol=1e-6, atol=1e-3)
    assert np.linalg.eigvalsh(0.5 * (K + K.T))[-1] > 0  # it resists


@pytest.mark.parametrize('what, axis, load, lo, hi', [
    # total laxity between +-load at 20 deg flexion under 20 N of compression, within the
    # spread of cadaver reports (Markolf et al. 1976 J Bone Joint Surg Am 58:583 measured
    # AP at +-100 N, VV at +-10 N*m and IE at +-10 N*m; IE here at +-5 N*m): mm, deg, deg
    ('anterior-posterior', 0, 100.0, 3.0, 10.0),
    ('varus-valgus', 3, 10.0, 3.0, 16.0),
    ('internal-external', 5, 5.0, 15.0, 60.0),
])
def test_laxities_at_20_degrees_are_within_the_published_ranges(knee, what, axis, load, lo,
                                                                hi):
    base = _solve(knee, 20.0, [0, 0, 20.0, 0, 0, 0])
    moved = []
    for sign in (1.0, -1.0):
        L = np.array([0, 0, 20.0, 0, 0, 0])
        L[axis] += sign * load
        moved.append(_solve(knee, 20.0, L))
    if axis == 0:  # the tibia's anterior translation in its own axes, mm
        R = _ry(math.radians(20.0))
        total = (R.T @ (moved[0][:3] - moved[1][:3]))[0] * 1e3
    else:  # the varus (b) or internal (c) angle, deg
        j = 3 if axis == 3 else 4
        total = math.degrees(moved[0][j] - moved[1][j])
        # the positive load turns it positively (the anatomical signs of a right knee)
        assert moved[0][j] > base[j] > moved[1][j]
    assert lo <= total <= hi, f'{what}: {total:.2f}'


def test_the_tibia_screws_home_internal_rotation_grows_with_flexion(knee):
    internal = [_solve(knee, f, [0, 0, 50.0, 0, 0, 0])[4] for f in (0.0, 10.0, 20.0, 30.0)]
    assert np.all(np.diff(internal) > 0), internal
    total = math.degrees(internal[-1] - internal[0])
    assert 2.0 < total < math.degrees(knee.spec.screw_home), total


def test_compression_is_carried_by_both_compartments(knee):
    x = _solve(knee, 15.0, [0, 0, 2600.0, 0, 0, 0])
    T = knee.T_base_femur @ knee._pose_in_femur(math.radians(15.0), x)
    P, F = knee.contacts(T)
    assert F[:, 2].sum() == pytest.approx(-2600.0, rel=0.02)  # ligaments carry a little
    share = F[0, 2] / F[:, 2].sum()
    assert 0.3 < share < 0.8, share  # the medial share (in vivo ~55-70 %)
    # the articular surfaces deform by about a millimetre (the tibia rises towards the
    # femur), not more
    assert 0.0003 < x[2] - _solve(knee, 15.0, [0, 0, 5.0, 0, 0, 0])[2] < 0.004


def test_a_left_knee_is_the_mirror_image_with_the_same_anatomical_signs(rig):
    right = specimen_from_dict(rig, read_knee_dict(), 'right')
    doc = read_knee_dict()
    doc['side'] = 'left'
    left = specimen_from_dict(rig, doc, 'left')
    np.testing.assert_allclose(left.angles(left.T_base_neutral),
                               right.angles(right.T_base_neutral), atol=1e-9)
    # a varus moment and an internal torque are mirrored loads: mx and mz change sign
    load = np.array([20.0, 10.0, 300.0, 3.0, 0.5, 2.0])
    mirror = load * [1, -1, 1, -1, 1, -1]
    xr, xl = _solve(right, 20.0, load), _solve(left, 20.0, mirror)
    np.testing.assert_allclose(xl * [1, -1, 1, -1, -1], xr, atol=1e-7)


def test_the_tray_lifts_off_only_when_the_load_leaves_the_footprint_s_kern():
    """A rigid plate on a tensionless Winkler foundation under a normal force N at offset e
    along its length 2a: fully seated while |e| <= a/3; beyond, the pressure is a triangle
    over 3 (a - e) from the loaded edge and the far edge lifts by (slope) x (the unloaded
    length), slope = 2N / (B (3 (a - e))^2 k)."""
    tray = TraySpec(half_length=0.024, half_width=0.037, insert_height=0.012,
                    interface_stiffness=2e10, grid=[121, 5])
    a, B, k, N = tray.half_length, 2 * tray.half_width, tray.interface_stiffness, 1000.0
    F = np.array([[0.0, 0.0, -N]])
    for e in (0.0, 0.3 * a, a / 3 - 1e-4):
        s = tray_seat(tray, np.array([[e, 0.0, 0.0]]), F)
        assert s['anterior_liftoff'] == 0.0 and s['posterior_liftoff'] == 0.0, e
    for e in (0.4 * a, 0.6 * a):
        Lc = 3 * (a - e)
        slope = 2 * N / (B * Lc * Lc * k)
        expected = slope * (2 * a - Lc)
        s = tray_seat(tray, np.array([[-e, 0.0, 0.0]]), F)  # posterior: the front lifts
        assert s['posterior_liftoff'] == 0.0
        assert s['anterior_liftoff'] == pytest.approx(expected, rel=0.03), e
        assert s['seated_fraction'] == pytest.approx(Lc / (2 * a), abs=0.02)


def test_a_posterior_push_on_the_tray_lifts_its_anterior_edge(rig):
    """The femur pushing the insert posteriorly (the tibia pushed anteriorly under it) tilts
    the tray about its posterior part: the anterior edge lifts once the push is large
    enough for the compression; more compression holds it down."""
    knee = specimen_from_dict(rig, read_knee_dict(tray_knee_path()), 'tray knee')

    def liftoff(fx, fz):
        x = _solve(knee, 15.0, [fx, 0, fz, 0, 0, 0])
        T = knee.T_base_femur @ knee._pose_in_femur(math.radians(15.0), x)
        return knee.tray_state(T)

    assert liftoff(0.0, 1000.0)['anterior_liftoff'] == 0.0
    pushed = liftoff(250.0, 1000.0)
    assert pushed['anterior_liftoff'] > 1e-6 and pushed['posterior_liftoff'] == 0.0
    assert liftoff(250.0, 2600.0)['anterior_liftoff'] < pushed['anterior_liftoff']
    assert liftoff(-250.0, 1000.0)['anterior_liftoff'] == 0.0
    with pytest.raises(ValueError, match='no tray'):
        specimen_from_dict(rig, read_knee_dict(), 'knee').tray_state(np.eye(4))


def test_random_knees_are_reproducible_valid_and_different(rig):
    a = random_knee_dict(np.random.default_rng(3), name='k3')
    b = random_knee_dict(np.random.default_rng(3), name='k3')
    c = random_knee_dict(np.random.default_rng(4), name='k4')
    assert a == b and a != c
    for doc in (a, c):
        knee = specimen_from_dict(rig, doc, doc['name'])
        assert knee.angles(knee.T_base_neutral)[0] == pytest.approx(knee.spec.mount_flexion)
        assert 'factors' in doc['description']


@pytest.mark.parametrize('edit, field', [
    (lambda d: d.pop('mount_flexion'), 'mount_flexion'),
    (lambda d: d['ligaments']['LCL'].update(stiffness=-1.0), 'ligaments.LCL.stiffness'),
    (lambda d: d['articulation']['medial'].update(shape='flat'), 'articulation.medial.shape'),
    (lambda d: d.update(ligaments={}), 'ligaments'),
])
def test_a_malformed_knee_file_names_the_field(rig, edit, field):
    doc = copy.deepcopy(read_knee_dict())
    edit(doc)
    with pytest.raises(SpecimenError, match=field.replace('.', r'\.')):
        specimen_from_dict(rig, doc, 'bad.yaml')


def test_the_knee_runs_in_the_simulated_rig(rig):
    """In the rig's physics (which uses the linear model, refreshed each 1 ms cycle): held at
    home and then 1 mm anterior, the specimen's true load is the knee's own wrench at the
    true pose, and no fault."""
    knee = specimen_from_dict(rig, read_knee_dict(default_knee_path()), 'knee')
    sim = SimRig(rig, None, knee)
    sim.configure()
    T_cor = rig.T_platform_cor
    for dx in (0.0, 1e-3):
        T = rig.T_home.copy()
        T[:3, 3] += T[:3, :3] @ (T_cor[:3, :3] @ [dx, 0.0, 0.0])
        L = hk.inverse_kinematics(rig, T)
        for _ in range(300):
            sim.write(sim.sim_time, 1e-3, LegCommand(0.0, MODE_POSITION, length=L))
            state = sim.read(sim.sim_time, 1e-3)
        assert state.status == STATUS_OK, state.fault
        w = sim.true_specimen_wrench()
        np.testing.assert_allclose(w, knee.wrench(sim.true_specimen_pose(), np.zeros(6)),
                                   atol=0.5)
    assert w[0] < -20.0  # 1 mm of anterior drawer is resisted


@pytest.mark.parametrize('side', ['right', 'left'])
def test_the_knee_s_angles_are_the_jcs_angles(rig, side):
    """The compiled model's flexion, varus and internal rotation (its passive terms) are
    hexabio_biomech.jcs's, for the tibia (COR frame) against the fixed femur."""
    from hexabio_biomech.jcs import jcs_coordinates
    doc = read_knee_dict()
    doc['side'] = side
    knee = specimen_from_dict(rig, doc, side)
    s = 1.0 if side == 'right' else -1.0
    x = _solve(knee, 25.0, [10.0, 5.0 * s, 400.0, 2.0 * s, 0.0, 1.5 * s])
    T = knee.T_base_femur @ knee._pose_in_femur(math.radians(25.0), x)
    np.testing.assert_allclose(knee.angles(T), jcs_coordinates(knee.T_base_femur, T, side)[3:],
                               atol=1e-12)
