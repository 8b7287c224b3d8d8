"""Lockstep (issue #13): a trial through the ROS graph on simulation time, one process per
node, gives the offline runner's report, figure for figure, on any host; two graph runs give
the same messages; a node that dies mid-trial is reported and the command fails.

The protocol is short (4.4 s with the settling hold) so that each graph trial takes ~15 s
here; the figures are compared with hexabio_bringup.report.compare.report_differences at 1e-9
relative (what differs is the offline bag's quaternions, computed by scipy, against the
nodes' pinocchio ones: a last-bit difference in the recorded poses).
"""
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hexabio_bringup import trial
from hexabio_bringup.record.bag import read_bag, read_series
from hexabio_bringup.report.compare import report_differences
from hexabio_core.streams import TOPICS

from helpers.processes import REPO

PROTOCOL = """\
name: lockstep_short
start_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
move_time: 0.5
preconditioning_cycles: 1
phases:
  - name: sine
    pause_before: 0.2
    pause_after: 0.2
    cycles: 2
    axes:
      x: {waveform: sine, amplitude: 0.0005, frequency: 1.0}
      ry: {waveform: sine, amplitude: 0.01, frequency: 1.0}
"""
RTOL = 1e-9


@pytest.fixture(scope='module')
def protocol(tmp_path_factory):
    path = tmp_path_factory.mktemp('protocol') / 'lockstep_short.yaml'
    path.write_text(PROTOCOL)
    return path


def _reports(out: Path, names) -> dict:
    return {n: json.loads((out / n / 'report.json').read_text()) for n in names}


def _run_both(tmp_path, protocol, *args):
    for mode in ('offline', 'graph'):
        argv = ['--protocol', str(protocol), '--quiet', '--out', str(tmp_path / mode), *args]
        assert trial.main(argv + (['--offline'] if mode == 'offline' else [])) == 0, mode


def _same(offline: dict, graph: dict) -> None:
    assert graph['run']['clock'] == 'lockstep'
    assert graph['run']['steps'] == offline['run']['cycles']
    differences = report_differences(offline, graph, RTOL)
    assert not differences, differences[:10]
    assert graph['samples_analysed'] == offline['samples_analysed'] > 1000
    assert graph['events'] == offline['events']


def test_position_controllers_through_the_graph_equal_offline(tmp_path, install_dir, protocol):
    names = ('siso', 'decoupled', 'dynamics_pd')
    _run_both(tmp_path, protocol, '--controller', ','.join(names))
    offline, graph = _reports(tmp_path / 'offline', names), _reports(tmp_path / 'graph', names)
    for name in names:
        _same(offline[name], graph[name])
    # the recorder lost nothing and stamped on simulation time: every step once, in order
    s = read_series(tmp_path / 'graph' / 'decoupled' / 'bag', [TOPICS['legs_state']])
    seq = s[TOPICS['legs_state']]['sequence']
    assert list(seq) == list(range(graph['decoupled']['run']['steps']))
    np.testing.assert_array_equal(s[TOPICS['legs_state']]['t_ns'],
                                  s[TOPICS['legs_state']]['stamp_ns'])


def test_active_and_dead_mass_preload_through_the_graph_equal_offline(tmp_path, install_dir,
                                                                      protocol):
    names = ('decoupled-active', 'decoupled-dead_mass')
    _run_both(tmp_path, protocol, '--controller', 'decoupled', '--preload', 'active,dead-mass')
    offline, graph = _reports(tmp_path / 'offline', names), _reports(tmp_path / 'graph', names)
    for name in names:
        _same(offline[name], graph[name])
    s = read_series(tmp_path / 'graph' / 'decoupled-active' / 'bag',
                    [TOPICS['preload_solution']])
    steps = graph[names[0]]['run']['steps']
    assert len(s[TOPICS['preload_solution']]['t']) == (steps - 1) // 4 + 1


