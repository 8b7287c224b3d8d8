"""Simulated drives: velocity loop step, position loop, force mode, friction."""
import numpy as np
import pytest
import yaml

from hexabio_core.hardware import LegCommand, MODE_FORCE, MODE_POSITION, MODE_VELOCITY, STATUS_OK
import hexabio_kinematics as hk
from hexabio_sim.params import default_sim_params_path, sim_params_from_dict
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.base import no_specimen

DT = 1e-3


def params_with(**sections):
    data = yaml.safe_load(default_sim_params_path().read_text())
    for name, values in sections.items():
        data[name].update(values)
    return sim_params_from_dict(data)


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def cycle(sim, command):
    sim.write(sim.sim_time, DT, command)
    return sim.read(sim.sim_time, DT)


@pytest.mark.parametrize('v', [0.01, -0.01])
def test_velocity_step_settles_within_the_loop_settling_time(rig, v):
    """150 Hz velocity loop with its PI zero at 1 / 4.2 ms: within 2 % after 20 ms (about
    five integral time constants). No specimen: the legs stay loaded by the platform's weight
    (a load reversal would cross the backlash, see test_sim_physics)."""
    sim = SimRig(rig, params_with(), no_specimen(rig))
    sim.configure()
    cmd = LegCommand(stamp=0.0, mode=MODE_VELOCITY, velocity=np.full(6, v))
    states = [cycle(sim, cmd) for _ in range(60)]
    vel = np.array([s.actuator_velocity for s in states])
    assert states[-1].status == STATUS_OK
    assert np.all(np.abs(vel[1] / v) > 0.5)  # fast rise: half way within 2 ms
    np.testing.assert_allclose(vel[20:], v, rtol=0.02)


def test_large_velocity_step_is_limited_by_the_peak_torque(rig):
    p = params_with()
    sim = SimRig(rig, p, no_specimen(rig))
    sim.configure()
    v = 0.15
    cmd = LegCommand(stamp=0.0, mode=MODE_VELOCITY, velocity=np.full(6, v))
    states = [cycle(sim, cmd) for _ in range(60)]
    a_max = p.drive.peak_force / p.drive.reflected_mass  # ~10.7 m/s^2
    vel = np.array([s.actuator_velocity for s in states])
    t = DT * np.arange(1, 61)
    assert np.all(vel[:, 0] <= a_max * t * 1.01)
    assert vel[5, 0] > 0.5 * a_max * t[5]  # it does accelerate at about that rate
    np.testing.assert_allclose(vel[40:], v, rtol=0.02)
    assert np.abs(states[3].actuator_force).max() == pytest.approx(p.drive.peak_force, rel=0.01)


def test_position_command_reaches_the_commanded_lengths(rig):
    sim = SimRig(rig, params_with(), load_specimen(rig))
    sim.configure()
    T = rig.T_home @ hk.pose_from_xyzrpy([0.5e-3, -0.3e-3, 0.4e-3, 0.002, -0.001, 0.003])
    L_cmd = hk.inverse_kinematics(rig, T)
    cmd = LegCommand(stamp=0.0, mode=MODE_POSITION, length=L_cmd)
    for _ in range(300):
        state = cycle(sim, cmd)
    # the drives' encoders reach the command to within the friction dead band of the
    # proportional position loop, which the integrator then removes
    np.testing.assert_allclose(state.actuator_length, L_cmd, atol=0.05e-6)
    np.testing.assert_allclose(state.actuator_velocity, 0, atol=1e-5)


def test_friction_opposes_the_motion(rig):
    """At constant velocity the motor's force exceeds the leg force by Coulomb + viscous
    friction, with the sign of the velocity (no specimen: no load reversal)."""
    p = params_with()
    for v in (0.01, -0.01):
        sim = SimRig(rig, p, no_specimen(rig))
        sim.configure()
        cmd = LegCommand(stamp=0.0, mode=MODE_VELOCITY, velocity=np.full(6, v))
        for _ in range(80):
            state = cycle(sim, cmd)
        friction = state.actuator_force - sim.true_leg_forces()
        expected = np.sign(v) * (p.drive.coulomb_friction + p.drive.viscous_friction * abs(v))
        np.testing.assert_allclose(friction, expected, rtol=0.05)


def _force_mode(rig, params, delta):
    sim = SimRig(rig, params, load_specimen(rig))
    sim.configure()
    f_cmd = sim.true_leg_forces() + delta
    cmd = LegCommand(stamp=0.0, mode=MODE_FORCE, force=f_cmd)
    for _ in range(4000):
        state = cycle(sim, cmd)
    assert state.status == STATUS_OK, state.fault
    return sim, state, f_cmd


def test_force_mode_produces_the_commanded_leg_force_at_a_stalled_nut(rig):
    """Uniform +100 N on every leg pushes the platform up against the specimen until the
    nuts stall; without friction the legs then carry exactly the commanded force."""
    params = params_with(drive={'coulomb_friction': 0.0})
    sim, state, f_cmd = _force_mode(rig, params, 100.0)
    np.testing.assert_allclose(state.actuator_force, f_cmd, rtol=1e-9)
    np.testing.assert_allclose(sim.true_leg_forces(), f_cmd, atol=0.5)
    assert sim.true_specimen_pose()[2, 3] > (rig.T_home @ rig.T_platform_cor)[2, 3] + 1e-4


def test_force_mode_with_stiction_stalls_within_the_coulomb_band(rig):
    params = params_with()
    sim, state, f_cmd = _force_mode(rig, params, 100.0)
    np.testing.assert_allclose(sim.true_leg_forces(), f_cmd,
                               atol=params.drive.coulomb_friction + 0.5)
    before = sim.true_nut_lengths()
    cycle(sim, None)
    np.testing.assert_array_equal(sim.true_nut_lengths(), before)  # stuck


def test_a_position_command_is_extrapolated_two_periods_at_most():
    """PVT: between commands the reference moves on at the commanded velocity, for
    PVT_HORIZON at most; a rig whose commands stop (or come late) does not run away."""
    from hexabio_core.hardware import LegCommand, MODE_POSITION
    import hexabio_kinematics as hk
    from hexabio_sim.sim_rig import PVT_HORIZON, SimRig
    rig = hk.default_rig()
    sim = SimRig(rig)
    sim.configure()
    L = hk.inverse_kinematics(rig, rig.T_home)
    for _ in range(300):  # settle on a held position command
        sim.write(sim.sim_time, 1e-3, LegCommand(sim.sim_time, MODE_POSITION, length=L,
                                                 velocity=np.zeros(6), force=np.zeros(6)))
    v = np.full(6, 5e-3)  # 5 mm/s
    L0 = sim.true_nut_lengths().copy()
    sim.write(sim.sim_time, 1e-3, LegCommand(sim.sim_time, MODE_POSITION, length=L, velocity=v,
                                             force=np.zeros(6)))
    sim.write(sim.sim_time, 0.05, None)  # a 50 ms stall
    moved = sim.true_nut_lengths() - L0
    # ~v x 2 ms plus the drive's settling, far from v x 50 ms = 250 um
    assert (np.abs(moved) < 5e-3 * (PVT_HORIZON + 4e-3)).all(), moved
