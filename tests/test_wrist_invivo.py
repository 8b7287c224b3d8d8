"""In-vivo wrist pipeline: known angles -> synthetic markers -> C3D / CSV files -> pipeline ->
angles (issue #6 sec. 5), cycles, the subject average and the helical-axis wander."""
from dataclasses import replace

import numpy as np
import pytest

from hexabio_biomech import anatomy
from hexabio_biomech.invivo import (
    average_subjects,
    cycle_starts,
    InVivoParams,
    marker_frames,
    normalise_cycles,
    prepare_markers,
    subject_cycles,
    trial_angles,
)
from hexabio_biomech.mocap import MocapError, write_c3d, write_marker_csv
from hexabio_studies import wrist_data as wd
from hexabio_studies.wrist_trials import helical_wander, invivo_study, read_markers

# marker noise as the issue asks; placement error and skin artefact are not recoverable by
# any pipeline (they change what the markers say the bones do), so they are off here
CLEAN = wd.SyntheticParams(noise=0.5e-3, sta=0.0, misplacement=0.0)


def _subject(seed, p=CLEAN, n_trials=1):
    rng = np.random.default_rng(seed)
    subject = wd.random_subject(rng, f's{seed}', p)
    return subject, wd.subject_trials(subject, rng, n_trials, p)


@pytest.mark.parametrize('fmt', ['c3d', 'csv'])
def test_angles_round_trip_through_files_within_half_a_degree(tmp_path, fmt):
    _, data = _subject(3)
    write = write_c3d if fmt == 'c3d' else write_marker_csv
    write(tmp_path / f'static.{fmt}', data['static'])
    write(tmp_path / f'trial.{fmt}', data['trials'][0])
    static, trial = (read_markers(tmp_path / f'{n}.{fmt}') for n in ('static', 'trial'))
    angles = trial_angles(trial, static)
    err = np.degrees(angles - data['angles'][0])
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    assert np.all(rms < 0.5), rms
    assert np.abs(err.mean(axis=0)).max() < 0.2  # no bias: the static trial is neutral
    # the files hold what was written (C3D: float32 mm)
    in_memory = trial_angles(data['trials'][0], data['static'])
    assert np.abs(np.degrees(angles - in_memory)).max() < 1e-3


def test_marker_artefacts_are_what_limits_the_in_vivo_accuracy():
    """With placement error and skin artefact on (the generator's defaults) the same
    pipeline is off by about a degree: measured here so the README figure stays true."""
    _, clean = _subject(4)
    _, dirty = _subject(4, wd.SyntheticParams())
    e_clean = np.degrees(trial_angles(clean['trials'][0], clean['static']) - clean['angles'][0])
    e_dirty = np.degrees(trial_angles(dirty['trials'][0], dirty['static']) - dirty['angles'][0])
    rms_clean = np.sqrt(np.mean(e_clean ** 2))
    rms_dirty = np.sqrt(np.mean(e_dirty ** 2))
    assert rms_clean < 0.5 < rms_dirty < 3.0


def test_without_static_trial_angles_carry_the_landmark_offset():
    _, data = _subject(5, wd.SyntheticParams(noise=0.0, sta=0.0, misplacement=3e-3))
    with_static = trial_angles(data['trials'][0], data['static'])
    without = trial_angles(data['trials'][0])
    truth = data['angles'][0]
    bias = lambda a: np.abs(np.degrees(a - truth).mean(axis=0)).max()  # noqa: E731
    assert bias(with_static) < 0.5 * bias(without)


def test_cycles_found_match_the_known_hammering_rhythm():
    subject, data = _subject(6, n_trials=2)
    sc = subject_cycles('s', data['trials'], data['static'])
    # 8 s trials, ~0.55-0.8 s per cycle: every complete cycle between extension peaks
    expected = sum(len(cycle_starts(t.time, a[:, 0])) - 1
                   for t, a in zip(data['trials'], data['angles']))
    assert len(sc.cycles) == expected >= 2 * int(8.0 / subject.period) - 4
    assert sc.durations.mean() == pytest.approx(subject.period, rel=0.05)
    assert sc.cycles.shape[1:] == (101, 3)
    # each normalised cycle runs from an extension peak to the next: FE is lowest at an end
    ends = np.minimum(sc.cycles[:, 0, 0], sc.cycles[:, -1, 0])
    assert np.all(ends <= sc.cycles[:, :, 0].min(axis=1) + np.radians(0.5))
    assert np.all(sc.cycles[:, 50, 0] > ends + np.radians(10.0))


