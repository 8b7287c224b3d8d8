"""Wrist motion reproduction (hexabio_control.wrist_replay): registration of synthetic
cadavers (hexabio_studies.wrist_data files) against the generator's truth and its refusals,
platform poses and protocol offsets of a registration, the assembled robot inputs (thesis
Fig 5.2), and the 'table' waveform (hexabio_control.protocol.Table) that carries them."""

import copy
from dataclasses import replace
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
import yaml

from hexabio_biomech import anatomy
from hexabio_biomech.mocap import MocapError, read_c3d, read_landmarks_csv
from hexabio_control.protocol.files import protocol_from_dict
from hexabio_control.protocol.spec import ProtocolError
from hexabio_control.wrist_replay import (
    assemble,
    cluster_names,
    protocol_dict,
    pure_motion,
    register,
    RegistrationError,
    WristCommand,
)
from hexabio_kinematics import default_rig, rig_from_dict
from hexabio_kinematics.kinematics import workspace_check_batch
from hexabio_kinematics.transforms import pose_from_xyzrpy, xyzrpy_from_pose
from hexabio_studies import wrist_data

DEG = math.pi / 180
SPECIMENS = ('specimen_01', 'specimen_02')


def angle_between(A, B):
    """deg between the rotations of two poses (or rotation matrices)."""
    A, B = np.asarray(A)[..., :3, :3], np.asarray(B)[..., :3, :3]
    return np.degrees(np.linalg.norm(Rotation.from_matrix(
        np.swapaxes(A, -1, -2) @ B).as_rotvec(), axis=-1))


def apply(T, p):
    return T[:3, :3] @ p + T[:3, 3]


# --- synthetic cadavers ---------------------------------------------------------------------

@pytest.fixture(scope='module')
def rig():
    return default_rig()


@pytest.fixture(scope='module')
def lab(rig, tmp_path_factory):
    """Two cadavers written by wrist_data and read back as a lab reads them."""
    root = tmp_path_factory.mktemp('wrist')
    wrist_data.write_cadavers(root, rig, n_specimens=2, seed=7)
    base, frame_b = read_landmarks_csv(root / 'rig' / 'rig_markers_base.csv')
    plat, frame_p = read_landmarks_csv(root / 'rig' / 'rig_markers_platform.csv')
    assert (frame_b, frame_p) == ('base', 'platform')
    static_pose = yaml.safe_load((root / 'rig' / 'static_pose.yaml').read_text())
    out = {'base': base, 'platform': plat,
           'T_static': pose_from_xyzrpy(static_pose['T_base_platform'])}
    for name in SPECIMENS:
        d = root / 'cadaver' / name
        ct, frame = read_landmarks_csv(d / 'ct_landmarks.csv')
        assert frame == 'ct'
        truth, T_lab_base = wrist_data.cadaver_from_truth(
            yaml.safe_load((d / 'truth.yaml').read_text()),
            yaml.safe_load((d / 'specimen.yaml').read_text()))
        out[name] = {'ct': ct, 'static': read_c3d(d / 'static_rig.c3d'), 'truth': truth,
                     'T_lab_base': T_lab_base}
    return out


def registered(lab, name='specimen_01', **change):
    s = lab[name]
    return register(change.get('ct', s['ct']), change.get('static', s['static']),
                    change.get('base', lab['base']), change.get('platform', lab['platform']),
                    change.get('T_base_platform', lab['T_static']))


@pytest.fixture(scope='module')
def reg(lab):
    return registered(lab)


@pytest.fixture(scope='module')
def trial_rig(reg, rig):
    """The rig of a wrist trial: home at the static capture's platform pose, its COR at the
    registered wrist centre."""
    doc = yaml.safe_load(Path(rig.source).read_text())
    doc['home_pose'] = [float(v) for v in xyzrpy_from_pose(reg.T_base_platform_static)]
    return reg.rig(rig_from_dict(doc, 'trial rig'))


