"""hexabio preload-trials (Table 3.5): the batch of offline trials and its summary."""
import json
import math

from hexabio_bringup.report.trial_report import AXES
from hexabio_studies import preload_trials as pt


def _report(errors, crossings, sim_time=10.0):
    return {'rms_tracking_error': dict(zip(AXES, errors)),
            'run': {'backlash_crossings_per_leg': crossings, 'sim_time': sim_time,
                    'servo_holds': 0}}


def test_summary_compares_the_last_mode_with_the_first_per_axis():
    reports = {'dead_mass': _report([2e-7, 1e-7, 1e-7, 1e-4, 1e-4, 1e-4], [30] * 6),
               'active': _report([1e-7, 2e-7, 0.5e-7, 0.5e-4, None, 1e-4], [0] * 6)}
    s = pt.summarise(reports, ['x', 'z'], limit_cycle=1.0)
    assert s['baseline'] == 'dead_mass' and s['compared'] == 'active'
    assert s['lower_on_axes'] == ['x', 'z', 'rx']  # y higher, ry missing, rz equal
    assert not s['lower_on_every_axis'] and s['lower_on_analysed_axes']
    assert s['modes']['dead_mass']['limit_cycle']  # 3 crossings per s > 1
    assert not s['modes']['active']['limit_cycle']


def test_preload_trials_runs_the_modes_and_writes_the_table(tmp_path, capsys):
    out = tmp_path / 't35'
    assert pt.main(['--out', str(out), '--protocols', 'hold_home', '--gains', 'default',
                    '--quiet']) == 0
    table = json.loads((out / 'table35.json').read_text())
    res = table['gains']['default']['hold_home']
    assert set(res['modes']) == {'dead_mass', 'active'}
    for m in res['modes'].values():
        assert len(m['backlash_crossings_per_leg']) == 6
        assert all(math.isfinite(v) for v in m['rms_tracking_error'].values())
        assert m['servo_holds'] == 0
    assert (out / 'default' / 'hold_home' / 'decoupled-active' / 'bag').is_dir()
    text = (out / 'table35.txt').read_text()
    assert 'hold_home' in text and 'active lower on' in text
    assert pt.main(['--out', str(out), '--gains', 'huge']) == 2
    assert 'huge' in capsys.readouterr().err
