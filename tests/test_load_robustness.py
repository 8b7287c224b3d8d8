"""The robustness benchmark (issue #19): ``hexabio load-robustness`` judges every run on the
issue's targets, the true off-axis load included, tests each class at its own moment, and
writes its table, JSON and plot.

The judging, table and plot are checked on synthetic reports; one real run goes through the
command's main(); the cervical class's scaled protocol is checked without running a trial.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from hexabio_bringup import load_trials as lt
from hexabio_sim.specimens.spine_family import CLASSES
from hexabio_studies import load_robustness as lr

AXES = lt.AXES


def report(**kw):
    """A report that meets every target (what joint_load_report and run_load_trial write)."""
    r = {'complete': True, 'aborts': [], 'primary_rms_error_fraction': 0.005,
         'rom_error_fraction': 0.004, 'peak_target_load': 7.5, 'peak_primary_load': 7.49,
         'off_axis_rms': {'force': 0.30, 'moment': 0.010},
         'off_axis_rms_true': {'force': 0.40, 'moment': 0.020},
         'rms_load_error': dict.fromkeys(AXES, 0.01),
         'rms_load_error_true': dict.fromkeys(AXES, 0.01),
         'valid': True, 'invalid_reasons': []}
    r.update(kw)
    return r


def row(cls='human_lumbar', specimen='human_lumbar-1-0', controller='adaptive', **kw):
    job = {'class': cls, 'specimen': specimen, 'test': 'flexion_ry_7p5Nm',
           'protocol': 'flexion_ry_7p5Nm', 'test_moment': 7.5, 'follower_load': 0.0,
           'controller': controller, 'preload': 'active', 'dir': 'x'}
    return lr.make_row(job, report(**kw))


def test_a_run_within_every_target_meets_them():
    v = lr.judge(report())
    assert v['targets'] == dict.fromkeys(lr.TARGETS, True) and v['meets'] is True
    assert v['off_axis_score_true'] == pytest.approx(max(0.40 / 0.5, 0.020 / 0.03))
    assert v['false_alarm'] is False


@pytest.mark.parametrize('change, missed', [
    ({'off_axis_rms_true': {'force': 0.6, 'moment': 0.02}}, 'off_axis_true'),
    ({'off_axis_rms_true': {'force': 0.4, 'moment': 0.031}}, 'off_axis_true'),
    ({'off_axis_rms': {'force': 0.51, 'moment': 0.0}}, 'off_axis'),
    ({'primary_rms_error_fraction': 0.021}, 'primary'),
    ({'primary_rms_error_fraction': None}, 'primary'),
    ({'rom_error_fraction': 0.025}, 'rom'),
    ({'rom_error_fraction': None}, 'rom'),
])
def test_one_target_missed_is_not_meeting_them(change, missed):
    v = lr.judge(report(**change))
    assert [t for t, ok in v['targets'].items() if not ok] == [missed]
    assert v['meets'] is False


def test_the_filtered_figure_alone_does_not_pass_a_run():
    # the case: 0.48 N filtered (within) against 0.66 N true (beyond)
    v = lr.judge(report(off_axis_rms={'force': 0.48, 'moment': 0.0},
                        off_axis_rms_true={'force': 0.66, 'moment': 0.0}))
    assert v['targets']['off_axis'] and not v['targets']['off_axis_true']
    assert not v['meets'] and v['off_axis_score_true'] == pytest.approx(1.32)


def test_an_abort_meets_no_target_and_a_failure_abort_is_a_false_alarm():
    failure = report(complete=False, aborts=['specimen failure on ry: load fell from 7.1 to '
                                             '2 N*m'], valid=False)
    v = lr.judge(failure)
    assert v['targets'] == dict.fromkeys(lr.TARGETS, False)
    assert v['false_alarm'] is True and v['meets'] is False
    limit = lr.judge(report(complete=False, aborts=['load limit on rz: |18.97| > 15 N*m']))
    assert limit['false_alarm'] is False and not limit['targets']['completed']


def test_an_invalid_trial_does_not_meet_whatever_its_figures():
    v = lr.judge(report(valid=False, invalid_reasons=['leg_servo held 7 cycles (pose error)']))
    assert all(v['targets'].values()) and v['meets'] is False


def test_a_run_that_could_not_run_is_a_failed_row():
    job = {'class': 'stiff', 'specimen': 'stiff-1-0', 'test': 'flexion_ry_7p5Nm',
           'protocol': 'flexion_ry_7p5Nm', 'test_moment': 7.5, 'follower_load': 300.0,
           'controller': 'position', 'preload': 'active', 'dir': 'd'}
    r = lr.make_row(job, None, 'ProtocolError: beyond the legs')
    assert r['meets'] is False and r['valid'] is False
    assert r['invalid_reasons'] == ['ProtocolError: beyond the legs']
    assert 'FAILED: ProtocolError: beyond the legs' in lr.robust_line(r)


def test_off_axis_score():
    assert lr.off_axis_score({'force': 0.25, 'moment': 0.03}) == 1.0
    assert lr.off_axis_score({'force': 1.0, 'moment': 0.0}) == 2.0
    assert lr.off_axis_score(None) is None


def synthetic_rows():
    return [
        row(specimen='human_lumbar-1-0'),
        row(specimen='human_lumbar-1-1', off_axis_rms_true={'force': 0.6, 'moment': 0.0}),
        row(specimen='human_lumbar-1-0', controller='fixed',
            off_axis_rms_true={'force': 2.0, 'moment': 0.0}),
        row(specimen='human_lumbar-1-1', controller='fixed', complete=False, valid=False,
            aborts=['specimen failure on ry: load fell'],
            invalid_reasons=['the load controller aborted: specimen failure on ry: load fell']),
        row('stiff', 'stiff-1-0'),
        row('stiff', 'stiff-1-0', controller='fixed', primary_rms_error_fraction=None,
            off_axis_rms_true={'force': 0.1, 'moment': 0.09}),
    ]


def test_the_table_counts_shares_alarms_and_the_worst_run_per_class_and_controller():
    rows = synthetic_rows()
    lines = lr.robustness_summary(rows)
    by = {tuple(ln.split()[:2]): ln for ln in lines if ln.startswith(('human_', 'stiff '))}
    overall = [ln for ln in lines if ln.startswith('all classes')]
    cells = by[('human_lumbar', 'adaptive')].split()
    # runs, completed, primary, rom, off_axis, off_axis_true, all, alarms
    assert cells[2:10] == ['2', '100.0', '100.0', '100.0', '100.0', '50.0', '50.0', '0']
    assert cells[10:12] == ['1.20', 'human_lumbar-1-1']  # 0.6 N / 0.5 N
    cells = by[('human_lumbar', 'fixed')].split()
    assert cells[2:10] == ['2', '50.0', '50.0', '50.0', '50.0', '0.0', '0.0', '1']
    assert cells[10:12] == ['4.00', 'human_lumbar-1-0']
    cells = by[('stiff', 'fixed')].split()
    assert cells[4] == '0.0' and cells[10] == '3.00'  # primary n/a: not met; 0.09 / 0.03
    assert [ln.split()[2:4] + ln.split()[9:10] for ln in overall] == [
        ['adaptive', '3', '66.7'], ['fixed', '3', '0.0']]
    assert 'adaptive: meets every target on 2 of 3 runs (66.7 %); 0 false specimen-failure ' \
           'alarms' in lines
    assert 'fixed: meets every target on 0 of 3 runs (0.0 %); 1 false specimen-failure ' \
           'alarm' in lines


def test_the_report_lists_every_failing_run_and_the_false_alarms():
    rows = synthetic_rows()
    text = lr.format_report(rows)
    assert 'runs that missed a target or are invalid: 4 of 6' in text
    failing = [ln for ln in text.splitlines() if ln.startswith('  human_lumbar-1-1 flexion_')]
    assert failing[0].startswith('  human_lumbar-1-1 flexion_ry_7p5Nm F0 adaptive: misses '
                                 'off_axis_true; off-axis 0.300 N 0.0100 N*m (true 0.600 N')
    assert 'ABORTED: specimen failure on ry: load fell (false alarm' in failing[1]
    assert 'human_lumbar-1-0 flexion_ry_7p5Nm F0 adaptive: meets' not in text
    assert 'primary n/a, ROM error 0.40 %' in text  # the stiff fixed run
    assert 'false specimen-failure alarms (no class specimen has a failure load):' in text
    assert '*invalid* human_lumbar-1-1 flexion_ry_7p5Nm F0 fixed: the load controller' in text


def test_the_plot_is_written_with_runs_that_have_no_score(tmp_path):
    rows = synthetic_rows()
    rows[0]['off_axis_score_true'] = 0.0  # drawn at the log axis' floor
    job = {'class': 'coupled', 'specimen': 'coupled-1-0', 'test': 't', 'protocol': 't',
           'test_moment': 7.5, 'follower_load': 0.0, 'controller': 'adaptive',
           'preload': 'active', 'dir': 'd'}
    rows.append(lr.make_row(job, None, 'RuntimeError: no data'))
    lr.plot_robustness(rows, tmp_path / 'robustness.png')
    assert (tmp_path / 'robustness.png').stat().st_size > 20_000


def peak(lp, axis):
    t = np.linspace(0.0, lp.duration, 40001)
    return float(np.max(np.abs(lp.targets.sample(t).offset[:, lt.AXES.index(axis)])))


def test_the_cervical_class_runs_its_tests_at_its_own_moment(tmp_path):
    """The cervical class's moment tests are built at 1.5 N*m, not at the file's 7.5 N*m;
    the lumbar classes' stay at 7.5; force tests keep their amplitude (no trial runs)."""
    assert CLASSES['human_cervical'].test_moment == 1.5
    args = lr.build_parser().parse_args(
        ['--out', str(tmp_path / 'out'), '--classes', 'human_cervical,human_lumbar',
         '--n-per-class', '1', '--tests', 'flexion_ry_7p5Nm,shear_lateral_y_50N',
         '--follower-load', '0,300', '--controller', 'adaptive'])
    jobs, docs = lr._plan(args)
    assert sorted(docs) == ['human_cervical-1-0', 'human_lumbar-1-0']
    tests = {(j['class'], j['test'], j['follower_load']) for j in jobs}
    assert tests == {(k, t, F) for k, t in (('human_cervical', 'flexion_ry_1p5Nm'),
                                            ('human_lumbar', 'flexion_ry_7p5Nm'),
                                            ('human_cervical', 'shear_lateral_y_50N'),
                                            ('human_lumbar', 'shear_lateral_y_50N'))
                     for F in (0.0, 300.0)}
    cervical = next(j for j in jobs if j['test'] == 'flexion_ry_1p5Nm'
                    and j['follower_load'] == 300.0)
    assert cervical['dir'].endswith('human_cervical-1-0/flexion_ry_1p5Nm_F300/adaptive')
    lp = lr.class_protocol(cervical['protocol'], cervical['test_moment'], 300.0)
    assert lp.name == 'flexion_ry_1p5Nm' and lp.follower_load == 300.0
    assert peak(lp, 'ry') == pytest.approx(1.5, rel=1e-4)
    assert peak(lr.class_protocol('flexion_ry_7p5Nm', 7.5), 'ry') == pytest.approx(7.5,
                                                                                  rel=1e-4)
    assert peak(lr.class_protocol('shear_lateral_y_50N', 1.5), 'y') == pytest.approx(
        50.0, rel=1e-4)
    assert not (tmp_path / 'out').exists()  # planning writes nothing


