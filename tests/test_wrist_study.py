"""The wrist study end to end (issue #6): the synthetic data set written by
``hexabio wrist-data``, ``hexabio wrist-study`` offline in its own process (registration,
replay on the simulated rig, in-vitro capture as C3D, Table 5.2, loads, carpal ratios,
figures), and one replay through the ROS graph."""
import json

import numpy as np
import pytest

from hexabio_biomech.mocap import read_c3d
from hexabio_bringup.report.compare import report_differences, RUN_KEYS
from hexabio_kinematics import default_rig
from hexabio_studies import wrist_data as wd
from hexabio_studies import wrist_trials as wt

from helpers.processes import run


@pytest.fixture(scope='module')
def data_set(tmp_path_factory):
    root = tmp_path_factory.mktemp('wrist') / 'data'
    r = run('hexabio', 'wrist-data', root, '--specimens', '2', timeout=120)
    assert r.returncode == 0, r.stderr
    return root


def test_data_set_holds_the_lab_files(data_set):
    names = {p.name for p in (data_set / 'cadaver' / 'specimen_01').iterdir()}
    assert {'ct_landmarks.csv', 'static_rig.c3d', 'specimen.yaml', 'truth.yaml'} <= names
    static = read_c3d(data_set / 'cadaver' / 'specimen_01' / 'static_rig.c3d')
    assert {'RAD1', 'MET4', 'SCA1', 'BASE1', 'PLAT4'} <= set(static.labels)
    assert static.rate == 100.0