@pytest.mark.parametrize('name', SPECIMENS)
def test_registration_finds_the_true_wrist(lab, name):
    r = registered(lab, name)
    cad = lab[name]['truth']
    T_bf = cad.T_base_forearm
    assert angle_between(r.T_base_forearm, T_bf) < 1.5
    assert np.linalg.norm(r.T_base_forearm[:3, 3] - T_bf[:3, 3]) < 1.5e-3  # US
    assert np.linalg.norm(r.cor_base - apply(T_bf, cad.landmarks['COR'])) < 1.5e-3
    T_ph = cad.T_platform_hand()
    assert angle_between(r.T_platform_hand, T_ph) < 1.5
    assert np.linalg.norm(r.T_platform_hand[:3, 3] - T_ph[:3, 3]) < 1.5e-3  # MC3B
    assert np.abs(r.mount_angles - cad.mount_angles).max() < 1.5 * DEG
    assert set(r.residuals) == {'base', 'platform', 'RAD', 'MET'}
    assert max(r.residuals.values()) < 1e-3
    assert r.check['platform_markers_position_mm'] < 0.1
    assert r.check['platform_markers_angle_deg'] < 0.05
    np.testing.assert_allclose(r.T_base_platform_static, cad.T_base_platform_static,
                               atol=1e-12)
    # the motion-capture frame: where the generator put it
    T_base_lab = anatomy.invert(lab[name]['T_lab_base'])
    assert angle_between(r.T_base_lab, T_base_lab) < 0.05
    assert np.linalg.norm(r.T_base_lab[:3, 3] - T_base_lab[:3, 3]) < 1e-4
    summary = r.summary()
    assert summary['mount_angles_deg'] == pytest.approx(np.degrees(r.mount_angles).tolist())


@pytest.mark.parametrize('name', ['FA_PROX', 'RS', 'US', 'MC3H', 'MC3B', 'MC2H', 'MC5H', 'COR'])
def test_registration_needs_every_ct_landmark(lab, name):
    ct = {k: v for k, v in lab['specimen_01']['ct'].items() if k != name}
    with pytest.raises(RegistrationError, match=f"CT landmark '{name}' missing"):
        registered(lab, ct=ct)


@pytest.mark.parametrize('marker', cluster_names('RAD') + cluster_names('MET'))
@pytest.mark.parametrize('direction', ['out', 'x', 'y', 'z'])
def test_a_moved_cluster_marker_is_caught_by_the_residual(lab, marker, direction):
    ct = dict(lab['specimen_01']['ct'])
    names = cluster_names(marker[:3])
    centre = np.mean([ct[n] for n in names], axis=0)
    out = ct[marker] - centre
    step = out / np.linalg.norm(out) if direction == 'out' else np.eye(3)['xyz'.index(direction)]
    ct[marker] = ct[marker] + 5e-3 * step  # 5 mm: away from the others, or any axis
    with pytest.raises(RegistrationError, match=rf'{marker[:3]} cluster: marker {marker[:3]}\d '
                       r'is \d\.\d\d mm off the rigid fit \(limit 1 mm\)'):
        registered(lab, ct=ct)


def test_a_wrong_static_pose_is_refused(lab):
    T = np.array(lab['T_static'])
    T[2, 3] += 0.02
    with pytest.raises(RegistrationError, match=r'platform markers put the platform 20\.\d\d mm'):
        registered(lab, T_base_platform=T)


@pytest.mark.parametrize('a, b', [('RAD1', 'RAD2'), ('RAD3', 'RAD4'), ('MET1', 'MET3'),
                                  ('MET2', 'MET4')])
def test_mislabelled_cluster_markers_are_caught(lab, a, b):
    static = lab['specimen_01']['static']
    labels = list(static.labels)
    i, j = labels.index(a), labels.index(b)
    labels[i], labels[j] = b, a
    with pytest.raises(RegistrationError, match=f'{a[:3]} cluster: .* off the rigid fit'):
        registered(lab, static=replace(static, labels=tuple(labels)))


