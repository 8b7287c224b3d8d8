"""A joint load trial through the ROS graph (one process per node, the joint_load_controller
streaming the setpoints), against the same trial offline: the bag, the status topic, the
report; in lockstep (the default) the graph's report is the offline one."""
import json

from hexabio_bringup import load_trials as lt
from hexabio_bringup.record.bag import read_series
from hexabio_bringup.report.compare import report_differences
from hexabio_control.joint_load import load_protocol_from_dict
from hexabio_kinematics import default_rig
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.spine import default_spine_path

DOC = {'kind': 'joint_load', 'name': 'flexion_graph', 'primary': 'ry', 'modes': {'ry': 'load'},
       'move_time': 0.5, 'preconditioning_cycles': 1,
       'phases': [{'name': 'flexion', 'pause_before': 0.5, 'cycles': 1,
                   'axes': {'ry': {'waveform': 'sine', 'amplitude': 3.0, 'frequency': 0.2}}}]}


def test_graph_load_trial_against_offline(install_dir, tmp_path):
    rig = default_rig()
    path = tmp_path / 'p.yaml'
    path.write_text(json.dumps(DOC))  # JSON is YAML
    lp = load_protocol_from_dict(DOC, str(path))
    reports = {}
    for mode in ('offline', 'processes'):
        specimen = load_specimen(rig, default_spine_path())
        reports[mode] = lt.run_load_trial(lp, specimen, 'adaptive', tmp_path / mode, rig=rig,
                                          mode=mode, specimen_file=default_spine_path())
    o, g = reports['offline'], reports['processes']
    assert o['complete'] and o['primary_rms_error_fraction'] < 0.02
    differences = report_differences(o, g, 1e-9)  # lockstep: the offline report
    assert not differences, differences[:10]
    assert g['run']['clock'] == 'lockstep' and g['run']['steps'] == o['run']['cycles']
    s = read_series(tmp_path / 'processes' / 'bag', ['/hexabio/load_control/status',
                                                     '/hexabio/sim/specimen_wrench_true'])
    status = s['/hexabio/load_control/status']
    assert len(status['t']) == (g['run']['steps'] - 1) // 4 + 1  # one per due step
    assert status['active'].any()
    assert (status['mode'][:, 4] == 1).all()
    assert len(s['/hexabio/sim/specimen_wrench_true']['t']) == g['run']['steps']
