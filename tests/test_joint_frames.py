"""Joint coordinate system targets (hexabio_control.joint_frames, ``coordinates: jcs`` load
protocols): the protocol's JCS names, the joint frames files, the conversions each control
cycle makes, the checks before a trial moves, and a knee trial run offline with its JCS
targets held (the bag written and read back)."""
import copy

import numpy as np
import pytest

from hexabio_bringup.record.bag import read_series
from hexabio_control.joint_frames import (
    CorCoordinates,
    JcsCoordinates,
    joint_frames_from_dict,
    JointFramesError,
    read_joint_frames,
    write_joint_frames,
)
from hexabio_control.joint_load import (
    check_jcs_targets,
    DOF_LOAD,
    DOF_POSITION,
    JointLoadParams,
    load_protocol_from_dict,
    LoadStep,
)
from hexabio_control.protocol.spec import ProtocolError
from hexabio_core.lockstep import StepClock
import hexabio_kinematics as hk
from hexabio_kinematics.transforms import poses_from_xyzrpy
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.knee import default_knee_path

# the knee's controller parameters (the study's): JCS slots [medial shift, AP, distraction,
# flexion, varus, internal]
KNEE = dict(load_limit=[600, 600, 3500, 40, 40, 40],
            motion_limit=[0.015, 0.015, 0.008, 0.4, 0.3, 0.6],
            compliance_min=[1e-6, 1e-6, 2e-8, 1e-3, 1e-3, 1e-3],
            compliance_max=[5e-4, 5e-4, 1e-5, 1.0, 0.05, 1.0],
            compliance_initial=[3e-5, 3e-5, 1e-6, 0.05, 0.01, 0.05],
            coupling_dofs=[], failure_min_load=[100, 100, 1000, 5, 5, 5])
FLEX_HOME = 0.2094  # the shipped knee's mount flexion, rad


def protocol(**over):
    doc = {'kind': 'joint_load', 'name': 'knee_flex_compress', 'coordinates': 'jcs',
           'primary': 'distraction',
           'modes': {'flexion': 'position', 'distraction': 'load', 'anterior_drawer': 'load',
                     'internal_rotation': 'load'},
           'start': {'flexion': FLEX_HOME}, 'move_time': 1.0,
           'phases': [{'name': 'load', 'pause_before': 0.5, 'pause_after': 0.5, 'cycles': 1,
                       'axes': {'distraction': {'waveform': 'haversine', 'amplitude': -500.0,
                                                'frequency': 0.5},
                                'flexion': {'waveform': 'haversine', 'amplitude': 0.08,
                                            'frequency': 0.5}}}]}
    doc.update(over)
    return doc


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def knee(rig):
    return load_specimen(rig, default_knee_path())


@pytest.fixture(scope='module')
def frames(knee, tmp_path_factory):
    femur, tibia = knee.landmarks()
    path = write_joint_frames(tmp_path_factory.mktemp('jcs') / 'frames.yaml', 'right', femur,
                              tibia)
    return read_joint_frames(path)


def test_a_jcs_protocol_names_its_dofs_as_the_jcs_does():
    lp = load_protocol_from_dict(protocol(), 'p')
    assert lp.coordinates == 'jcs' and lp.dof_names[3] == 'flexion'
    assert list(lp.modes) == [2, DOF_LOAD, DOF_LOAD, DOF_POSITION, 2, DOF_LOAD]
    assert lp.summary()['modes']['varus'] == 'unconstrained'
    assert lp.summary()['primary'] == 'distraction'
    for bad, field in ((dict(modes={'flexion': 'position', 'rz': 'load'}), 'modes'),
                       (dict(primary='ry'), 'primary'),
                       (dict(start={'internal_rotation': 0.1}), 'start.rz')):
        with pytest.raises(ProtocolError, match=field):
            load_protocol_from_dict(protocol(**bad), 'p')