@pytest.mark.parametrize('marker', ['BASE2', 'PLAT4', 'RAD3', 'MET1'])
def test_a_marker_missing_from_the_static_capture_is_named(lab, marker):
    static = lab['specimen_01']['static']
    without = static.subset([n for n in static.labels if n != marker])
    with pytest.raises((MocapError, RegistrationError), match=f"missing marker.*'{marker}'"):
        registered(lab, static=without)
    points = np.array(static.points)
    points[20:35, static.labels.index(marker)] = np.nan  # seen, with a gap
    with pytest.raises((MocapError, RegistrationError), match=f"'{marker}' not seen"):
        registered(lab, static=replace(static, points=points))


def test_a_rig_marker_missing_from_its_reference_file_is_named(lab):
    base = {k: v for k, v in lab['base'].items() if k != 'BASE3'}
    with pytest.raises(RegistrationError, match=r"rig base markers: markers \['BASE3'\]"):
        registered(lab, base=base)


# --- a registration -------------------------------------------------------------------------

def random_angles(seed, n=40, deg=(30.0, 20.0, 15.0)):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 3)) * np.array(deg) * DEG


def test_platform_poses_turn_the_hand_about_the_cor(reg):
    a0 = reg.mount_angles
    np.testing.assert_allclose(reg.platform_poses(a0), reg.T_base_platform_static, atol=1e-12)
    np.testing.assert_allclose(reg.platform_poses(np.stack([a0, a0])),
                               np.stack([reg.T_base_platform_static] * 2), atol=1e-12)
    a = random_angles(0)
    T = reg.platform_poses(a)
    assert T.shape == (40, 4, 4)
    np.testing.assert_allclose(reg.angles_from_platform(T), a, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(T[:, :3, :3]), 1.0, atol=1e-12)
    # the COR, rigid with the platform, stays where it is: a rotation about it
    cor_platform = apply(anatomy.invert(reg.T_base_platform_static), reg.cor_base)
    moved = np.einsum('nij,j->ni', T[:, :3, :3], cor_platform) + T[:, :3, 3]
    np.testing.assert_allclose(moved, np.broadcast_to(reg.cor_base, (40, 3)), atol=1e-12)
    # and the hand's orientation in the forearm is R(a)
    R_fh = reg.T_base_forearm[:3, :3].T @ (T @ reg.T_platform_hand)[:, :3, :3]
    np.testing.assert_allclose(R_fh, anatomy.wrist_rotation(a), atol=1e-12)


def test_offsets_are_rotations_about_the_cor_in_forearm_axes(reg, rig, trial_rig):
    r2 = trial_rig
    a = random_angles(1)
    off = reg.offsets(r2, a)
    assert off.shape == (40, 6)
    assert np.abs(off[:, :3]).max() < 1e-12
    np.testing.assert_allclose(reg.offsets(r2, reg.mount_angles[None]), 0.0, atol=1e-12)
    # X-Y-Z fixed angles of R(a) R(a0)^T: the turn from the mounted posture, forearm axes
    R = Rotation.from_euler('xyz', off[:, 3:]).as_matrix()
    np.testing.assert_allclose(
        R, anatomy.wrist_rotation(a) @ anatomy.wrist_rotation(reg.mount_angles).T, atol=1e-12)
    assert np.abs(off[:, 3:]).max() > 10 * DEG
    # offsets are from the rig's home: with home elsewhere (the default rig, above the
    # static pose) they carry the COR's displacement from home, in COR axes
    T_home_cor = rig.T_home @ reg.T_platform_cor
    shift = (anatomy.invert(T_home_cor) @ reg.T_base_platform_static @ reg.T_platform_cor)
    assert np.linalg.norm(shift[:3, 3]) > 1e-3
    np.testing.assert_allclose(reg.offsets(reg.rig(rig), a)[:, :3],
                               np.broadcast_to(shift[:3, 3], (40, 3)), atol=1e-12)


