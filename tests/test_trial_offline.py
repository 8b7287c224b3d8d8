"""Offline trials: the cores stepped in one process, recorded to a real bag, reported.

These are the results issue #3 asks of the simulation: the decoupled (sensing-frame) loop
beats per-leg SISO on the encoders, and under a large axial load the non-collocated loop
keeps the specimen pose error below a tenth of the collocated loop's.
"""
import json

import numpy as np
import pinocchio as pin
import pytest

from hexabio_bringup import trial
from hexabio_bringup.record.bag import read_bag, read_metadata, typestore
from hexabio_bringup.record.cdr import FixedLayout, LayoutError
from hexabio_control.protocol.cor import CorSetpoint
import hexabio_kinematics as hk


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.mark.parametrize('msgtype, frame', [
    ('geometry_msgs/msg/PoseStamped', 'base'), ('geometry_msgs/msg/WrenchStamped', 'load_cell'),
    ('geometry_msgs/msg/TwistStamped', 'base'), ('hexabio_msgs/msg/LegStates', ''),
    ('hexabio_msgs/msg/LegCommands', '')])
def test_fixed_layout_cdr_is_byte_identical_to_rosbags(msgtype, frame):
    store = typestore()
    layout = FixedLayout(store, msgtype, {'header.frame_id': frame})
    rng = np.random.default_rng(0)
    cols = {}
    for name in layout.fields:
        dt = layout.dtype[name]
        shape = (7,) + dt.shape
        cols[name] = (rng.integers(0, 200, shape) if dt.base.kind in 'iu'
                      else rng.normal(size=shape))
    for i, data in enumerate(layout.encode(cols)):
        msg = store.deserialize_cdr(data, msgtype)
        assert bytes(store.serialize_cdr(msg, msgtype)) == data
        assert msg.header.frame_id == frame
        assert msg.header.stamp.sec == cols['header.stamp.sec'][i]
    with pytest.raises(LayoutError, match='not a fixed-layout'):
        FixedLayout(store, 'diagnostic_msgs/msg/DiagnosticArray')  # has a sequence


def test_platform_setpoint_twist_is_the_pose_derivative():
    rig = hk.default_rig().with_cor(hk.pose_from_xyzrpy([0.01, -0.02, 0.15, 0.1, 0.2, 0.3]))
    cor_setpoint = CorSetpoint(rig)
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(-1, 1, 6) * [2e-3, 2e-3, 2e-3, 0.2, 0.2, 0.2]
        dq = rng.normal(size=6) * [0.01, 0.01, 0.01, 0.3, 0.3, 0.3]
        T, twist = cor_setpoint(q, dq)
        np.testing.assert_allclose(T, cor_setpoint.pose(q), atol=1e-15)
        Tp, _ = cor_setpoint(q + h * dq, dq)
        Tm, _ = cor_setpoint(q - h * dq, dq)
        fd = np.r_[(Tp[:3, 3] - Tm[:3, 3]) / (2 * h),
                   pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)]
        np.testing.assert_allclose(twist, fd, atol=1e-9)


def _run(tmp_path, *args):
    out = tmp_path / 'out'
    assert trial.main([*args, '--offline', '--quiet', '--out', str(out)]) == 0
    return out


def test_offline_trial_writes_a_bag_and_a_report(tmp_path, rig):
    out = _run(tmp_path, '--protocol', 'demo', '--controller', 'decoupled')
    report = json.loads((out / 'report.json').read_text())
    meta = read_metadata(out / 'bag')
    assert meta['controller'] == 'decoupled' and meta['protocol'] == 'demo'
    assert meta['project_revision'] != ''
    msgs = read_bag(out / 'bag', ['/hexabio/legs/state', '/hexabio/trial/events'])
    states = msgs['/hexabio/legs/state']
    assert [m.sequence for _, m in states] == list(range(len(states)))
    assert len(states) == report['run']['cycles']
    events = [m.event for _, m in msgs['/hexabio/trial/events']]
    assert events[0] == 0 and events[-1] == 4  # TRIAL_START ... TRIAL_END
    for key in ('rms_tracking_error', 'rms_tracking_error_true'):
        assert set(report[key]) == {'x', 'y', 'z', 'rx', 'ry', 'rz'}
    # the demo moves millimetres and degrees; the loop tracks to micrometres / millidegrees
    e = report['rms_tracking_error_true']
    assert max(e['x'], e['y'], e['z']) < 20e-6 and max(e['rx'], e['ry'], e['rz']) < 1e-3
    assert report['run']['sim_fault'] == '' and report['run']['servo_holds'] == 0
    assert (out / 'tracking.png').stat().st_size > 10_000
    assert (out / 'error.png').stat().st_size > 10_000


