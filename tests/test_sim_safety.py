"""Safe hold of the simulated rig: command validation, watchdog, stroke limit, and every
command bounded in time at the drive."""
import math

import numpy as np
import pytest

from hexabio_core.hardware import (
    FAULT_INVALID_INPUT,
    FAULT_NONE,
    FAULT_STALE_COMMAND,
    LegCommand,
    LegLimits,
    MODE_FORCE,
    MODE_HOLD,
    MODE_POSITION,
    MODE_VELOCITY,
    STATUS_FAULT,
    STATUS_HOLDING,
    STATUS_OK,
    validate_command,
)
import hexabio_kinematics as hk
from hexabio_sim.params import load_sim_params, with_watchdog
from hexabio_sim.sim_rig import PVT_HORIZON, SimRig
from hexabio_sim.specimens import load_specimen

DT = 1e-3
LIMITS = LegLimits(max_velocity=0.2, max_force=9000.0)


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture
def sim(rig):
    s = SimRig(rig, load_sim_params(), load_specimen(rig))
    s.configure()
    return s


def cycle(sim, command):
    sim.write(sim.sim_time, DT, command)
    return sim.read(sim.sim_time, DT)


def home_lengths(rig):
    return hk.inverse_kinematics(rig, rig.T_home)


def velocity_command(v=0.005):
    return LegCommand(stamp=0.0, mode=MODE_VELOCITY, velocity=np.full(6, v))


def with_item(a, i, value):
    a = np.array(a, dtype=float)
    a[i] = value
    return a


def bad_commands(rig):
    L = home_lengths(rig)
    lo, hi = rig.actuator_stroke
    return {
        'nan length': (LegCommand(0.0, MODE_POSITION, length=with_item(L, 2, math.nan)),
                       'length[2]'),
        'inf velocity': (LegCommand(0.0, MODE_VELOCITY, velocity=with_item(np.zeros(6), 4,
                                                                           math.inf)),
                         'velocity[4]'),
        'nan force in HOLD': (LegCommand(0.0, MODE_HOLD, force=with_item(np.zeros(6), 0,
                                                                         math.nan)),
                              'force[0]'),
        'out of stroke': (LegCommand(0.0, MODE_POSITION, length=with_item(L, 1, hi + 1e-3)),
                          'length[1]'),
        'below stroke': (LegCommand(0.0, MODE_POSITION, length=with_item(L, 5, lo - 1e-3)),
                         'length[5]'),
        'too fast': (LegCommand(0.0, MODE_VELOCITY, velocity=with_item(np.zeros(6), 3, -0.25)),
                     'velocity[3]'),
        'too strong': (LegCommand(0.0, MODE_FORCE, force=with_item(np.zeros(6), 0, 9500.0)),
                       'force[0]'),
        'feed-forward too strong': (LegCommand(0.0, MODE_POSITION, length=L,
                                               force=with_item(np.zeros(6), 2, -9001.0)),
                                    'force[2]'),
        'bad mode': (LegCommand(0.0, 7), 'mode'),
        'nan stamp': (LegCommand(math.nan, MODE_HOLD), 'stamp'),
        'wrong shape': (LegCommand(0.0, MODE_POSITION, length=L[:5]), 'length'),
    }


def test_validate_command_names_the_offending_field(rig):
    for name, (cmd, field) in bad_commands(rig).items():
        err = validate_command(cmd, rig, LIMITS)
        assert err.startswith(field), (name, err)
    L = home_lengths(rig)
    for cmd in (LegCommand(0.0, MODE_POSITION, length=L, velocity=np.full(6, 0.2)),
                LegCommand(0.0, MODE_VELOCITY, length=np.zeros(6), velocity=np.full(6, -0.1)),
                LegCommand(0.0, MODE_FORCE, force=np.full(6, -9000.0)),
                LegCommand(0.0, MODE_HOLD, length=np.zeros(6), velocity=np.full(6, 5.0)),
                LegCommand(1, MODE_POSITION, length=list(L))):
        assert validate_command(cmd, rig, LIMITS) == ''


