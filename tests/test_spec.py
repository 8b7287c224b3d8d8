"""``hexabio spec``: the specification sheet's cores against independent references, and the
command end to end (offline, and its accuracy row in lockstep through the graph)."""

import json
import math

import numpy as np
import pytest
import yaml

from hexabio_kinematics import default_rig, default_rig_path, load_rig
from hexabio_kinematics import workspace as ws
from hexabio_kinematics.kinematics import leg_forces_from_wrench, workspace_check_batch
from hexabio_kinematics.transforms import force_transform
from hexabio_preload.capacity import LoadCapacity
from hexabio_preload.dynamics import InverseDynamics, PayloadParams
from hexabio_studies import spec
from hexabio_studies.stiffness_report import compute

from helpers.processes import run


@pytest.fixture(scope='module')
def rig():
    return default_rig()


@pytest.fixture
def short_rig_file(tmp_path):
    """The default rig with a 100 mm actuator stroke (+-50 mm) instead of 170 mm."""
    data = yaml.safe_load(default_rig_path().read_text())
    home = 0.5130  # the default rig's actuator length at home (its file's comment)
    data['actuator_legs']['min_length'] = round(home - 0.050, 4)
    data['actuator_legs']['max_length'] = round(home + 0.050, 4)
    data['name'] = 'short-stroke'
    path = tmp_path / 'short_rig.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


# -- the noise spectrum -------------------------------------------------------------------------

def test_the_spectrum_finds_a_tone_and_the_white_noise_level():
    fs, sigma, amp, f0 = 50.0, 0.2, 0.5, 7.3
    rng = np.random.default_rng(3)
    t = np.arange(int(600 * fs)) / fs
    x = amp * np.sin(2 * np.pi * f0 * t) + sigma * rng.standard_normal(len(t))
    sp = spec.noise_spectrum(x, fs, nfft=512, window='hann', overlap=0.75)
    f, db = sp['f'], sp['db'][:, 0]
    assert abs(f[np.argmax(db)] - f0) <= fs / 512
    floor = np.median(db[(np.abs(f - f0) > 1.0) & (f > 0.5) & (f < fs / 2 - 0.5)])
    assert floor == pytest.approx(10 * np.log10(2 * sigma ** 2 / fs), abs=0.3)  # one-sided
    assert sp['rms'][0] == pytest.approx(math.sqrt(sigma ** 2 + amp ** 2 / 2), rel=0.02)


def test_resampling_to_fig_6_2s_rate_keeps_the_in_band_noise():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((200_000, 1))           # white at 1 kHz: 1 / 500 per Hz
    y = spec.resample(x, 1000.0, 50.0)
    assert len(y) == 10_000
    sp = spec.noise_spectrum(y, 50.0)
    assert np.median(sp['psd'][5:-5, 0]) == pytest.approx(2 / 1000.0, rel=0.1)
    with pytest.raises(spec.SpecError, match='not a simple ratio'):
        spec.resample(x, 1000.0, 1000.0 / math.pi)
    with pytest.raises(spec.SpecError, match='at least nfft'):
        spec.noise_spectrum(y[:100], 50.0)


def test_batch_means_give_the_standard_uncertainty_of_a_mean():
    rng = np.random.default_rng(5)
    u = [spec.batch_mean(rng.normal(1.0, 0.5, (1000, 1)))[1][0] for _ in range(200)]
    assert np.mean(u) == pytest.approx(0.5 / math.sqrt(1000), rel=0.1)


# -- workspace ----------------------------------------------------------------------------------

@pytest.mark.parametrize('axis', range(6))
def test_each_dof_reaches_its_first_limit_and_names_it(rig, axis):
    """Inside the reach every check passes (kinematics.workspace_check_batch for both leg
    sets, the redundant leg's stroke from the preload model); just beyond, the named limit
    fails in the independent check."""
    model = InverseDynamics(rig)
    lo, hi = rig.redundant_leg.stroke
    for sign in (-1, 1):
        e = ws.extent(rig, axis, sign)
        assert 0.0 < e.travel < ws.DEFAULT_MAX_TRAVEL[axis] and e.binding
        for travel, inside in ((e.travel * (1 - 1e-4), True), (e.travel + 1e-5, False)):
            q = np.zeros(6)
            q[axis] = sign * travel
            T = ws.platform_poses(rig, q[None])
            ok = [bool(workspace_check_batch(rig, T, legs)['ok'][0])
                  for legs in ('actuator', 'sensing')]
            L7 = model.leg_lengths(T[0])[6]
            ok.append(lo <= L7 <= hi)
            if inside:
                assert all(ok), (axis, sign, ok)
            else:
                name = e.binding[0]
                if name.endswith('stroke') and not name.startswith('redundant'):
                    legs, i = name.split()[0], int(name.split()[2])
                    margin = workspace_check_batch(rig, T, legs)['stroke_margin'][0, i]
                    assert margin < 0, name
                elif name == 'redundant leg stroke':
                    assert not lo <= L7 <= hi
                else:
                    assert name in ws.violated(rig, q)


