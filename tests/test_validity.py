"""Trials tell the truth (issue #13): a trial that held, aborted, faulted, lost a node or its
timing is reported invalid, its tables mark it and its command exits 1 with the reason last.

The reasons are checked on synthetic reports (one per cause), then two real offline trials
run through the ``hexabio trial`` command in their own process: one made to hold on purpose,
one that runs clean.
"""
import copy
import json

import pytest
import yaml

from hexabio_bringup.report.trial_report import format_table
from hexabio_bringup.report.validity import (
    exit_status,
    INVALID_MARK,
    LATE_FRACTION_LIMIT,
    load_table_failures,
    load_trial_validity,
    mark,
    trial_validity,
)
from hexabio_studies import load_table
from hexabio_studies import preload_trials as pt

from helpers.processes import run

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
LEGS = '/hexabio/legs/state'


def offline_report(**run):
    """A valid offline position trial report, as run_one writes it."""
    report = {
        'metadata': {'settle_time': '0.5', 'clock': 'offline'},
        'protocol': {'name': 'hold_home', 'duration': 5.0},
        'samples_analysed': 4000, 'warnings': [],
        'rms_tracking_error': dict.fromkeys(AXES, 1e-7),
        'faults': {'count': 0, 'by_severity': {}, 'by_code': {}, 'list': []},
        'timing': {LEGS: {'messages': 5501, 'sequence': {'missing': 0, 'gaps': 0}}},
        'run': {'clock': 'offline', 'realtime_factor': 3.0, 'servo_holds': 0,
                'servo_counters': {'holds': 0, 'by_reason': {}}, 'sim_status': 0,
                'sim_fault': ''}}
    report['run'].update(run)
    return report


def graph_report(clock='lockstep', **run):
    """A valid graph trial report (lockstep by default)."""
    report = offline_report()
    report['metadata']['clock'] = clock
    report['run'] = {
        'clock': clock, 'steps': 5501, 'steps_expected': 5501, 'aborted': '',
        'nodes_lost': [], 'faults': [], 'realtime_factor': 0.5,
        'exit_codes': {'recorder': 0, 'sim_rig': 0, 'sensing_frame_estimator': 0,
                       'leg_servo': 0},
        'diagnostics': {'leg_servo': {'holds': '3', 'holds_by_reason':
                                      json.dumps({'no setpoint yet': 3})},
                        'sim_rig': {'late_fraction': '0.01'}}}
    report['run'].update(run)
    return report


def fault(severity, source, message):
    return {'t': 1.0, 'severity': severity, 'code': 'FAULT_LIMIT', 'source': source,
            'field': '', 'message': message}


def with_faults(report, *faults):
    report['faults'] = {'count': len(faults), 'list': list(faults), 'by_severity': {
        s: sum(f['severity'] == s for f in faults) for s in {f['severity'] for f in faults}}}
    return report


def test_clean_offline_and_graph_trials_are_valid():
    assert trial_validity(offline_report()) == []
    assert trial_validity(graph_report()) == []
    assert trial_validity(graph_report('realtime')) == []


def test_an_aborted_run_is_invalid():
    reasons = trial_validity(graph_report(aborted='sim_rig: stale command: no command '
                                                  'for 251 ms'))
    assert reasons == ['the run aborted: sim_rig: stale command: no command for 251 ms']


def test_servo_holds_are_counted_per_reason_without_those_before_the_first_setpoint():
    held = offline_report(servo_counters={'holds': 6515, 'by_reason': {
        'no setpoint yet': 3, 'pose error': 6512}})
    assert trial_validity(held) == ['leg_servo held 6512 cycles (pose error)']
    two = offline_report(servo_counters={'by_reason': {'pose error': 10, 'oscillation': 90}})
    assert trial_validity(two) == ['leg_servo held 100 cycles (oscillation 90, pose error 10)']
    # a load trial's first step has no setpoint by design: not a reason
    assert trial_validity(offline_report(servo_counters={'by_reason': {
        'no setpoint yet': 1}})) == []


def test_graph_servo_holds_come_from_its_diagnostics_or_their_total_in_older_reports():
    report = graph_report()
    report['run']['diagnostics']['leg_servo']['holds_by_reason'] = json.dumps(
        {'no setpoint yet': 492, 'stale state': 33})
    assert trial_validity(report) == ['leg_servo held 33 cycles (stale state)']
    del report['run']['diagnostics']['leg_servo']['holds_by_reason']
    (reason,) = trial_validity(report)
    assert reason.startswith('leg_servo held 3 cycles (reasons not reported')
    report['run']['diagnostics']['leg_servo']['holds'] = '0'
    assert trial_validity(report) == []