def test_decoupled_siso_beats_siso_by_a_quarter_on_the_specification_test(tmp_path):
    out = _run(tmp_path, '--protocol', 'spec_sine_1mm_1deg', '--controller', 'siso,decoupled')
    reports = {c: json.loads((out / c / 'report.json').read_text())
               for c in ('siso', 'decoupled')}
    axes = ('x', 'y', 'z', 'rx', 'ry', 'rz')
    reduction = [1 - reports['decoupled']['rms_tracking_error_true'][a]
                 / reports['siso']['rms_tracking_error_true'][a] for a in axes]
    assert np.mean(reduction) >= 0.25, reduction
    table = (out / 'comparison.txt').read_text()
    assert 'siso' in table and 'decoupled' in table and 'reduction' in table


def test_non_collocated_loop_keeps_a_tenth_of_the_collocated_error_under_20_kN(tmp_path, rig):
    out = _run(tmp_path, '--protocol', 'hold_home', '--controller', 'siso,decoupled',
               '--external-load', '0', '0', '-20000', '0', '0', '0')
    e = {c: json.loads((out / c / 'report.json').read_text())['rms_tracking_error_true']['z']
         for c in ('siso', 'decoupled')}
    assert e['decoupled'] <= 0.1 * e['siso'], e
    # consistent with the stiffness model of the rig (#2): collocated compliance + backlash
    w = np.array([0, 0, -20000.0, 0, 0, 0])
    C = {d: hk.system_compliance(rig, rig.T_home, d) for d in ('collocated', 'non_collocated')}
    assert e['siso'] == pytest.approx(abs((C['collocated'] @ w)[2]) + 10e-6, rel=0.1)
    assert e['decoupled'] == pytest.approx(abs((C['non_collocated'] @ w)[2]), rel=0.2)


def test_bad_trial_arguments_are_refused(tmp_path, capsys):
    assert trial.main(['--protocol', 'demo', '--controller', 'pid', '--offline',
                       '--out', str(tmp_path)]) == 2
    assert 'controller' in capsys.readouterr().err
    assert trial.main(['--protocol', 'no_such_protocol', '--offline', '--out',
                       str(tmp_path)]) == 2
    for bad, why in (('kq=3', 'expected KEY=VALUE'), ('kp=fast', 'not a number'),
                     ('kp=-1', 'kp must be')):
        assert trial.main(['--protocol', 'demo', '--offline', '--servo-param', bad,
                           '--out', str(tmp_path)]) == 2
        assert why in capsys.readouterr().err
    assert trial.main(['--protocol', 'demo', '--offline', '--preload', 'active',
                       '--preload-smoothing', '-1', '--out', str(tmp_path)]) == 2
    assert 'preload-smoothing' in capsys.readouterr().err
    # graph mode: only the gains leg_servo declares as ROS parameters
    assert trial.main(['--protocol', 'demo', '--servo-param', 'integral_limit=1e-4',
                       '--out', str(tmp_path)]) == 2
    assert 'offline only' in capsys.readouterr().err