def test_offline_study_meets_table52_target(data_set, tmp_path):
    out = tmp_path / 'study'
    r = run('hexabio', 'wrist-study', data_set, '--out', out, '--specimens', 'specimen_01',
            '--motions', 'hammering,fe', '--repetitions', '2', '--pause', '0.5',
            '--hammering-cycle-time', '2.5', '--pure-cycle-time', '3.0', timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert 'Table 5.2' in r.stdout
    report = json.loads((out / 'report.json').read_text())
    t52 = report['table52']
    assert set(t52) == {'hammering/FE', 'hammering/RUD', 'fe/FE'}
    for key, row in t52.items():
        assert 0.0 < row['mean'] <= 1.0, (key, row)  # thesis target: <= 1 deg
        assert len(row['per_repetition_mean']) == 2
    assert report['targets']['met']
    trial = json.loads((out / 'specimen_01' / 'hammering' / 'wrist.json').read_text())
    # the rig itself tracks the command far better than the motion capture can tell
    assert max(trial['rig_estimate_rms_error_deg'][:2]) < 0.05
    # the replay turns the hand about the assumed COR: it stays within a millimetre
    assert trial['helical_wander']['centre_residual_rms'] < 1e-3
    capture = read_c3d(out / 'specimen_01' / 'hammering' / 'invitro_hammering.c3d')
    assert capture.n_frames > 100 and 'LUN3' in capture.labels
    load = np.array(report['load_response_hammering']['mean'])
    assert load.shape == (101, 6) and np.isfinite(load).all()
    assert np.abs(load).max() > 0.0
    carpal = report['carpal']['fe']['flexion']
    assert carpal['MET']['ratio_mean'] == pytest.approx(1.0, abs=0.05)
    assert carpal['MET']['r2_mean'] > 0.99
    assert 0.3 < carpal['SCA']['ratio_mean'] < 1.0  # the model's 0.7-0.9, measured
    for png in ('fig5_2_hammering_input', 'fig5_5_fe', 'fig5_7_hammering',
                'fig5_8_load_response', 'fig5_9_carpal_pure', 'fig5_10_carpal_hammering'):
        assert (out / f'{png}.png').stat().st_size > 1000
    assert (out / 'table52.txt').read_text().startswith('Table 5.2')


def test_study_refuses_bad_options(data_set, tmp_path):
    r = run('hexabio', 'wrist-study', data_set, '--out', tmp_path / 'x', '--motions',
            'juggling', timeout=60)
    assert r.returncode == 2 and 'juggling' in r.stderr
    r = run('hexabio', 'wrist-study', data_set, '--out', tmp_path / 'x', '--repetitions', '0',
            timeout=60)
    assert r.returncode == 2 and 'repetitions' in r.stderr


def test_graph_replay(install_dir, data_set, tmp_path):
    """One hammering repetition through the lockstep ROS graph (one process per node) and
    offline: the same trial report and the same wrist results (the in-vitro capture is
    seeded alike), and within the Table 5.2 target."""
    rig = default_rig()
    cad = wt.load_cadaver(data_set, 'specimen_02', rig)
    avg = wt.invivo_study(data_set)['average']
    study = wt.StudyParams(repetitions=1, pause=0.5, hammering_cycle_time=2.5,
                           positioning_time=1.5)
    cmd = wt.commands(avg.mean, cad.registration.mount_angles, study)['hammering']
    results, reports = {}, {}
    for mode in ('offline', 'graph'):
        results[mode] = wt.run_trial(cad, 'hammering', cmd, tmp_path / mode,
                                     offline=mode == 'offline', study=study)
        reports[mode] = json.loads((tmp_path / mode / 'trial' / 'report.json').read_text())
    # the same files, written to each run's own directory
    differences = report_differences(reports['offline'], reports['graph'], 1e-9,
                                     RUN_KEYS + ('source',))
    assert not differences, differences[:10]
    assert reports['graph']['events']['by_event'].get('EVENT_TRIAL_END') == 1
    np.testing.assert_allclose(results['graph']['rms_error_deg'],
                               results['offline']['rms_error_deg'], rtol=1e-6)
    capture = read_c3d(tmp_path / 'graph' / 'invitro_hammering.c3d')
    assert capture.n_frames == pytest.approx(cmd.t[-1] * 100.0, abs=2)
    assert max(results['graph']['rms_error_deg'][:2]) <= 1.0


def test_workspace_is_checked_before_anything_moves(data_set, tmp_path):
    rig = default_rig()
    cad = wt.load_cadaver(data_set, 'specimen_01', rig)
    from hexabio_control.wrist_replay import pure_motion
    cmd = pure_motion('RUD', (np.radians(35.0), np.radians(35.0)), 2.0,
                      start=cad.registration.mount_angles)
    with pytest.raises(ValueError, match='leaves the workspace'):
        wt.run_trial(cad, 'rud', cmd, tmp_path / 't')
    assert not (tmp_path / 't' / 'trial').exists()


def test_registration_locates_the_cadaver(data_set):
    rig = default_rig()
    for name in ('specimen_01', 'specimen_02'):
        cad = wt.load_cadaver(data_set, name, rig)
        truth = cad.truth
        T_bf = truth.T_base_forearm
        cor = T_bf[:3, :3] @ truth.landmarks['COR'] + T_bf[:3, 3]
        assert np.linalg.norm(cad.registration.cor_base - cor) < 1.5e-3
        assert np.abs(np.degrees(cad.registration.mount_angles - truth.mount_angles)).max() < 2
        # the simulated specimen's centre moved by the registration error
        shift = np.array(cad.specimen_doc['centre_offset']) - np.array(
            wd.yaml.safe_load((cad.dir / 'specimen.yaml').read_text())['centre_offset'])
        assert np.linalg.norm(shift) == pytest.approx(
            np.linalg.norm(cor - cad.registration.cor_base), rel=1e-9)


def test_landmarks_digitised_in_the_lab_frame(data_set, tmp_path):
    """Landmarks taken with a pointer during the static capture (frame 'lab', no CT): the
    static capture's markers are then the clusters' reference."""
    import shutil

    from hexabio_biomech import anatomy
    from hexabio_biomech.mocap import write_landmarks_csv
    root = tmp_path / 'data'
    shutil.copytree(data_set / 'rig', root / 'rig')
    shutil.copytree(data_set / 'cadaver' / 'specimen_01', root / 'cadaver' / 'specimen_01')
    d = root / 'cadaver' / 'specimen_01'
    (d / 'ct_landmarks.csv').unlink()
    rig = default_rig()
    truth, T_lab_base = wd.cadaver_from_truth(
        wd.yaml.safe_load((d / 'truth.yaml').read_text()),
        wd.yaml.safe_load((d / 'specimen.yaml').read_text()))
    c = truth.landmarks['COR']
    R = anatomy.wrist_rotation(truth.mount_angles)
    T_lab_f = T_lab_base @ truth.T_base_forearm
    lab = {}
    for name, p in truth.landmarks.items():
        if name in anatomy.HAND_LANDMARKS:
            p = c + R @ (p - c)  # the hand as mounted
        lab[name] = T_lab_f[:3, :3] @ p + T_lab_f[:3, 3]
    write_landmarks_csv(d / 'landmarks.csv', lab, 'lab')
    cad = wt.load_cadaver(root, 'specimen_01', rig)
    cor = truth.T_base_forearm[:3, :3] @ c + truth.T_base_forearm[:3, 3]
    assert np.linalg.norm(cad.registration.cor_base - cor) < 0.5e-3
    assert np.abs(np.degrees(cad.registration.mount_angles - truth.mount_angles)).max() < 0.3
    (d / 'landmarks.csv').write_text((d / 'landmarks.csv').read_text().replace(
        '# frame: lab', '# frame: scanner'))
    with pytest.raises(ValueError, match='scanner'):
        wt.load_cadaver(root, 'specimen_01', rig)