def test_fault_severity_faults_are_reasons_and_warnings_are_not():
    warn = with_faults(graph_report(), fault('SEVERITY_WARN', 'leg_servo',
                                             'holding: no setpoint yet'))
    assert trial_validity(warn) == []
    one = with_faults(graph_report(), fault('SEVERITY_FAULT', 'sim_rig', 'limit: leg 3'))
    assert trial_validity(one) == ['1 FAULT reported: sim_rig: limit: leg 3']
    two = with_faults(graph_report(), fault('SEVERITY_FAULT', 'sim_rig', 'limit: leg 3'),
                      fault('SEVERITY_FAULT', 'sim_rig', 'limit: leg 4'))
    assert trial_validity(two) == ['2 FAULTs reported, the first sim_rig: limit: leg 3']
    # the FAULT that aborted the run is that abort, named once
    aborted = with_faults(graph_report(aborted='sim_rig: limit: leg 3'),
                          fault('SEVERITY_FAULT', 'sim_rig', 'limit: leg 3'))
    assert trial_validity(aborted) == ['the run aborted: sim_rig: limit: leg 3']


def test_an_offline_rig_that_ends_in_a_fault_is_invalid():
    assert trial_validity(offline_report(sim_fault='limit: actuator leg 2 left the stroke',
                                         sim_status=2)) == [
        'the rig ended the trial in a fault: limit: actuator leg 2 left the stroke']
    assert trial_validity(offline_report(sim_status=2)) == [
        'the rig ended the trial in a fault: STATUS_FAULT']


def test_a_node_that_exited_badly_or_was_lost_is_a_reason():
    codes = {'recorder': 0, 'sim_rig': 0, 'sensing_frame_estimator': -11, 'leg_servo': None}
    assert trial_validity(graph_report(exit_codes=codes)) == [
        'node sensing_frame_estimator exited with code -11',
        'node leg_servo was killed (it has no exit code)']
    lost = trial_validity(graph_report(nodes_lost=['leg_servo']))
    assert lost == ['1 node lost during the trial: leg_servo']
    # the runner's abort names the lost node already
    assert trial_validity(graph_report(nodes_lost=['leg_servo'],
                                       aborted='node lost: leg_servo')) == [
        'the run aborted: node lost: leg_servo']


def test_real_time_trials_hold_the_rig_to_the_late_fraction_limit():
    late = graph_report('realtime')
    late['run']['diagnostics']['sim_rig']['late_fraction'] = '0.123'
    assert trial_validity(late) == [
        "real time: 12.3 % of the rig's cycles late (limit 5 %)"]
    late['run']['diagnostics']['sim_rig']['late_fraction'] = str(LATE_FRACTION_LIMIT)
    assert trial_validity(late) == []
    del late['run']['diagnostics']['sim_rig']
    (reason,) = trial_validity(late)
    assert reason.startswith('real time: sim_rig reported no cycle timing')
    # lockstep and offline trials are not judged on the wall clock
    lockstep = graph_report()
    lockstep['run']['diagnostics']['sim_rig']['late_fraction'] = '0.5'
    assert trial_validity(lockstep) == []


def test_lockstep_trials_must_run_and_record_every_step():
    short = graph_report(steps=3000)
    assert trial_validity(short) == ["lockstep: the rig ran 3000 of the protocol's 5501 steps"]
    # without the runner's count: settle (metadata) + the protocol's duration, 1 kHz
    del short['run']['steps_expected']
    assert trial_validity(short) == ["lockstep: the rig ran 3000 of the protocol's 5501 steps"]
    # an aborted run is short because it aborted: one reason, the abort
    assert trial_validity(graph_report(steps=3000, aborted='sim_rig: limit')) == [
        'the run aborted: sim_rig: limit']
    lost = graph_report()
    lost['timing'][LEGS] = {'messages': 5400, 'sequence': {'missing': 101, 'gaps': 2}}
    assert trial_validity(lost) == [
        'lockstep: the bag holds 5400 of the 5501 legs/state samples the rig published',
        'lockstep: 101 legs/state sequence numbers missing from the bag (2 gaps)']