def test_subject_average_matches_the_known_average():
    subjects, truths = [], []
    for seed in (10, 11, 12):
        _, data = _subject(seed)
        subjects.append(subject_cycles(f's{seed}', data['trials'], data['static']))
        t, a = data['trials'][0].time, data['angles'][0]
        truths.append(normalise_cycles(t, a, cycle_starts(t, a[:, 0]))[0].mean(axis=0))
    avg = average_subjects(subjects)
    truth = np.mean(truths, axis=0)
    assert np.abs(np.degrees(avg.mean - truth)).max() < 0.5
    assert avg.sd.shape == (101, 3) and np.all(avg.sd >= 0)
    assert avg.cycles_per_subject == tuple(len(s.cycles) for s in subjects)
    assert avg.summary()['range_deg']['FE'][0] < -10.0  # extension in the hammering path


def test_short_gap_is_filled_and_long_gap_named():
    _, data = _subject(7)
    trial = data['trials'][0]
    pts = np.array(trial.points)
    j = trial.labels.index('MC2H')
    pts[300:305, j] = np.nan  # 50 ms
    filled = trial_angles(trial.with_points(pts), data['static'])
    assert np.sqrt(np.mean(np.degrees(filled - data['angles'][0]) ** 2)) < 0.5
    pts[300:340, j] = np.nan  # 0.4 s
    with pytest.raises(MocapError, match='MC2H'):
        trial_angles(trial.with_points(pts), data['static'])


def test_missing_landmark_marker_is_named():
    _, data = _subject(8)
    trial = data['trials'][0]
    keep = [n for n in trial.labels if n != 'EM']
    with pytest.raises(MocapError, match='EM'):
        trial_angles(trial.subset(keep))


def test_left_arm_gives_the_right_arm_angles():
    _, data = _subject(9)
    s = np.array([-1.0, 1.0, 1.0])
    left = [d.with_points(np.asarray(d.points) * s) for d in (data['static'],
                                                              data['trials'][0])]
    a_left = trial_angles(left[1], left[0], InVivoParams(side='left'))
    a_right = trial_angles(data['trials'][0], data['static'])
    assert np.abs(a_left - a_right).max() < 1e-9


def test_helical_axes_detect_a_wandering_centre():
    """The thesis assumed a fixed wrist COR. With the RUD axis offset from the FE axis the
    finite helical axes of hammering wander; with intersecting axes they do not."""
    results = {}
    for offset in (0.0, 6e-3):
        p = replace(CLEAN, noise=0.0, rud_axis_offset=offset)
        rng = np.random.default_rng(13)
        subject = wd.random_subject(rng, 's', p)
        subject = replace(subject, rud_offset=np.array([0.0, -offset, 0.0]))
        data = wd.subject_trials(subject, rng, 1, p)
        Tf, Th = marker_frames(prepare_markers(data['trials'][0]))
        results[offset] = helical_wander(anatomy.invert(Tf) @ Th, np.radians(5.0))
    fixed, moving = results[0.0], results[6e-3]
    assert fixed['fixed_centre_residual_rms'] < 0.2e-3
    assert fixed['axis_distance_mean'] < 0.5e-3
    assert moving['fixed_centre_residual_rms'] > 1e-3
    assert moving['axis_distance_mean'] > 4 * fixed['axis_distance_mean']


def test_data_set_on_disk_runs_through_the_in_vivo_study(tmp_path):
    wd.write_invivo(tmp_path, n_subjects=2, seed=1, n_trials=2)
    d = tmp_path / 'invivo' / 'subject_01'
    assert {p.name for p in d.iterdir()} >= {'static.c3d', 'hammering_1.c3d',
                                             'hammering_2.csv'}
    vivo = invivo_study(tmp_path)
    avg = vivo['average']
    assert avg.subjects == ('subject_01', 'subject_02')
    lo, hi = avg.summary()['range_deg']['RUD']
    # the generator's population path: RUD -9.6 .. +27.2 deg at 100 %
    assert -20.0 < lo < 0.0 < 15.0 < hi < 40.0
    assert set(vivo['wander']) == {'subject_01', 'subject_02'}
    (d / 'hammering_2.csv').write_text('not a marker table\n')
    with pytest.raises(MocapError, match='hammering_2.csv'):
        invivo_study(tmp_path)
