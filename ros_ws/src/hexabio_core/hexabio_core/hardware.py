"""Hardware interface of the rig: what a driver reads and writes, in SI units.

Shaped like a ros2_control hardware component (``configure``, ``read(t, dt)``,
``write(t, dt)``): the simulated rig (``sim_rig.SimRig``) is one implementation, an FPGA /
ballscrew driver the other. Counts, mm and deg are converted inside a driver; at this
boundary all is SI. The constants match ``hexabio_msgs/LegStates`` and ``LegCommands``.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
import math

import numba as nb
import numpy as np

from hexabio_core.arrays import F64, is_f64, Vec6

MODE_HOLD = 0      # brake and hold the current length; setpoints ignored
MODE_POSITION = 1  # length (moving on at the velocity until the next command), force ff
MODE_VELOCITY = 2  # velocity, with force feed-forward
MODE_FORCE = 3     # axial force (motor torque)
# every mode but HOLD drives the legs for sim_rig.PVT_HORIZON after its command at most, then
# the drive stops at zero speed (SimRig; a driver's command timeout)
MODES = (MODE_HOLD, MODE_POSITION, MODE_VELOCITY, MODE_FORCE)

STATUS_OK = 0
STATUS_HOLDING = 1  # brakes on
STATUS_FAULT = 2

# What a fault is, as data (hexabio_msgs/Fault's FAULT_* codes): HardwareState.fault_code and
# every published Fault carry one; nothing sorts faults by their message text.
FAULT_NONE = 0
FAULT_STALE_COMMAND = 1
FAULT_STALE_SENSOR = 2
FAULT_LIMIT = 3
FAULT_INVALID_INPUT = 4
FAULT_NODE_LOST = 5
FAULT_SOLVER = 6
FAULT_SPECIMEN_FAILURE = 7
FAULT_OPERATOR_ABORT = 8



def _nan6() -> np.ndarray:
    return np.full(6, np.nan)


def _zeros6() -> np.ndarray:
    return np.zeros(6)


@dataclass
class HardwareState:
    """What ``read()`` returns: one sample of every sensor. Leg order is the rig file's.

    Attributes
    ----------
    stamp : float
        Sample time, s.
    actuator_length, actuator_velocity : (6,) ndarray
        Actuator leg lengths (m) and their rates (m/s), from the ballscrew encoders.
    actuator_force : (6,) ndarray
        Axial leg forces, N; + = the leg pushes the platform away from its base joint.
    sensing_length, sensing_velocity : (6,) ndarray
        The sensing frame's leg lengths (m) and rates (m/s).
    redundant_length, redundant_velocity, redundant_force : float
        The redundant leg's length (m), rate (m/s) and load-cell force (N); NaN without it.
    wrench_load_cell : (6,) ndarray
        [force N; moment N*m] at the load-cell origin, load-cell axes: the wrench the
        specimen applies to the platform.
    status : int
        One of STATUS_*.
    fault : str
        What went wrong, '' when nothing did.
    fault_code : int
        The fault as data: one of FAULT_* (FAULT_NONE when none).
    """

    stamp: float
    actuator_length: Vec6 = field(default_factory=_nan6)
    actuator_velocity: Vec6 = field(default_factory=_nan6)
    actuator_force: Vec6 = field(default_factory=_nan6)
    sensing_length: Vec6 = field(default_factory=_nan6)
    sensing_velocity: Vec6 = field(default_factory=_nan6)
    redundant_length: float = math.nan
    redundant_velocity: float = math.nan
    redundant_force: float = math.nan
    wrench_load_cell: Vec6 = field(default_factory=_nan6)
    status: int = STATUS_HOLDING
    fault: str = ''
    fault_code: int = FAULT_NONE


@dataclass
class LegCommand:
    """Setpoints of the six actuator legs and the redundant leg, SI.

    Attributes
    ----------
    stamp : float
        Command time, s.
    mode : int
        One of MODE_*, for the six actuator legs.
    length : (6,) ndarray
        Leg lengths, m (POSITION).
    velocity : (6,) ndarray
        Leg rates, m/s (VELOCITY; feed-forward in POSITION).
    force : (6,) ndarray
        Axial forces, N (FORCE; feed-forward in POSITION and VELOCITY).
    redundant_mode : int
        One of MODE_*, for the redundant leg.
    redundant_length, redundant_velocity, redundant_force : float
        The redundant leg's setpoints: m, m/s, N.
    """

    stamp: float
    mode: int
    length: Vec6 = field(default_factory=_zeros6)
    velocity: Vec6 = field(default_factory=_zeros6)
    force: Vec6 = field(default_factory=_zeros6)
    redundant_mode: int = MODE_HOLD
    redundant_length: float = math.nan
    redundant_velocity: float = math.nan
    redundant_force: float = math.nan


@dataclass(frozen=True)
class LegLimits:
    """Command limits: max |velocity| per leg, m/s, and max |force| per leg, N."""

    max_velocity: float
    max_force: float


def _as_vector6(name: str, value) -> tuple[str, np.ndarray | None]:
    """('' and a float (6,) array) or (an error naming the field, None)."""
    if is_f64(value, _SHAPE6):
        return '', value
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return f'{name}: not a numeric array', None
    if a.shape != (6,):
        return f'{name}: must have shape (6,), got {a.shape}', None
    return '', a


_FIELDS = ('length', 'velocity', 'force')
_NDARRAY, _SHAPE6 = np.ndarray, (6,)
_NOT_FINITE, _STROKE, _LIMIT = 1, 4, 5  # violation kinds of _first_violation (kind + field)


@nb.njit(cache=True, nogil=True)
def _first_nonfinite(a):
    for i in range(6):
        if not math.isfinite(a[i]):
            return i
    return -1


@nb.njit(cache=True, nogil=True)
def _first_violation(mode, length, velocity, force, lo, hi, max_velocity, max_force):
    """Return 0 when the setpoints are safe, else 8 * code + leg index.

    Codes: 1-3 non-finite length, velocity, force; 4 length outside [lo, hi] (POSITION);
    5-6 |velocity|, |force| above the limit (all modes but HOLD).
    """
    i = _first_nonfinite(length)
    if i >= 0:
        return 8 * _NOT_FINITE + i
    i = _first_nonfinite(velocity)
    if i >= 0:
        return 8 * (_NOT_FINITE + 1) + i
    i = _first_nonfinite(force)
    if i >= 0:
        return 8 * (_NOT_FINITE + 2) + i
    if mode == MODE_POSITION:
        for i in range(6):
            if length[i] < lo or length[i] > hi:
                return 8 * _STROKE + i
    if mode != MODE_HOLD:
        for i in range(6):
            if abs(velocity[i]) > max_velocity:
                return 8 * _LIMIT + i
        for i in range(6):
            if abs(force[i]) > max_force:
                return 8 * (_LIMIT + 1) + i
    return 0


@nb.njit(cache=True, nogil=True)
def accept_command_into(mode, length, velocity, force, limits, out, write):
    """Check a command as validate_command does and write it into a driver's input vector.

    Parameters
    ----------
    mode : int
        One of MODE_*.
    length, velocity, force : (6,) ndarray
        Setpoints, m, m/s, N.
    limits : (8,) ndarray
        Stroke lo, hi (m), max velocity (m/s), max force (N), then the offsets in ``out``
        of the mode and of the length, velocity and force setpoints.
    out : ndarray
        The driver's input vector, written when the checks pass and ``write`` is True.
    write : bool
        Whether to write an accepted command.

    Returns
    -------
    int
        The ``_first_violation`` code, 0 when none.
    """
    code = _first_violation(mode, length, velocity, force, limits[0], limits[1], limits[2],
                            limits[3])
    if code == 0 and write:
        i_mode, i_len, i_vel, i_force = int(limits[4]), int(limits[5]), int(limits[6]), \
            int(limits[7])
        out[i_mode] = mode
        for i in range(6):
            out[i_len + i] = length[i]
            out[i_vel + i] = velocity[i]
            out[i_force + i] = force[i]
    return code


def validate_command(cmd: LegCommand, rig, limits: LegLimits) -> str:
    """Return '' when a command is safe to apply to the legs of a rig, else why not.

    Parameters
    ----------
    cmd : LegCommand
        The command.
    rig : hexabio_kinematics.rig.Rig
        Its stroke and redundant leg (any object with ``actuator_stroke`` and
        ``redundant_leg``).
    limits : LegLimits
        The legs' velocity (m/s) and force (N) limits.

    Returns
    -------
    str
        '' or the error, naming the field.

    Notes
    -----
    Checks: stamp and every setpoint finite (NaN/Inf refused even where the mode ignores the
    field), mode known, in POSITION the lengths within the actuator stroke, outside HOLD
    |velocity| <= limits.max_velocity and |force| <= limits.max_force. The redundant fields
    are checked only when the rig has a redundant leg (they are NaN without it). The checks
    run compiled: this is on the 1 kHz path.
    """
    err, arrays = command_arrays(cmd)
    if err:
        return err
    lo, hi = rig.actuator_stroke
    code = _first_violation(int(cmd.mode), arrays[0], arrays[1], arrays[2], lo, hi,
                            limits.max_velocity, limits.max_force)
    if code:
        return violation_message(code, arrays, lo, hi, limits)
    return redundant_error(cmd, rig)


def command_arrays(cmd: LegCommand) -> tuple[str, tuple[np.ndarray, ...] | None]:
    """Return a command's setpoints as float (6,) arrays, or the error naming its field.

    validate_command's first checks: ('', (length, velocity, force)) when the stamp is a
    finite number, the mode known and the setpoints six numbers, else (the error, None).
    The compiled checks (``_first_violation``) follow.
    """
    stamp, mode, length, velocity, force = (cmd.stamp, cmd.mode, cmd.length, cmd.velocity,
                                            cmd.force)
    # the usual command, checked in one expression (1 kHz path); anything else below
    if (type(stamp) is float and stamp - stamp == 0.0 and type(mode) is int
            and 0 <= mode <= 3 and type(length) is _NDARRAY and type(velocity) is _NDARRAY
            and type(force) is _NDARRAY and length.dtype is F64
            and velocity.dtype is F64 and force.dtype is F64
            and length.shape == velocity.shape == force.shape == _SHAPE6):
        return '', (length, velocity, force)
    if not isinstance(cmd.stamp, (int, float)) or not math.isfinite(cmd.stamp):
        return f'stamp = {cmd.stamp!r} is not a finite number', None
    if cmd.mode not in MODES:
        return (f'mode = {cmd.mode!r} is not one of MODE_HOLD/POSITION/VELOCITY/FORCE (0..3)',
                None)
    arrays = []
    for name in _FIELDS:
        err, a = _as_vector6(name, getattr(cmd, name))
        if err:
            return err, None
        arrays.append(a)
    return '', tuple(arrays)


def violation_message(code: int, arrays: tuple[np.ndarray, ...], lo: float, hi: float,
                      limits: LegLimits) -> str:
    """The error of a nonzero _first_violation code on the setpoints arrays."""
    kind, i = divmod(code, 8)
    if kind < _STROKE:
        f = kind - _NOT_FINITE
        return f'{_FIELDS[f]}[{i}] = {arrays[f][i]!r} is not finite'
    if kind == _STROKE:
        return (f'length[{i}] = {arrays[0][i]:.6g} m outside the actuator stroke '
                f'[{lo}, {hi}] m')
    f, limit, unit = ((1, limits.max_velocity, 'm/s') if kind == _LIMIT
                      else (2, limits.max_force, 'N'))
    return (f'{_FIELDS[f]}[{i}] = {arrays[f][i]:.6g} {unit} exceeds the limit '
            f'{limit} {unit}')


def redundant_error(cmd: LegCommand, rig) -> str:
    """validate_command's checks of the redundant leg's fields ('' without the leg)."""
    if rig.redundant_leg is not None:
        if cmd.redundant_mode not in MODES:
            return f'redundant_mode = {cmd.redundant_mode!r} is not one of MODE_* (0..3)'
        if cmd.redundant_mode == MODE_HOLD:
            return ''  # a held leg ignores its setpoints
        for name in ('redundant_length', 'redundant_velocity', 'redundant_force'):
            v = getattr(cmd, name)
            if not math.isfinite(v):
                return f'{name} = {v!r} is not finite'
    return ''


class HardwareInterface(ABC):
    """The rig as the control loop sees it (ros2_control hardware-component shape).

    A cycle is ``state = read(t, dt)``, compute, ``write(t, dt, command)``; dt is the cycle
    period, s. ``write`` with command None means no new command this cycle: the hardware
    keeps the last one until its watchdog holds the legs.
    """

    @abstractmethod
    def configure(self) -> None:
        """Bring the hardware to a known, held state (brakes on)."""

    @abstractmethod
    def read(self, t: float, dt: float) -> HardwareState:
        """Sample the sensors at time t, s."""

    @abstractmethod
    def write(self, t: float, dt: float, command: LegCommand | None) -> None:
        """Apply command (None: no new command) for the next dt, s."""