def test_a_trial_that_measured_nothing_is_invalid():
    nothing = offline_report()
    nothing['samples_analysed'] = 0
    nothing['warnings'] = ['no measured sample falls in an analysed cycle']
    assert trial_validity(nothing) == [
        'no measured sample falls in an analysed cycle (0 samples analysed)']


def load_report(controller='adaptive', **run):
    report = {'controller': controller, 'complete': True, 'aborts': [],
              'analysed_window': [18.5, 38.5], 'rms_load_error': dict.fromkeys(AXES, 0.1),
              'primary_rms_error_fraction': 0.003, 'rom_error_fraction': 0.001,
              'modes': dict.fromkeys(AXES, 'unconstrained'),
              'run': {'clock': 'offline', 'servo_holds': 1, 'sim_status': 0, 'sim_fault': '',
                      'servo_counters': {'by_reason': {'no setpoint yet': 1}},
                      'load_control_aborted': False}}
    report['run'].update(run)
    return report


def test_load_trials_are_invalid_when_incomplete_aborted_or_their_run_failed():
    assert load_trial_validity(load_report()) == []
    aborted = load_report('fixed')
    aborted.update(complete=False, aborts=['load limit on rz: |18.97| > 15 N*m'])
    assert load_trial_validity(aborted) == [
        'the load controller aborted: load limit on rz: |18.97| > 15 N*m']
    short = load_report()
    short['complete'] = False
    assert load_trial_validity(short) == ['the trial ended before its analysed cycle at 38.5 s']
    held = load_report(servo_counters={'by_reason': {'no setpoint yet': 1, 'pose error': 7}})
    assert load_trial_validity(held) == ['leg_servo held 7 cycles (pose error)']
    # the real-time runner aborts on the load controller's FAULT: that abort, named once
    rt = load_report(clock='realtime', aborted='joint_load_controller: load limit on rz',
                     diagnostics={'sim_rig': {'late_fraction': '0.3'}})
    rt.update(complete=False, aborts=['load limit on rz'])
    assert load_trial_validity(rt) == [
        'the load controller aborted: load limit on rz',
        "real time: 30.0 % of the rig's cycles late (limit 5 %)"]


def test_a_load_trial_that_never_reached_its_load_is_invalid():
    """Below 80 % of its peak target in the analysed cycle, its errors are fractions of a
    load the specimen never saw."""
    low = dict(load_report(), primary='ry', units={'ry': 'N*m'}, peak_target_load=7.5,
               peak_primary_load=5.9)
    assert load_trial_validity(low) == [
        'the primary load on ry reached 5.9 N*m, 79 % of its peak target 7.5 N*m (at least '
        '80 % needed)']
    assert load_table_failures(dict(low, controller='fixed'), baseline=True) == []
    assert load_trial_validity(dict(low, peak_primary_load=6.0)) == []
    # an aborted trial is judged on its abort, not on the load of what ran
    aborted = dict(low, complete=False, aborts=['load limit on z: |-163.9| > 160 N'])
    assert load_trial_validity(aborted) == [
        'the load controller aborted: load limit on z: |-163.9| > 160 N']
    # no peak (an older report, or none asked for): not judged on it
    assert load_trial_validity(dict(low, peak_target_load=0.0)) == []
    assert load_trial_validity(load_report()) == []


def test_a_baseline_abort_is_a_result_of_the_table_and_its_broken_run_is_not():
    aborted = load_report('fixed')
    aborted.update(complete=False, aborts=['load limit on rz: |18.97| > 15 N*m'])
    assert load_table_failures(aborted, baseline=True) == []
    assert load_table_failures(aborted, baseline=False) == load_trial_validity(aborted)
    broken = load_report('fixed', clock='lockstep', steps=100, steps_expected=5000,
                         exit_codes={'sim_rig': -9})
    assert load_table_failures(broken, baseline=True) == [
        'node sim_rig exited with code -9', "lockstep: the rig ran 100 of the protocol's "
                                            '5000 steps']


