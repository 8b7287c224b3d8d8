"""The simulated rig behind the hardware interface: physics, drives, specimen and sensors.

``SimRig(rig, params, specimen)``: ``configure()`` puts the platform at the rig's home pose
in static equilibrium (legs braked, their nuts where the platform sits at home under
gravity and the specimen); each ``write(t, dt, command)`` validates the command (an unsafe
one holds the legs and raises a fault), applies it and advances the compiled physics by dt
in substeps at the physics rate; ``read(t, dt)`` samples the encoders, the drives' force
estimates and the load cell at the current simulated time.

Safe hold (architecture.md): the legs brake on an invalid command (STATUS_FAULT), a nut
leaving the stroke (STATUS_FAULT) and, once a first valid command has armed it, the
watchdog when no command came for longer than params.limits.watchdog_timeout
(STATUS_HOLDING, fault 'stale command: ...'). The watchdog counts the rig's own cycles, as
an FPGA counts its ticks: a write() longer than the shortest one so far (the rig's loop was
itself late and catches up) adds one cycle, not its whole dt, so a rig that was not running
does not blame the command stream. A later valid command releases the hold
(a MODE_HOLD command keeps the legs held) and clears the fault; ``fault_count`` and
``invalid_command_count`` keep the history.

Every command is bounded in time at the drive, whatever its mode: PVT_HORIZON after the
last command a POSITION reference stops moving on, a VELOCITY setpoint steps to zero and a
FORCE command becomes a zero-speed stop with its force as feed-forward; the drive's
velocity loop brings the nut to rest at its torque limit and holds it there (a servo
drive's zero-speed stop), until the next command or the watchdog's brake.

Specimen-protection interlock (the FPGA's: it runs on the rig's own cycle, whoever else is
late). read() makes the load-cell samples, so read() checks the newest one, expressed at
the specimen COR (specimen_cor axes), against ``specimen_load_limits`` (per axis the
smaller of params.limits.specimen_load and the specimen's own, params.specimen_load_limits).
When one |component| exceeds its limit the state read() returns is STATUS_FAULT with a fault
such as 'limit: specimen load fz -812.3 N beyond +-800 N (interlock)', the legs brake from
the write() that follows (the same cycle) and ``interlock_trips`` counts it. The trip
latches: commands do not move the legs until a valid MODE_HOLD command arrives while the
newest reading is within the limits (a reset that starts no motion, as ISO 13849-1 asks of
a manual reset); motion commands then release the legs as usual. The interlock sees what
the cell reads, clipped at the cell's full scale.
"""
from __future__ import annotations

import math
import time

import numba as nb
import numpy as np
import numpy.typing as npt

from hexabio_core.hardware import (
    accept_command_into,
    command_arrays,
    FAULT_INVALID_INPUT,
    FAULT_LIMIT,
    FAULT_NONE,
    FAULT_STALE_COMMAND,
    HardwareInterface,
    HardwareState,
    LegCommand,
    MODE_FORCE,
    MODE_HOLD,
    MODE_POSITION,
    MODE_VELOCITY,
    redundant_error,
    STATUS_FAULT,
    STATUS_HOLDING,
    STATUS_OK,
    violation_message,
)
from hexabio_kinematics.kinematics import inverse_kinematics
from hexabio_kinematics.rig import default_rig, Rig
from hexabio_kinematics.transforms import cross, force_transform, pose_from_xyzrpy
from hexabio_sim import physics as ph
from hexabio_sim import redundant_leg as RL
from hexabio_sim.params import load_sim_params, SimParams, specimen_load_limits
from hexabio_sim.redundant_leg import RedundantLegModel
from hexabio_sim.sensors import (
    Encoders,
    LoadCell,
    read_sensors,
    read_sensors_consts,
    RS_FACT,
    RS_LACT,
    RS_LSEN,
    RS_VACT,
    RS_VSEN,
    RS_WLC,
)
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.base import LinearSpecimen, no_specimen, Specimen