def test_bad_arguments_exit_2_before_anything_runs(tmp_path, capsys):
    out = str(tmp_path / 'o')
    assert lr.robustness_main(['--out', out, '--classes', 'ovine']) == 2
    assert "--classes 'ovine': each must be one of human_lumbar" in capsys.readouterr().err
    assert lr.robustness_main(['--out', out, '--tests', 'nope']) == 2
    assert 'no such load protocol' in capsys.readouterr().err
    assert lr.robustness_main(['--out', out, '--controller', 'fixed', '--require', '0.9']) == 2
    assert '--require judges the adaptive controller' in capsys.readouterr().err
    assert lr.robustness_main(['--out', out, '--tests', 'compression_z_300N',
                               '--follower-load', '300', '--jobs', '2']) == 2
    assert 'nothing to run' in capsys.readouterr().err
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'f').write_text('')
    assert lr.robustness_main(['--out', str(tmp_path / 'full')]) == 2
    assert 'exists and is not empty' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


def strings_that_are_booleans(x, path=''):
    """Paths of every string 'True'/'False' in a JSON document (a numpy bool's str)."""
    if isinstance(x, dict):
        return [p for k, v in x.items() for p in strings_that_are_booleans(v, f'{path}.{k}')]
    if isinstance(x, list):
        return [p for i, v in enumerate(x) for p in strings_that_are_booleans(v, f'{path}.{i}')]
    return [path] if x in ('True', 'False') else []


