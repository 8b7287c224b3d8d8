"""Leg servo: platform pose setpoint -> leg commands, with the three controllers of thesis ch. 2.

- ``siso``: one PID per leg on the actuator (motor) encoders, collocated. The leg-length
  error L_d - L_enc drives a velocity demand to the drive's inner velocity loop. It cannot
  see leg compression, structural compliance or backlash, which all sit between the
  encoder and the specimen.
- ``decoupled``: decoupled SISO. The pose error measured by the sensing frame (twist-like
  e = [t_d - t; log3(R_d R^T)] in base) is mapped into leg space with the Jacobian,
  e_L = J(T) e (Jacobian-based decoupling), and the same per-leg PID acts on it. Closing a
  25 Hz loop through the backlash, the stick-slip friction and the platform's modes on the
  far side of the legs limit-cycles (~70 Hz in the simulated rig), so the error fed to the
  PID is a complementary blend: e_L below ``blend_frequency``, the collocated encoder
  error above it (first-order filters, F_low + F_high = 1). At steady state and at the
  protocols' 0.01-1 Hz the loop acts on the sensing frame, and thus on leg compression,
  frame compliance and backlash offsets the encoders cannot see.
- ``dynamics_pd``: task-space PD on the sensing-frame pose with model feed-forward
  (computed torque): a = a_d + Kp e + Kd (twist_d - twist), leg forces
  f = J^-T (M a + h - gravity - w_specimen), plus the legs' reflected drive inertia and
  Coulomb + viscous friction, sent in force (torque) mode. Force mode puts the backlash
  inside the loop: once a leg's force changes sign the loop can limit-cycle (thesis ch. 3,
  the reason for the preload leg).

Every command is limited before it leaves: stroke (setpoints whose legs leave the stroke
are refused and the last valid one is held), leg velocity and leg force. A setpoint whose
twist asks a leg for more than ``max_velocity`` (J @ twist), or whose leg velocities change
faster than the drives can accelerate (``max_setpoint_acceleration``, see ServoParams), is
refused likewise: the servo keeps the last valid setpoint and never follows the bad one.

The 1 kHz path is compiled: ``set_setpoint`` checks a setpoint and computes its leg lengths
and rates in one kernel, ``update`` runs the checks, the pose error and the siso / decoupled
law in another (dynamics_pd continues in numpy after the checks). Both kernels live in
hexabio_kinematics._kernels (servo_setpoint, servo_update) next to the kinematics they
inline, so numba's file-keyed cache cannot keep a stale copy of them. Inputs of another
shape than (6,) / (4, 4) take the numpy formulation (``_update_numpy``), which
tests/test_hotpath_servo.py also runs side by side with the kernels.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from hexabio_core.arrays import as_f64
from hexabio_core.hardware import MODE_FORCE, MODE_HOLD, MODE_VELOCITY
from hexabio_core.params import (
    check_fields,
    check_non_negative,
    check_positive,
    check_vector,
    Param,
    Table,
)
from hexabio_kinematics import _kernels as K
from hexabio_kinematics import jacobian, Rig
from hexabio_kinematics.transforms import cross, transform_wrench

Controller = Literal['siso', 'decoupled', 'dynamics_pd']
CONTROLLERS: tuple[Controller, ...] = ('siso', 'decoupled', 'dynamics_pd')

NO_SETPOINT = 'no setpoint yet'  # the hold reason before the first setpoint


@dataclass(frozen=True)
class ServoParams:
    """Gains and limits of LegServo (SI).

    Defaults: outer position loop crossover ~25 Hz, well under the drive velocity loop's
    ~150 Hz bandwidth and the 1 kHz rate (one-cycle delay costs ~9 deg of phase at 25 Hz);
    integral corner ~3 Hz.

    Attributes
    ----------
    controller : {'siso', 'decoupled', 'dynamics_pd'}
        The control law (the module docstring).
    rate : float
        Control rate, Hz.
    kp : float
        Velocity demand per length error, 1/s.
    ki : float
        Integral gain, 1/s^2.
    kd : float
        Gain on the velocity error, -.
    integral_limit : float
        Anti-windup clamp of the integrated error, m.
    blend_frequency : float
        decoupled: sensing error below, encoders above, Hz.
    pd_frequency : float
        dynamics_pd: task-space natural frequency, Hz (25 Hz limit-cycles in the simulated
        rig).
    pd_damping : float
        dynamics_pd: task-space damping ratio, -.
    model_mass : float
        dynamics_pd model: platform + load cell + fixture, kg.
    model_com : (float, float, float)
        dynamics_pd model: its centre of mass, m, in platform.
    model_inertia : (float, float, float)
        dynamics_pd model: its inertia about the COM (diagonal), kg*m^2.
    model_leg_inertia : float
        Drive inertia reflected to one leg, kg.
    model_leg_viscous : float
        Leg viscous friction, N*s/m.
    model_leg_coulomb : float
        Leg Coulomb friction, N, smoothed over +-1 mm/s of leg velocity.
    gravity : (float, float, float)
        m/s^2, in base.
    max_velocity : float
        Leg velocity limit, m/s per leg.
    max_force : float
        Leg force limit, N per leg.
    max_setpoint_acceleration : float
        The fastest change of a setpoint's leg velocities (J @ twist) the legs can follow,
        m/s^2 per leg: max_force / model_leg_inertia = 9000 N / 884 kg, the load's share
        ignored (an upper bound). Judged over max_velocity / max_setpoint_acceleration
        (19.6 ms): within any such window a leg's setpoint velocity may change by
        max_velocity at most.
    stroke_margin : float
        Kept from each stroke end, m.
    max_pose_error : (float, float)
        (m, rad): a pose error beyond this -> hold.
    oscillation_growth : float
        servo_step.OscillationGuard: hold when the ringing part of the pose error grows by
        this factor in each of three 20 ms windows (0: no guard, e.g. to study a limit
        cycle; else > 1).

    Raises
    ------
    ValueError
        A field is out of its range (also the ranges leg_servo declares, SERVO_PARAMS).
    """

    controller: Controller = 'decoupled'
    rate: float = 1000.0                 # Hz
    kp: float = 2 * np.pi * 25.0         # 1/s, velocity demand per length error
    ki: float = 2 * np.pi * 25.0 * 2 * np.pi * 3.0  # 1/s^2
    kd: float = 0.0                      # -, on the velocity error
    integral_limit: float = 2e-4         # m, anti-windup clamp of the integrated error
    blend_frequency: float = 10.0        # Hz, decoupled: sensing error below, encoders above
    # dynamics_pd: task-space natural frequency / damping, and the controller's model
    pd_frequency: float = 10.0           # Hz (25 Hz limit-cycles in the simulated rig)
    pd_damping: float = 0.9
    model_mass: float = 50.0             # kg, platform + load cell + fixture
    model_com: tuple[float, float, float] = (0.0, 0.0, 0.03)  # m, in platform
    model_inertia: tuple[float, float, float] = (1.2, 1.2, 2.2)  # kg m^2 about the COM
    model_leg_inertia: float = 884.0     # kg, drive inertia reflected to one leg
    model_leg_viscous: float = 2000.0    # N s/m
    model_leg_coulomb: float = 80.0      # N, smoothed over +-1 mm/s of leg velocity
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    # limits
    max_velocity: float = 0.2            # m/s per leg
    max_force: float = 9000.0            # N per leg
    # m/s^2 per leg: the fastest change of a setpoint's leg velocities (J @ twist) the legs
    # can follow: the drive's force limit over its reflected inertia, max_force /
    # model_leg_inertia = 9000 N / 884 kg (sim_default.yaml: limits.max_leg_force, drive
    # motor + screw inertia at the nut), the load's share ignored (an upper bound). Judged
    # over the time the drive takes from rest to the velocity limit at that acceleration,
    # max_velocity / max_setpoint_acceleration (19.6 ms): within any such window a leg's
    # setpoint velocity may change by max_velocity at most, so a step of the velocity within
    # the limit (a sine's start, a triangle's corner: <= 23 mm/s in the shipped protocols)
    # passes, and a reversal at speed or a faster oscillation is refused
    max_setpoint_acceleration: float = 9000.0 / 884.0
    stroke_margin: float = 1e-3          # m kept from each stroke end
    max_pose_error: tuple[float, float] = (5e-3, 0.05)  # m, rad: beyond this -> hold
    # servo_step.OscillationGuard: hold when the ringing part of the pose error grows by this
    # factor in each of three 20 ms windows (0: no guard, e.g. to study a limit cycle)
    oscillation_growth: float = 1.25

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ValueError(f'controller must be one of {CONTROLLERS}, got {self.controller!r}')
        check_positive(self, 'rate', 'kp', 'max_velocity', 'max_force', 'pd_frequency',
                       'pd_damping', 'model_mass', 'blend_frequency',
                       'max_setpoint_acceleration')
        if not (np.isfinite(self.oscillation_growth) and (self.oscillation_growth == 0
                                                          or self.oscillation_growth > 1)):
            raise ValueError(f'oscillation_growth must be 0 (off) or > 1, got '
                             f'{self.oscillation_growth!r}')
        check_non_negative(self, 'ki', 'kd', 'integral_limit', 'stroke_margin',
                           'model_leg_inertia', 'model_leg_viscous', 'model_leg_coulomb')
        check_vector(self, 'model_com', 3)
        check_vector(self, 'model_inertia', 3, positive=True)
        check_vector(self, 'gravity', 3)
        check_vector(self, 'max_pose_error', 2, positive=True)
        check_fields(self, SERVO_PARAMS)  # the ranges leg_servo declares


# leg_servo's ServoParams parameters, settable at run time (a change starts the new law
# from a clean state); the other fields keep their defaults in the graph (offline:
# hexabio trial --servo-param)
SERVO_PARAMS: Table = (
    Param('controller', ServoParams.controller, 'the control law', choices=CONTROLLERS,
          read_only=False),
    Param('kp', ServoParams.kp, 'proportional gain (velocity demand per length error)',
          '1/s', (0.0, 1e4), read_only=False),
    Param('ki', ServoParams.ki, 'integral gain', '1/s^2', (0.0, 1e6), read_only=False),
    Param('kd', ServoParams.kd, 'derivative gain on the velocity error', '', (0.0, 100.0),
          read_only=False),
    Param('blend_frequency', ServoParams.blend_frequency,
          'decoupled: sensing error below, encoders above', 'Hz', (0.0, 500.0),
          read_only=False),
    Param('pd_frequency', ServoParams.pd_frequency,
          'dynamics_pd task-space natural frequency', 'Hz', (0.0, 500.0), read_only=False),
    Param('max_velocity', ServoParams.max_velocity, 'leg velocity limit', 'm/s', (0.0, 10.0),
          read_only=False),
    Param('max_force', ServoParams.max_force, 'leg force limit', 'N', (0.0, 1e6),
          read_only=False),
    Param('oscillation_growth', ServoParams.oscillation_growth,
          'hold when the ringing pose error grows by this factor in three 20 ms windows '
          'running (0: no oscillation guard)', '', (0.0, 100.0), read_only=False),
)


@dataclass
class ServoCommand:
    """Leg command (arrays (6,), SI) with the reason when it is a hold.

    Attributes
    ----------
    mode : int
        A hexabio_core.hardware MODE_*: MODE_VELOCITY, MODE_FORCE or MODE_HOLD.
    length : (6,) ndarray
        Leg lengths, m (at a hold, the legs' own).
    velocity : (6,) ndarray
        Leg velocities, m/s.
    force : (6,) ndarray
        Leg forces, N.
    reason : str
        Why it is a hold ('' otherwise).
    """

    mode: int
    length: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    reason: str = ''


def pose_error(T_desired: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Twist-like pose error [t_d - t; log3(R_d R^T)] in base at the platform origin.

    Parameters
    ----------
    T_desired : (4, 4) ndarray
        The desired platform pose in base, m.
    T : (4, 4) ndarray
        The platform pose in base, m.

    Returns
    -------
    (6,) ndarray
        [translation m; rotation rad], base axes.
    """
    return np.concatenate((T_desired[:3, 3] - T[:3, 3], pin.log3(T_desired[:3, :3] @ T[:3, :3].T)))


_CTRL_CODE = {'siso': 0, 'decoupled': 1, 'dynamics_pd': 2}  # _kernels.SC_CTRL
_SP_WHY = {K.SP_BAD_POSE: 'setpoint pose: must be a finite 4x4 transform',
           K.SP_BAD_TWIST: 'setpoint twist: must be 6 finite numbers',
           K.SP_NOT_ORTHONORMAL: 'setpoint pose: rotation is not orthonormal'}
# the part of a setpoint each refusal is about (LegServo.refused_field)
POSE, TWIST = 'pose', 'twist'
_SP_FIELD = {K.SP_BAD_TWIST: TWIST}


_SHAPE6, _SHAPE44 = (6,), (4, 4)


@dataclass
class _Counters:
    rejected_setpoints: int = 0
    holds: int = 0
    saturated: int = 0
    last_reason: str = ''
    by_reason: dict = field(default_factory=dict)


class LegServo:
    """One instance per rig; call ``update`` once per cycle.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig whose legs are commanded.
    params : ServoParams, optional
        Gains and limits (default: the defaults).

    Attributes
    ----------
    rig : hexabio_kinematics.Rig
        As given.
    params : ServoParams
        As given.
    dt : float
        Control period, s (1 / params.rate).
    counters : object
        rejected_setpoints, holds, saturated (commands limited), last_reason and
        by_reason (holds per reason).
    refused_field : str
        POSE or TWIST: what the last refusal was about.
    """

    def __init__(self, rig: Rig, params: ServoParams = ServoParams()):
        self.rig = rig
        self.params = params
        self.dt = 1.0 / params.rate
        lo, hi = rig.actuator_stroke
        self._lo, self._hi = lo + params.stroke_margin, hi - params.stroke_margin
        self._com = np.array(params.model_com)
        self._M_body = pin.Inertia(params.model_mass, self._com,
                                   np.diag(params.model_inertia)).matrix()
        self._g = np.array(params.gravity)
        wn = 2 * np.pi * params.pd_frequency
        self._pd_kp, self._pd_kd = wn * wn, 2 * params.pd_damping * wn
        self._blend_alpha = 1.0 - np.exp(-2 * np.pi * params.blend_frequency * self.dt)
        ctx = np.zeros(K.SC_SIZE)
        ctx[K.SC_BASE:K.SC_BASE + 18] = rig.base_points.ravel()
        ctx[K.SC_PLAT:K.SC_PLAT + 18] = rig.platform_points.ravel()
        ctx[K.SC_LO], ctx[K.SC_HI], ctx[K.SC_DT] = self._lo, self._hi, self.dt
        ctx[K.SC_KP], ctx[K.SC_KI], ctx[K.SC_KD] = params.kp, params.ki, params.kd
        ctx[K.SC_ILIM], ctx[K.SC_ALPHA] = params.integral_limit, self._blend_alpha
        ctx[K.SC_VMAX] = params.max_velocity
        ctx[K.SC_EMAX_T], ctx[K.SC_EMAX_R] = params.max_pose_error
        ctx[K.SC_CTRL] = _CTRL_CODE[params.controller]
        self._ctx = ctx
        self._siso = params.controller == 'siso'
        self._accel_time = params.max_velocity / params.max_setpoint_acceleration  # s
        # the accepted setpoints' leg velocities over the last _accel_time (a ring)
        n = int(np.ceil(self._accel_time * params.rate)) + 2
        self._ring_t, self._ring_Ld = np.full(n, -np.inf), np.zeros((n, 6))
        self._accel_window = self._accel_time * (1.0 + 1e-9)  # s, rounding aside
        self._motion_out = np.zeros(3)
        self.counters = _Counters()
        self.refused_field = ''  # POSE or TWIST: what the last refusal was about
        self.reset()

    def reset(self) -> None:
        """Start from a clean state: no setpoint, the integral and the blend cleared."""
        self._state = np.zeros(13)  # integral (6), blend (6), blend started
        self._integral = self._state[0:6]  # the integrated leg error, m (a view)
        self._blend = self._state[6:12]  # low-passed (sensing - encoder) leg-space error
        self._T_sp = self._T_sp_given = None
        self._sp = np.zeros((4, 6))
        self._twist_sp = self._sp[K.SP_TWIST]
        self._accel_sp = self._sp[K.SP_ACCEL]
        self._L_sp = None
        self._t_sp = 0.0  # s: the accepted setpoints' time, from their intervals
        self._ring_t[:] = -np.inf
        self._ring_k = 0

    # ---- setpoints -------------------------------------------------------------------
    def set_setpoint(self, T_base_platform: npt.ArrayLike,
                     twist: npt.ArrayLike | None = None, interval: float | None = None) -> str:
        """Accept a platform pose setpoint and its twist, or say why it was refused.

        A refused setpoint leaves the previous one active; ``refused_field`` says whether
        the pose or the twist was refused.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            The platform pose setpoint in base, m.
        twist : (6,) array_like, optional
            Its twist [v of the platform origin; w], base axes, m/s and rad/s (default 0).
        interval : float, optional
            Time since the previous setpoint was made, s (None: one period), for the
            acceleration check.

        Returns
        -------
        str
            '' or why it was refused.
        """
        T = as_f64(T_base_platform)
        tw = np.zeros(6) if twist is None else as_f64(twist)
        T_sp = np.empty((4, 4))
        sp = np.empty((4, 6))
        if T.shape == _SHAPE44 and tw.shape == _SHAPE6:
            code = K.servo_setpoint(T, tw, tw if self._T_sp is None else self._twist_sp,
                                    self._ctx, T_sp, sp)
            why = '' if code == 0 else _SP_WHY.get(code) or self._stroke_why(sp[K.SP_L])
            field = _SP_FIELD.get(code, POSE)
            if not why:
                why = self._motion_why(sp[K.SP_LD], interval)
                field = TWIST
        else:
            why = self._check_setpoint_numpy(T, tw)
            field = TWIST if why.startswith('setpoint twist') else POSE
        if why:
            return self.refuse(why, field)
        self._t_sp = self._t_next
        k = self._ring_k = (self._ring_k + 1) % len(self._ring_t)
        self._ring_t[k], self._ring_Ld[k] = self._t_sp, sp[K.SP_LD]
        self._T_sp, self._sp = T_sp, sp
        self._twist_sp, self._L_sp, self._accel_sp = sp[K.SP_TWIST], sp[K.SP_L], sp[K.SP_ACCEL]
        self._T_sp_given = T_sp
        return ''

    @property
    def setpoint_pose(self) -> np.ndarray | None:
        """The platform pose setpoint in use (4x4, base), None before the first."""
        return self._T_sp

    def advance_setpoint(self, dt: float) -> bool:
        """Move the last accepted setpoint on along its own twist by dt.

        A first-order hold: p + v dt, exp(w dt) R, twist and acceleration unchanged, for a
        setpoint stamped dt before the sample being answered. Always from the pose as
        given, so calls do not accumulate.

        Parameters
        ----------
        dt : float
            How far to move it, s.

        Returns
        -------
        bool
            False (setpoint unchanged) when there is none or the moved pose leaves the
            stroke.
        """
        if self._T_sp is None:
            return False
        T0, tw = self._T_sp_given, self._twist_sp
        T = np.empty((4, 4))
        T[3] = T0[3]
        T[:3, 3] = T0[:3, 3] + tw[:3] * dt
        T[:3, :3] = pin.exp3(tw[3:] * dt) @ T0[:3, :3]
        T_sp, sp = np.empty((4, 4)), np.empty((4, 6))
        # the previous twist that keeps the acceleration the kernel derives as it was
        tw_prev = tw - self._accel_sp * self._ctx[K.SC_DT]
        if K.servo_setpoint(T, tw.copy(), tw_prev, self._ctx, T_sp, sp) != 0:
            return False
        self._T_sp, self._sp = T_sp, sp
        self._twist_sp, self._L_sp, self._accel_sp = sp[K.SP_TWIST], sp[K.SP_L], sp[K.SP_ACCEL]
        return True

    def refuse(self, why: str, field: str = POSE) -> str:
        """Count a refused setpoint, also one refused before it reached the servo.

        E.g. one refused for its frame.

        Parameters
        ----------
        why : str
            Why it was refused.
        field : str, optional
            POSE or TWIST: what the refusal is about.

        Returns
        -------
        str
            ``why``.
        """
        self.counters.rejected_setpoints += 1
        self.counters.last_reason = why
        self.refused_field = field
        return why

    def _motion_why(self, Ld: np.ndarray, interval: float | None) -> str:
        """Why a setpoint's leg velocities are beyond the legs' limits, or ''.

        Ld = J @ twist (m/s); leaves its time in _t_next. Compiled (_kernels.setpoint_motion:
        ~1 us, the same in numpy ~25 us); _motion_why_numpy is the formulation.
        """
        p = self.params
        dt = interval if interval is not None and interval > 0.0 else self.dt
        self._t_next = t = self._t_sp + dt
        out = self._motion_out
        code = K.setpoint_motion(Ld, t, self._accel_window, p.max_velocity, self._ring_t,
                                 self._ring_Ld, out)
        return '' if code == 0 else self._motion_text(code, out)

    def _motion_why_numpy(self, Ld: np.ndarray, t: float) -> str:
        """_motion_why at setpoint time t in numpy (the reference of the kernel)."""
        p = self.params
        v = np.abs(Ld)
        i = int(v.argmax())
        if v[i] > p.max_velocity:
            return self._motion_text(K.SM_VELOCITY, (i, Ld[i], 0.0))
        recent = t - self._ring_t <= self._accel_window
        if not recent.any():
            return ''
        change = np.abs(Ld - self._ring_Ld[recent])  # (recent, 6), m/s
        j, i = np.unravel_index(int(change.argmax()), change.shape)
        if change[j, i] > p.max_velocity:
            return self._motion_text(K.SM_ACCELERATION,
                                     (i, change[j, i], t - self._ring_t[recent][j]))
        return ''

    def _motion_text(self, code: int, out) -> str:
        p = self.params
        i, value, lag = int(out[0]), float(out[1]), float(out[2])
        if code == K.SM_VELOCITY:
            return (f'setpoint twist: leg {i} velocity {value:.4g} m/s (J @ twist) beyond the '
                    f'legs\' limit {p.max_velocity:g} m/s')
        return (f'setpoint twist: leg {i} acceleration: its velocity (J @ twist) changes by '
                f'{value:.4g} m/s in {lag * 1e3:.3g} ms, beyond what the legs\' '
                f'{p.max_setpoint_acceleration:.4g} m/s^2 change in '
                f'{self._accel_time * 1e3:.3g} ms ({p.max_velocity:g} m/s)')

    def _stroke_why(self, L: np.ndarray) -> str:
        bad = np.flatnonzero((L < self._lo) | (L > self._hi))
        return ('setpoint pose: leg ' + ', '.join(str(i) for i in bad)
                + f' outside the stroke [{self._lo:.4f}, {self._hi:.4f}] m')

    @staticmethod
    def _check_setpoint_numpy(T: np.ndarray, tw: np.ndarray) -> str:
        """Why a setpoint of the wrong shape is refused (the kernel's first two checks)."""
        if T.shape != (4, 4) or not np.isfinite(T).all():
            return 'setpoint pose: must be a finite 4x4 transform'
        return 'setpoint twist: must be 6 finite numbers'

    # ---- control ---------------------------------------------------------------------
    def hold(self, actuator_length: npt.ArrayLike, reason: str) -> ServoCommand:
        """A hold at the legs' lengths for a reason found outside the servo law.

        A stale state or an oscillation, say; counted with the servo's own holds.

        Parameters
        ----------
        actuator_length : (6,) array_like
            The legs' lengths, m (non-finite values become 0).
        reason : str
            Why.

        Returns
        -------
        ServoCommand
            MODE_HOLD at those lengths, with the reason.
        """
        return self._hold(np.nan_to_num(np.asarray(actuator_length, dtype=float)), reason)

    def _hold(self, L_now: np.ndarray, reason: str) -> ServoCommand:
        self.counters.holds += 1
        self.counters.last_reason = reason
        self.counters.by_reason[reason.split(':')[0]] = (
            self.counters.by_reason.get(reason.split(':')[0], 0) + 1)
        return ServoCommand(MODE_HOLD, L_now.copy(), np.zeros(6), np.zeros(6), reason)

    def update(self, actuator_length: npt.ArrayLike, actuator_velocity: npt.ArrayLike,
               T_measured: npt.ArrayLike | None = None,
               twist_measured: npt.ArrayLike | None = None,
               wrench_cor: npt.ArrayLike | None = None) -> ServoCommand:
        """One control cycle.

        Parameters
        ----------
        actuator_length, actuator_velocity : (6,) array_like
            Actuator encoders, m and m/s.
        T_measured : (4, 4) array_like, optional
            Sensing-frame pose of the platform in base, m (needed by decoupled and
            dynamics_pd).
        twist_measured : (6,) array_like, optional
            Sensing-frame twist of the platform in base, [v of the platform origin; w], m/s
            and rad/s (needed by decoupled and dynamics_pd).
        wrench_cor : (6,) array_like, optional
            The specimen's wrench on the platform at the COR, specimen_cor axes, N and N*m,
            as the estimator gives it (dynamics_pd feed-forward; zero if None).

        Returns
        -------
        ServoCommand
            The limited command (MODE_VELOCITY; dynamics_pd: MODE_FORCE), or a hold with
            its reason.
        """
        L, Ld = as_f64(actuator_length), as_f64(actuator_velocity)
        T, tw = T_measured, twist_measured
        if self._siso:
            T = tw = None
            T_k, tw_k = self._T_sp, self._twist_sp  # unused by siso
        elif T is None or tw is None:
            T_k = tw_k = None
        else:
            T_k, tw_k = as_f64(T), as_f64(tw)
        if (T_k is None or self._T_sp is None or L.shape != _SHAPE6 or Ld.shape != _SHAPE6
                or T_k.shape != _SHAPE44 or tw_k.shape != _SHAPE6):
            return self._update_numpy(L, Ld, T_measured, twist_measured, wrench_cor)
        out = np.empty((4, 6))
        code, saturated = K.servo_update(L, Ld, T_k, tw_k, self._T_sp, self._sp, self._state,
                                         self._ctx, out)
        if code == 0:
            if saturated:
                self.counters.saturated += 1
            return ServoCommand(MODE_VELOCITY, out[0], out[1], out[2])
        if code == K.UP_LEGS_NOT_FINITE:
            return self._hold(np.nan_to_num(L), 'leg state: non-finite actuator length/velocity')
        if code == K.UP_POSE_NOT_FINITE:
            return self._hold(L, 'measured pose: non-finite')
        e = out[3]
        if code == K.UP_POSE_ERROR:
            return self._hold(L, f'pose error: {e.round(6).tolist()} beyond the limit')
        return self._dynamics_pd(L, T, tw, e.copy(), wrench_cor)

    def _update_numpy(self, L: np.ndarray, Ld: np.ndarray, T_measured, twist_measured,
                      wrench_cor) -> ServoCommand:
        """update() in numpy: the formulation _kernels.servo_update compiles.

        Also the path of the holds before a setpoint or a measured pose exist and of inputs
        of other shapes.
        """
        if not (np.isfinite(L).all() and np.isfinite(Ld).all()):
            return self._hold(np.nan_to_num(L), 'leg state: non-finite actuator length/velocity')
        if self._T_sp is None:
            return self._hold(L, NO_SETPOINT)
        ctrl = self.params.controller
        if ctrl != 'siso':
            if T_measured is None or twist_measured is None:
                return self._hold(L, 'measured pose: missing (sensing frame)')
            T = np.asarray(T_measured, dtype=float)
            tw = np.asarray(twist_measured, dtype=float)
            if not (np.isfinite(T).all() and np.isfinite(tw).all()):
                return self._hold(L, 'measured pose: non-finite')
            e = pose_error(self._T_sp, T)
            if (np.abs(e[:3]).max() > self.params.max_pose_error[0]
                    or np.abs(e[3:]).max() > self.params.max_pose_error[1]):
                return self._hold(L, f'pose error: {e.round(6).tolist()} beyond the limit')
        J_sp = jacobian(self.rig, self._T_sp)
        Ld_sp = J_sp @ self._twist_sp
        p = self.params
        if ctrl == 'dynamics_pd':
            return self._dynamics_pd(L, T, tw, e, wrench_cor)
        err, derr = self._L_sp - L, Ld_sp - Ld
        if ctrl == 'decoupled':
            gap = jacobian(self.rig, T) @ e - err  # what the encoders do not see
            if self._state[12] == 0.0:
                self._blend[:] = gap
                self._state[12] = 1.0
            self._blend[:] = self._blend + self._blend_alpha * (gap - self._blend)
            err = err + self._blend
        self._integral[:] = np.clip(self._integral + err * self.dt, -p.integral_limit,
                                    p.integral_limit)
        v = Ld_sp + p.kp * err + p.ki * self._integral + p.kd * derr
        return self._limited(MODE_VELOCITY, self._L_sp, v, np.zeros(6))

    def _dynamics_pd(self, L, T, tw, e, wrench_cor) -> ServoCommand:
        p = self.params
        a = self._accel_sp + self._pd_kp * e + self._pd_kd * (self._twist_sp - tw)  # base
        R = T[:3, :3]
        # spatial inertia about the platform origin: body matrix rotated into base axes
        Ad = np.zeros((6, 6))
        Ad[:3, :3] = Ad[3:, 3:] = R
        M = Ad @ self._M_body @ Ad.T
        w = tw[3:]
        c = R @ self._com
        mg = p.model_mass * self._g
        f_grav = np.concatenate((mg, cross(c, mg)))
        # velocity-product terms at the origin (mixed representation)
        h = np.concatenate((p.model_mass * cross(w, cross(w, c)),
                            cross(w, M[3:, 3:] @ w)))
        w_ext = np.zeros(6)
        if wrench_cor is not None:
            # COR frame seen from an base-aligned frame at the platform origin
            T_origin_cor = self.rig.T_platform_cor.copy()
            T_origin_cor[:3, :] = R @ T_origin_cor[:3, :]
            w_ext = transform_wrench(T_origin_cor, wrench_cor)
        wrench_legs = M @ a + h - f_grav - w_ext
        J = jacobian(self.rig, T)
        f_leg = np.linalg.solve(J.T, wrench_legs)
        Ldd = J @ a
        Ld = J @ tw
        Ld_sp = J @ self._twist_sp
        f_drive = (f_leg + p.model_leg_inertia * Ldd + p.model_leg_viscous * Ld
                   + p.model_leg_coulomb * np.tanh(Ld_sp / 1e-3))
        return self._limited(MODE_FORCE, self._L_sp, J @ self._twist_sp, f_drive)

    def _limited(self, mode: int, L_target: np.ndarray, v: np.ndarray,
                 f: np.ndarray) -> ServoCommand:
        p = self.params
        vc = np.clip(v, -p.max_velocity, p.max_velocity)
        fc = np.clip(f, -p.max_force, p.max_force)
        if not (np.array_equal(vc, v) and np.array_equal(fc, f)):
            self.counters.saturated += 1
        return ServoCommand(mode, L_target.copy(), vc, fc)