def test_the_registered_rig_has_its_cor_at_the_wrist(reg, rig):
    r2 = reg.rig(rig)
    assert r2 is not rig
    T = reg.T_base_platform_static @ r2.T_platform_cor
    np.testing.assert_allclose(T[:3, 3], reg.cor_base, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], reg.T_base_forearm[:3, :3], atol=1e-12)
    np.testing.assert_allclose(r2.T_platform_cor, reg.T_platform_cor, atol=0)
    np.testing.assert_array_equal(r2.T_home, rig.T_home)
    np.testing.assert_array_equal(r2.base_points, rig.base_points)


def test_check_workspace(reg, trial_rig):
    r2 = trial_rig
    for axis in ('FE', 'RUD'):
        small = pure_motion(axis, (10 * DEG, 10 * DEG), start=reg.mount_angles)
        reg.check_workspace(r2, small)  # passes
    big = pure_motion('FE', (40 * DEG, 40 * DEG), start=reg.mount_angles)
    T = reg.platform_poses(big.angles)
    ok = np.logical_and(*(workspace_check_batch(r2, T, legs)['ok']
                          for legs in ('actuator', 'sensing')))
    k = int(np.argmin(ok))  # the first sample out of reach
    assert not ok[k] and k > 0
    assert np.abs(big.angles[k, 0]) > 10 * DEG
    with pytest.raises(ValueError, match=rf"wrist command 'pure_FE' leaves the workspace at "
                       rf"t = {big.t[k]:.2f} s \(FE {np.degrees(big.angles[k, 0]):.1f}, "):
        reg.check_workspace(r2, big)


# --- robot inputs ---------------------------------------------------------------------------

def cycle_with_drift(n=11, seed=2):
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    cycle = np.column_stack([0.3 * np.sin(2 * np.pi * u), 0.2 * np.sin(4 * np.pi * u + 1.0),
                             0.1 * np.cos(2 * np.pi * u)]) + rng.normal(0.0, 0.02, (n, 3))
    cycle[-1] += [0.03, -0.02, 0.01]  # does not end where it began
    return cycle


def detrended(cycle):
    u = np.linspace(0.0, 1.0, len(cycle))
    return cycle - np.outer(u, cycle[-1] - cycle[0])


ASSEMBLY = dict(cycle_time=2.0, repetitions=3, pause=1.5, positioning_time=1.0, dt=0.01)