@pytest.mark.parametrize('case', ['nan length', 'inf velocity', 'out of stroke', 'too fast',
                                  'too strong', 'bad mode', 'wrong shape'])
def test_invalid_command_holds_the_legs_and_raises_a_fault(rig, sim, case):
    cmd, field = bad_commands(rig)[case]
    for _ in range(20):
        cycle(sim, velocity_command())
    state = cycle(sim, cmd)
    assert state.status == STATUS_FAULT
    assert state.fault.startswith('invalid command: ' + field), state.fault
    assert sim.invalid_command_count == 1
    L = sim.true_nut_lengths()
    for _ in range(60):  # the platform's momentum rings out on the braked legs
        cycle(sim, None)
    T = sim.true_platform_pose()
    for _ in range(30):
        state = cycle(sim, None)
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)  # braked: nothing moves
    np.testing.assert_allclose(sim.true_platform_pose(), T, atol=1e-8)
    np.testing.assert_array_equal(state.actuator_velocity, 0.0)
    assert state.fault.startswith('invalid command')  # not overwritten by the watchdog
    assert state.fault_code == FAULT_INVALID_INPUT  # the fault as data
    # a valid command releases the hold
    state = cycle(sim, velocity_command())
    assert (state.status, state.fault, state.fault_code) == (STATUS_OK, '', FAULT_NONE)


def test_invalid_command_from_rest_moves_nothing(rig, sim):
    L, T = sim.true_nut_lengths(), sim.true_platform_pose()
    for cmd, _ in bad_commands(rig).values():
        state = cycle(sim, cmd)
        assert state.status in (STATUS_FAULT, STATUS_HOLDING)
    assert sim.invalid_command_count == len(bad_commands(rig))  # a NaN HOLD counts too
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)
    np.testing.assert_allclose(sim.true_platform_pose(), T, atol=1e-9)


def test_watchdog_holds_after_the_timeout_and_a_valid_command_releases(sim):
    for _ in range(10):
        state = cycle(sim, velocity_command())
    assert state.status == STATUS_OK
    states = [cycle(sim, None) for _ in range(40)]
    # the last command runs on until the 20 ms timeout, then the brakes hold
    assert all(s.status == STATUS_OK for s in states[:20])
    tripped = next(i for i, s in enumerate(states) if s.status == STATUS_HOLDING)
    assert 20 <= tripped <= 21
    assert states[tripped].fault.startswith('stale command: no leg command for 2')
    assert states[tripped].fault.endswith(' ms')
    assert states[tripped].fault_code == FAULT_STALE_COMMAND
    L = sim.true_nut_lengths()
    np.testing.assert_array_equal(states[-1].actuator_velocity, 0.0)  # legs stopped
    for _ in range(5):
        cycle(sim, None)
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)
    # MODE_HOLD clears the fault but keeps the legs held; a motion command releases them
    state = cycle(sim, LegCommand(0.0, MODE_HOLD))
    assert (state.status, state.fault) == (STATUS_HOLDING, '')
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)
    state = cycle(sim, velocity_command())
    state = cycle(sim, velocity_command())
    assert (state.status, state.fault) == (STATUS_OK, '')
    assert np.all(state.actuator_velocity > 0.001)
    assert sim.fault_count == 1


def test_watchdog_is_armed_by_the_first_command(sim):
    for _ in range(100):
        state = cycle(sim, None)
    assert (state.status, state.fault) == (STATUS_HOLDING, '')


def test_a_nut_leaving_the_stroke_brakes_all_legs(rig):
    sim = SimRig(rig, load_sim_params())  # no specimen to hold the platform back
    sim.configure()
    lo, hi = rig.actuator_stroke
    margin = hi - home_lengths(rig).max()
    v = 0.1
    for _ in range(round((margin / v + 0.1) / DT)):
        state = cycle(sim, velocity_command(v))
        if state.status != STATUS_OK:
            break
    assert state.status == STATUS_FAULT
    assert state.fault.startswith('limit: actuator leg')
    L = sim.true_nut_lengths()
    assert L.max() == pytest.approx(hi, abs=v * 1e-4 * 2)
    for _ in range(10):
        state = cycle(sim, None)
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)


