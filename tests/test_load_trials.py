"""Joint load trials offline (issue #5): the real simulated rig, the spine specimen, the load
controller, a real bag written and read back, the report."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml

from hexabio_bringup import load_trials as lt
from hexabio_bringup.record.bag import read_series
from hexabio_bringup.report.validity import INVALID_MARK
from hexabio_control.joint_load import JointLoadParams, load_protocol_from_dict
from hexabio_control.protocol.timeline import EVENT_ABORT
from hexabio_kinematics import default_rig
from hexabio_sim.specimens import specimen_from_dict
from hexabio_sim.specimens.spine import default_spine_path
from hexabio_studies import load_table

RIG = default_rig()
BASE = yaml.safe_load(default_spine_path().read_text())


def short_flexion(amplitude=5.0, follower=0.0, frequency=0.25):
    """One analysed cycle after one preconditioning cycle: 2 x 4 s."""
    return load_protocol_from_dict({
        'kind': 'joint_load', 'name': 'flexion_short', 'primary': 'ry',
        'modes': {'ry': 'load'}, 'follower_load': follower, 'move_time': 0.5,
        'preconditioning_cycles': 1,
        'phases': [{'name': 'flexion', 'pause_before': 0.5, 'pause_after': 0.2, 'cycles': 1,
                    'axes': {'ry': {'waveform': 'sine', 'amplitude': amplitude,
                                    'frequency': frequency}}}]})


def spine(doc=None):
    return specimen_from_dict(RIG, doc or BASE, 'test')


@pytest.fixture(scope='module')
def adaptive(tmp_path_factory):
    out = tmp_path_factory.mktemp('lt') / 'adaptive'
    return out, lt.run_load_trial(short_flexion(), spine(), 'adaptive', out, rig=RIG)


def test_adaptive_trial_report_bag_and_plots(adaptive):
    out, r = adaptive
    assert r['complete'], r['aborts']
    assert set(r['rms_load_error']) == set(lt.AXES)
    # the primary follows its load within 2 % of the peak, the others stay near zero load
    assert r['peak_target_load'] == pytest.approx(5.0, rel=1e-3)
    assert r['primary_rms_error_fraction'] < 0.02
    for a in ('rx', 'rz'):
        assert r['rms_load_error'][a] < 0.05
    for a in ('y', 'z'):
        assert r['rms_load_error'][a] < 1.0
    # the raw error has the load cell's noise in it; the true one has not
    assert r['rms_load_error_raw']['ry'] > r['rms_load_error_true']['ry']
    # range of motion within 2 % of the specimen model's under ideal load control
    meas, true = r['primary_axis']['measured'], r['primary_axis']['true']
    assert r['rom_error_fraction'] < 0.02
    assert meas['rom_pos'] > 0 > meas['rom_neg']
    assert true['ez_stiffness_pos'] > 0 and meas['ez_stiffness_pos'] > 0
    assert meas['ez_stiffness_pos'] == pytest.approx(true['ez_stiffness_pos'], rel=0.25)
    # coupled motion: flexion moves x (the model's flexion-shear coupling)
    assert r['coupled_motion']['x'] > 1e-5
    assert (out / 'load_displacement.png').stat().st_size > 10_000
    assert (out / 'load_error.png').stat().st_size > 10_000
    assert json.loads((out / 'report.json').read_text())['controller'] == 'adaptive'
    s = read_series(out / 'bag', ['/hexabio/load_control/status'])['/hexabio/load_control/status']
    assert s['mode'].shape[1] == 6 and (s['mode'][:, 4] == 1).all()
    t = s['t'] - s['t'][0]  # the controller starts after the 0.5 s settle
    assert s['active'][t > 0.51].all() and not s['active'][t < 0.49].any()
    assert np.isfinite(s['gain']).all() and (s['gain'] > 0).all()


def test_position_baseline_loads_the_specimen_off_target(adaptive, tmp_path):
    _, ra = adaptive
    r = lt.run_load_trial(short_flexion(), spine(), 'position', tmp_path / 'p', rig=RIG)
    assert r['modes']['rx'] == 'unconstrained'  # judged against the load test
    assert r['protocol']['modes']['rx'] == 'position'
    # the motion is the ideal one's amplitude, but the load is not the target's
    assert r['primary_rms_error_fraction'] > 3 * ra['primary_rms_error_fraction']
    assert r['rms_load_error']['x'] > ra['rms_load_error']['x']


def test_specimen_failure_aborts_and_is_recorded(tmp_path):
    doc = copy.deepcopy(BASE)
    doc['axes']['ry']['failure_load'] = 3.0  # N*m on the elastic element
    sp = spine(doc)
    r = lt.run_load_trial(short_flexion(), sp, 'adaptive', tmp_path / 'f', rig=RIG)
    assert sp.failed_axes == ['ry']
    assert not r['complete'] and len(r['aborts']) == 1 and 'failure on ry' in r['aborts'][0]
    assert r['analysed_window'][1] < short_flexion().targets.analysed_intervals()[0][0]
    assert 'ABORTED' in lt.summary_line(r)
    ev = read_series(tmp_path / 'f' / 'bag', ['/hexabio/trial/events'])['/hexabio/trial/events']
    aborts = [m for e, m in zip(ev['event'], ev['message']) if e == EVENT_ABORT]
    assert len(aborts) == 1 and 'failure on ry' in aborts[0]


def test_a_stiffened_failure_is_caught_within_60_ms(tmp_path):
    """Under a 300 N follower load the flexion stiffens x1.81 (Gardner-Morse & Stokes): a
    3.5 N*m failure load on the elastic element, compared with its stiffened load, is reached
    within the 5 N*m test (compared with the unstiffened one, as before issue #19, it would
    have needed ~6.3 N*m and never failed); the abort follows the model's failure within
    60 ms (the drop's 50 ms and a controller cycle), and names it."""
    doc = copy.deepcopy(BASE)
    doc['axes']['ry']['failure_load'] = 3.5  # N*m
    sp = spine(doc)
    out = tmp_path / 'sf'
    r = lt.run_load_trial(short_flexion(follower=300.0), sp, 'adaptive', out, rig=RIG)
    assert sp.failed_axes == ['ry']
    assert len(r['aborts']) == 1 and 'specimen failure on ry' in r['aborts'][0]
    s = read_series(out / 'bag', ['/hexabio/sim/specimen_wrench_true', '/hexabio/trial/events'])
    w = s['/hexabio/sim/specimen_wrench_true']
    L = -w['wrench'][:, 4]  # the true flexion load on the specimen
    k_fail = int(np.argmax(np.abs(L)))  # the elastic element gave way at its peak load
    assert 3.5 < abs(L[k_fail]) < 5.0  # the stiffened 3.5 N*m (+ viscous, hysteresis)
    ev = s['/hexabio/trial/events']
    t_abort = [t for t, e in zip(ev['stamp_ns'], ev['event']) if e == EVENT_ABORT][0]
    assert 0 < (t_abort - w['stamp_ns'][k_fail]) * 1e-9 <= 0.06 + 0.008


def test_follower_load_holds_compression(tmp_path):
    r = lt.run_load_trial(short_flexion(follower=300.0), spine(), 'adaptive', tmp_path / 'fl',
                          rig=RIG)
    assert r['follower_load'] == 300.0
    assert r['rms_load_error']['z'] < 3.0  # around -300 N
    # the compression stiffens the flexion: a smaller range of motion than without it
    free = lt.ideal_response(short_flexion(), spine())[1][:, 4]
    assert r['primary_axis']['measured']['rom'] < 0.95 * np.ptp(free)


def test_curve_metrics_on_a_known_curve():
    t = np.linspace(0, 10, 5001)
    target = 10 * np.sin(2 * np.pi * 0.1 * t)
    disp = np.where(target > 0, 0.02 + target / 200, -0.01 + target / 100)  # EZ 200 / 100
    m = lt.curve_metrics(t, target, disp, target, (0.0, 10.0))
    assert m['rom_pos'] == pytest.approx(0.07, rel=1e-3)
    assert m['rom_neg'] == pytest.approx(-0.11, rel=1e-3)
    assert m['ez_stiffness_pos'] == pytest.approx(200, rel=1e-3)
    assert m['ez_stiffness_neg'] == pytest.approx(100, rel=1e-3)
    assert m['neutral_zone_pos'] == pytest.approx(0.02, abs=1e-3)
    assert m['neutral_zone_neg'] == pytest.approx(-0.01, abs=1e-3)


def test_shipped_load_protocols_load_with_and_without_follower():
    names = lt.available_load_protocols()
    assert len(names) == 6
    for n in names:
        lp = lt.load_load_protocol(n, 300.0)
        assert lp.follower_load == 300.0
        assert lp.targets.sample([lp.targets.move_time + 0.1]).offset[0, 2] == -300.0
        assert len(lp.targets.analysed_intervals()) == 1


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    assert lt.main(['--protocol', 'nope', '--out', str(tmp_path)]) == 2
    assert 'no such load protocol' in capsys.readouterr().err
    assert lt.main(['--protocol', 'flexion_ry_7p5Nm', '--out', str(tmp_path),
                    '--controller', 'magic']) == 2
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(dict(BASE, axes={'x': BASE['axes']['x']})))
    assert lt.main(['--protocol', 'flexion_ry_7p5Nm', '--out', str(tmp_path),
                    '--specimen', str(bad)]) == 2
    assert 'axes.y' in capsys.readouterr().err


