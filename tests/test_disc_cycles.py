"""Repetitive loading of a lumbar disc (hexabio study disc-cycles, thesis 6.3.2): the axial
poro-viscoelastic branch of the spine model against its closed-form creep, its absence
changing nothing, a short repetitive trial through the joint load controller whose creep
grows with the cycles and recovers (incompletely) in a rest, its split and decimated bag
read back whole, and the study's command end to end."""
import copy
import json
import math

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
import yaml

from hexabio_bringup.offline import OfflineConfig, run_offline
from hexabio_bringup.record.bag import read_metadata, read_series
from hexabio_control.joint_load import JointLoadParams, load_protocol_from_dict
from hexabio_control.protocol.timeline import trial_events
import hexabio_kinematics as hk
from hexabio_sim.params import load_sim_params
from hexabio_sim.specimens import load_specimen, specimen_from_dict
from hexabio_sim.specimens.spine import (
    default_spine_path,
    disc_creep_spine_path,
    random_spine_dict,
)
from hexabio_studies.disc_cycles import (
    creep_figures,
    CycleAnalysis,
    disc_protocol_dict,
    recording_windows,
)

from helpers.processes import run

Z = 2
SETTLE = 0.5
# short time constants, so that a 10 s loading and rest show what 1000 s ones do in hours
FAST_BRANCHES = [{'compliance': 2.0e-7, 'time_constant': 1.0, 'recovery_time_constant': 4.0},
                 {'compliance': 3.0e-7, 'time_constant': 4.0, 'recovery_time_constant': 16.0}]
SHORT = dict(cycles=10, frequency=1.0, rest=10.0, reload_cycles=2)  # disc_protocol_dict


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def creep_doc():
    return yaml.safe_load(disc_creep_spine_path().read_text())


def with_branches(doc, branches):
    doc = copy.deepcopy(doc)
    doc['poroelastic'] = {'branches': branches}
    return doc


def test_constant_load_creeps_as_the_kelvin_chain(rig, creep_doc):
    """Under a constant compression the axial displacement creeps by sum_j c_j F (1 - exp(-t
    / tau_j)), F the elastic element's load (the applied load less the hysteresis slider's
    slip load), checked after the 2 s viscoelastic branch has relaxed; unloaded it recovers
    with the recovery time constants."""
    branches = [{'compliance': 1.0e-7, 'time_constant': 20.0, 'recovery_time_constant': 60.0},
                {'compliance': 2.0e-7, 'time_constant': 80.0, 'recovery_time_constant': 240.0}]
    s = specimen_from_dict(rig, with_branches(creep_doc, branches))
    dt, hold = 0.01, 300.0
    n = int(hold / dt)
    load = np.zeros((2 * n, 6))
    load[:n, Z] = -800.0
    d = s.ideal_response(load, dt)
    t = dt * np.arange(1, 2 * n + 1)
    F = -800.0 + creep_doc['axes']['z']['hysteresis']['slip_load']
    t0 = 15.0

    def creep(t, tau):
        return sum(b['compliance'] * F * (math.exp(-t0 / b[tau]) - np.exp(-t / b[tau]))
                   for b in branches)

    m = (t >= t0) & (t <= hold)
    i0 = np.flatnonzero(m)[0]
    np.testing.assert_allclose(d[m, Z] - d[i0, Z], creep(t[m], 'time_constant')
                               - creep(t[i0], 'time_constant'), atol=2e-6)
    assert d[n - 1, Z] - d[i0, Z] < -100e-6  # it crept (m)
    # unloaded: the creep left decays with the recovery time constants
    w_end = [b['compliance'] * F * (1 - math.exp(-hold / b['time_constant'])) for b in branches]
    m = t >= hold + t0
    left = sum(w * np.exp(-(t[m] - hold) / b['recovery_time_constant'])
               for w, b in zip(w_end, branches))
    np.testing.assert_allclose(d[m, Z] - d[-1, Z], left - left[-1], atol=3e-6)


