"""leg_servo's cycle: one leg state in, one leg command out. The leg_servo node and the
offline runner both step this class, so the graph and ``--offline`` compute the same command
from the same inputs (hexabio_kinematics.lockstep names which inputs those are).

Each cycle: the sensing-frame estimator core runs on the state's sensing legs; the newest
setpoint, stamped up to ``hold_limit`` before the state, is moved on along its twist to
the state's stamp; the servo law runs; with active preload the redundant leg is
force-controlled toward the preload optimiser's newest demand.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexabio_control.redundant_force import leg_length_and_rate, RedundantForceController
from hexabio_control.servo import LegServo, MODE_HOLD, MODE_POSITION, ServoCommand
from hexabio_kinematics.estimator import Estimate, SensingFrameEstimator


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
        self.hold_limit = hold_limit
        self.force = RedundantForceController(rig.redundant_leg) if active_preload else None
        self.preload_demand: float | None = None
        self._sp_stamp: float | None = None

    def set_setpoint(self, stamp: float, T_base_platform, twist) -> str:
        """A setpoint made at ``stamp`` (s); '' or why it was refused."""
        why = self.servo.set_setpoint(T_base_platform, twist)
        if not why:
            self._sp_stamp = stamp
        return why

    def set_preload(self, redundant_force: float) -> None:
        if np.isfinite(redundant_force):
            self.preload_demand = float(redundant_force)

    def step(self, stamp: float, actuator_length, actuator_velocity, sensing_length,
             redundant_force: float, wrench_load_cell) -> StepResult:
        est = self.estimator.update(stamp, sensing_length, wrench_load_cell)
        if self._sp_stamp is not None:  # the setpoint at this state's time, not at arrival
            lag = stamp - self._sp_stamp
            if 0.0 < lag <= self.hold_limit:
                self.servo.advance_setpoint(lag)
        ok = est.ok
        out = self.servo.update(actuator_length, actuator_velocity,
                                est.T_base_platform if ok else None,
                                est.twist_platform if ok else None, est.wrench_cor)
        return StepResult(out, est, self._redundant(est, redundant_force))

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
