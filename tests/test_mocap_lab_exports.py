"""Motion capture as labs export it (issue #18, 7): subject-prefixed labels, gaps exported as
(0, 0, 0), swapped and moved markers, a left arm, a unit slip by a power of ten, and gap
filling that smooths noise instead of interpolating it. Each case is a lab-style file made
from the synthetic wrist data (hexabio_studies.wrist_data) that the pipeline read wrongly and
silently before, and now reads right or refuses naming the file and markers."""
from dataclasses import replace

import ezc3d
import numpy as np
import pytest

from hexabio_biomech import anatomy
from hexabio_biomech.invivo import InVivoParams, trial_angles
from hexabio_biomech.mocap import (
    fill_gaps,
    marker_noise,
    MarkerData,
    MocapError,
    read_c3d,
    read_marker_csv,
    write_c3d,
    write_marker_csv,
)
from hexabio_studies import wrist_data as wd
from hexabio_studies.wrist_trials import invivo_study, read_markers, study_main

CLEAN = wd.SyntheticParams(sta=0.0, misplacement=0.0)  # noise 0.5 mm


def _subject(seed=3, p=CLEAN):
    rng = np.random.default_rng(seed)
    data = wd.subject_trials(wd.random_subject(rng, f's{seed}', p), rng, 1, p)
    return data['static'], data['trials'][0], data['angles'][0]


def _max_error_deg(angles, truth):
    return np.abs(np.degrees(angles - truth)).max(axis=0)


def _relabel(data, pairs=(), prefix=''):
    labels = list(data.labels)
    for a, b in pairs:
        i, j = labels.index(a), labels.index(b)
        labels[i], labels[j] = labels[j], labels[i]
    return replace(data, labels=tuple(prefix + label for label in labels))


# prefixed labels

@pytest.mark.parametrize('fmt', ['c3d', 'csv'])
def test_subject_prefixed_labels_are_read(tmp_path, fmt):
    static, trial, truth = _subject()
    write = write_c3d if fmt == 'c3d' else write_marker_csv
    for name, data in (('static', static), ('trial', trial)):
        write(tmp_path / f'{name}.{fmt}', _relabel(data, prefix='Sub01:'))
    s, t = (read_markers(tmp_path / f'{n}.{fmt}') for n in ('static', 'trial'))
    assert t.labels == trial.labels
    assert _max_error_deg(trial_angles(t, s), truth).max() < 2.0
    with pytest.raises(MocapError, match=r"subject 'Sub02' not in the file \(its subjects: "
                                         'Sub01'):
        read_markers(tmp_path / f'trial.{fmt}', 'Sub02')


def test_two_subjects_in_one_file_need_a_choice(tmp_path):
    static, trial, truth = _subject()
    _, other, _ = _subject(4)
    both = MarkerData(tuple(f'Sub01:{n}' for n in trial.labels)
                      + tuple(f'Sub02:{n}' for n in other.labels) + ('BASE1',), trial.rate,
                      np.concatenate([trial.points, other.points, trial.points[:, :1]],
                                     axis=1))
    write_c3d(tmp_path / 'both.c3d', both)
    with pytest.raises(MocapError, match=r'both\.c3d: markers of several subjects \(Sub01, '
                                         r'Sub02\) share names .*--subject'):
        read_c3d(tmp_path / 'both.c3d')
    one = read_c3d(tmp_path / 'both.c3d', subject='Sub01')
    assert one.labels == trial.labels + ('BASE1',)  # unprefixed markers are kept
    assert _max_error_deg(trial_angles(one, static), truth).max() < 2.0
    # a subject and a rig with their own marker names need no choice
    rig = MarkerData(('Sub01:RS', 'Rig:BASE1'), trial.rate, trial.points[:, :2])
    assert read_c3d(_written(tmp_path / 'rig.c3d', rig)).labels == ('RS', 'BASE1')


def _written(path, data):
    write_c3d(path, data)
    return path


