"""leg_servo's cycle: one leg state in, one leg command out. The leg_servo node and the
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
from hexabio_kinematics.estimator import Estimate, SensingFrameEstimator


def stale_state_limit(params: ServoParams, safety: float = 2.0) -> float:
    """The age (s, from the state's stamp) beyond which leg_servo must not act on a state.

    The position loop is an integrator kp/s with the PI zero at ki/kp: crossover w = kp
    (rad/s), phase margin pi/2 - atan(ki / kp / w) less the 1.5 samples of the sampled loop
    (one of computation, half of the hold). Its delay margin is what is left, divided by w;
    a state older than 1/``safety`` of it is refused. Default gains: 3.9 ms.
    """
    w = params.kp
    margin = math.pi / 2 - math.atan(params.ki / params.kp / w) - w * 1.5 / params.rate
    if margin <= 0:
        raise ValueError(f'kp {params.kp:g} 1/s leaves no phase margin at {params.rate:g} Hz')
    return margin / w / safety


class OscillationGuard:
    """Trips when the oscillating part of the platform's pose error grows: the error
    (setpoint - measured, translation m and rotation rad, each scaled by the servo's
    pose-error limit) less its ``cutoff`` Hz low-pass, whose peaks grow by ``growth`` or
    more in ``windows`` consecutive windows of ``window`` s, the last above ``floor`` (a
    fraction of the limit; growth is ServoParams.oscillation_growth, 0 turns it off). A
    loop going unstable rings near its crossover (tens of Hz)
    and is caught long before the limit; a loop that only lags a motion of a few Hz has a
    smooth error, which the low-pass takes out."""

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
        self._smooth = None
        self._peak = 0.0
        self._count = 0
        self._last_peak = None
        self._grown = 0
        self.tripped = ''

    def update(self, T_setpoint, T_measured) -> str:
        """'' or why the loop is oscillating (then it stays tripped until reset())."""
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
    command: ServoCommand
    estimate: Estimate
    redundant: tuple[int, float, float]  # (mode, nut position m, velocity m/s)


class ServoStep:
    """The servo, its estimator and (optionally) the redundant leg's force controller."""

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
        """Hold the legs from the next cycle on, for the rest of this step's life (an
        operator's ABORT: no setpoint or guard reset lifts it)."""
        self.aborted = self.aborted or (reason or 'operator abort')

    def set_setpoint(self, stamp: float, T_base_platform, twist) -> str:
        """A setpoint made at ``stamp`` (s); '' or why it was refused."""
        last = self._sp_stamp
        why = self.servo.set_setpoint(T_base_platform, twist,
                                      None if last is None else stamp - last)
        if not why:
            self._sp_stamp = stamp
        return why

    def set_preload(self, redundant_force: float) -> None:
        if np.isfinite(redundant_force):
            self.preload_demand = float(redundant_force)

    def step(self, stamp: float, actuator_length, actuator_velocity, sensing_length,
             redundant_force: float, wrench_load_cell) -> StepResult:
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
        """A hold of the six legs (and the redundant one) for ``reason``, counted."""
        return StepResult(self.servo.hold(actuator_length, reason), est,
                          (MODE_HOLD, 0.0, 0.0))

    def _redundant(self, est: Estimate, force_measured: float) -> tuple[int, float, float]:
        """Force control toward the optimiser's demand while the estimate is good, else
        hold."""
        if (self.force is None or self.preload_demand is None or not est.ok
                or not np.isfinite(force_measured)):
            return MODE_HOLD, 0.0, 0.0
        L7, L7_rate = leg_length_and_rate(self.rig.redundant_leg, est.T_base_platform,
                                          est.twist_platform)
        x_cmd, v_ff = self.force.update(self.preload_demand, force_measured, L7, L7_rate)
        return MODE_POSITION, x_cmd, v_ff