def _payloads(bag: Path) -> dict[str, list[bytes]]:
    from rosbags.rosbag2 import Reader
    out: dict[str, list[bytes]] = {}
    with Reader(bag) as reader:
        for connection, _t, data in reader.messages():
            out.setdefault(connection.topic, []).append(bytes(data))
    return out


def test_two_lockstep_runs_publish_the_same_messages(tmp_path, install_dir, protocol):
    for run in ('a', 'b'):
        argv = ['--protocol', str(protocol), '--quiet', '--out', str(tmp_path / run),
                '--controller', 'decoupled']
        assert trial.main(argv) == 0
    a, b = _payloads(tmp_path / 'a' / 'bag'), _payloads(tmp_path / 'b' / 'bag')
    # diagnostics carry each process's own timing; events carry the trial's random id
    skip = {TOPICS['diagnostics'], TOPICS['trial_events']}
    assert set(a) == set(b)
    for topic in sorted(set(a) - skip):
        assert len(a[topic]) == len(b[topic]), topic
        assert a[topic] == b[topic], topic
    assert len(a[TOPICS['legs_command']]) > 4000


def _children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of every descendant of pid (from /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            try:
                cmd = (Path('/proc') / str(child) / 'cmdline').read_bytes().replace(b'\0', b' ')
            except OSError:
                continue
            out.append((child, cmd.decode(errors='replace')))
            todo.append(child)
    return out


@pytest.mark.parametrize('victim', ['sensing_frame_estimator', 'recorder'])
def test_a_node_lost_mid_trial_fails_the_trial(tmp_path, install_dir, victim):
    out = tmp_path / 'trial'
    process = subprocess.Popen(
        [sys.executable, '-m', 'hexabio_bringup.cli', 'trial', '--protocol', 'demo',
         '--controller', 'decoupled', '--out', str(out)],
        cwd=REPO, env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: chunks.extend(iter(
        lambda: os.read(process.stderr.fileno(), 4096), b'')), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:  # mid-trial: 3 s simulated (the progress line)
            shown = re.findall(rb'([0-9.]+) / [0-9.]+ s simulated', b''.join(chunks))
            if shown and float(shown[-1]) >= 3.0:
                break
            time.sleep(0.2)
        pids = [pid for pid, cmd in _children(process.pid) if f'/{victim} ' in cmd + ' ']
        assert pids, _children(process.pid)
        os.kill(pids[0], signal.SIGKILL)
        stdout = process.stdout.read().decode()
        process.wait(timeout=180)
        reader.join(10)
        stderr = b''.join(chunks).decode(errors='replace')
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 1, (stdout, stderr)
    last = stderr.strip().splitlines()[-1]
    assert victim in last and 'invalid' in last, stderr[-2000:]
    report = json.loads((out / 'report.json').read_text())
    assert report['valid'] is False
    assert any(victim in r for r in report['invalid_reasons']), report['invalid_reasons']
    if victim != 'recorder':  # the bag is complete and says what happened
        faults = read_bag(out / 'bag', [TOPICS['faults']])[TOPICS['faults']]
        assert any(m.code == m.FAULT_NODE_LOST for _, m in faults)
    else:  # the runner recovered the recorder's bag: it reads, the report says what was lost
        recovery = report['run']['bag_recovery']
        assert 'error' not in recovery and recovery['lost_duration_s'] > 0, recovery
        assert any('recovered up to log time' in r for r in report['invalid_reasons'])
        assert not any('no report' in r for r in report['invalid_reasons'])
        states = read_bag(out / 'bag', [TOPICS['legs_state']])[TOPICS['legs_state']]
        assert [m.sequence for _, m in states] == list(range(len(states)))
        assert len(states) > 1000
        print(f'\nrecorder killed in lockstep: bag recovered to '
              f'{recovery["last_log_time_ns"] * 1e-9:.3f} s, {recovery["lost_duration_s"]:.3f} s '
              f'of the trial after it lost (the rig runs ahead of the recorder by up to '
              f'recorder_window steps)')