def test_active_preload_keeps_the_ballscrews_off_their_backlash(tmp_path, rig):
    """A 1 mm, 1 Hz z sinusoid (its start is a velocity step): without preload the six
    legs cross their backlash; with the redundant leg's active preload (optimiser at
    250 Hz, force control through the shock absorber) none does."""
    from hexabio_bringup.offline import OfflineConfig, run_offline
    from hexabio_control.protocol.files import protocol_from_dict
    from hexabio_sim.params import load_sim_params
    from hexabio_sim.specimens import load_specimen
    protocol = protocol_from_dict({
        'name': 'z_sine', 'start_pose': [0] * 6, 'move_time': 0.5,
        'preconditioning_cycles': 0,
        'phases': [{'name': 'z', 'pause_before': 0.5, 'pause_after': 0.2, 'cycles': 3,
                    'axes': {'z': {'waveform': 'sine', 'amplitude': 0.001,
                                   'frequency': 1.0}}}]})
    runs = {}
    for mode in ('none', 'active'):
        cfg = OfflineConfig(rig=rig, sim_params=load_sim_params(), specimen=load_specimen(rig),
                            preload=mode, record_every=50)
        runs[mode] = run_offline(cfg, protocol, tmp_path / mode, {'trial_id': mode})
    assert sum(runs['none']['backlash_crossings_per_leg']) > 0
    assert runs['active']['backlash_crossings_per_leg'] == [0] * 6
    assert runs['active']['cycles_with_a_leg_in_its_backlash'] == 0
    assert runs['active']['preload_infeasible_solves'] == 0


def test_active_preload_lets_the_servo_run_at_a_higher_gain(tmp_path, rig):
    """Thesis ch. 3: at twice the shipped position-loop crossover (50 Hz) the loop closed
    through the sensing frame limit-cycles on the ballscrews' backlash wherever the legs'
    forces come near zero, with a 150 kg dead mass too (its weight lowers the platform's
    modes); with active preload no leg crosses its backlash and every axis tracks better
    than with the dead mass."""
    from hexabio_bringup.offline import OfflineConfig, run_offline
    from hexabio_bringup.report.trial_report import make_report
    from hexabio_control.protocol.files import protocol_from_dict
    from hexabio_control.servo import ServoParams
    from hexabio_sim.params import load_sim_params, with_dead_mass
    from hexabio_sim.specimens import load_specimen
    from hexabio_studies.preload_trials import GAINS
    protocol = protocol_from_dict({
        'name': 'xz_sine', 'start_pose': [0] * 6, 'move_time': 0.5,
        'preconditioning_cycles': 1,
        'phases': [{'name': 'xz', 'pause_before': 0.3, 'pause_after': 0.2, 'cycles': 2,
                    'axes': {'x': {'waveform': 'sine', 'amplitude': 0.001, 'frequency': 1.0},
                             'rz': {'waveform': 'sine', 'amplitude': 0.0175,
                                    'frequency': 1.0}}}]})
    runs, errors = {}, {}
    for mode in ('dead_mass', 'active'):
        params = load_sim_params()
        if mode == 'dead_mass':
            params = with_dead_mass(params, 150.0)
        cfg = OfflineConfig(rig=rig, sim_params=params, specimen=load_specimen(rig),
                            preload=mode, servo=ServoParams(**GAINS['high']))
        runs[mode] = run_offline(cfg, protocol, tmp_path / mode / 'bag', {'trial_id': mode})
        errors[mode] = make_report(tmp_path / mode / 'bag', tmp_path / mode, protocol, rig,
                                   plot=False)['rms_tracking_error']
    per_s = max(runs['dead_mass']['backlash_crossings_per_leg']) / runs['dead_mass']['sim_time']
    print(f'\ndead mass at 50 Hz: {per_s:.0f} backlash crossings per leg per s; RMS error '
          + ', '.join(f'{a} {errors["dead_mass"][a]:.3g} / {errors["active"][a]:.3g}'
                      for a in errors['active']) + ' (dead mass / active, m or rad)')
    assert per_s > 20.0  # a limit cycle, not a few crossings at reversals
    assert runs['active']['backlash_crossings_per_leg'] == [0] * 6
    for axis, e in errors['active'].items():
        assert e < errors['dead_mass'][axis], axis