def test_wrist_study_reads_the_chosen_subject(tmp_path, capsys):
    wd.write_invivo(tmp_path, n_subjects=2, seed=1, n_trials=1)
    d = tmp_path / 'invivo' / 'subject_01'
    for name in ('static.c3d', 'hammering_1.c3d'):
        data = read_c3d(d / name)
        write_c3d(d / name, MarkerData(
            tuple(f'subject_01:{n}' for n in data.labels)
            + tuple(f'helper:{n}' for n in data.labels), data.rate,
            np.concatenate([data.points, data.points[::-1]], axis=1)))
    with pytest.raises(MocapError, match='several subjects'):
        invivo_study(tmp_path)
    # the manifest's subject, or --subject, chooses; a subject absent from a file is refused
    vivo = invivo_study(tmp_path, subject='subject_01')
    assert vivo['average'].subjects == ('subject_01', 'subject_02')
    assert study_main([str(tmp_path), '--out', str(tmp_path / 'out'), '--subject',
                       'nobody']) == 2
    assert "subject 'nobody' not in the file" in capsys.readouterr().err


# zero-filled gaps

def test_gap_exported_as_zeros_is_a_gap(tmp_path):
    static, trial, truth = _subject()
    path = _written(tmp_path / 'zero_gap.c3d', trial)
    c3d = ezc3d.c3d(str(path))
    j = trial.labels.index('MC2H')
    c3d['data']['points'][:3, j, 300:305] = 0.0
    c3d['data']['meta_points']['residuals'][0, j, 300:305] = 0.0  # residual 0: "seen"
    c3d.write(str(path))
    data = read_c3d(path)
    assert data.gaps() == {'MC2H': [(300, 305)]}
    assert _max_error_deg(trial_angles(data, static), truth).max() < 2.0  # was 185 deg PS
    rows = tmp_path / 'zero_gap.csv'
    write_marker_csv(rows, trial)
    lines = rows.read_text().splitlines()
    h = next(i for i, line in enumerate(lines) if line.startswith('frame,'))
    col = lines[h].split(',').index('MC2H_x')
    for i in range(h + 301, h + 304):  # frames 300-302
        cells = lines[i].split(',')
        cells[col:col + 3] = ['0', '0', '0']
        lines[i] = ','.join(cells)
    rows.write_text('\n'.join(lines) + '\n')
    assert read_marker_csv(rows).gaps() == {'MC2H': [(300, 303)]}


# swapped and moved markers

@pytest.mark.parametrize('pair,segment', [(('MC2H', 'MC5H'), 'hand'), (('RS', 'US'), 'forearm')])
def test_markers_swapped_in_the_trial_are_named(pair, segment):
    static, trial, _ = _subject()
    swapped = _relabel(trial, [pair])
    with pytest.raises(MocapError, match=rf'segment {segment}: markers {pair[0]} and {pair[1]} '
                                         r'look swapped in frames 0-799'):
        trial_angles(swapped, static)  # was 26-186 deg off, silently


@pytest.mark.parametrize('pair', [('MC2H', 'MC5H'), ('RS', 'US')])
def test_markers_swapped_in_both_trials_are_refused(pair):
    static, trial, _ = _subject()
    with pytest.raises(MocapError, match=r"hand's radial axis .* more than 90 deg from the "
                                         r"forearm's .*look swapped"):
        trial_angles(_relabel(trial, [pair]), _relabel(static, [pair]))


def test_a_marker_moved_mid_trial_is_named():
    static, trial, _ = _subject()
    points = np.array(trial.points)
    head, base = (trial.labels.index(n) for n in ('MC3H', 'MC3B'))
    axis = points[400:, head] - points[400:, base]
    points[400:, head] += 0.015 * axis / np.linalg.norm(axis, axis=1)[:, None]  # re-stuck
    with pytest.raises(MocapError, match=r'segment hand: marker MC3H moved on the segment in '
                                         r'frames 400-799 \(4-7\.99 s\) \(400 frames\)'):
        trial_angles(trial.with_points(points), static)
    # within the tolerance the trial is read; the tolerance is a parameter
    trial_angles(trial.with_points(points), static, InVivoParams(marker_tolerance=0.02))


def test_skin_artefact_passes_the_geometry_check():
    """The default artefact (2 mm/rad, 2 mm placement) on a few subjects: no refusal."""
    for seed in (20, 21, 22):
        static, trial, truth = _subject(seed, wd.SyntheticParams())
        assert np.sqrt(np.mean(np.degrees(trial_angles(trial, static) - truth) ** 2)) < 3.0


# the arm's side