_TIME_EPS = 1e-9  # s, tolerance of clock comparisons (the clock is a float sum of dt)
_MAX_CATCH_UP_SAMPLES = 64  # load-cell samples computed at most per read
PVT_HORIZON = 2e-3  # s: a command drives the legs this long at most (two 1 kHz periods:
#                     the command after next is late), then the drive stops
WRENCH_AXES = (('fx', 'N'), ('fy', 'N'), ('fz', 'N'), ('mx', 'N*m'), ('my', 'N*m'),
               ('mz', 'N*m'))


class SimulationError(RuntimeError):
    """The physics produced a non-finite state (a bug or absurd parameters)."""


@nb.njit(cache=True, nogil=True)
def worst_load_axis(X_limit_cor_lc: np.ndarray, wrench_load_cell: np.ndarray) -> int:
    """The axis of a load-cell wrench furthest beyond its limit at the COR, -1 when none is.

    The interlock's check, ~0.5 us; numpy's matrix product, abs and argmax cost ~2 us of
    each read.

    Parameters
    ----------
    X_limit_cor_lc : (6, 6) ndarray
        The force transform load cell -> COR with row i divided by axis i's limit (N or
        N*m), so that a row's product is the fraction of the limit.
    wrench_load_cell : (6,) ndarray
        The load cell's reading, load-cell origin and axes, N and N*m.

    Returns
    -------
    int
        The axis (0-5, [fx .. mz], specimen_cor axes) furthest beyond its limit, -1 when
        none is beyond.
    """
    worst, axis = 1.0, -1
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += X_limit_cor_lc[i, j] * wrench_load_cell[j]
        if abs(s) > worst:
            worst, axis = abs(s), i
    return axis


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = p
    return T


_NAN = math.nan
_NO_NOISE = np.zeros((1, 6))


