"""The leg_servo cycle (ServoStep) and the guards that hold the legs when its timing is lost.

leg_servo's cycle: one leg state in, one leg command out. The leg_servo node and the
offline runner both step this class, so the graph and ``--offline`` compute the same command
from the same inputs (hexabio_core.lockstep names which inputs those are).

Each cycle: the sensing-frame estimator core runs on the state's sensing legs; the newest
setpoint, stamped up to ``hold_limit`` before the state, is moved on along its twist to
the state's stamp; the servo law runs; with active preload the redundant leg is
force-controlled toward the preload optimiser's newest demand.

Two guards hold the legs before a loop that lost its timing hurts a specimen:
- ``stale_state_limit(params)``: the oldest leg state the loop may act on, from its delay
  margin (the leg_servo node refuses older states on the wall clock: a real-time rig);
- ``OscillationGuard``: a pose error whose peaks grow window after window is a loop going
  unstable; it holds long before the error reaches the servo's pose-error limit.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from hexabio_control.redundant_force import leg_length_and_rate, RedundantForceController
from hexabio_control.servo import LegServo, pose_error, ServoCommand, ServoParams
from hexabio_core.hardware import MODE_HOLD, MODE_POSITION
from hexabio_core.lockstep import PRELOAD_SOLUTION, rate_params, SETPOINT_EVERY_STEP
from hexabio_core.params import Param, RIG_FILE, Table
from hexabio_kinematics.estimator import Estimate, SensingFrameEstimator


def stale_state_limit(params: ServoParams, safety: float = 2.0) -> float:
    """The age (s, from the state's stamp) beyond which leg_servo must not act on a state.

    The position loop is an integrator kp/s with the PI zero at ki/kp: crossover w = kp
    (rad/s), phase margin pi/2 - atan(ki / kp / w) less the 1.5 samples of the sampled loop
    (one of computation, half of the hold). Its delay margin is what is left, divided by w;
    a state older than 1/``safety`` of it is refused. Default gains: 3.9 ms.

    Parameters
    ----------
    params : ServoParams
        The servo's gains (kp, ki) and rate.
    safety : float, optional
        The delay margin's share a state may use is 1/safety.

    Returns
    -------
    float
        The age limit, s.

    Raises
    ------
    ValueError
        kp leaves no phase margin at the rate.
    """
    w = params.kp
    margin = math.pi / 2 - math.atan(params.ki / params.kp / w) - w * 1.5 / params.rate
    if margin <= 0:
        raise ValueError(f'kp {params.kp:g} 1/s leaves no phase margin at {params.rate:g} Hz')
    return margin / w / safety


class OscillationGuard:
    """Trips when the oscillating part of the platform's pose error grows.

    The error (setpoint - measured, translation m and rotation rad, each scaled by the
    servo's pose-error limit) less its ``cutoff`` Hz low-pass, whose peaks grow by
    ``growth`` or more in ``windows`` consecutive windows of ``window`` s, the last above
    ``floor`` (a fraction of the limit; growth is ServoParams.oscillation_growth, 0 turns it
    off). A loop going unstable rings near its crossover (tens of Hz) and is caught long
    before the limit; a loop that only lags a motion of a few Hz has a smooth error, which
    the low-pass takes out.

    Parameters
    ----------
    params : ServoParams
        The servo's max_pose_error, rate and oscillation_growth.
    window : float, optional
        Length of a window, s.
    windows : int, optional
        Consecutive windows of growth that trip.
    floor : float, optional
        The last window's peak must exceed this fraction of the pose-error limit.
    cutoff : float, optional
        Corner of the error's low-pass, Hz.

    Attributes
    ----------
    scale : (6,) ndarray
        1 / the pose-error limit, 1/m and 1/rad.
    n : int
        Cycles per window.
    alpha : float
        The low-pass's coefficient per cycle.
    growth : float
        ServoParams.oscillation_growth (0: off).
    windows : int
        As given.
    floor : float
        As given.
    tripped : str
        Why it tripped ('' until it does).
    """

    def __init__(self, params: ServoParams, window: float = 0.02, windows: int = 3,
                 floor: float = 0.05, cutoff: float = 5.0):
        growth = params.oscillation_growth  # 0: off
        self.scale = 1.0 / np.array([params.max_pose_error[0]] * 3
                                    + [params.max_pose_error[1]] * 3)
        self.n = max(int(round(window * params.rate)), 1)
        self.alpha = 1.0 - math.exp(-2 * math.pi * cutoff / params.rate)
        self.growth, self.windows, self.floor = growth, windows, floor
        self.reset()

    def reset(self) -> None:
        """Clear the low-pass and the windows' peaks, and untrip."""
        self._smooth = None
        self._peak = 0.0
        self._count = 0
        self._last_peak = None
        self._grown = 0
        self.tripped = ''

    def update(self, T_setpoint, T_measured) -> str:
        """Take one cycle's pose error; '' or why the loop is oscillating.

        Once tripped it stays tripped until reset().

        Parameters
        ----------
        T_setpoint : (4, 4) ndarray or None
            The platform pose setpoint in base, m.
        T_measured : (4, 4) ndarray or None
            The measured platform pose in base, m (either None: the cycle is not counted).

        Returns
        -------
        str
            '' or why the loop is oscillating (``tripped``).
        """
        if self.tripped or not self.growth or T_setpoint is None or T_measured is None:
            return self.tripped
        e = pose_error(T_setpoint, T_measured) * self.scale
        if self._smooth is None:
            self._smooth = e
        self._smooth = self._smooth + self.alpha * (e - self._smooth)
        self._peak = max(self._peak, float(np.abs(e - self._smooth).max()))
        self._count += 1
        if self._count < self.n:
            return ''
        peak, self._peak, self._count = self._peak, 0.0, 0
        last, self._last_peak = self._last_peak, peak
        if last is not None and peak >= self.growth * max(last, 1e-12):
            self._grown += 1
        else:
            self._grown = 0
        if self._grown >= self.windows and peak > self.floor:
            self.tripped = (f'oscillation: the pose error rang up {self.windows} windows '
                            f'running to {peak:.0%} of the hold limit')
        return self.tripped


@dataclass
class StepResult:
    """One ServoStep cycle's output.

    Attributes
    ----------
    command : ServoCommand
        The six legs' command.
    estimate : Estimate or None
        The sensing-frame estimate of the cycle.
    redundant : (int, float, float)
        The redundant leg's (mode, nut position m, velocity m/s).
    """

    command: ServoCommand
    estimate: Estimate
    redundant: tuple[int, float, float]  # (mode, nut position m, velocity m/s)


# the leg_servo node's own parameters (ServoParams': servo.SERVO_PARAMS; the estimator's:
# estimator.ESTIMATOR_PARAMS), with the lockstep rates of its inputs
LEG_SERVO_PARAMS: Table = (
    RIG_FILE,
    Param('active_preload', False, "command the redundant leg's force from preload/solution"),
    Param('setpoint_hold_limit', 0.02,
          "a setpoint stamped up to this long before the leg state being answered is moved "
          "on along its twist to the state's stamp; older ones are used as they are", 's',
          (0.0, 1.0)),
    Param('max_state_age', 0.0,
          'real time: a leg state older than this (wall clock against its stamp) is not '
          "acted on: the legs hold; 0 = from the loop's delay margin "
          '(servo_step.stale_state_limit)', 's', (0.0, 1.0)),
    *rate_params('setpoint', SETPOINT_EVERY_STEP,
                 'the setpoint (trial runner: every state, at once)'),
    *rate_params('preload', PRELOAD_SOLUTION, 'the preload solution'),
)


class ServoStep:
    """The servo, its estimator and (optionally) the redundant leg's force controller.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig (its redundant_leg with active preload).
    servo : LegServo
        The servo law.
    estimator : SensingFrameEstimator
        The sensing-frame estimator core.
    active_preload : bool, optional
        Force-control the redundant leg toward the preload optimiser's newest demand.
    hold_limit : float, optional
        The newest setpoint, stamped up to this before the state (s), is moved on along its
        twist to the state's stamp.

    Attributes
    ----------
    rig, servo, estimator, hold_limit
        As given.
    guard : OscillationGuard
        The servo's oscillation guard.
    force : RedundantForceController or None
        The redundant leg's force controller, with active preload.
    preload_demand : float or None
        The optimiser's newest demand, N.
    aborted : str
        Why an operator aborted: every later cycle holds.

    Raises
    ------
    ValueError
        active_preload on a rig with no redundant_leg.
    """

    def __init__(self, rig, servo: LegServo, estimator: SensingFrameEstimator,
                 active_preload: bool = False, hold_limit: float = 0.02):
        if active_preload and rig.redundant_leg is None:
            raise ValueError(f'active_preload: rig {rig.name!r} has no redundant_leg')
        self.rig, self.servo, self.estimator = rig, servo, estimator
        self.guard = OscillationGuard(servo.params)
        self.hold_limit = hold_limit
        self.force = RedundantForceController(rig.redundant_leg) if active_preload else None
        self.preload_demand: float | None = None
        self._sp_stamp: float | None = None
        self.aborted = ''  # why an operator aborted: every later cycle holds

    def abort(self, reason: str) -> None:
        """Hold the legs from the next cycle on, for the rest of this step's life.

        An operator's ABORT: no setpoint or guard reset lifts it.

        Parameters
        ----------
        reason : str
            Why ('': 'operator abort'); a later abort keeps the first's.
        """
        self.aborted = self.aborted or (reason or 'operator abort')

    def set_setpoint(self, stamp: float, T_base_platform, twist) -> str:
        """A setpoint made at ``stamp`` (s); '' or why it was refused.

        Parameters
        ----------
        stamp : float
            When the setpoint was made, s.
        T_base_platform : (4, 4) array_like
            The platform pose setpoint in base, m.
        twist : (6,) array_like or None
            Its twist [v of the platform origin; w], base axes, m/s and rad/s.

        Returns
        -------
        str
            '' or why it was refused (LegServo.set_setpoint).
        """
        last = self._sp_stamp
        why = self.servo.set_setpoint(T_base_platform, twist,
                                      None if last is None else stamp - last)
        if not why:
            self._sp_stamp = stamp
        return why

    def set_preload(self, redundant_force: float) -> None:
        """Take the preload optimiser's newest demand for the redundant leg.

        Parameters
        ----------
        redundant_force : float
            The demanded leg force, N; a non-finite demand is ignored.
        """
        if np.isfinite(redundant_force):
            self.preload_demand = float(redundant_force)

    def step(self, stamp: float, actuator_length, actuator_velocity, sensing_length,
             redundant_force: float, wrench_load_cell) -> StepResult:
        """One cycle: the leg state of ``stamp`` in, the leg command out (module docstring).

        Parameters
        ----------
        stamp : float
            The state's stamp, s.
        actuator_length, actuator_velocity : (6,) array_like
            Actuator encoders, m and m/s.
        sensing_length : (6,) array_like
            Sensing legs' lengths, m.
        redundant_force : float
            The redundant leg's load cell, N.
        wrench_load_cell : (6,) array_like
            The load cell's wrench, N and N*m, in load_cell.

        Returns
        -------
        StepResult
            The command (a hold after an abort or an oscillation), the estimate and the
            redundant leg's command.
        """
        est = self.estimator.update(stamp, sensing_length, wrench_load_cell)
        if self.aborted:
            return self.hold(actuator_length, self.aborted, est)
        if self._sp_stamp is not None:  # the setpoint at this state's time, not at arrival
            lag = stamp - self._sp_stamp
            if 0.0 < lag <= self.hold_limit:
                self.servo.advance_setpoint(lag)
        ok = est.ok
        why = self.guard.update(self.servo.setpoint_pose, est.T_base_platform if ok else None)
        if why:
            return self.hold(actuator_length, why, est)
        out = self.servo.update(actuator_length, actuator_velocity,
                                est.T_base_platform if ok else None,
                                est.twist_platform if ok else None, est.wrench_cor)
        return StepResult(out, est, self._redundant(est, redundant_force))

    def hold(self, actuator_length, reason: str, est: Estimate | None = None) -> StepResult:
        """A hold of the six legs (and the redundant one) for ``reason``, counted.

        Parameters
        ----------
        actuator_length : (6,) array_like
            The legs' lengths, m.
        reason : str
            Why.
        est : Estimate, optional
            The cycle's estimate, for the result.

        Returns
        -------
        StepResult
            The hold.
        """
        return StepResult(self.servo.hold(actuator_length, reason), est,
                          (MODE_HOLD, 0.0, 0.0))

    def _redundant(self, est: Estimate, force_measured: float) -> tuple[int, float, float]:
        """Force control toward the optimiser's demand while the estimate is good, else hold."""
        if (self.force is None or self.preload_demand is None or not est.ok
                or not np.isfinite(force_measured)):
            return MODE_HOLD, 0.0, 0.0
        L7, L7_rate = leg_length_and_rate(self.rig.redundant_leg, est.T_base_platform,
                                          est.twist_platform)
        x_cmd, v_ff = self.force.update(self.preload_demand, force_measured, L7, L7_rate)
        return MODE_POSITION, x_cmd, v_ff
