"""Specimen-protection interlock of the simulated rig: the load cell's reading at the COR
against per-axis limits, the brake on the same cycle, the latch and its reset."""
import copy

import numpy as np
import pytest
import yaml

from hexabio_core.hardware import (
    LegCommand,
    MODE_HOLD,
    MODE_POSITION,
    MODE_VELOCITY,
    STATUS_FAULT,
    STATUS_HOLDING,
    STATUS_OK,
)
import hexabio_kinematics as hk
from hexabio_kinematics.transforms import transform_wrench
from hexabio_sim.params import (
    default_sim_params_path,
    load_sim_params,
    sim_params_from_dict,
    SimParamsError,
    specimen_load_limits,
    with_specimen_load_limits,
)
from hexabio_sim.sim_rig import SimRig, worst_load_axis
from hexabio_sim.specimens import load_specimen

DT = 1e-3
LIMITS = [300.0, 300.0, 300.0, 20.0, 20.0, 20.0]  # N, N*m


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def make_sim(rig, limits=LIMITS, specimen=None):
    params = load_sim_params() if limits is None else \
        with_specimen_load_limits(load_sim_params(), limits)
    sim = SimRig(rig, params, load_specimen(rig) if specimen is None else specimen)
    sim.configure()
    return sim


def cycle(sim, command):
    sim.write(sim.sim_time, DT, command)
    return sim.read(sim.sim_time, DT)


def wrench_cor(rig, state):
    """A state's load-cell reading at the COR, specimen_cor axes (pinocchio's SE3 action)."""
    T_cor_load_cell = np.linalg.inv(rig.T_platform_cor) @ rig.T_platform_load_cell
    return transform_wrench(T_cor_load_cell, state.wrench_load_cell)


def fault_value(state):
    """The value an interlock fault names ('limit: specimen load my 104.2 N*m beyond ...')."""
    return float(state.fault.split()[4])


def hold_home(rig):
    return LegCommand(0.0, MODE_POSITION, length=hk.inverse_kinematics(rig, rig.T_home))


def test_driving_into_the_specimen_brakes_on_the_first_sample_beyond_the_limit(rig):
    """All legs extend at 5 mm/s into the 1000 N/mm specimen (~5 N per cycle in z): the
    first reading beyond 300 N trips; the legs do not move from the next write on, however
    the commands go on, and the specimen's true load stops just past the limit."""
    sim = make_sim(rig)
    cmd = LegCommand(0.0, MODE_VELOCITY, velocity=np.full(6, 5e-3))
    prev = sim.read(0.0, DT)
    for _ in range(500):
        state = cycle(sim, cmd)
        if state.status != STATUS_OK:
            break
        prev = state
    w_prev, w = wrench_cor(rig, prev), wrench_cor(rig, state)
    assert np.all(np.abs(w_prev) <= LIMITS)
    assert abs(w[2]) > LIMITS[2] and np.all(np.abs(w[[0, 1, 3, 4, 5]]) <= LIMITS[:2] + LIMITS[3:])
    assert state.status == STATUS_FAULT
    assert state.fault == f'limit: specimen load fz {w[2]:.1f} N beyond +-300 N (interlock)'
    assert sim.interlock_trips == 1 and sim.interlock_latched
    L = sim.true_nut_lengths()
    true_fz = []
    for _ in range(100):
        state = cycle(sim, cmd)
        true_fz.append(abs(sim.true_specimen_wrench()[2]))
        np.testing.assert_array_equal(sim.true_nut_lengths(), L)  # braked that same cycle
        assert state.fault.endswith('(interlock)') and state.status == STATUS_FAULT
    # the cell's 200 Hz filter lags ~1 ms: a few cycles of 5 N beyond the limit at most
    assert max(true_fz) < 1.1 * LIMITS[2]
    assert sim.interlock_trips == 1