def test_a_jcs_protocol_without_joint_frames_is_refused(rig):
    lp = load_protocol_from_dict(protocol(), 'p')
    with pytest.raises(ProtocolError, match='coordinates: jcs needs the joint frames'):
        LoadStep(rig, lp, JointLoadParams(**KNEE), StepClock(), 0.5)


def test_joint_frames_files_are_validated(knee, tmp_path):
    femur, tibia = knee.landmarks()
    doc = {'schema_version': 1, 'side': 'right', 'frame': 'cor_home',
           'femur': {k: v.tolist() for k, v in femur.items()},
           'tibia': {k: v.tolist() for k, v in tibia.items()}}
    frames = joint_frames_from_dict(doc)
    np.testing.assert_allclose(frames.T_cor_tibia, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(frames.T_home_cor_femur, knee.T_neutral_femur, atol=1e-12)
    bad = copy.deepcopy(doc)
    del bad['femur']['FHC']
    with pytest.raises(JointFramesError, match='FHC'):
        joint_frames_from_dict(bad)
    bad = copy.deepcopy(doc)
    bad['side'] = 'up'
    with pytest.raises(JointFramesError, match='side'):
        joint_frames_from_dict(bad)
    bad = copy.deepcopy(doc)
    bad['tibia']['TMC'] = bad['tibia']['TLC']
    with pytest.raises(JointFramesError, match='TLC'):
        joint_frames_from_dict(bad)
    (tmp_path / 'x.yaml').write_text('femur: [1, 2')
    with pytest.raises(JointFramesError, match='invalid joint frames .*x.yaml: not valid YAML'):
        read_joint_frames(tmp_path / 'x.yaml')
    with pytest.raises(JointFramesError, match='cannot read joint frames .*none.yaml'):
        read_joint_frames(tmp_path / 'none.yaml')


def test_the_conversions_are_each_other_s_inverse(rig, frames):
    """A pose made from JCS offsets measures as them; a setpoint's twist is its pose's rate;
    the JCS loads of a wrench made from JCS loads are those loads."""
    from hexabio_biomech import jcs
    C = JcsCoordinates(rig, frames)
    q = np.array([0.001, -0.002, 0.0005, 0.05, 0.01, -0.02])
    u = np.array([0.001, 0.002, -0.001, 0.1, 0.05, -0.2])
    T_cor = C.cor_pose(q)
    L = np.array([5.0, -20.0, -300.0, 1.0, 2.0, -0.5])
    T_t = C.tibia_pose(T_cor)
    w_on_tibia = jcs.wrench_from_jcs_loads(C.T_base_femur, T_t, L, 'right')
    # the specimen's wrench on the platform at the COR is minus the load on the tibia there
    w_cor = -np.linalg.solve(C._X_tibia_cor, w_on_tibia)
    load, offset = C.measure(w_cor, T_cor)
    np.testing.assert_allclose(offset, q, atol=1e-12)
    np.testing.assert_allclose(load, L, atol=1e-9)
    T0, twist = C.setpoint(q, u)
    h = 1e-6
    T1, _ = C.setpoint(q + u * h, u)
    np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) / h, twist[:3], rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(T0 @ rig.T_platform_cor, T_cor, atol=1e-12)
    # the COR's coordinates are the protocol offsets of the old controller
    Cc = CorCoordinates(rig)
    T, _ = Cc.setpoint(q, u)
    np.testing.assert_allclose(Cc.measure(np.zeros(6), T @ rig.T_platform_cor)[1], q,
                               atol=1e-12)