SHORT_DOC = {'kind': 'joint_load', 'name': 'flexion_short', 'primary': 'ry',
             'modes': {'ry': 'load'}, 'move_time': 0.5, 'preconditioning_cycles': 1,
             'phases': [{'name': 'flexion', 'pause_before': 0.5, 'pause_after': 0.2,
                         'cycles': 1, 'axes': {'ry': {'waveform': 'sine', 'amplitude': 4.0,
                                                      'frequency': 0.25}}}]}


def test_the_table_command_writes_its_table(tmp_path, capsys):
    proto = tmp_path / 'short.yaml'
    proto.write_text(yaml.safe_dump(SHORT_DOC))
    assert load_table.main(['--out', str(tmp_path / 't'), '--tests', str(proto),
                          '--controller', 'adaptive', '--follower-load', '0']) == 0
    table = (tmp_path / 't' / 'table43.txt').read_text().splitlines()
    assert table[0].split()[:3] == ['test', 'follower', 'ctl'] and len(table) == 4
    row = json.loads((tmp_path / 't' / 'table43.json').read_text())[0]
    assert row['controller'] == 'adaptive' and set(row['rms_load_error']) == set(lt.AXES)
    assert f'{row["rms_load_error"]["ry"]:11.4f}' in table[2]


@pytest.mark.parametrize('args, why', [
    (['--tests', 'no_such_test'], 'no such load protocol'),
    (['--follower-load', '0,heavy'], 'heavy'),
])
def test_a_bad_table_argument_is_a_usage_error_before_any_trial(tmp_path, capsys, args, why):
    with pytest.raises(SystemExit) as exit_:
        load_table.main(['--out', str(tmp_path / 't'), *args])
    assert exit_.value.code == 2 and why in capsys.readouterr().err
    assert not (tmp_path / 't').exists()


