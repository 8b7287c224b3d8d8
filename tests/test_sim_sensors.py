"""Sensor models: load cell noise, filter bandwidth, frame and clipping; encoders."""
import numpy as np
import pytest
from scipy import signal

from hexabio_core.hardware import LegCommand, MODE_VELOCITY
import hexabio_kinematics as hk
from hexabio_sim.params import load_sim_params
from hexabio_sim.sensors import drive_force_estimate, LoadCell, quantise
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens.base import LinearSpecimen

DT = 1e-3


@pytest.fixture(scope='module')
def params():
    return load_sim_params()


@pytest.fixture(scope='module')
def recording(params):
    """32768 samples (~33 s at 1 kHz) of a static wrench through the load cell."""
    lc = LoadCell(params.load_cell, np.eye(4), np.random.default_rng(3))
    w = np.array([10.0, -20.0, -600.0, 1.0, -2.0, 0.5])
    lc.reset(w)
    return w, np.array([lc.sample(w) for _ in range(32768)])


def test_load_cell_noise_has_the_parameterised_std(params, recording):
    w, y = recording
    p = params.load_cell
    np.testing.assert_allclose(y.mean(axis=0), w, atol=0.05)
    expected = [p.force_noise_std] * 3 + [p.torque_noise_std] * 3
    np.testing.assert_allclose(y.std(axis=0), expected, rtol=0.05)


def test_load_cell_noise_rolls_off_at_the_filter_bandwidth(params, recording):
    """Welch PSD of a static recording: flat below the bandwidth, half power (-3 dB) at it,
    far below it near Nyquist."""
    _, y = recording
    p = params.load_cell
    f, P = signal.welch(y - y.mean(axis=0), fs=p.sample_rate, nperseg=1024, axis=0)
    low = P[(f > 5) & (f < 50)].mean(axis=0)
    at_bw = P[np.abs(f - p.bandwidth) < 10].mean(axis=0)
    high = P[f > 0.9 * p.sample_rate / 2].mean(axis=0)
    np.testing.assert_allclose(at_bw / low, 0.5, atol=0.12)
    assert np.all(high / low < 0.02)


def test_load_cell_reads_the_specimen_wrench_in_its_own_frame(params):
    """The load cell sits 60 mm above the platform, the COR 150 mm: a shear force at the COR
    reads as the same force plus a moment arm of 90 mm at the load cell."""
    rig = hk.default_rig()
    w_cor = np.array([200.0, 0.0, -500.0, 0.0, 3.0, 0.0])
    specimen = LinearSpecimen(np.zeros((6, 6)), np.zeros((6, 6)), w_cor,
                              rig.T_home @ rig.T_platform_cor)
    sim = SimRig(rig, params, specimen)
    sim.configure()
    readings = []
    for _ in range(2000):
        sim.write(sim.sim_time, DT, None)
        readings.append(sim.read(sim.sim_time, DT).wrench_load_cell)
    h = rig.T_platform_cor[2, 3] - rig.T_platform_load_cell[2, 3]
    expected = w_cor + [0, 0, 0, 0, h * w_cor[0], 0]  # m_lc = m_cor + r x f, r = [0, 0, h]
    np.testing.assert_allclose(np.mean(readings, axis=0), expected, atol=0.05)


def test_load_cell_clips_at_full_scale(params):
    lc = LoadCell(params.load_cell, np.eye(4), np.random.default_rng(0))
    w = np.array([0, 0, -20000.0, 0, 0, 900.0])
    lc.reset(w)
    y = lc.sample(w)
    assert y[2] == -params.load_cell.full_scale[2] and y[5] == params.load_cell.full_scale[5]


def test_encoders_quantise_to_their_resolution(params):
    x = np.array([0.5, 0.5 + 0.4e-7, 0.5 + 0.6e-7, -1.25e-7, 0.0, 0.123456789])
    q = quantise(x, 1e-7)
    np.testing.assert_allclose(q, np.round(x / 1e-7) * 1e-7, atol=1e-16)
    np.testing.assert_array_equal(quantise(x, 0.0), x)
    rig = hk.default_rig()
    sim = SimRig(rig, params)
    sim.configure()
    for _ in range(30):
        sim.write(sim.sim_time, DT, LegCommand(0.0, MODE_VELOCITY, velocity=np.full(6, 3e-3)))
    state = sim.read(sim.sim_time, DT)
    for measured, true, res in ((state.actuator_length, sim.true_nut_lengths(),
                                 params.drive.encoder_resolution),
                                (state.sensing_length, sim.true_sensing_lengths(),
                                 params.sensing_encoder.resolution)):
        counts = measured / res
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-3)
        assert np.all(np.abs(measured - true) <= 0.5 * res * (1 + 1e-6))
    assert params.drive.encoder_resolution == pytest.approx(0.005 / 2 ** 20)


def test_drive_force_estimate_is_torque_times_two_pi_eta_over_lead(params):
    d = params.drive
    f = drive_force_estimate(np.array([1.0, -2.0, 0.0, 8.36, 0.5, -0.5]), d.force_per_torque)
    np.testing.assert_allclose(f[3], 8.36 * 2 * np.pi * 0.9 / 0.005)
    np.testing.assert_allclose(f[:2], [1130.97, -2261.95], rtol=1e-5)