def test_left_arm_without_side_is_refused_and_read_with_it():
    static, trial, truth = _subject()
    s = np.array([-1.0, 1.0, 1.0])
    left = [d.with_points(d.points * s) for d in (static, trial)]
    with pytest.raises(MocapError, match=r"side='right', but the markers are those of a left "
                                         r"arm .*pass side='left'"):
        trial_angles(left[1], left[0])  # was FE and PS sign-flipped, silently
    for side in ('left', 'auto'):
        assert _max_error_deg(trial_angles(left[1], left[0], InVivoParams(side=side)),
                              truth).max() < 2.0
    assert anatomy.arm_side({n: trial.marker(n) for n in trial.labels})[0] == 'right'
    with pytest.raises(MocapError, match='or EL and EM are swapped'):
        trial_angles(_relabel(trial, [('EL', 'EM')]), _relabel(static, [('EL', 'EM')]))


# units

# (cm labelled m reads 100 times too large: beyond 20 m, the file check refuses that)
@pytest.mark.parametrize('label,factor,numbers', [('cm', 10.0, 'mm'), ('mm', 0.1, 'cm')])
def test_unit_slip_by_a_power_of_ten_is_named(tmp_path, label, factor, numbers):
    static, trial, _ = _subject()
    # numbers in one unit, the file labelled another: factor x the true size once read
    write_c3d(tmp_path / 's.c3d', static.with_points(static.points * factor), units=label)
    write_c3d(tmp_path / 't.c3d', trial.with_points(trial.points * factor), units=label)
    s, t = read_c3d(tmp_path / 's.c3d'), read_c3d(tmp_path / 't.c3d')  # passes the file check
    k = round(np.log10(factor))
    with pytest.raises(MocapError, match=rf"t\.c3d: segment lengths are 10\^{k} times an arm's "
                                         rf"\(the file says '{label}'\): the numbers look like "
                                         rf'{numbers}: forearm \(US to elbow\)'):
        trial_angles(t, s)


# gap filling

def _gap_errors(method, noise=0.4e-3, seeds=(0, 1, 2, 3)):
    """(N,) m: 3-D distance of every filled sample from the true path; 0.1 s gaps every
    0.4 s in every marker of hammering trials with white noise ``noise``."""
    p = wd.SyntheticParams(noise=0.0)
    errors = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        trial = wd.subject_trials(wd.random_subject(rng, 's', p), rng, 1, p)['trials'][0]
        truth = np.array(trial.points)
        points = truth + rng.normal(0.0, noise, truth.shape)
        for j in range(len(trial.labels)):
            for start in range(50 + j % 4, trial.n_frames - 60, 40):
                points[start:start + 10, j] = np.nan
        filled, _ = fill_gaps(trial.with_points(points), 0.1, method=method)
        gap = np.isnan(points[:, :, 0])
        np.testing.assert_array_equal(filled.points[~gap], points[~gap])  # seen: unchanged
        errors.append(np.linalg.norm(filled.points[gap] - truth[gap], axis=1))
    return np.concatenate(errors)


def test_gap_filling_smooths_the_noise():
    cubic, smooth = np.median(_gap_errors('cubic')), np.median(_gap_errors('smoothing'))
    print(f'0.1 s gaps at 0.4 mm noise: median {cubic * 1e3:.2f} mm off the path with the '
          f'exact cubic spline, {smooth * 1e3:.2f} mm with the smoothing spline')
    assert cubic > 1.8e-3  # the exact spline carries the noise of the gap's neighbours
    assert smooth < 0.5 * cubic and smooth < 1.0e-3


def test_noise_estimate_from_second_differences():
    _, trial, _ = _subject(5, wd.SyntheticParams(noise=0.4e-3, sta=0.0, misplacement=0.0))
    sigma = marker_noise(trial)
    assert sigma.shape == (8, 3)
    assert np.median(sigma) == pytest.approx(0.4e-3, rel=0.1)
    # noise-free data are filled as before: exactly through the seen samples
    _, clean, _ = _subject(5, wd.SyntheticParams(noise=0.0, sta=0.0, misplacement=0.0))
    points = np.array(clean.points)
    points[300:305, 0] = np.nan
    filled, _ = fill_gaps(clean.with_points(points))
    assert np.abs(filled.points[300:305, 0] - clean.points[300:305, 0]).max() < 0.1e-3
