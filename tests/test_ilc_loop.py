"""Iterative learning control on the real loop (joint_load.CycleLearning over LoadStep, run
offline on the simulated rig): a repeated flexion moment on the default spinal unit learned
cycle by cycle against the same trial without learning, the correction held within the
trial's load limit, and the protocol and parameter errors it refuses."""
import numpy as np
import pytest

from hexabio_bringup.load_trials import check_load_trial
from hexabio_bringup.offline import OfflineConfig, run_offline
from hexabio_control.ilc import ILCParams
from hexabio_control.joint_load import JointLoadParams, load_protocol_from_dict, LoadStep
from hexabio_core.lockstep import StepClock
import hexabio_kinematics as hk
from hexabio_sim.specimens import load_specimen


def protocol(cycles=6, amplitude=5.0):
    return load_protocol_from_dict({
        'kind': 'joint_load', 'name': 'repeated_flexion', 'primary': 'ry',
        'modes': {'ry': 'load'}, 'move_time': 0.5, 'preconditioning_cycles': 1,
        'phases': [{'name': 'flexion', 'pause_before': 0.5, 'pause_after': 0.5,
                    'cycles': cycles, 'axes': {'ry': {'waveform': 'sine',
                                                      'amplitude': amplitude,
                                                      'frequency': 0.5}}}]}, 'repeated')


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _run(rig, lp, ilc, tmp_path, params=None):
    params = params or JointLoadParams()
    _, sim_params = check_load_trial(rig, lp, params, None, 'active')
    cfg = OfflineConfig(rig=rig, sim_params=sim_params, specimen=load_specimen(rig),
                        joint_load=params, ilc=ilc, preload='active')
    stats = run_offline(cfg, lp, tmp_path / 'bag', {}, None)
    assert not stats['load_control_aborted'], stats['load_control_abort_reason']
    return stats['ilc']


def test_learning_cuts_the_repeated_error_the_loop_alone_keeps(rig, tmp_path):
    """Without learning (a gain of 1e-6) every cycle has the loop's lag error; with ILC
    (gain 0.5, Q at 3 Hz) the error falls cycle by cycle to a fifth of the first's or less
    (measured: 0.162 -> 0.030 N*m in five cycles)."""
    lp = protocol()
    base = _run(rig, lp, ILCParams(gain=1e-6, q_cutoff=3.0), tmp_path / 'base')['rms']['ry']
    learned = _run(rig, lp, ILCParams(gain=0.5, lead=0.02, q_cutoff=3.0),
                   tmp_path / 'ilc')
    rms = learned['rms']['ry']
    assert len(rms) == len(base) == 6
    assert max(base) / min(base) < 1.5, base  # the loop alone repeats its error
    assert rms[0] == pytest.approx(base[0], rel=1e-6)  # cycle 0 runs uncorrected
    assert rms[0] / min(rms[1:]) >= 5.0, rms
    assert rms[-1] < 0.5 * base[-1], (rms, base)


def test_learning_keeps_the_loop_within_the_load_limit(rig, tmp_path):
    """A 5 N*m target under a 5.15 N*m load limit, learned at the full gain: the correction
    (clipped so that target + correction stays within the limit) never takes the measured
    load past the limit, where the controller would abort the trial."""
    lp = protocol(cycles=4)
    params = JointLoadParams().model_copy(update={'load_limit': [400.0, 400.0, 2000.0,
                                                                  15.0, 5.15, 15.0]})
    out = _run(rig, lp, ILCParams(gain=1.0, lead=0.02, q_cutoff=3.0), tmp_path, params)
    assert out['rms']['ry'][-1] < out['rms']['ry'][0], out
    from hexabio_bringup.record.bag import read_series
    w = read_series(tmp_path / 'bag', ['/hexabio/specimen/wrench'])['/hexabio/specimen/wrench']
    assert np.abs(w['wrench'][:, 4]).max() < 5.15 * 1.02  # raw: the cell's noise on top


def test_learning_needs_repeated_cycles_and_load_dofs(rig):
    one = protocol(cycles=1)
    with pytest.raises(ValueError, match='repeats no analysed cycle'):
        LoadStep(rig, one, JointLoadParams(), StepClock(), 0.5, ilc=ILCParams())
    with pytest.raises(ValueError, match="ilc dofs: 'rz' is not a LOAD DOF"):
        LoadStep(rig, protocol(), JointLoadParams(), StepClock(), 0.5,
                 ilc=ILCParams(dofs=['rz']))