@pytest.mark.parametrize('late', [0.030, 0.100])
def test_a_late_host_cycle_does_not_carry_the_legs_past_the_limit(rig, late):
    """A real-time host loop that runs late writes one long cycle (the whole elapsed time)
    with a position command 2 mm beyond the legs (they drive there at their servo's speed
    for the whole cycle): the interlock still checks every load-cell sample inside it, so the
    legs brake at the first one beyond the limit, not at the end of the late cycle, and the
    specimen's true load stops within the cell filter's lag of the limit, as on time."""
    sim = make_sim(rig)
    state = sim.read(0.0, DT)
    L = state.actuator_length
    true_fz = []
    for _ in range(3):  # late cycles only
        sim.write(sim.sim_time, late, LegCommand(0.0, MODE_POSITION, length=L + 2e-3))
        state = sim.read(sim.sim_time, late)
        true_fz.append(abs(sim.true_specimen_wrench()[2]))
    assert state.status == STATUS_FAULT and state.fault.endswith('(interlock)')
    assert sim.interlock_trips == 1
    assert LIMITS[2] < abs(fault_value(state)) < 1.5 * LIMITS[2]  # a sample, not the end
    assert max(true_fz) < 2.0 * LIMITS[2], true_fz  # 2269 N without the check


def test_the_interlock_latches_until_a_hold_command_within_the_limits(rig):
    """An external load step trips it; motion commands and a MODE_HOLD command while the
    load is still on keep it latched, so does unloading alone (no restart without a reset);
    a MODE_HOLD command within the limits resets it (legs still held), and only then does a
    motion command release the legs. An invalid command meanwhile keeps its own fault."""
    sim = make_sim(rig)
    for _ in range(50):
        state = cycle(sim, hold_home(rig))
    assert state.status == STATUS_OK
    sim.set_external_wrench([0.0, 0.0, -400.0, 0.0, 0.0, 0.0])
    for _ in range(10):
        state = cycle(sim, hold_home(rig))
    assert state.status == STATUS_FAULT and state.fault.startswith('limit: specimen load fz -')
    L = sim.true_nut_lengths()
    for cmd in (hold_home(rig), LegCommand(0.0, MODE_HOLD), hold_home(rig)):
        state = cycle(sim, cmd)
        assert state.status == STATUS_FAULT and state.fault.endswith('(interlock)')
    state = cycle(sim, LegCommand(0.0, MODE_POSITION, length=np.full(6, np.nan)))
    assert state.fault.startswith('invalid command: length[0]')
    sim.set_external_wrench(np.zeros(6))
    for _ in range(20):  # unloaded: the reading is back within the limits
        state = cycle(sim, hold_home(rig))
    assert np.all(np.abs(wrench_cor(rig, state)) <= LIMITS)
    assert state.status == STATUS_FAULT and state.fault.endswith('(interlock)')
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)
    state = cycle(sim, LegCommand(0.0, MODE_HOLD))
    assert (state.status, state.fault) == (STATUS_HOLDING, '') and not sim.interlock_latched
    np.testing.assert_array_equal(sim.true_nut_lengths(), L)
    state = cycle(sim, hold_home(rig))
    assert (state.status, state.fault) == (STATUS_OK, '')
    assert sim.interlock_trips == 1
    sim.set_external_wrench([0.0, 0.0, 0.0, 0.0, 0.0, 30.0])  # trips again, on mz
    for _ in range(10):
        state = cycle(sim, hold_home(rig))
    assert state.fault.startswith('limit: specimen load mz ')
    assert state.fault.endswith(' N*m beyond +-20 N*m (interlock)')
    assert 20.0 < fault_value(state) < 1.05 * 30.0  # a sample of the filtered step
    assert sim.interlock_trips == 2