def _stall_after(sim, command, cycles=60, stall=150):
    """`cycles` cycles of command, then `stall` cycles without one: the nut lengths (6,)
    and velocities (6,) when the stall starts, the nut lengths after it and the last state."""
    for _ in range(cycles):
        state = cycle(sim, command)
    L0, v0 = sim.true_nut_lengths(), state.actuator_velocity
    for _ in range(stall):
        state = cycle(sim, None)
    return L0, v0, sim.true_nut_lengths(), state


def _stopping_bound(params, v):
    """|travel| (6,), m, of nuts at velocity v (6,) that run on PVT_HORIZON, then stop at
    the drive's peak force (a_max = peak force / reflected mass, ~10.7 m/s^2)."""
    a_max = params.drive.peak_force / params.drive.reflected_mass
    return np.abs(v) * PVT_HORIZON + v * v / (2 * a_max)


@pytest.mark.parametrize('v', [0.1, -0.1, 0.2])
def test_a_velocity_command_stops_after_the_horizon_through_a_stall(rig, v):
    """A velocity command runs PVT_HORIZON after the last command, then the drive stops at
    its torque limit and holds zero speed: over a 150 ms stall (watchdog 0.5 s, not firing)
    the legs move at most v * horizon + the stopping distance v^2 / (2 a_max), not the
    v * 150 ms (30 mm at 0.2 m/s) of an unbounded command."""
    p = with_watchdog(load_sim_params(), 0.5)
    sim = SimRig(rig, p, load_specimen(rig))
    sim.configure()
    L0, v0, L1, state = _stall_after(sim, velocity_command(v))
    np.testing.assert_allclose(v0, v, rtol=0.01)
    moved = L1 - L0
    assert np.all(np.sign(moved) == np.sign(v))
    assert np.all(np.abs(moved) <= _stopping_bound(p, v0)), moved
    assert (state.status, state.fault) == (STATUS_OK, '')  # stopped, not braked
    np.testing.assert_allclose(state.actuator_velocity, 0.0, atol=1e-6)
    np.testing.assert_allclose(sim.true_nut_lengths(), L1, atol=0.1e-6)  # and holds there


def test_the_watchdog_still_brakes_a_stopped_velocity_command(rig, sim):
    L0, v0, L1, state = _stall_after(sim, velocity_command(0.1), stall=40)
    assert state.status == STATUS_HOLDING
    assert state.fault.startswith('stale command: no leg command for 2')
    assert np.all(np.abs(L1 - L0) <= _stopping_bound(sim.params, v0))


def test_a_force_command_becomes_a_zero_speed_stop_after_the_horizon(rig):
    """A force command pushing the unloaded platform up (300 N over its weight per leg)
    accelerates it for as long as it lasts; past the horizon the drive brings the nuts to
    rest at its torque limit and holds them there."""
    p = with_watchdog(load_sim_params(), 0.5)
    sim = SimRig(rig, p)
    sim.configure()
    cmd = LegCommand(0.0, MODE_FORCE, force=sim.true_leg_forces() + 300.0)
    L0, v0, L1, state = _stall_after(sim, cmd, cycles=20)
    assert np.all(v0 > 1e-3)  # moving up, accelerating
    assert np.all(np.abs(L1 - L0) <= _stopping_bound(p, v0)), L1 - L0
    assert (state.status, state.fault) == (STATUS_OK, '')  # stopped, not braked
    np.testing.assert_allclose(state.actuator_velocity, 0.0, atol=1e-6)
    for _ in range(20):
        cycle(sim, None)
    np.testing.assert_allclose(sim.true_nut_lengths(), L1, atol=0.1e-6)