def test_recovery_slower_than_exudation_leaves_creep_after_an_equal_rest(rig, creep_doc):
    """The same cyclic loading and rest: with recovery as fast as creep the rest recovers
    more of the creep than with the shipped 3.5x slower recovery (the incomplete recovery
    the branch exists for)."""
    dt, f = 0.005, 1.0
    t = np.arange(0.0, 200.0, dt)
    load = np.zeros((t.size, 6))
    cyc = t < 100.0
    load[:, Z] = np.where(cyc, -300.0 - 700.0 * np.sin(math.pi * f * t) ** 2, -50.0)
    fractions = {}
    for name, factor in (('symmetric', 1.0), ('shipped', None)):
        doc = copy.deepcopy(creep_doc)
        if factor is not None:
            for b in doc['poroelastic']['branches']:
                b['recovery_time_constant'] = b['time_constant'] * factor
        s = specimen_from_dict(rig, doc)
        d = s.ideal_response(load, dt)
        creep_before = d[int(0.5 / dt), Z] - d[int(99.5 / dt), Z]  # at the first, last peak
        z_rest_end = d[-1, Z]
        z_rest_start = d[int(102.0 / dt), Z]
        assert creep_before > 20e-6
        fractions[name] = (z_rest_end - z_rest_start) / creep_before
    assert 0 < fractions['shipped'] < fractions['symmetric']


def test_without_the_branch_the_model_is_unchanged(rig, creep_doc):
    """The default file has no branch and gives the bits of one whose branch is negligible
    (the branch's code runs and adds nothing); random specimens of it stay without one."""
    base = yaml.safe_load(default_spine_path().read_text())
    plain = load_specimen(rig, default_spine_path())
    assert plain.spec.poroelastic is None and plain.axial_creep == 0.0
    tiny = specimen_from_dict(rig, with_branches(base, [
        {'compliance': 1e-300, 'time_constant': 1.0, 'recovery_time_constant': 1.0}]))
    dt = 0.004
    t = np.arange(0.0, 20.0, dt)
    load = np.zeros((t.size, 6))
    load[:, Z] = -300.0 - 500.0 * np.sin(0.5 * t) ** 2
    load[:, 4] = 5.0 * np.sin(0.3 * t)
    a, b = plain.ideal_response(load, dt), tiny.ideal_response(load, dt)
    assert np.array_equal(a, b)
    with_creep = specimen_from_dict(rig, creep_doc).ideal_response(load, dt)
    assert np.abs(with_creep[:, Z] - a[:, Z]).max() > 20e-6  # the real branch does change z
    assert 'poroelastic' not in random_spine_dict(base, np.random.default_rng(0))
    doc = random_spine_dict(creep_doc, np.random.default_rng(0))
    kz = doc['axes']['z']['neutral_stiffness'] / creep_doc['axes']['z']['neutral_stiffness']
    assert kz != pytest.approx(1.0)
    assert doc['poroelastic']['branches'][0]['compliance'] == pytest.approx(
        creep_doc['poroelastic']['branches'][0]['compliance'] / kz)


@pytest.fixture(scope='module')
def short_trial(rig, creep_doc, tmp_path_factory):
    """A short repetitive trial through the joint load controller, recorded decimated
    between its analysed cycles and split into files (small blocks and files)."""
    out = tmp_path_factory.mktemp('disc')
    lp = load_protocol_from_dict(disc_protocol_dict(**SHORT), 'disc_cycles')
    specimen = specimen_from_dict(rig, with_branches(creep_doc, FAST_BRANCHES))
    windows = recording_windows(lp, SETTLE, [1, 5])
    cfg = OfflineConfig(rig=rig, sim_params=load_sim_params(), specimen=specimen,
                        joint_load=JointLoadParams(), settle_time=SETTLE,
                        record_windows=windows, record_between=20, flush_rows=2000,
                        split_bytes=2**20)
    analysis = CycleAnalysis(lp, SETTLE, rig, [('loading', 1), ('loading', 10)])
    stats = run_offline(cfg, lp, out / 'bag', {'trial_id': 'disc'}, observe=analysis)
    return {'lp': lp, 'stats': stats, 'analysis': analysis, 'rows': analysis.cycles(),
            'bag': out / 'bag', 'windows': windows}