def test_a_shorter_stroke_shrinks_the_workspace_and_only_that(rig, short_rig_file):
    short = load_rig(short_rig_file)
    full, cut = ws.dof_ranges(rig), ws.dof_ranges(short)
    for a in ws.AXES:
        for d in ('negative', 'positive'):
            assert cut[a][d].travel <= full[a][d].travel + 1e-9
    assert cut['z']['positive'].travel < 0.6 * full['z']['positive'].travel
    assert cut['z']['positive'].binding[0].startswith('actuator leg')
    cap_full = LoadCapacity(rig, 9000.0, 600.0).capacities(rig.T_home)
    cap_cut = LoadCapacity(short, 9000.0, 600.0).capacities(short.T_home)
    assert cap_cut['z']['positive']['legs'].load == pytest.approx(
        cap_full['z']['positive']['legs'].load, rel=1e-12)


# -- load capacity ------------------------------------------------------------------------------

def test_the_legs_capacity_puts_the_binding_leg_at_its_force_limit(rig):
    F = 9000.0
    payload = PayloadParams()
    cap = LoadCapacity(rig, F, 600.0, payload=payload).capacities(rig.T_home)
    T = rig.T_home
    T_origin = np.eye(4)
    T_origin[:3, 3] = T[:3, 3]
    X = force_transform(np.linalg.inv(T_origin) @ T @ rig.T_platform_cor)
    weight = InverseDynamics(rig, payload).required_wrench(T)
    for i, a in enumerate(ws.AXES):
        for d, sign in (('negative', -1), ('positive', 1)):
            c = cap[a][d]['legs']
            e = np.zeros(6)
            e[i] = sign * c.load
            # the legs' wrench on the platform = weight + the specimen's reaction (-w)
            f7 = np.linalg.lstsq(InverseDynamics(rig).structure_matrix(T)[:, :6],
                                 weight + X @ e, rcond=None)[0]
            assert np.max(np.abs(f7)) == pytest.approx(F, rel=1e-9), (a, d)
            assert abs(f7[int(c.binding.split()[-1])]) == pytest.approx(F, rel=1e-9)
            # and by the kinematics core's own Jacobian
            f = leg_forces_from_wrench(rig, T, weight + X @ e)
            np.testing.assert_allclose(f, f7, rtol=1e-9, atol=1e-6)


def test_the_preloaded_capacity_is_the_largest_load_some_tension_keeps_backlash_free(rig):
    F, m = 9000.0, 600.0
    cap = LoadCapacity(rig, F, m).capacities(rig.T_home)
    model = InverseDynamics(rig)
    S = model.structure_matrix(rig.T_home)
    T_origin = np.eye(4)
    T_origin[:3, 3] = rig.T_home[:3, 3]
    X = force_transform(np.linalg.inv(T_origin) @ rig.T_home @ rig.T_platform_cor)
    weight = model.required_wrench(rig.T_home)
    t_grid = np.linspace(*rig.redundant_leg.force_limits, 20001)

    def feasible(load_cor):  # brute force over the redundant leg's tensions
        f6 = np.linalg.solve(S[:, :6], (weight + X @ load_cor)[:, None] - np.outer(S[:, 6],
                                                                                  t_grid))
        return bool(np.any(np.all((f6 >= m - 1e-6) & (f6 <= F + 1e-6), axis=0)))
    for i, a in enumerate(ws.AXES):
        for d, sign in (('negative', -1), ('positive', 1)):
            s = cap[a][d]['backlash_free_preloaded'].load
            e = np.zeros(6)
            e[i] = sign
            assert feasible(0.999 * s * e), (a, d, s)
            assert not feasible(1.01 * s * e), (a, d, s)


# -- the command --------------------------------------------------------------------------------