class SimRig(HardwareInterface):
    """Simulated rig behind the hardware interface (module docstring).

    The redundant (preload) leg, when the rig has one, is redundant_leg.RedundantLegModel:
    its drive takes MODE_HOLD or MODE_POSITION commands (redundant_length: the ballscrew
    nut's position from the base joint, m; redundant_velocity its feed-forward, m/s); its
    force acts on the platform at its joint, bypassing the load cell, held over each
    write(); read() gives the nut position and velocity and the leg's load cell (with its
    noise). It holds whenever the actuator legs hold.

    Parameters
    ----------
    rig : Rig
        The hexabio_kinematics Rig.
    params : SimParams or None, optional
        The simulation's parameters (default: the shipped sim_default.yaml).
    specimen : Specimen or None, optional
        A specimen.Specimen (default: nothing mounted).

    Attributes
    ----------
    rig, params, specimen
        As given (params and specimen with their defaults).
    invalid_command_count : int
        Commands refused since configure().
    fault_count : int
        Faults raised since configure().
    interlock_trips : int
        Interlock trips since configure().
    """

    def __init__(self, rig: Rig, params: SimParams | None = None,
                 specimen: Specimen | None = None):
        self.rig = rig
        self.params = load_sim_params() if params is None else params
        self.specimen = no_specimen(rig) if specimen is None else specimen
        self._model = ph.build_model(rig, self.params)
        self._limits = self.params.leg_limits()
        # accept_command_into's limits and the step's input layout
        self._command_limits = np.array([*rig.actuator_stroke, self._limits.max_velocity,
                                         self._limits.max_force, ph.I_MODE, ph.I_LEN,
                                         ph.I_VEL, ph.I_FORCE], dtype=float)
        self._rate = self.params.physics.rate
        self._gamma = self.params.drive.force_per_torque
        self._res_act = self.params.drive.encoder_resolution
        self._res_sen = self.params.sensing_encoder.resolution
        self._lc_period = 1.0 / self.params.load_cell.sample_rate
        self._T_lc_cor = np.linalg.inv(rig.T_platform_load_cell) @ rig.T_platform_cor
        self._X_cor_lc = force_transform(np.linalg.inv(rig.T_platform_cor)
                                         @ rig.T_platform_load_cell)
        limits = np.array(self.params.limits.specimen_load, dtype=float)
        own = specimen_load_limits(self.specimen)
        self._load_limits = limits if own is None else np.minimum(limits, own)
        self._load_limits.setflags(write=False)
        self._X_limit_cor_lc = np.ascontiguousarray(self._X_cor_lc
                                                    / self._load_limits[:, None])
        # a LinearSpecimen's linear model is itself: set once, not per cycle
        self._constant_specimen = type(self.specimen) is LinearSpecimen
        self._external = np.zeros(6)
        self._x = np.zeros(ph.X_SIZE)
        self._inp = np.zeros(ph.I_SIZE)
        self._configured = False
        r = rig.redundant_leg
        self._leg7 = None if r is None else RedundantLegModel(
            r, velocity_bandwidth=self.params.drive.velocity_loop_bandwidth,
            position_gain=self.params.drive.position_loop_gain,
            max_velocity=self.params.limits.max_leg_velocity,
            half_backlash=0.5 * self.params.drive.backlash, rate=self._rate)

    # --- HardwareInterface ------------------------------------------------------------------

    def configure(self) -> None:
        """Platform at home, at rest, in static equilibrium; legs braked (STATUS_HOLDING)."""
        x, inp, m = self._x, self._inp, self._model
        x[:] = 0.0
        inp[:] = 0.0
        inp[ph.I_MODE] = MODE_HOLD
        x[ph.X_POS:ph.X_POS + 3] = self.rig.T_home[:3, 3]
        x[ph.X_ROT:ph.X_ROT + 9] = self.rig.T_home[:3, :3].ravel()
        x[ph.X_LNUT:ph.X_LNUT + 6] = inverse_kinematics(self.rig, self.rig.T_home)
        P = self.rig.platform_points
        k = self.rig.leg_axial_stiffness
        hb = m.prm[ph.P_HB]
        self.specimen.reset()
        ph.evaluate_state(m, x, inp)
        for _ in range(8):  # fixed point of the structure's deflection; C K_specimen << 1
            self._refresh_specimen()
            ph.evaluate_state(m, x, inp)
            Ub = x[ph.X_UB:ph.X_UB + 18].reshape(6, 3)
            Jb = np.hstack([Ub, np.cross(P, Ub)])  # rows: body wrench per unit leg force
            f_now = x[ph.X_FLEG:ph.X_FLEG + 6]
            w_other = x[ph.X_WNET:ph.X_WNET + 6] - Jb.T @ f_now
            f = np.linalg.solve(Jb.T, -w_other)
            x[ph.X_LNUT:ph.X_LNUT + 6] = (x[ph.X_LGEO:ph.X_LGEO + 6] + f / k
                                          + np.sign(f) * hb)
        ph.evaluate_state(m, x, inp)
        x[ph.X_TORQUE:ph.X_TORQUE + 6] = x[ph.X_FLEG:ph.X_FLEG + 6] / self._gamma
        x[ph.X_INTEG:ph.X_INTEG + 6] = x[ph.X_TORQUE:ph.X_TORQUE + 6]
        x[ph.X_BRAKED] = 1.0
        self._time = 0.0
        self._status = STATUS_HOLDING
        self._fault = ''
        self._fault_code = FAULT_NONE
        self._idle: float | None = None  # s without a command, in counted cycles
        self._since_command = 0.0  # s of simulated time since the last accepted command
        self._cycle = math.inf  # the shortest write() dt so far: one cycle
        self.invalid_command_count = 0
        self.fault_count = 0
        self.interlock_trips = 0
        self._interlock = ''  # the latched interlock's fault, '' when not latched
        self._load_cell = LoadCell(self.params.load_cell, self._T_lc_cor,
                                   np.random.default_rng(self.params.seed))
        self._w_lc = self._load_cell.reset(x[ph.X_WCOR:ph.X_WCOR + 6])
        self._lc_next = 1
        if self._leg7 is not None:  # unloaded, held at its home length
            L7, _, u = self._redundant_geometry()
            self._leg7.prm[RL.R_GAX] = float(u @ np.asarray(self.params.physics.gravity))
            self._leg7.configure(L7, 0.0)
            self._leg7_cmd = (MODE_HOLD, self._leg7.drive_position, 0.0)
            self._leg7_rng = np.random.default_rng(self.params.seed + 7)
        self._read_time = 0.0
        self._enc = np.zeros((2, 2, 6))  # [actuator, sensing] x [last lengths, velocities]
        self._act_encoders = Encoders(self._res_act, x[ph.X_LNUT:ph.X_LNUT + 6], self._enc[0])
        self._sen_encoders = Encoders(self._res_sen, x[ph.X_LSEN:ph.X_LSEN + 6], self._enc[1])
        self._sensor_consts = read_sensors_consts(
            self._res_act, self._res_sen, self._gamma,
            (ph.X_LNUT, ph.X_LSEN, ph.X_TORQUE, ph.X_WCOR), self._load_cell)
        self._configured = True

    def read(self, t: float, dt: float) -> HardwareState:
        """Sensors at the current simulated time.

        Velocities are encoder differences over the interval since the previous read; the
        load cell advances by the samples due since then, and the interlock checks the
        newest one.

        Parameters
        ----------
        t, dt : float
            The caller's time and cycle period, s (the stamp is the simulated time).

        Returns
        -------
        HardwareState
            Stamped with the simulated time, s: leg lengths, m, velocities, m/s, drive force
            estimates, N, sensing lengths and velocities, the redundant leg's nut position,
            velocity and load cell (NaN without the leg), the load cell's wrench (load-cell
            origin and axes, N and N*m), status and fault.

        Raises
        ------
        RuntimeError
            Before configure().
        """
        if not self._configured:
            self._require_configured()
        now = self._time
        elapsed = now - self._read_time
        if elapsed > _TIME_EPS:
            self._read_time = now
        else:
            elapsed = 0.0
        due = math.floor((now + _TIME_EPS) / self._lc_period) - self._lc_next + 1
        # after a long gap only the last samples matter (the filter settles in ~ms)
        n_lc = min(due, _MAX_CATCH_UP_SAMPLES) if due > 0 else 0
        if due > 0:
            self._lc_next += due
        lc = self._load_cell
        rows = lc.reserve(n_lc) if n_lc else None
        if rows is None:  # no sample due, or they straddle two noise blocks: one by one
            for _ in range(n_lc):
                self._w_lc[:] = lc.sample(self._x[ph.X_WCOR:ph.X_WCOR + 6])
            noise, k, n_lc = _NO_NOISE, 0, 0
        else:
            noise, k = rows
        out = np.empty((6, 6))
        read_sensors(self._x, elapsed, self._enc, self._sensor_consts, noise, k, n_lc,
                     lc.filter_state, self._w_lc, out)
        if due > 0:
            self._check_interlock()
        # positional: HardwareState's field order (the keyword call costs 1 us more)
        r7 = (_NAN, _NAN, _NAN) if self._leg7 is None else self._redundant_sensors()
        return HardwareState(now, out[RS_LACT], out[RS_VACT], out[RS_FACT], out[RS_LSEN],
                             out[RS_VSEN], *r7, out[RS_WLC], self._status, self._fault,
                             self._fault_code)

    def write(self, t: float, dt: float, command: LegCommand | None) -> None:
        """Apply command (None: keep the last one, watchdog permitting) and advance dt, s.

        Parameters
        ----------
        t : float
            The caller's time, s.
        dt : float
            The step, s (> 0), in substeps at the physics rate.
        command : LegCommand or None
            The command; an invalid one holds the legs with STATUS_FAULT.

        Raises
        ------
        RuntimeError
            Before configure().
        ValueError
            When dt is not a positive number of seconds.
        SimulationError
            When the physics produced a non-finite state (the legs are held first).
        """
        if not self._configured:
            self._require_configured()
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be a positive number of seconds, got {dt!r}')
        self._cycle = min(self._cycle, dt)
        if command is not None:
            self._accept(command)
            if self._interlock:
                self._keep_interlock(command)
        elif self._idle is not None and self._fault == '':
            if self._idle > self._limits_timeout() + _TIME_EPS:
                self._hold(STATUS_HOLDING,
                           f'stale command: no leg command for {self._idle * 1e3:.0f} ms',
                           FAULT_STALE_COMMAND)
        if self._idle is not None:
            self._idle += self._cycle
        if not self._constant_specimen:
            # internal states over the last cycle (about dt), then its model for this one
            T_cor = self.true_specimen_pose()
            self.specimen.advance(T_cor, self._x[ph.X_VCOR:ph.X_VCOR + 6], dt)
            self._refresh_specimen(T_cor)
        if self._leg7 is not None:
            self._step_redundant(dt, command)
        n = max(1, round(dt * self._rate))
        h = dt / n
        # a command drives the legs for PVT_HORIZON at most, then the drive stops (the
        # position reference stops moving on; a velocity or force command becomes a
        # zero-speed stop): a late or missing command must not be extrapolated without bound
        # (measured: a 50 ms stall with a saturated position command ran the platform 4 mm
        # off in z; a velocity command ran leg 0 30 mm in 150 ms)
        pvt_left = PVT_HORIZON - self._since_command
        if pvt_left < dt and self._drives_on():
            n1 = min(n, max(0, round(pvt_left * self._rate)))
            code = self._step(n1, h, self._time) if n1 else ph.STEP_OK
            self._stop_drives()
            if code == ph.STEP_OK and n > n1:
                code = self._step(n - n1, h, self._time + n1 * h)
        else:
            code = self._step(n, h, self._time)
        self._since_command += dt
        self._time += dt
        if code == ph.STEP_NOT_FINITE:
            self._hold(STATUS_FAULT, 'simulation: non-finite physics state', FAULT_INVALID_INPUT)
            raise SimulationError(f'non-finite physics state at t = {self._time:.6f} s')
        if code >= 0:
            lo, hi = self.rig.actuator_stroke
            L = self._x[ph.X_LNUT + code]
            self._hold(STATUS_FAULT, f'limit: actuator leg {code} length {L:.6f} m left the '
                                     f'stroke [{lo}, {hi}] m', FAULT_LIMIT)

    def _step(self, n: int, h: float, t_start: float) -> int:
        """Run ph.step n substeps of h s from simulated time t_start.

        Across a late cycle (one that spans a load-cell sample before its end) the interlock
        is checked at every such sample, as the rig's FPGA checks each one whatever the host
        loop does: a late loop must not carry the legs past the specimen load limit for the
        whole cycle (measured: a 30 ms cycle with a position command 2 mm ahead tripped a
        300 N fz limit at 2269 N without the check; with it at 362 N, as 1 ms cycles do at
        360 N). The sample at the cycle's end is left to read().
        """
        m, x, inp = self._model, self._x, self._inp
        done = 0
        while not self._interlock:
            # substeps to the next load-cell sample; none before the end: step the rest
            j = math.ceil((self._lc_next * self._lc_period - t_start) / h - 1e-6)
            if j >= n:
                break
            if j > done:
                code = ph.step(j - done, h, x, m.prm, m.geo, m.mats, m.frames, inp)
                done = j
                if code != ph.STEP_OK:
                    return code
            self._w_lc[:] = self._load_cell.sample(x[ph.X_WCOR:ph.X_WCOR + 6])
            self._lc_next += 1
            self._check_interlock()
        if done >= n:
            return ph.STEP_OK
        return ph.step(n - done, h, x, m.prm, m.geo, m.mats, m.frames, inp)

    def _drives_on(self) -> bool:
        """True while the command in the inputs would move the legs on by itself."""
        mode = self._inp[ph.I_MODE]
        return mode == MODE_FORCE or (mode != MODE_HOLD
                                      and bool(self._inp[ph.I_VEL:ph.I_VEL + 6].any()))

    def _stop_drives(self) -> None:
        """End the command's horizon: the drives come to a zero-speed stop.

        POSITION references stop moving on, a VELOCITY setpoint steps to zero, a FORCE
        command becomes a zero-speed stop (VELOCITY 0, its force the feed-forward, the
        integrator set so that the torque does not jump).
        """
        inp, x = self._inp, self._x
        if inp[ph.I_MODE] == MODE_FORCE:
            inp[ph.I_MODE] = MODE_VELOCITY
            x[ph.X_INTEG:ph.X_INTEG + 6] = (x[ph.X_TORQUE:ph.X_TORQUE + 6]
                                            - inp[ph.I_FORCE:ph.I_FORCE + 6] / self._gamma)
        inp[ph.I_VEL:ph.I_VEL + 6] = 0.0

    # --- the redundant leg ------------------------------------------------------------------

    def _redundant_geometry(self):
        """(L7 m, dL7/dt m/s, u (3,) unit leg direction in base) from the platform's state."""
        x = self._x
        R = x[ph.X_ROT:ph.X_ROT + 9].reshape(3, 3)
        V = x[ph.X_TWIST:ph.X_TWIST + 6]  # body twist at the origin, platform axes
        return self.rig.redundant_leg.joint_geometry(R, x[ph.X_POS:ph.X_POS + 3],
                                                     R @ V[:3], R @ V[3:])

    def _step_redundant(self, dt: float, command: LegCommand | None) -> None:
        leg = self._leg7
        if self._inp[ph.I_MODE] == MODE_HOLD:  # held rig (brakes, watchdog, fault)
            if self._leg7_cmd[0] != MODE_HOLD:
                self._leg7_cmd = (MODE_HOLD, leg.drive_position, 0.0)
        elif command is not None:
            if command.redundant_mode == MODE_POSITION:
                self._leg7_cmd = (MODE_POSITION, float(command.redundant_length),
                                  float(command.redundant_velocity))
            elif self._leg7_cmd[0] != MODE_HOLD:
                self._leg7_cmd = (MODE_HOLD, leg.drive_position, 0.0)
        _, x_cmd, v_ff = self._leg7_cmd
        L7, L7_rate, u = self._redundant_geometry()
        leg.step(dt, L7, L7_rate, x_cmd, v_ff)
        R = self._x[ph.X_ROT:ph.X_ROT + 9].reshape(3, 3)
        ub = R.T @ u
        F = leg.force
        self._inp[ph.I_WPLAT:ph.I_WPLAT + 3] = F * ub
        self._inp[ph.I_WPLAT + 3:ph.I_WPLAT + 6] = F * cross(self.rig.redundant_leg
                                                               .platform_point, ub)

    def _redundant_sensors(self) -> tuple[float, float, float]:
        leg = self._leg7
        noise = self.rig.redundant_leg.load_cell_noise_std
        F = leg.force + (noise * self._leg7_rng.standard_normal() if noise else 0.0)
        return leg.drive_position, float(leg.x[RL.X_VM]), F

    @property
    def redundant_leg_force(self) -> float:
        """The redundant leg's true force on the platform (NaN without the leg), N."""
        return math.nan if self._leg7 is None else self._leg7.force

    # --- commands and faults ----------------------------------------------------------------

    def _limits_timeout(self) -> float:
        return self.params.limits.watchdog_timeout

    def _accept(self, cmd: LegCommand) -> None:
        """validate_command, then the command into the step's inputs (one compiled call)."""
        err, arrays = command_arrays(cmd)
        if not err:
            write = self.rig.redundant_leg is None  # else its fields are checked first
            length, velocity, force = arrays
            code = accept_command_into(int(cmd.mode), length, velocity, force,
                                       self._command_limits, self._inp, write)
            if code:
                err = violation_message(code, arrays, *self.rig.actuator_stroke, self._limits)
            elif not write:
                err = redundant_error(cmd, self.rig)
                if not err:
                    accept_command_into(int(cmd.mode), length, velocity, force,
                                        self._command_limits, self._inp, True)
        if err:
            self.invalid_command_count += 1
            self._hold(STATUS_FAULT, f'invalid command: {err}', FAULT_INVALID_INPUT)
            return
        self._idle = 0.0
        self._since_command = 0.0
        self._status = STATUS_HOLDING if cmd.mode == MODE_HOLD else STATUS_OK
        self._fault = ''
        self._fault_code = FAULT_NONE

    def _check_interlock(self) -> None:
        """Trip the interlock (brake, STATUS_FAULT, latched) on a load beyond the limits.

        When the newest load-cell sample at the COR is beyond the specimen load limits on
        any axis.
        """
        if self._interlock:
            return
        i = worst_load_axis(self._X_limit_cor_lc, self._w_lc)
        if i >= 0:
            axis, unit = WRENCH_AXES[i]
            wrench_cor = self._X_cor_lc @ self._w_lc
            self._interlock = (f'limit: specimen load {axis} {wrench_cor[i]:.1f} {unit} beyond '
                               f'+-{self._load_limits[i]:g} {unit} (interlock)')
            self.interlock_trips += 1
            self._hold(STATUS_FAULT, self._interlock, FAULT_LIMIT)

    def _keep_interlock(self, cmd: LegCommand) -> None:
        """Reset or keep the latched interlock on a command.

        While the interlock is latched: a valid MODE_HOLD command with the newest reading
        within the limits resets it (the legs stay held); any other valid command is held
        with the interlock's fault (an invalid one keeps its own).
        """
        if self._fault:
            return  # invalid: held, with its fault
        if cmd.mode == MODE_HOLD and worst_load_axis(self._X_limit_cor_lc, self._w_lc) < 0:
            self._interlock = ''
            return
        self._inp[ph.I_MODE] = MODE_HOLD
        self._status = STATUS_FAULT
        self._fault = self._interlock
        self._fault_code = FAULT_LIMIT

    def _hold(self, status: int, fault: str, code: int) -> None:
        self._inp[ph.I_MODE] = MODE_HOLD
        if fault and fault != self._fault:
            self.fault_count += 1
        self._status = status
        self._fault = fault
        self._fault_code = code

    def _refresh_specimen(self, T_cor: np.ndarray | None = None) -> None:
        """Put the specimen's local linear model at the current state into the step's inputs.

        T_cor: its COR pose, when the caller has it.
        """
        c, K, D = self.specimen.linearization(
            self.true_specimen_pose() if T_cor is None else T_cor,
            self._x[ph.X_VCOR:ph.X_VCOR + 6])
        self._inp[ph.I_WSPEC:ph.I_WSPEC + 6] = c + self._external
        self._model.mats[ph.M_KSPEC] = K
        self._model.mats[ph.M_DSPEC] = D
        ph.evaluate_state(self._model, self._x, self._inp)

    def _require_configured(self) -> None:
        if not self._configured:
            raise RuntimeError('SimRig.configure() must be called before read() / write()')

    # --- ground truth and test hooks (simulation only) --------------------------------------

    @property
    def sim_time(self) -> float:
        """Simulated time since configure(), s."""
        return self._time

    @property
    def status(self) -> int:
        """The rig's status (STATUS_OK, STATUS_HOLDING or STATUS_FAULT), as read() gives it."""
        return self._status

    @property
    def fault(self) -> str:
        """The current fault's message, '' when none."""
        return self._fault

    @property
    def specimen_load_limits(self) -> np.ndarray:
        """The interlock's |wrench| limits (6,) at the COR, specimen_cor axes, N and N*m."""
        return self._load_limits

    @property
    def interlock_latched(self) -> bool:
        """True from an interlock trip until its reset (a MODE_HOLD command within limits)."""
        return bool(self._interlock)

    def set_external_wrench(self, w_cor: npt.ArrayLike) -> None:
        """Set an extra constant wrench on the platform at the COR, on top of the specimen's.

        A disturbance or a test load. It passes through the load cell.

        Parameters
        ----------
        w_cor : (6,) array_like
            The wrench [f; m] at the COR, COR (specimen_cor) axes, N and N*m.

        Raises
        ------
        ValueError
            When w_cor is not a finite (6,) wrench.
        """
        w = np.asarray(w_cor, dtype=float)
        if w.shape != (6,) or not np.isfinite(w).all():
            raise ValueError(f'w_cor must be a finite (6,) wrench, got {w!r}')
        self._external = w.copy()
        if self._configured:
            self._refresh_specimen()

    def true_platform_pose(self) -> np.ndarray:
        """T_base_platform (4, 4) of the actuator-joint ring body."""
        return _pose(self._x[ph.X_ROT:ph.X_ROT + 9], self._x[ph.X_POS:ph.X_POS + 3])

    def true_platform_twist(self) -> np.ndarray:
        """Body twist (6,) of the platform at its origin, platform axes, m/s and rad/s."""
        return self._x[ph.X_TWIST:ph.X_TWIST + 6].copy()

    def true_specimen_pose(self) -> np.ndarray:
        """T_base_cor (4, 4): the specimen mount's COR, the structure's deflection included."""
        return _pose(self._x[ph.X_RCOR:ph.X_RCOR + 9], self._x[ph.X_PCOR:ph.X_PCOR + 3])

    def true_specimen_wrench(self) -> np.ndarray:
        """Wrench (6,) the specimen (and external load) applies to the platform at the COR."""
        return self._x[ph.X_WCOR:ph.X_WCOR + 6].copy()

    def true_leg_forces(self) -> np.ndarray:
        """Axial force (6,) of each actuator leg, N, + = push."""
        return self._x[ph.X_FLEG:ph.X_FLEG + 6].copy()

    def true_nut_lengths(self) -> np.ndarray:
        """Leg length (6,) set by each nut (the unquantised motor encoder length), m."""
        return self._x[ph.X_LNUT:ph.X_LNUT + 6].copy()

    def true_actuator_lengths(self) -> np.ndarray:
        """Joint-centre distance (6,) |P_i - A_i| of each actuator leg, m."""
        return self._x[ph.X_LGEO:ph.X_LGEO + 6].copy()

    def true_sensing_lengths(self) -> np.ndarray:
        """Unquantised sensing leg lengths (6,), m."""
        return self._x[ph.X_LSEN:ph.X_LSEN + 6].copy()