def test_an_abort_before_any_load_reports_no_percentage_of_it(tmp_path):
    """The controller aborts while the 300 N follower load ramps in (z's load limit set to
    160 N), before the primary is loaded: the analysed window's peak target is 0, so there
    is no percentage of it (this printed 6e13 %), and report.json has JSON booleans."""
    limit = list(JointLoadParams().load_limit)
    limit[2] = 160.0  # N: the interlock (2x) still clears the follower load
    out = tmp_path / 'early'
    r = lt.run_load_trial(short_flexion(follower=300.0), spine(), 'adaptive', out, rig=RIG,
                          params=JointLoadParams(load_limit=limit))
    assert r['aborts'] and 'load limit on z' in r['aborts'][0]
    assert r['peak_target_load'] == 0.0 and r['primary_rms_error_fraction'] is None
    assert 'primary n/a of peak' in lt.summary_line(r)
    row = dict(r, test='flexion_short', follower_load=300.0)
    assert load_table.format_table([row]).splitlines()[2].split()[-2:] == ['n/a', INVALID_MARK]
    # the off-axis pairs: every DOF but the primary (ry), force and moment apart
    e = r['rms_load_error_true']
    assert r['off_axis_rms_true'] == {'force': max(e['x'], e['y'], e['z']),
                                      'moment': max(e['rx'], e['rz'])}
    saved = json.loads((out / 'report.json').read_text())
    assert saved['complete'] is False and saved['valid'] is False
    assert saved['run']['load_control_aborted'] is True
    assert saved['primary_rms_error_fraction'] is None