def test_assemble_builds_the_thesis_robot_input():
    cycle, start = cycle_with_drift(), np.array([0.05, -0.04, 0.12])
    c = assemble('h', cycle, start=start, hold_ps=0.07, **ASSEMBLY)
    dt, n_c, n_h, n_p = 0.01, 200, 150, 100
    assert isinstance(c, WristCommand) and c.name == 'h'
    assert len(c.t) == len(c.angles) == 2 * n_p + 1 + 3 * (n_c + n_h)
    np.testing.assert_allclose(np.diff(c.t), dt, rtol=1e-9)
    np.testing.assert_allclose(c.angles[0], start, atol=1e-15)
    np.testing.assert_allclose(c.angles[-1], start, atol=1e-15)
    assert [p[0] for p in c.phases] == ['repetition_1', 'repetition_2', 'repetition_3']
    starts = np.array([p[1] for p in c.phases])
    ends = np.array([p[2] for p in c.phases])
    np.testing.assert_allclose(ends - starts, 2.0, rtol=1e-9)
    np.testing.assert_allclose(starts[1:] - ends[:-1], 1.5, rtol=1e-9)
    assert starts[0] == pytest.approx(1.0)
    assert c.t[-1] - ends[-1] == pytest.approx(1.5 + 1.0)  # the last pause, then back
    ref = detrended(cycle)
    ref[:, 2] = 0.07
    for s in starts:
        i0 = int(round(s / dt))
        rep = c.angles[i0:i0 + n_c + 1]
        np.testing.assert_allclose(rep[::20], ref, atol=1e-9)  # the cycle's samples
        np.testing.assert_array_equal(rep[:, 2], 0.07)          # PS held
        pause = c.angles[i0 + n_c:i0 + n_c + n_h]
        np.testing.assert_array_equal(pause, np.broadcast_to(rep[-1], pause.shape))
    # positioning: smooth (quintic) from start to the cycle's first sample
    pos = c.angles[:n_p + 1]
    np.testing.assert_allclose(pos[-1], ref[0], atol=1e-9)
    np.testing.assert_allclose(pos[n_p // 2], (start + ref[0]) / 2, atol=1e-12)
    np.testing.assert_allclose(pos[1] - pos[0], 0.0, atol=1e-4 * np.abs(ref[0] - start).max())
    # the whole input is continuous: no sample step larger than the cycle's own
    assert np.abs(np.diff(c.angles, axis=0)).max() < 0.02
    # at() holds before and after, interpolates in between
    np.testing.assert_allclose(c.at([-5.0, c.t[-1] + 5.0]), [start, start], atol=1e-15)
    np.testing.assert_allclose(c.at(c.t[7] + 0.5 * dt), (c.angles[7] + c.angles[8]) / 2,
                               atol=1e-15)


def test_assemble_lets_ps_follow_the_cycle():
    cycle = cycle_with_drift()
    c = assemble('h', cycle, hold_ps=None, **ASSEMBLY)
    i0 = int(round(c.phases[1][1] / 0.01))
    np.testing.assert_allclose(c.angles[i0:i0 + 201:20], detrended(cycle), atol=1e-9)
    np.testing.assert_allclose(c.angles[[0, -1]], 0.0, atol=1e-15)  # default start


@pytest.mark.parametrize('cycle, kw, words', [
    (np.zeros((10, 2)), {}, r'cycle must be \(n >= 4, 3\), got \(10, 2\)'),
    (np.zeros((3, 3)), {}, r'got \(3, 3\)'),
    (np.zeros(30), {}, r'got \(30,\)'),
    (None, dict(cycle_time=0.0), 'cycle_time'),
    (None, dict(cycle_time=-1.0), 'cycle_time'),
    (None, dict(pause=-0.1), 'pause >= 0'),
    (None, dict(positioning_time=0.0), 'positioning_time'),
    (None, dict(repetitions=0), 'repetitions >= 1'),
    (None, dict(dt=0.0), 'dt'),
    (None, dict(dt=2.0), r'cycle_time >= 4 dt'),
    (None, dict(positioning_time=0.004), 'positioning_time >= dt'),
])
def test_assemble_refuses_bad_input(cycle, kw, words):
    cycle = cycle_with_drift() if cycle is None else cycle
    with pytest.raises(ValueError, match=words):
        assemble('bad', cycle, **dict(ASSEMBLY, **kw))


def test_assemble_never_jumps_for_a_short_positioning_time():
    try:
        c = assemble('h', cycle_with_drift(), **dict(ASSEMBLY, positioning_time=0.004))
    except ValueError:
        return  # refusing it is fine too
    np.testing.assert_allclose(c.angles[[0, -1]], 0.0, atol=1e-12)
    assert np.abs(np.diff(c.angles, axis=0)).max() < 0.02


def _check_mask(c, t):
    rep = c.repetition(t)
    expected = np.full(t.shape, -1)
    for i, (_, a, b) in enumerate(c.phases):
        expected[(t >= a) & (t < b)] = i
    np.testing.assert_array_equal(rep, expected)
    np.testing.assert_array_equal(c.motion_mask(t), rep >= 0)
    return rep


@pytest.mark.parametrize('kw', [
    dict(ASSEMBLY),
    dict(cycle_time=6.0, repetitions=3, pause=2.0, positioning_time=2.0, dt=0.01),  # study
    dict(cycle_time=0.7, repetitions=4, pause=0.9, positioning_time=1.1, dt=0.01),
])
def test_motion_mask_and_repetition_follow_the_phases(kw):
    c = assemble('h', cycle_with_drift(), **kw)
    n_c, dt = int(round(kw['cycle_time'] / kw['dt'])), kw['dt']
    mid = _check_mask(c, c.t[:-1] + dt / 2)  # between samples: away from the boundaries
    assert [int((mid == i).sum()) for i in range(kw['repetitions'])] == [n_c] * kw['repetitions']
    assert (mid == -1).sum() == len(c.t) - 1 - kw['repetitions'] * n_c
    # at the samples themselves: each repetition holds n_c of them, from its first
    rep = _check_mask(c, c.t)
    for i, (_, a, _) in enumerate(c.phases):
        k = np.nonzero(rep == i)[0]
        assert len(k) == n_c and k[0] == int(round(a / dt)), (i, len(k), k[0])
    np.testing.assert_array_equal(c.repetition(np.array([-1.0, c.t[-1] + 1.0])), [-1, -1])


def test_pure_motion_reaches_its_amplitudes():
    ext, flex = 25 * DEG, 15 * DEG
    c = pure_motion('FE', (ext, flex), cycle_time=6.0, repetitions=2, pause=1.0)
    assert c.name == 'pure_FE' and len(c.phases) == 2
    for _, a, b in c.phases:
        inside = (c.t >= a) & (c.t < b)
        fe = c.angles[inside, 0]
        assert fe.max() == pytest.approx(flex, rel=1e-6)
        assert fe.min() == pytest.approx(-ext, rel=1e-6)
        # flexion first: the peak at a quarter, the extension at three quarters of the cycle
        assert c.t[inside][np.argmax(fe)] - a == pytest.approx(1.5, abs=0.011)
        assert c.t[inside][np.argmin(fe)] - a == pytest.approx(4.5, abs=0.011)
    np.testing.assert_array_equal(c.angles[:, 1:], 0.0)
    rud = pure_motion('RUD', (10 * DEG, 20 * DEG))
    assert rud.angles[:, 1].max() == pytest.approx(20 * DEG, rel=1e-6)
    assert rud.angles[:, 1].min() == pytest.approx(-10 * DEG, rel=1e-6)
    np.testing.assert_array_equal(rud.angles[:, [0, 2]], 0.0)
    with pytest.raises(KeyError):
        pure_motion('PS', (0.1, 0.1))


# --- protocol documents ('table' waveform) --------------------------------------------------

def test_protocol_dict_replays_the_offsets(reg, trial_rig):
    r2 = trial_rig
    c = pure_motion('FE', (10 * DEG, 10 * DEG), start=reg.mount_angles, repetitions=2)
    off = reg.offsets(r2, c.angles)
    doc = protocol_dict(c, off)
    (phase,) = doc['phases']
    assert set(phase['axes']) == {'rx', 'ry', 'rz'}  # the translations do not move
    assert all(ax['waveform'] == 'table' for ax in phase['axes'].values())
    p = protocol_from_dict(copy.deepcopy(doc))
    (timing,) = p.phases
    assert timing.motion_end - timing.motion_start == pytest.approx(c.t[-1], rel=1e-12)
    np.testing.assert_allclose(p.start_pose, off[0], atol=0)
    s = p.sample(c.t)
    np.testing.assert_allclose(s.offset, off, rtol=0, atol=1e-12)
    mid = p.sample(c.t[:-1] + 0.5 * (c.t[1] - c.t[0]))
    np.testing.assert_allclose(mid.offset, (off[:-1] + off[1:]) / 2, rtol=0, atol=1e-12)
    quarter = p.sample(c.t[:-1] + 0.25 * (c.t[1] - c.t[0]))
    np.testing.assert_allclose(quarter.offset, 0.75 * off[:-1] + 0.25 * off[1:], rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(p.sample([p.duration + 1.0]).offset[0], off[0], atol=0)
    np.testing.assert_allclose(p.setpoint(float(c.t[123]))[0], off[123], atol=1e-12)
    # the offsets are the platform poses of the command
    T = r2.T_home @ r2.T_platform_cor @ _poses_from_offsets(s.offset) @ anatomy.invert(
        r2.T_platform_cor)
    np.testing.assert_allclose(T, reg.platform_poses(c.angles), atol=1e-12)


def _poses_from_offsets(q):
    T = np.zeros((len(q), 4, 4))
    T[:, :3, :3] = Rotation.from_euler('xyz', q[:, 3:]).as_matrix()
    T[:, :3, 3], T[:, 3, 3] = q[:, :3], 1.0
    return T


def test_protocol_dict_refuses_what_it_cannot_describe():
    c = pure_motion('FE', (10 * DEG, 10 * DEG))
    with pytest.raises(ValueError, match='does not move'):
        protocol_dict(c, np.zeros((len(c.t), 6)))
    uneven = replace(c, t=c.t * (1 + 1e-3 * np.arange(len(c.t)) / len(c.t)))
    with pytest.raises(ValueError, match='uniformly'):
        protocol_dict(uneven, np.ones((len(c.t), 6)))


def test_a_replay_beyond_the_offset_limit_is_refused(reg, trial_rig):
    c = pure_motion('FE', (40 * DEG, 40 * DEG), start=reg.mount_angles)
    doc = protocol_dict(c, reg.offsets(trial_rig, c.angles))
    with pytest.raises(ProtocolError) as info:
        protocol_from_dict(doc, 'fe40.yaml')
    fields = dict(info.value.fields)
    assert 'beyond the limit +-0.523599 rad' in fields['phases.0.axes.rz.values']


def table_doc(values, dt=0.1, axis='rz', **phase):
    return {'name': 'table', 'move_time': 0.5,
            'phases': [dict({'name': 'p', 'cycles': 1, 'axes': {
                axis: {'waveform': 'table', 'dt': dt, 'values': values}}}, **phase)]}


def test_a_table_is_linear_between_its_samples_and_repeats():
    p = protocol_from_dict(table_doc([0.0, 0.004, -0.002, 0.0], dt=0.5, axis='y', cycles=2,
                                     pause_before=0.25))
    (ph,) = p.phases
    assert ph.period == 1.5 and ph.motion_end - ph.motion_start == 3.0
    assert ph.motion_start == 0.75
    t = ph.motion_start + np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.25, 3.0])
    s = p.sample(t)
    np.testing.assert_allclose(s.offset[:, 1],
                               [0.0, 0.002, 0.004, 0.001, -0.002, 0.0, 0.004, 0.001, 0.0],
                               atol=1e-15)
    np.testing.assert_allclose(s.velocity[:3, 1], [0.008, 0.008, -0.012], atol=1e-12)
    np.testing.assert_array_equal(np.delete(s.offset, 1, axis=1), 0.0)


@pytest.mark.parametrize('values, dt, field, words', [
    ([0.0, 0.2, 0.6, 0.0], 0.1, 'values', 'beyond the limit +-0.523599 rad'),
    ([0.0, -0.1, -0.53, 0.0], 0.1, 'values', 'rz reaches -0.53'),
    ([0.0, 0.1, 0.2], 0.1, 'values', 'leaves rz at 0.2 rad: a step'),
    ([0.1, 0.2, 0.0], 0.1, 'values', 'the table starts at 0.1 rad'),
    ([0.0], 0.1, 'values', 'at least 2'),
    ([], 0.1, 'values', 'at least 2'),
    ([0.0, 0.1, 0.0], 0.0, 'dt', 'greater than 0'),
    ([0.0, 0.1, 0.0], -0.1, 'dt', 'greater than 0'),
    ([0.0, float('nan'), 0.0], 0.1, 'values.1', 'finite'),
])
def test_bad_tables_are_refused_naming_the_field(values, dt, field, words):
    with pytest.raises(ProtocolError) as info:
        protocol_from_dict(table_doc(values, dt), 'table.yaml')
    fields = dict(info.value.fields)
    assert f'phases.0.axes.rz.{field}' in fields, fields
    assert words in fields[f'phases.0.axes.rz.{field}']
    assert f'phases.0.axes.rz.{field}: ' in str(info.value)


def test_tables_within_the_limits_load():
    p = protocol_from_dict(table_doc([0.0, 0.2, -0.52, 0.0]))
    assert p.phases[0].period == pytest.approx(0.3)
    assert p.sample([0.5 + 0.2]).offset[0, 5] == pytest.approx(-0.52)