def test_one_real_run_writes_its_table_json_plot_and_keeps_a_failed_bag(tmp_path, capsys):
    out = tmp_path / 'rob'
    status = lr.robustness_main(['--out', str(out), '--classes', 'human_lumbar',
                                 '--n-per-class', '1', '--tests', 'flexion_ry_7p5Nm',
                                 '--follower-load', '0', '--controller', 'adaptive',
                                 '--jobs', '1'])
    stdout = capsys.readouterr().out
    (r,) = json.loads((out / 'robustness.json').read_text())
    assert status == (0 if r['valid'] else 1)  # --require not given: validity alone
    assert (r['class'], r['specimen'], r['test'], r['controller']) == (
        'human_lumbar', 'human_lumbar-1-0', 'flexion_ry_7p5Nm', 'adaptive')
    run_dir = out / r['dir']
    assert run_dir == out / 'human_lumbar-1-0' / 'flexion_ry_7p5Nm_F0' / 'adaptive'
    spec = (out / 'human_lumbar-1-0' / 'specimen.yaml').read_text()
    assert 'class human_lumbar' in spec
    rep = json.loads((run_dir / 'report.json').read_text())
    # JSON booleans, never the string a numpy bool becomes
    assert rep['complete'] is True or rep['complete'] is False
    assert rep['valid'] is True or rep['valid'] is False
    assert strings_that_are_booleans(rep) == [] and strings_that_are_booleans(r) == []
    assert r['meets'] in (True, False) and set(r['targets']) == set(lr.TARGETS)
    # the row's figures are the report's, its off-axis pair the report's RMS over ry's others
    off = [a for a in AXES if a != 'ry']
    for key, rms in (('off_axis_rms', 'rms_load_error'),
                     ('off_axis_rms_true', 'rms_load_error_true')):
        assert rep[key] == r[key] == {'force': max(rep[rms][a] for a in off[:3]),
                                      'moment': max(rep[rms][a] for a in off[3:])}
    assert r['off_axis_score_true'] == pytest.approx(lr.off_axis_score(rep['off_axis_rms_true']))
    assert r['meets'] == lr.judge(rep)['meets']
    assert rep['peak_target_load'] == pytest.approx(7.5, rel=1e-3)
    assert 0.0 < rep['peak_primary_load'] < 10.0
    # --keep-bags failed: the bag stays exactly when the run missed a target
    assert (run_dir / 'bag').exists() == (not r['meets']) == r['bag_kept']
    assert (run_dir / 'report.json').exists() and (run_dir / 'load_error.png').exists()
    text = (out / 'robustness.txt').read_text()
    assert text.splitlines()[2].split()[:3] == ['human_lumbar', 'adaptive', '1']
    assert f'adaptive: meets every target on {int(r["meets"])} of 1 runs' in text
    assert lr.robust_line(r) in stdout
    assert (out / 'robustness.png').stat().st_size > 20_000