def bench(n: int = 20000, seed: int = 0) -> dict:
    """Print and return the median / p99 wall time of write() (one 1 ms cycle) and read().

    Default rig, parameters and specimen; POSITION commands tracking a 1 mm / 1 deg
    sinusoid on all six axes at 1 Hz, prepared before the timed loop.

    Parameters
    ----------
    n : int, optional
        Number of timed cycles.
    seed : int, optional
        Unused.

    Returns
    -------
    dict
        {'write'|'read': {'median_us', 'p99_us'}} in us, 'real_time_factor' (simulated
        over wall time) and 'substeps_per_write'.
    """
    rig = default_rig()
    sim = SimRig(rig, load_sim_params(), load_specimen(rig))
    sim.configure()
    dt = 1e-3
    amp = np.array([1e-3] * 3 + [math.radians(1.0)] * 3)
    phase = np.arange(6) * np.pi / 3
    cmds = []
    for k in range(n):
        X = amp * np.sin(2 * np.pi * k * dt + phase) * min(1.0, k * dt)
        cmds.append(LegCommand(stamp=k * dt, mode=MODE_POSITION,
                               length=inverse_kinematics(rig, rig.T_home @ pose_from_xyzrpy(X))))
    for k in range(200):  # warm-up: compile or load the numba cache
        sim.read(k * dt, dt)
        sim.write(k * dt, dt, cmds[0])
    sim.configure()
    t_read = np.empty(n)
    t_write = np.empty(n)
    clock = time.perf_counter_ns
    wall = clock()
    for k in range(n):
        t0 = clock()
        sim.read(k * dt, dt)
        t1 = clock()
        sim.write(k * dt, dt, cmds[k])
        t2 = clock()
        t_read[k] = t1 - t0
        t_write[k] = t2 - t1
    wall = (clock() - wall) * 1e-9
    out = {name: {'median_us': float(np.median(v) * 1e-3),
                  'p99_us': float(np.percentile(v, 99) * 1e-3)}
           for name, v in (('write', t_write), ('read', t_read))}
    out['real_time_factor'] = n * dt / wall
    out['substeps_per_write'] = round(dt * sim.params.physics.rate)
    print(f"write (1 ms, {out['substeps_per_write']} substeps): median "
          f"{out['write']['median_us']:.1f} us, p99 {out['write']['p99_us']:.1f} us")
    print(f"read: median {out['read']['median_us']:.1f} us, p99 {out['read']['p99_us']:.1f} us")
    print(f"read + write loop: {out['real_time_factor']:.0f}x real time")
    return out


if __name__ == '__main__':
    bench()
