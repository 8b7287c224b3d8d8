"""``hexabio study tibial-tray`` (thesis 6.3.3, Fig 6.7): the gait stance profile on the
knee with a cementless tray, in its JCS, offline and through the lockstep graph, with ILC on
the compression and a baseline; the report's per-cycle errors and lift-off, its figures, and
the arguments it refuses."""
import json

import numpy as np
import pytest

from hexabio_studies import tibial_tray

from helpers.processes import run


def _png_has_content(path):
    import matplotlib.image as mpimg
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100
    return float(np.std(img[..., :3])) > 0.02  # not a blank page


def _check_report(out, labels):
    report = json.loads((out / 'tibial_tray.json').read_text())
    assert set(report['trials']) == set(labels)
    assert report['jcs']['coordinates'][3] == 'flexion'
    assert 'ISO 14243-1' in report['gait_profile']['source']
    assert report['gait_profile']['peak_compression_N'] == pytest.approx(2600.0)
    for label in labels:
        tr = report['trials'][label]
        assert tr['complete'] and not tr['invalid_reasons'], tr['invalid_reasons']
        assert len(tr['cycles']) == report['cycles']
        for row in tr['cycles']:
            # the compression is held to a few % of its 2.6 kN peak, the flexion to ~1 deg
            assert 0 < row['rms_distraction'] < 150.0, row
            assert row['rms_flexion'] < 0.02, row
            assert row['rms_in_band_distraction'] <= row['rms_distraction']
        assert len(tr['liftoff']) == report['cycles']
        for row in tr['liftoff']:
            assert 0.0 <= row['peak_anterior_m'] < 1e-3 and 0.0 <= row['peak_posterior_m']
    for name in report['figures']:
        assert _png_has_content(out / name), name
    return report


def test_the_study_runs_offline_with_ilc_and_a_baseline(install_dir, tmp_path):
    out = tmp_path / 'tray'
    r = run('hexabio', 'study', 'tibial-tray', '--out', out, '--cycles', '2', '--quiet',
            timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    report = _check_report(out, ['ilc', 'baseline'])
    ilc, base = (report['trials'][k] for k in ('ilc', 'baseline'))
    # the first analysed cycle runs uncorrected in both; the controller's own ILC account
    # is there for the learned trial only
    assert ilc['cycles'][0]['rms_distraction'] == pytest.approx(
        base['cycles'][0]['rms_distraction'], rel=0.05)
    assert 'controller_ilc' in ilc and 'controller_ilc' not in base
    assert ilc['controller_ilc']['learned_dofs'] == ['z']  # the distraction's slot
    assert 'ILC on the compression' in r.stdout
    for f in ('protocol.yaml', 'joint_frames.yaml', 'specimen.yaml', 'ilc.yaml'):
        assert (out / f).is_file(), f
    again = run('hexabio', 'study', 'tibial-tray', '--out', out, timeout=60)
    assert again.returncode == 2 and 'already has results' in again.stderr


def test_the_study_runs_through_the_lockstep_graph(install_dir, tmp_path):
    """The same JCS protocol with ILC through the node graph (joint_load_controller with its
    joint frames and ILC parameter files): the targets are held as offline."""
    out = tmp_path / 'tray_graph'
    r = run('hexabio', 'study', 'tibial-tray', '--out', out, '--cycles', '2', '--quiet',
            '--mode', 'processes', '--no-baseline', timeout=900)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    _check_report(out, ['ilc'])


@pytest.mark.parametrize('args, message', [
    (['--cycles', '1'], '--cycles must be at least 2'),
    (['--time-scale', '0.5'], '--time-scale must be in'),
    (['--no-ilc', '--no-baseline'], 'leaves no trial'),
    (['--digitising-noise', '-1'], '--digitising-noise must be in'),
])
def test_bad_arguments_are_refused(install_dir, tmp_path, args, message):
    r = run('hexabio', 'study', 'tibial-tray', '--out', tmp_path / 'x', *args, timeout=60)
    assert r.returncode == 2 and message in r.stderr, r.stderr


def test_the_summary_of_an_ilc_run_too_short_to_learn_says_so():
    errors = {name: {'rms': [1.0], 'unit': 'N', 'first_over_best': None,
                     'first_over_best_in_band': None, 'aim_met': False}
              for name in tibial_tray.LOAD_DOFS}
    lines = tibial_tray.summary_lines({'trials': {'ilc': {'errors': errors}}})
    assert lines[-1].startswith('ILC on the compression: first / best learned cycle n/a')
    assert 'not met' in lines[-1]