def test_a_run_missing_the_required_share_exits_1_saying_so_last(tmp_path, capsys,
                                                                  monkeypatch):
    """--require, with the run itself replaced by a report that misses the true off-axis
    target (the command's own machinery: rows, table, exit status)."""
    def fake(job):
        from pathlib import Path
        Path(job['dir']).mkdir(parents=True)
        return copy.deepcopy(report(off_axis_rms_true={'force': 0.7, 'moment': 0.0})), None, 1.0
    monkeypatch.setattr(lr, 'run_job', fake)
    out = tmp_path / 'req'
    assert lr.robustness_main(['--out', str(out), '--classes', 'stiff', '--n-per-class', '2',
                               '--tests', 'flexion_ry_7p5Nm', '--follower-load', '0',
                               '--controller', 'adaptive', '--jobs', '1',
                               '--require', '0.5']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == ('hexabio load-robustness: adaptive meets every target on 0 of 2 runs '
                       '(0.0 %), below --require 0.5')
    rows = json.loads((out / 'robustness.json').read_text())
    assert [r['specimen'] for r in rows] == ['stiff-1-0', 'stiff-1-1']
    assert all(r['targets']['off_axis'] and not r['targets']['off_axis_true'] for r in rows)


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def test_killing_the_command_ends_its_workers(tmp_path):
    """SIGKILL of the command (a CI timeout, a killed terminal) must not leave its worker
    processes running their trials: they ended with it (PR_SET_PDEATHSIG), and so does the
    pool's resource tracker."""
    import os
    import signal
    import subprocess
    import time
    p = subprocess.Popen(['hexabio', 'load-robustness', '--out', str(tmp_path / 'k'),
                          '--classes', 'human_lumbar', '--n-per-class', '1',
                          '--tests', 'flexion_ry_7p5Nm', '--controller', 'adaptive',
                          '--jobs', '2'], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 120
        started = tmp_path / 'k'
        # two workers and the tracker, and a trial started (its worker is past its setup)
        while time.monotonic() < deadline and not (len(kids) >= 3
                                                   and list(started.glob('*/*/adaptive'))):
            time.sleep(0.5)
            kids = _children(p.pid)
        assert len(kids) >= 3, kids
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.2)
        assert not [k for k in kids if _alive(k)]
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        for k in kids:
            if _alive(k):
                os.kill(k, signal.SIGKILL)


# the fixed seed set (spine_family.TEST_SEED, one specimen a class) over the six Table 4.1
# tests with and without a 300 N follower load (the compression test without): 55 runs.
# Measured at issue #19's end: FIXED_SET_MEETS of them meet every target; the misses are the
# cervical unit's flexion with and without the follower load (true z 0.55 and 0.63 N, the
# filtered 0.32-0.37 N: the primary's ~10 Hz command jitter, which the legs track imperfectly,
# against its 2.9e6 N/m sticking disc). The test guards that share (2 runs of slack for a
# platform's rounding) and the targets every run meets.
FIXED_SET_MEETS = 53


def test_the_fixed_seed_set_over_the_six_table_4_1_tests(tmp_path):
    from hexabio_control.joint_load import available_load_protocols
    from hexabio_sim.specimens.spine_family import TEST_SEED
    out = tmp_path / 'fixed'
    lr.robustness_main(['--out', str(out), '--n-per-class', '1', '--seed', str(TEST_SEED),
                        '--tests', ','.join(available_load_protocols()),
                        '--controller', 'adaptive', '--jobs', '2', '--keep-bags', 'none'])
    rows = json.loads((out / 'robustness.json').read_text())
    assert len(rows) == 5 * 11
    assert all(r['targets']['completed'] for r in rows), [r['dir'] for r in rows
                                                           if not r['targets']['completed']]
    assert not any(r['false_alarm'] for r in rows)
    assert all(r['targets']['primary'] and r['targets']['rom'] for r in rows)
    assert sum(r['meets'] for r in rows) >= FIXED_SET_MEETS - 2
    assert max(r['off_axis_score_true'] for r in rows) < 1.5