def test_jcs_targets_beyond_the_rig_or_the_motion_limit_are_refused(rig, frames):
    C = JcsCoordinates(rig, frames)
    params = JointLoadParams(**KNEE)
    check_jcs_targets(load_protocol_from_dict(protocol(), 'p'), C, params, rig)  # fits
    far = protocol()
    far['phases'][0]['axes']['flexion']['amplitude'] = 0.3  # to 29 deg: beyond the tilt
    with pytest.raises(ProtocolError, match="flexion.*outside the rig's workspace"):
        check_jcs_targets(load_protocol_from_dict(far, 'p'), C, params.model_copy(
            update={'motion_limit': [0.015, 0.015, 0.008, 0.6, 0.3, 0.6]}), rig)
    far['phases'][0]['axes']['flexion']['amplitude'] = 0.45  # 0.45 rad from home
    with pytest.raises(ProtocolError,
                       match=r'flexion: 0.4\d+ rad from the joint.s home.*motion limit'):
        check_jcs_targets(load_protocol_from_dict(far, 'p'), C, params)


def test_a_knee_trial_holds_its_jcs_targets_offline(rig, knee, frames, tmp_path):
    """Flexion (position) from 12 to 16.6 deg and back with 500 N of compression (load),
    the AP force and IE torque held at zero, varus and medial shift free: the bag's measured
    pose and wrench, in the JCS, follow the targets."""
    from hexabio_bringup.offline import OfflineConfig, run_offline
    from hexabio_sim.params import load_sim_params, with_specimen_load_limits
    params = JointLoadParams(**KNEE)
    lp = load_protocol_from_dict(protocol(), 'p', load_limit=params.load_limit,
                                 motion_limit=params.motion_limit)
    cfg = OfflineConfig(rig=rig, sim_params=with_specimen_load_limits(
        load_sim_params(), [700, 700, 4000, 45, 45, 45]), specimen=knee, joint_load=params,
        joint_frames=frames, preload='active')
    stats = run_offline(cfg, lp, tmp_path / 'bag', {}, None)
    assert not stats['load_control_aborted'], stats['load_control_abort_reason']
    assert stats['servo_counters']['by_reason'].keys() <= {'no setpoint yet'}
    s = read_series(tmp_path / 'bag', ['/hexabio/specimen/wrench', '/hexabio/specimen/pose'])
    w, p = s['/hexabio/specimen/wrench'], s['/hexabio/specimen/pose']
    C = JcsCoordinates(rig, frames)
    T = poses_from_xyzrpy(p['xyzrpy'])
    n = min(len(T), len(w['wrench']))
    t = (w['stamp_ns'][:n] - w['stamp_ns'][0]) * 1e-9 - 0.5  # protocol time (0.5 s settle)
    meas = [C.measure(w['wrench'][k], T[k]) for k in range(0, n, 10)]
    L = np.array([m[0] for m in meas])
    q = np.array([C.absolute(m[1]) for m in meas])
    target = lp.targets.sample(t[::10]).offset
    peak = np.argmin(target[:, 2])  # the compression's peak (and the flexion's)
    assert L[peak, 2] == pytest.approx(-500.0, abs=25.0)
    assert q[peak, 3] == pytest.approx(FLEX_HOME + 0.08, abs=0.005)
    moving = (t[::10] > 1.5) & (t[::10] < 3.5)
    assert np.abs(L[moving, 1]).max() < 40.0  # the AP force held at zero, N
    assert np.abs(L[moving, 5]).max() < 1.0   # the IE torque, N*m


def test_load_trial_refuses_a_jcs_protocol_and_names_the_study(tmp_path, capsys):
    """hexabio load-trial reports the spine's figures (ROM, NZ, the ideal response): a JCS
    protocol is refused before anything runs, pointing to the study that reports it."""
    import yaml

    from hexabio_bringup.load_trials import main
    path = tmp_path / 'jcs.yaml'
    path.write_text(yaml.safe_dump(protocol()))
    assert main(['--protocol', str(path), '--out', str(tmp_path / 'o'), '--offline',
                 '--quiet']) == 2
    err = capsys.readouterr().err
    assert 'coordinates: jcs protocols are not reported here' in err
    assert 'hexabio study tibial-tray' in err
    assert not (tmp_path / 'o').exists()