def test_the_sheet_offline_agrees_with_the_cores_and_its_trials(tmp_path, rig):
    out = tmp_path / 'sheet'
    r = run('hexabio', 'spec', '--out', out, '--mode', 'offline', '--noise-duration', '12',
            '--verify-points', '1', '--cycles', '1', '--capacity-poses', '20', timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    sheet = json.loads((out / 'spec.json').read_text())
    for name in ('spec.txt', 'spec.html', 'workspace.png', 'noise.png'):
        assert (out / name).stat().st_size > 0, name
    assert sheet['valid'] is True and sheet['invalid'] == {}
    assert 'Workspace at the COR' in r.stdout and 'Verification' in r.stdout
    # workspace and stiffness: the cores' own figures
    ranges = ws.dof_ranges(rig)
    for a in ws.AXES:
        assert sheet['workspace']['from_home'][a]['positive']['travel'] == pytest.approx(
            ranges[a]['positive'].travel, abs=1e-9)
    ref = compute(rig, rig.T_home, np.zeros(6))['designs']
    for d in ('collocated', 'non_collocated'):
        assert list(sheet['stiffness'][d].values()) == pytest.approx(
            ref[d]['axis_stiffness'], rel=1e-12)
    # accuracy: the trial's own report, phase by phase
    rep = json.loads((out / 'trials' / 'accuracy' / 'report.json').read_text())
    for a in ws.AXES:
        assert sheet['accuracy']['measured'][a]['rms'] == rep['phases'][f'sine_{a}']['rms'][a]
        assert 0 < sheet['accuracy']['measured'][a]['rms'] < (5e-6 if a in 'xyz' else 1e-4)
    # verification: the reference reaches the set point, the error is within a few U
    for p in sheet['verification']['points']:
        assert abs(p['reference'] - p['commanded']) < 0.01 * abs(p['commanded'])
        assert abs(p['load_error']) < 3 * p['load_expanded_uncertainty'] + 1e-3, p
    # noise: the braked cell reads the configured 1 kHz noise (sim_default: 0.3 N, 0.015 N*m)
    braked = sheet['noise']['conditions']['braked']['std_at_source_rate']
    assert braked['Fz'] == pytest.approx(0.3, rel=0.1)
    assert braked['Tz'] == pytest.approx(0.015, rel=0.1)
    assert set(sheet['noise']['conditions']) == {'holding', 'braked', 'preload', 'filtered'}


def test_another_rig_file_gives_another_sheet(tmp_path, short_rig_file):
    out = tmp_path / 'short'
    r = run('hexabio', 'spec', '--rig', short_rig_file, '--out', out, '--sections',
            'workspace,capacity,stiffness', '--capacity-poses', '10', timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    sheet = json.loads((out / 'spec.json').read_text())
    assert sheet['rig'] == 'short-stroke'
    z = sheet['workspace']['from_home']['z']['positive']
    assert z['travel'] < 0.06 and z['binding'][0].startswith('actuator leg')


@pytest.mark.parametrize('argv, message', [
    (['--sections', 'workspace,bogus'], 'unknown'),
    (['--verify-points', '500', '--sections', 'verification'], 'outside the workspace'),
    (['--noise-conditions', 'quiet'], 'noise-conditions'),
    (['--capacity-span', '2'], 'capacity-span'),
    (['--rig', '/nonexistent/rig.yaml'], 'rig'),
])
def test_bad_arguments_exit_2_naming_the_option(tmp_path, argv, message):
    r = run('hexabio', 'spec', '--out', tmp_path / 'x', *argv, timeout=120)
    assert r.returncode == 2 and message in r.stderr, r.stderr


def test_an_existing_sheet_is_never_overwritten(tmp_path):
    (tmp_path / 'spec.json').write_text('{}')
    r = run('hexabio', 'spec', '--out', tmp_path, '--sections', 'stiffness', timeout=120)
    assert r.returncode == 2 and 'holds a sheet' in r.stderr
    assert (tmp_path / 'spec.json').read_text() == '{}'


def test_the_accuracy_row_in_lockstep_equals_offline(tmp_path):
    """The graph in lockstep (the sheet's default) and the offline runner give the same
    figures (docs/architecture.md, Clocks)."""
    figures = {}
    for mode in ('lockstep', 'offline'):
        out = tmp_path / mode
        r = run('hexabio', 'spec', '--out', out, '--mode', mode, '--sections', 'accuracy',
                '--cycles', '1', '--frequency', '2', timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]
        figures[mode] = json.loads((out / 'spec.json').read_text())['accuracy']['measured']
    for a in ws.AXES:
        for k in ('rms', 'peak'):
            assert figures['lockstep'][a][k] == pytest.approx(figures['offline'][a][k],
                                                              rel=1e-6), (a, k)


def test_cor_offsets_invert_platform_poses():
    """workspace.cor_offsets (the COR offsets rig_view and the console show) undoes
    platform_poses, one pose or many."""
    rig = default_rig()
    q = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                  [1e-3, -2e-3, 3e-3, 0.02, -0.03, 0.05],
                  [-5e-3, 4e-3, -1e-3, -0.1, 0.08, -0.2]])
    np.testing.assert_allclose(ws.cor_offsets(rig, ws.platform_poses(rig, q)), q, atol=1e-12)
    np.testing.assert_allclose(ws.cor_offsets(rig, ws.platform_poses(rig, q[1])[0]), q[1:2],
                               atol=1e-12)
