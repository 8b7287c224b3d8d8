"""SimRig's compiled read and command path against the sensor classes they fuse."""
import dataclasses
import math

import numpy as np
import pytest
import yaml

from hexabio_core.hardware import (
    FAULT_INVALID_INPUT,
    FAULT_NONE,
    HardwareState,
    LegCommand,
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
from hexabio_sim import physics as ph
from hexabio_sim.params import default_sim_params_path, load_sim_params, sim_params_from_dict
from hexabio_sim.sensors import drive_force_estimate, Encoders
from hexabio_sim.sim_rig import _MAX_CATCH_UP_SAMPLES, _TIME_EPS, SimRig
from hexabio_sim.specimens import load_specimen


class ReferenceSimRig(SimRig):
    """SimRig reading its sensors through Encoders.read, LoadCell.sample and
    drive_force_estimate and applying commands through validate_command, one numpy step at
    a time (the formulation the compiled read and accept replace)."""

    def configure(self):
        super().configure()
        x = self._x
        self._act_encoders = Encoders(self._res_act, x[ph.X_LNUT:ph.X_LNUT + 6])
        self._sen_encoders = Encoders(self._res_sen, x[ph.X_LSEN:ph.X_LSEN + 6])

    def read(self, t, dt):
        self._require_configured()
        x = self._x
        now = self._time
        elapsed = now - self._read_time
        if elapsed > _TIME_EPS:
            self._read_time = now
        else:
            elapsed = 0.0
        L_act, v_act = self._act_encoders.read(x[ph.X_LNUT:ph.X_LNUT + 6], elapsed)
        L_sen, v_sen = self._sen_encoders.read(x[ph.X_LSEN:ph.X_LSEN + 6], elapsed)
        due = math.floor((now + _TIME_EPS) / self._lc_period) - self._lc_next + 1
        if due > 0:
            for _ in range(min(due, _MAX_CATCH_UP_SAMPLES)):
                self._w_lc = self._load_cell.sample(x[ph.X_WCOR:ph.X_WCOR + 6])
            self._lc_next += due
            self._check_interlock()
        r7 = (math.nan,) * 3 if self._leg7 is None else self._redundant_sensors()
        return HardwareState(
            stamp=now, redundant_length=r7[0], redundant_velocity=r7[1],
            redundant_force=r7[2], actuator_length=L_act, actuator_velocity=v_act,
            actuator_force=drive_force_estimate(x[ph.X_TORQUE:ph.X_TORQUE + 6], self._gamma),
            sensing_length=L_sen, sensing_velocity=v_sen,
            wrench_load_cell=self._w_lc.copy(), status=self._status, fault=self._fault,
            fault_code=self._fault_code)

    def _accept(self, cmd):
        err = validate_command(cmd, self.rig, self._limits)
        if err:
            self.invalid_command_count += 1
            self._hold(STATUS_FAULT, f'invalid command: {err}', FAULT_INVALID_INPUT)
            return
        self._idle = 0.0
        self._since_command = 0.0
        inp = self._inp
        inp[ph.I_MODE] = cmd.mode
        inp[ph.I_LEN:ph.I_LEN + 6] = cmd.length
        inp[ph.I_VEL:ph.I_VEL + 6] = cmd.velocity
        inp[ph.I_FORCE:ph.I_FORCE + 6] = cmd.force
        self._status = STATUS_HOLDING if cmd.mode == MODE_HOLD else STATUS_OK
        self._fault = ''
        self._fault_code = FAULT_NONE


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _params(**load_cell):
    data = yaml.safe_load(default_sim_params_path().read_text())
    data['load_cell'].update(load_cell)
    return sim_params_from_dict(data)


def _assert_same_state(a, b, what):
    for f in dataclasses.fields(HardwareState):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(y, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f'{what} {f.name}')
        elif isinstance(y, float) and math.isnan(y):
            assert math.isnan(x), (what, f.name)
        else:
            assert x == y, (what, f.name)


def _commands(rig):
    """(dt, command) per cycle: tracking commands in every mode, invalid ones (NaN, out of
    stroke, over the limits, bad mode and stamp, wrong shapes), silences long enough for
    the watchdog, longer cycles (several load-cell samples per read) and a gap beyond the
    catch-up limit."""
    L = hk.inverse_kinematics(rig, rig.T_home)
    for k in range(900):
        dt = 1e-3
        X = np.r_[1e-3 * np.sin(2 * np.pi * k * 1e-3), 0, 0, 0, 0, 0.01]
        Lk = hk.inverse_kinematics(rig, rig.T_home @ hk.pose_from_xyzrpy(X * min(1, k / 200)))
        cmd = LegCommand(stamp=k * 1e-3, mode=MODE_POSITION, length=Lk,
                         velocity=np.zeros(6), force=np.zeros(6))
        if 300 <= k < 400:
            cmd = LegCommand(stamp=k * 1e-3, mode=MODE_VELOCITY,
                             velocity=np.full(6, 2e-3 * np.cos(k / 20)))
        if 400 <= k < 450:
            cmd = LegCommand(stamp=k * 1e-3, mode=MODE_FORCE, force=np.full(6, 1500.0))
        bad = {
            100: LegCommand(0.0, MODE_POSITION, length=np.r_[L[:5], np.nan]),
            110: LegCommand(0.0, MODE_POSITION, length=L + 1.0),
            120: LegCommand(0.0, MODE_VELOCITY, velocity=np.full(6, 5.0)),
            130: LegCommand(0.0, MODE_FORCE, force=np.full(6, 1e6)),
            140: LegCommand(0.0, 7, length=L),
            150: LegCommand(math.inf, MODE_POSITION, length=L),
            160: LegCommand(0.0, MODE_POSITION, length=L[:4]),
            170: LegCommand(0.0, MODE_POSITION, length=list(L)),  # a list is fine
            180: LegCommand(0.0, MODE_HOLD, length=L),
        }
        cmd = bad.get(k, cmd)
        if 500 <= k < 560:
            cmd = None  # silence: the watchdog holds the legs
        if 600 <= k < 620:
            dt = 3e-3
        if k == 700:
            dt = 0.1  # more samples due than the catch-up limit
        yield dt, cmd


@pytest.mark.parametrize('sample_rate', [1000.0, 3000.0])
def test_compiled_read_and_accept_are_the_reference(rig, sample_rate):
    params = _params(sample_rate=sample_rate)
    sim = SimRig(rig, params, load_specimen(rig))
    ref = ReferenceSimRig(rig, params, load_specimen(rig))
    sim.configure()
    ref.configure()
    for k, (dt, cmd) in enumerate(_commands(rig)):
        t = sim.sim_time
        _assert_same_state(sim.read(t, dt), ref.read(t, dt), f'cycle {k}')
        if k % 97 == 3:  # a second read in the same instant: velocities are kept
            _assert_same_state(sim.read(t, dt), ref.read(t, dt), f'cycle {k} again')
        sim.write(t, dt, cmd)
        ref.write(t, dt, cmd)
        np.testing.assert_array_equal(sim._x, ref._x, err_msg=f'cycle {k}')
        np.testing.assert_array_equal(sim._inp, ref._inp, err_msg=f'cycle {k}')
        assert (sim.status, sim.fault) == (ref.status, ref.fault), k
    assert sim.invalid_command_count == ref.invalid_command_count == 7
    assert sim.fault_count == ref.fault_count


def test_load_cell_samples_straddling_two_noise_blocks(rig):
    """A read whose samples span the end of one noise block and the start of the next draws
    the same noise as sample() one by one."""
    sim = SimRig(rig, load_sim_params(), load_specimen(rig))
    ref = ReferenceSimRig(rig, load_sim_params(), load_specimen(rig))
    sim.configure()
    ref.configure()
    cmd = LegCommand(0.0, MODE_VELOCITY, velocity=np.zeros(6))
    straddled = False
    for k in range(4200):
        t = sim.sim_time
        lc = sim._load_cell
        dt = 5e-3 if 0 < lc._noise.shape[0] - lc._k < 5 else 1e-3
        straddled |= dt > 1e-3
        _assert_same_state(sim.read(t, dt), ref.read(t, dt), f'cycle {k}')
        sim.write(t, dt, cmd)
        ref.write(t, dt, cmd)
    assert straddled
    _assert_same_state(sim.read(sim.sim_time, 1e-3), ref.read(sim.sim_time, 1e-3), 'end')


def test_states_own_their_arrays(rig):
    sim = SimRig(rig, load_sim_params(), load_specimen(rig))
    sim.configure()
    a = sim.read(0.0, 1e-3)
    sim.write(0.0, 1e-3, LegCommand(0.0, MODE_VELOCITY, velocity=np.full(6, 1e-3)))
    b = sim.read(1e-3, 1e-3)
    for f in ('actuator_length', 'actuator_velocity', 'actuator_force', 'sensing_length',
              'sensing_velocity', 'wrench_load_cell'):
        assert not np.shares_memory(getattr(a, f), getattr(b, f)), f
    before = sim.true_nut_lengths()
    b.actuator_velocity[:] = 99.0  # scribbling on a state leaves the rig alone
    c = sim.read(1e-3, 1e-3)
    assert np.all(c.actuator_velocity != 99.0)
    np.testing.assert_array_equal(sim.true_nut_lengths(), before)


def _command_arrays_reference(cmd):
    """validate_command's first checks as they were written before the one-expression fast
    path: stamp, mode, then each setpoint through _as_vector6."""
    from hexabio_core.hardware import _as_vector6, MODES

    if not isinstance(cmd.stamp, (int, float)) or not math.isfinite(cmd.stamp):
        return f'stamp = {cmd.stamp!r} is not a finite number', None
    if cmd.mode not in MODES:
        return (f'mode = {cmd.mode!r} is not one of MODE_HOLD/POSITION/VELOCITY/FORCE (0..3)',
                None)
    arrays = []
    for name in ('length', 'velocity', 'force'):
        err, a = _as_vector6(name, getattr(cmd, name))
        if err:
            return err, None
        arrays.append(a)
    return '', tuple(arrays)


def test_command_checks_fast_path_is_the_general_one():
    from hexabio_core.hardware import command_arrays

    z = np.zeros(6)
    variants = [dict(), dict(stamp=np.float64(1.0)), dict(stamp=3), dict(stamp=math.nan),
                dict(stamp=-math.inf), dict(stamp='0'), dict(mode=True), dict(mode=1.0),
                dict(mode=4), dict(mode=-1), dict(mode=np.int64(2)), dict(length=list(z)),
                dict(velocity=z.astype(np.float32)), dict(force=z[:, None]),
                dict(length=np.zeros(7)), dict(force=np.array(['a'] * 6)),
                dict(velocity=np.arange(12.0)[::2]), dict(length=np.full(6, math.nan))]
    for v in variants:
        cmd = LegCommand(**{**dict(stamp=0.5, mode=MODE_POSITION, length=z.copy(),
                                   velocity=z.copy(), force=z.copy()), **v})
        err, arrays = command_arrays(cmd)
        ref_err, ref_arrays = _command_arrays_reference(cmd)
        assert err == ref_err, v
        if arrays is None:
            assert ref_arrays is None, v
        else:
            for a, b in zip(arrays, ref_arrays):
                assert a.dtype == np.float64 and a.shape == (6,)
                np.testing.assert_array_equal(a, b)