def test_tables_mark_invalid_trials():
    good = mark(offline_report(), [])
    bad = mark(offline_report(), ['leg_servo held 6512 cycles (pose error)'])
    table = format_table({'siso': good, 'decoupled': bad}).splitlines()
    assert f'decoupled {INVALID_MARK}' in table[1] and f'siso {INVALID_MARK}' not in table[1]
    assert f'{INVALID_MARK} decoupled: leg_servo held 6512 cycles (pose error)' in table
    assert INVALID_MARK not in format_table({'siso': good, 'decoupled': good})
    # an older report without a verdict is judged from its run
    old = offline_report(sim_status=2, sim_fault='limit: leg 1')
    assert INVALID_MARK in format_table({'siso': good, 'old': old})
    row = {'test': 'axial_rotation_rz_7p5Nm', 'follower_load': 300.0, 'controller': 'fixed',
           'error': 'aborted: load limit on rz'}
    mark(row, ['the load controller aborted: load limit on rz'])
    text = load_table.format_table([row])
    assert text.splitlines()[2].endswith(INVALID_MARK)
    assert 'a baseline\'s (fixed, position) own abort is a reported result' in text
    modes = {m: _preload_report(m) for m in ('dead_mass', 'active')}
    mark(modes['active'], ['leg_servo held 5 cycles (pose error)'])
    summary = pt.summarise(modes, ['x'], 1.0)
    assert not summary['modes']['active']['valid'] and summary['modes']['dead_mass']['valid']
    text = pt.format_summary({'gains': {'default': {'hold_home': summary}},
                              'servo_params': {'default': {}}})
    assert f'active {INVALID_MARK}' in text and f'dead_mass {INVALID_MARK}' not in text


def _preload_report(mode):
    r = offline_report(backlash_crossings_per_leg=[0] * 6, sim_time=5.5, preload=mode)
    return mark(r, [])


def test_exit_status_puts_the_reasons_last(capsys):
    assert exit_status('hexabio trial', {'siso': [], 'decoupled': []}) == 0
    assert exit_status('hexabio trial', {'siso': [], 'decoupled': ['a', 'b']}) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[-1] == 'hexabio trial: decoupled: invalid: a; b'


MOVE = {'name': 'move_x', 'description': 'a 10 mm x move, then a hold',
        'start_pose': [0.01, 0.0, 0.0, 0.0, 0.0, 0.0], 'move_time': 0.5,
        'preconditioning_cycles': 0,
        'phases': [{'name': 'hold', 'cycles': 1,
                    'axes': {'x': {'waveform': 'hold', 'amplitude': 0.0, 'duration': 1.0}}}]}


def test_a_trial_that_held_exits_1_with_the_reason_last(tmp_path):
    """A position loop gain of 2500 1/s leaves the loop no phase margin at 1 kHz
    (servo_step.stale_state_limit): it rings up during the move and the oscillation guard
    holds the rig, as designed. (Legs limited to 1 mm/s, which this test used before, now
    refuse the 10 mm move before anything moves: hexabio_bringup.feasibility.)"""
    protocol = tmp_path / 'move_x.yaml'
    protocol.write_text(yaml.safe_dump(copy.deepcopy(MOVE)))
    out = tmp_path / 'held'
    r = run('hexabio', 'trial', '--protocol', protocol, '--offline', '--quiet', '--out', out,
            '--servo-param', 'kp=2500', timeout=300)
    assert r.returncode == 1, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith('hexabio trial: decoupled: invalid: leg_servo held '), last
    report = json.loads((out / 'report.json').read_text())
    assert report['valid'] is False
    assert report['invalid_reasons'][0].startswith('leg_servo held ')
    assert 'INVALID' in r.stdout and 'invalid: leg_servo held' in r.stdout


def test_a_clean_trial_exits_0_with_one_summary_line(tmp_path):
    out = tmp_path / 'clean'
    r = run('hexabio', 'trial', '--protocol', 'hold_home', '--offline', '--quiet', '--out',
            out, timeout=300)
    assert r.returncode == 0, r.stderr
    (line,) = r.stdout.strip().splitlines()
    assert line.startswith('decoupled: valid: RMS tracking error: x ')
    assert 'x real time' in line and 'clock offline' in line
    report = json.loads((out / 'report.json').read_text())
    assert report['valid'] is True and report['invalid_reasons'] == []
    assert report['run']['clock'] == 'offline'


@pytest.mark.parametrize('prog', ['load-trial', 'load-trials', 'load-robustness',
                                  'preload-trials', 'wrist-study', 'trial', 'spec'])
def test_every_trial_command_states_its_exit_rule(prog):
    r = run('hexabio', prog, '--help')
    assert r.returncode == 0 and 'Exit status' in r.stdout.replace('\n', ' '), r.stdout
