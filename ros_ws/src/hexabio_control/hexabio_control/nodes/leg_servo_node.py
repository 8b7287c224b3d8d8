"""leg_servo: platform pose setpoint -> IK -> leg commands at 1 kHz.

Runs one cycle per sensor sample: on legs/state for ``siso`` (actuator encoders), on
platform/twist (the estimator's last output for that sample) for ``decoupled`` and
``dynamics_pd``. Each command carries the sequence number of the leg state it answers,
so the rig can tell a late command from a fresh one.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LegCommands, LegStates
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from hexabio_control.servo import CONTROLLERS, LegServo, MODE_HOLD, ServoParams
from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.nodes.common import (BurstLog, declare, pose_to_matrix,
                                             publish_diagnostics, QOS_EVENTS, QOS_STREAM, run,
                                             TOPICS, twist_to_array, wrench_to_array)

_TUNABLE = ('kp', 'ki', 'kd', 'max_velocity', 'max_force')


class LegServoNode(Node):

    def __init__(self):
        super().__init__('leg_servo')
        d = ServoParams()
        rig_file = declare(self, 'rig_file', '', 'rig YAML file; empty = the default rig')
        values = {
            'controller': declare(self, 'controller', d.controller,
                                  f'one of {", ".join(CONTROLLERS)}'),
            'kp': declare(self, 'kp', d.kp, 'proportional gain, 1/s (velocity per length)'),
            'ki': declare(self, 'ki', d.ki, 'integral gain, 1/s^2'),
            'kd': declare(self, 'kd', d.kd, 'derivative gain on the velocity error, -'),
            'pd_frequency': declare(self, 'pd_frequency', d.pd_frequency,
                                    'dynamics_pd task-space natural frequency, Hz'),
            'max_velocity': declare(self, 'max_velocity', d.max_velocity,
                                    'leg velocity limit, m/s'),
            'max_force': declare(self, 'max_force', d.max_force, 'leg force limit, N'),
        }
        self.rig = load_rig(rig_file) if rig_file else default_rig()
        self.core = LegServo(self.rig, ServoParams(**values))  # raises naming a bad value
        self._burst = BurstLog(self.get_logger())
        self._legs: LegStates | None = None
        self._T = self._twist = None
        self._wrench_cor = None
        self._sp_twist = np.zeros(6)
        self._cmd = LegCommands()
        self.pub_cmd = self.create_publisher(LegCommands, TOPICS['legs_command'], QOS_STREAM)
        self.pub_fault = self.create_publisher(Fault, TOPICS['faults'], QOS_EVENTS)
        self.create_subscription(TwistStamped, TOPICS['setpoint_twist'], self._on_sp_twist,
                                 QOS_STREAM)
        self.create_subscription(PoseStamped, TOPICS['setpoint_pose'], self._on_sp_pose,
                                 QOS_STREAM)
        self.create_subscription(LegStates, TOPICS['legs_state'], self._on_legs, QOS_STREAM)
        self.create_subscription(PoseStamped, TOPICS['platform_pose'], self._on_pose,
                                 QOS_STREAM)
        self.create_subscription(TwistStamped, TOPICS['platform_twist'], self._on_twist,
                                 QOS_STREAM)
        self._wrench_sub = None
        self._watch_wrench()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.commands_sent = 0
        publish_diagnostics(self, self._counts, lambda: self.core.counters.last_reason or 'ok')
        self.get_logger().info(f'{self.core.params.controller} servo on rig {self.rig.name!r}')

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in ('controller', 'pd_frequency') or p.name in _TUNABLE:
                changes[p.name] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        current = {k: getattr(self.core.params, k) for k in ('controller', 'pd_frequency',
                                                             *_TUNABLE)}
        try:
            new = ServoParams(**{**current, **changes})
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.core = LegServo(self.rig, new)  # a new controller starts from a clean state
        self._watch_wrench()
        return SetParametersResult(successful=True)

    def _watch_wrench(self) -> None:
        """Subscribe to the specimen wrench only for dynamics_pd, the one law that uses it
        (a 1 kHz callback costs CPU the rig's loop needs)."""
        if self.core.params.controller == 'dynamics_pd' and self._wrench_sub is None:
            self._wrench_sub = self.create_subscription(
                WrenchStamped, TOPICS['specimen_wrench'], self._on_wrench, QOS_STREAM)

    # ---- inputs ---------------------------------------------------------------------
    def _on_sp_twist(self, msg: TwistStamped) -> None:
        self._sp_twist = twist_to_array(msg.twist)

    def _on_sp_pose(self, msg: PoseStamped) -> None:
        why = self.core.set_setpoint(pose_to_matrix(msg.pose), self._sp_twist)
        if why and self._burst.report('setpoint', why):
            self._fault(Fault.FAULT_INVALID_INPUT, 'setpoint/pose', why)

    def _on_pose(self, msg: PoseStamped) -> None:
        self._T = pose_to_matrix(msg.pose)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self._wrench_cor = wrench_to_array(msg.wrench)

    def _on_legs(self, msg: LegStates) -> None:
        self._legs = msg
        if self.core.params.controller == 'siso':
            self._cycle()

    def _on_twist(self, msg: TwistStamped) -> None:
        self._twist = twist_to_array(msg.twist)
        if self.core.params.controller != 'siso':
            self._cycle()

    # ---- output ---------------------------------------------------------------------
    def _cycle(self) -> None:
        legs = self._legs
        if legs is None:
            return
        out = self.core.update(legs.actuator_length, legs.actuator_velocity, self._T,
                               self._twist, self._wrench_cor)
        if out.mode == MODE_HOLD and out.reason and self._burst.report('hold', out.reason):
            self._fault(Fault.FAULT_LIMIT, '', f'holding: {out.reason}', Fault.SEVERITY_WARN)
        c = self._cmd
        c.header.stamp = legs.header.stamp
        c.header.frame_id = ''
        c.mode = out.mode
        c.length = out.length
        c.velocity = out.velocity
        c.force = out.force
        c.redundant_mode = MODE_HOLD
        c.sequence = legs.sequence
        self.pub_cmd.publish(c)
        self.commands_sent += 1

    def _fault(self, code: int, field: str, message: str,
               severity: int = Fault.SEVERITY_WARN) -> None:
        f = Fault(severity=severity, code=code, source=self.get_name(), field=field,
                  message=message)
        f.header.stamp = self.get_clock().now().to_msg()
        self.pub_fault.publish(f)

    def _counts(self) -> dict:
        c = self.core.counters
        return {'commands_sent': self.commands_sent, 'holds': c.holds,
                'rejected_setpoints': c.rejected_setpoints, 'saturated': c.saturated,
                'controller': self.core.params.controller}

    def close(self) -> None:
        self._burst.flush()


def main(args=None) -> int:
    return run(LegServoNode, args)


if __name__ == '__main__':
    sys.exit(main())
