"""Real time (``--clock realtime``, as a hardware rig runs) on a host that misses deadlines:
the specimen is never loaded beyond the rig's limit by more than the load cell's lag, the
platform never strays beyond the servo's hold threshold, and the trial's exit code and
report say what happened (issue #13, part 3).

The graph is starved on purpose: a CPU hog beside it and sim_rig's own fault injection
(state stalls of 20-100 ms on a few cycles in a thousand, dropped commands). Whatever the
host does, every stall is ridden through or ends in a named hold.
"""
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

from hexabio_bringup.record.bag import read_series
from hexabio_bringup.report.trial_report import cor_offsets, interpolate_command, wrap_angles
from hexabio_control.servo import ServoParams
from hexabio_core.streams import TOPICS
import hexabio_kinematics as hk

from helpers.processes import REPO, run

PROTOCOL = """\
name: realtime_sine
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
move_time: 0.5
preconditioning_cycles: 1
phases:
  - name: sine
    pause_before: 0.2
    pause_after: 0.2
    cycles: 3
    axes:
      x: {waveform: sine, amplitude: 0.001, frequency: 1.0}
"""
DEFAULT_LIMITS = np.array([2000.0, 2000.0, 25000.0, 100.0, 100.0, 100.0])


@pytest.fixture
def protocol(tmp_path):
    path = tmp_path / 'realtime_sine.yaml'
    path.write_text(PROTOCOL)
    return path


def _trial(tmp_path, protocol, *args):
    out = tmp_path / 'trial'
    r = run('hexabio', 'trial', '--protocol', protocol, '--clock', 'realtime',
            '--controller', 'decoupled', '--quiet', '--out', out, *args, timeout=300)
    assert r.returncode in (0, 1), r.stderr[-3000:]
    report = json.loads((out / 'report.json').read_text())
    return r, report, out


def _check_safe_and_truthful(r, report, out, limits) -> dict:
    """The safety and the report's truth, whatever the host did; returns figures."""
    s = read_series(out / 'bag', [TOPICS['specimen_wrench'], TOPICS['setpoint_pose'],
                                  TOPICS['sim_specimen_pose_true'], TOPICS['specimen_pose']])
    w = s[TOPICS['specimen_wrench']]['wrench']  # the specimen's wrench at the COR
    assert len(w) > 100
    # the largest change over three samples: the interlock brakes at the first filtered
    # sample beyond the limit, and the cell's 200 Hz filter goes on rising for its ~2 ms lag
    # after it (seen: 53.4, 65.8, 66.0 N on a 60 N limit after a late servo's catch-up step)
    step = np.abs(w[3:] - w[:-3]).max(axis=0)
    peak = np.abs(w).max(axis=0)
    assert (peak <= limits + step).all(), (peak, limits, step)
    # the true COR pose against the command, over the whole trial (holds included); with no
    # setpoint at all (the trial ended before streaming), against home
    rig = hk.default_rig()
    sp = s.get(TOPICS['setpoint_pose'])
    true = s.get(TOPICS['sim_specimen_pose_true']) or s[TOPICS['specimen_pose']]
    q_true = cor_offsets(rig, true['xyzrpy'], 'cor')
    q_at, inside = np.zeros_like(q_true), np.zeros(len(q_true), dtype=bool)
    if sp is not None and len(sp['t']):
        q_at, inside = interpolate_command(sp['stamp_ns'] * 1e-9,
                                           cor_offsets(rig, sp['xyzrpy'], 'platform'),
                                           true['stamp_ns'] * 1e-9)
    if not inside.any():  # no command in the truth's time span: the rig held home
        q_at, inside = np.zeros_like(q_true), np.ones(len(q_true), dtype=bool)
    excursion = np.abs(wrap_angles(q_true[inside] - q_at[inside])).max(axis=0)
    limit_t, limit_r = ServoParams().max_pose_error
    one_cycle = ServoParams().max_velocity * 1e-3  # a leg's motion in one cycle, m
    lever = 0.5  # m: the COR's lever arm from the platform, generously
    bound = np.r_[[limit_t + lever * limit_r + one_cycle] * 3, [limit_r] * 3]
    assert (excursion <= bound).all(), (excursion, bound)
    holds = [f for f in report['faults']['list']
             if f['severity'] == 'SEVERITY_FAULT' or f['message'].startswith('holding')]
    stale = [f for f in report['faults']['list'] if 'stale' in f['message']]
    if r.returncode == 0:
        assert report['valid'] and not report['invalid_reasons']
        assert not [f for f in report['faults']['list'] if f['severity'] == 'SEVERITY_FAULT']
    else:
        assert not report['valid'] and report['invalid_reasons']
        last = r.stderr.strip().splitlines()[-1]
        assert 'invalid' in last, last
    diag = report['run']['diagnostics'].get('sim_rig', {})  # none on a host starved enough
    return {'late_fraction': float(diag.get('late_fraction', 'nan')), 'holds': len(holds),
            'stale': len(stale), 'stalls': int(diag.get('injected_stalls', 0)),
            'drops': int(diag.get('injected_drops', 0)), 'valid': report['valid'],
            'reasons': report['invalid_reasons'], 'peak_load': peak.tolist(),
            'excursion': excursion.tolist()}


def test_the_interlock_brakes_the_legs_at_the_specimen_load_limit(tmp_path, install_dir,
                                                                   protocol):
    # 1 mm of x shear loads the linear default specimen to ~125 N: 60 N stops it half-way
    limits = DEFAULT_LIMITS.copy()
    limits[0] = 60.0
    r, report, out = _trial(tmp_path, protocol, '--load-limits', *limits)
    figures = _check_safe_and_truthful(r, report, out, limits)
    assert r.returncode == 1
    tripped = [f['message'] for f in report['faults']['list'] if '(interlock)' in f['message']]
    if tripped:  # it names the axis, value and limit
        assert 'fx' in tripped[0] and '60 N' in tripped[0], tripped
        assert any('interlock' in why for why in report['invalid_reasons'])
    else:  # the loop held for another named reason before the load got there
        assert figures['peak_load'][0] < limits[0], figures
        warnings.warn(f'interlock not reached: the trial held first ({figures["reasons"]})')


def test_a_starved_graph_holds_safely_and_says_so(tmp_path, install_dir, protocol):
    hog = subprocess.Popen([sys.executable, '-c', 'while True: pass'], cwd=REPO)
    try:
        r, report, out = _trial(tmp_path, protocol, '--fault-stalls', '0.003',
                                '--fault-drops', '0.01', '--fault-seed', '3')
    finally:
        hog.kill()
        hog.wait()
    figures = _check_safe_and_truthful(r, report, out, DEFAULT_LIMITS)
    assert figures['stalls'] > 0 or figures['reasons'], figures  # faults were injected
    if figures['stalls']:
        # a 20-100 ms stall outlasts the rig's 20 ms watchdog: ridden through only if the
        # watchdog held and a fresh command released it; either way it is named
        assert r.returncode == 1 and any('stale' in why for why in figures['reasons']), figures
    warnings.warn(f'starved real-time graph: {figures}')