def test_short_repetitive_run_creeps_with_the_cycles_and_recovers_in_a_rest(short_trial):
    stats, rows = short_trial['stats'], short_trial['rows']
    assert not stats['load_control_aborted'], stats['load_control_abort_reason']
    loading = [r for r in rows if r['phase'] == 'loading']
    assert len(loading) == SHORT['cycles'] and len(rows) == SHORT['cycles'] + 2
    # the loads were held at the peaks and troughs of every cycle (the flexion moment
    # overshoots by <10 % in the first, while the controller adapts its gain)
    for r in rows:
        assert r['load_z_peak'] == pytest.approx(-1000.0, abs=10.0)
        assert r['load_z_trough'] == pytest.approx(-300.0, abs=10.0)
        assert r['load_ry_peak'] == pytest.approx(5.0, abs=0.5 if r is rows[0] else 0.2)
    creep = [loading[0]['z_peak'] - r['z_peak'] for r in loading]  # m, + = shortened
    assert creep[1] > 10e-6
    assert creep[1] < creep[4] < creep[9]
    assert np.all(np.diff(creep) > 0)  # grows cycle on cycle
    fig = creep_figures(rows)
    assert fig['last']['peak'] == pytest.approx(creep[9])
    # measured (estimator) against the simulation's truth
    assert fig['last']['peak'] == pytest.approx(fig['last']['peak_true'], abs=5e-6)
    rec = fig['recovery']
    # it recovered in the rest, but not all (recovery is 4x slower than the creep)
    assert 0.2 < rec['recovered_fraction'] < 0.95
    rest = short_trial['analysis'].rest_lengthening()
    assert rest['lengthening'] > 10e-6
    held = short_trial['analysis'].loads_held()
    assert held['rms_error'][Z] < 15.0 and held['rms_error'][4] < 0.25


def test_split_and_decimated_bag_reads_back_completely(short_trial):
    bag, stats = short_trial['bag'], short_trial['stats']
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(files) >= 2 and files[0] == 'bag_0.mcap'
    assert stats['bag_files'] == len(files)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert sorted(meta['relative_file_paths']) == files
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    series = read_series(bag)
    for topic, n in counts.items():
        assert len(series[topic]['t']) == n, topic
        assert np.all(np.diff(series[topic]['t_ns']) >= 0), topic
    state = series['/hexabio/legs/state']
    assert len(state['t']) == stats['recorded_cycles']
    events = trial_events(short_trial['lp'].targets, SETTLE)
    assert len(series['/hexabio/trial/events']['t']) == len(events)
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == sum(counts.values())
        assert reader.message_count == sum(counts.values())
    assert read_metadata(bag)['trial_id'] == 'disc'
    # 1 kHz inside the windows, one step in 20 between them
    k = np.round(state['stamp'] * 1e3).astype(int)
    t = k * 1e-3
    inside = np.zeros(k.size, dtype=bool)
    for t0, t1 in short_trial['windows']:
        inside |= (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    assert np.all(k[~inside] % 20 == 0)
    for t0, t1 in short_trial['windows']:
        m = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        assert m.sum() == pytest.approx(round((t1 - t0) * 1e3), abs=1)
    assert (~inside).sum() > 100


def test_study_command_writes_its_files(tmp_path, creep_doc):
    spec = tmp_path / 'fast.yaml'
    spec.write_text(yaml.safe_dump(with_branches(creep_doc, FAST_BRANCHES)))
    out = tmp_path / 'out'
    r = run('hexabio', 'study', 'disc-cycles', '--out', out, '--cycles', '4', '--rest', '3',
            '--reload-cycles', '1', '--specimen', spec, '--record', 'split', '--split-size',
            '1', '--quiet', timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    for name in ('disc_cycles.json', 'disc_cycles.csv', 'creep.png', 'displacement.png',
                 'protocol.yaml', 'specimen.yaml'):
        assert (out / name).stat().st_size > 0, name
    report = json.loads((out / 'disc_cycles.json').read_text())
    assert report['valid'] and len(report['cycles']) == 5
    assert report['creep']['last']['peak'] > 0
    assert 0 < report['creep']['recovery']['recovered_fraction'] < 1
    assert report['runtime']['peak_memory_bytes'] > 0 and report['runtime']['wall'] > 0
    assert report['record']['bag_files'] >= 2
    assert len((out / 'disc_cycles.csv').read_text().splitlines()) == 6
    assert 'creep at peak load' in r.stdout and 'peak memory' in r.stdout
    # a second run into the same directory is refused
    again = run('hexabio', 'study', 'disc-cycles', '--out', out, '--cycles', '2', timeout=60)
    assert again.returncode == 2 and 'already has results' in again.stderr


@pytest.mark.parametrize('args, message', [
    (['--cycles', '0'], 'cycles must be an integer >= 1'),
    (['--trough', '1200'], 'must be below peak'),
    (['--record', 'some'], "invalid choice: 'some'"),
    (['--analysed-cycles', '1,x'], 'comma-separated cycle numbers'),
])
def test_bad_arguments_exit_non_zero_naming_them(tmp_path, args, message):
    r = run('hexabio', 'study', 'disc-cycles', '--out', tmp_path / 'x', *args, timeout=60)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert not (tmp_path / 'x').exists()