def test_the_load_is_judged_at_the_cor_not_at_the_load_cell(rig):
    """A shear at the COR (0.09 m above the load cell origin) is a moment at the load cell
    origin, not at the COR: 1500 N of fx reads ~135 N*m of my at the cell and does not trip a
    100 N*m moment limit; a 120 N*m moment at the COR does."""
    sim = make_sim(rig, [2000.0, 2000.0, 2000.0, 100.0, 100.0, 100.0])
    cmd = LegCommand(0.0, MODE_HOLD)
    sim.set_external_wrench([1500.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(50):
        state = cycle(sim, cmd)
    assert abs(state.wrench_load_cell[4]) > 100.0
    assert sim.interlock_trips == 0 and state.fault == ''
    sim.set_external_wrench([0.0, 0.0, 0.0, 0.0, 120.0, 0.0])
    for _ in range(50):
        state = cycle(sim, cmd)
    assert sim.interlock_trips == 1
    assert state.fault.startswith('limit: specimen load my 1')
    assert state.fault.endswith(' N*m beyond +-100 N*m (interlock)')
    assert 100.0 < fault_value(state) < 1.05 * 120.0  # Butterworth: 4.3 % step overshoot


def test_the_default_limits_admit_the_20_kN_frame_test(rig):
    """The thesis's 20 kN FEA case under the default limits: no trip. The Omega160's z
    channel clips at 6250 N, so the reading stays at -6250 N."""
    sim = make_sim(rig, limits=None)
    np.testing.assert_array_equal(sim.specimen_load_limits,
                                  load_sim_params().limits.specimen_load)
    sim.set_external_wrench([0.0, 0.0, -20000.0, 0.0, 0.0, 0.0])
    for _ in range(300):
        state = cycle(sim, hold_home(rig))
    assert sim.interlock_trips == 0 and (state.status, state.fault) == (STATUS_OK, '')
    assert state.wrench_load_cell[2] == -6250.0


@pytest.mark.parametrize('limits', [[1.0] * 5, [1.0] * 7, [1.0] * 5 + [np.nan],
                                    [np.inf] + [1.0] * 5, [1.0] * 5 + [0.0], [-1.0] + [1.0] * 5,
                                    ['abc'] * 6, None, 800.0])
def test_bad_specimen_load_limits_are_refused_naming_the_field(limits):
    with pytest.raises(SimParamsError) as err:
        with_specimen_load_limits(load_sim_params(), limits)
    assert 'limits.specimen_load' in str(err.value), str(err.value)


def test_specimen_load_limits_override_is_a_validated_copy():
    p = load_sim_params()
    q = with_specimen_load_limits(p, np.array(LIMITS))
    assert q.limits.specimen_load == LIMITS
    assert p.limits.specimen_load != LIMITS
    assert q.model_dump()['drive'] == p.model_dump()['drive']
    assert q.limits.watchdog_timeout == p.limits.watchdog_timeout


@pytest.mark.parametrize('value', [KeyError, [1.0] * 5, [1.0, 1.0, 1.0, 1.0, 1.0, -2.0]])
def test_a_params_file_needs_valid_specimen_load_limits(value):
    doc = copy.deepcopy(yaml.safe_load(default_sim_params_path().read_text()))
    if value is KeyError:
        del doc['limits']['specimen_load']
    else:
        doc['limits']['specimen_load'] = value
    with pytest.raises(SimParamsError) as err:
        sim_params_from_dict(doc)
    assert 'limits.specimen_load' in str(err.value), str(err.value)


def test_a_specimen_carrying_limits_tightens_the_interlock(rig):
    specimen = load_specimen(rig)
    assert specimen_load_limits(specimen) is None  # no shipped specimen carries any
    specimen.load_limits = [5000.0, 100.0, 5000.0, 5000.0, 5000.0, 10.0]
    sim = make_sim(rig, specimen=specimen)
    np.testing.assert_array_equal(sim.specimen_load_limits,
                                  [300.0, 100.0, 300.0, 20.0, 20.0, 10.0])
    specimen.load_limits = [1.0] * 5 + [np.nan]
    with pytest.raises(SimParamsError, match='load_limits'):
        SimRig(rig, load_sim_params(), specimen)


def test_compiled_load_check_is_the_pinocchio_formulation(rig):
    """worst_load_axis against the wrench moved to the COR by pinocchio's SE3 action, for
    random wrenches around random limits (a load cell rotated and offset from the COR)."""
    rng = np.random.default_rng(0)
    T_cor_load_cell = hk.pose_from_xyzrpy([0.01, -0.02, -0.09, 0.3, -0.2, 1.0])
    X_cor_lc = hk.force_transform(T_cor_load_cell)
    checked = set()
    for _ in range(2000):
        limits = rng.uniform(10.0, 1000.0, 6)
        w = rng.normal(0.0, 300.0, 6)
        ratio = np.abs(transform_wrench(T_cor_load_cell, w)) / limits
        expected = int(ratio.argmax()) if ratio.max() > 1.0 else -1
        if abs(ratio.max() - 1.0) < 1e-9:
            continue  # on the boundary: rounding decides
        assert worst_load_axis(np.ascontiguousarray(X_cor_lc / limits[:, None]), w) == expected
        checked.add(expected)
    assert checked == {-1, 0, 1, 2, 3, 4, 5}
