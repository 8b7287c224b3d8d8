"""leg_servo: platform pose setpoint -> IK -> leg commands at 1 kHz.

Runs one cycle per leg state (legs/state, 1 kHz) and answers it with one leg command that
carries the state's sequence number, so the rig can tell a late command from a fresh one.

The sensing-frame pose and twist that ``decoupled`` and ``dynamics_pd`` need come from the
same SensingFrameEstimator core the sensing_frame_estimator node runs, fed here from the
sensing-leg lengths of the very leg state being answered. The inner loop is then one round
trip (rig -> servo -> rig) instead of two hops plus the estimator's: each hop between
processes costs ~0.2-0.4 ms on a 2-core virtual machine, and a 1 kHz loop has 1 ms. The
estimator node's topics serve the recorder, lab tools and the slower outer loops.
``dynamics_pd`` also takes load_cell/wrench for its feed-forward (expressed at the COR by
the same core).

With ``active_preload`` it also force-controls the redundant leg toward the demand on
preload/solution (RedundantForceController, through the shock absorber). Experimental in
the graph: on a 2-core VM the six-process graph with the preload_optimiser is overloaded
(issue #4); offline the same cores keep every ballscrew off its backlash.
"""
from __future__ import annotations

from collections import deque
import json
import sys
import time

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LegCommands, LegStates, PreloadSolution
import numpy as np
from rclpy.node import Node

from hexabio_control.servo import LegServo, NO_SETPOINT, SERVO_PARAMS, ServoParams, TWIST
from hexabio_control.servo_step import (
    LEG_SERVO_PARAMS,
    OscillationGuard,
    ServoStep,
    stale_state_limit,
)
from hexabio_control.warmup import prime
from hexabio_core.hardware import MODE_HOLD
from hexabio_core.health import ALIVE, ERROR, Rule
from hexabio_core.lockstep import rate_of, StepClock
from hexabio_core.nodes.common import (
    BurstLog,
    drop_through,
    lockstep_enabled,
    publish_diagnostics,
    QOS_CONTROL,
    QOS_EVENTS,
    QOS_LOCKSTEP,
    run,
    stream_qos,
)
from hexabio_core.nodes.faults import FaultPublisher
from hexabio_core.nodes.parameters import declare_table
from hexabio_core.nodes.wire import (
    codec,
    leg_commands_bytes,
    LegStatesView,
    read_pose,
    read_spatial,
    stamp_ns,
    WireError,
)
from hexabio_core.streams import FRAMES, NAMES
from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.estimator import ESTIMATOR_PARAMS, EstimatorParams, SensingFrameEstimator
from hexabio_kinematics.warmup import prime_estimator

# the level of its /diagnostics status (hexabio_core.health): a hold other than
# waiting for the first setpoint makes a trial invalid
LEG_SERVO_HEALTH = (
    Rule('commands_sent', 'leg state answered', ALIVE),
    Rule('safety_holds', 'cycles held', level=ERROR),
    Rule('rejected_setpoints', 'setpoints refused'),
    Rule('fk_failures', 'sensing FK failures'),
)


class LegServoNode(Node):

    def __init__(self):
        super().__init__('leg_servo')
        node = declare_table(self, LEG_SERVO_PARAMS)
        self.preload, self.hold_limit = node['active_preload'], node['setpoint_hold_limit']
        params = declare_table(self, SERVO_PARAMS, ServoParams, apply=self._new_params)
        estimator = declare_table(self, ESTIMATOR_PARAMS, EstimatorParams)
        self.setpoint_rate = rate_of(node, 'setpoint')
        self.preload_rate = rate_of(node, 'preload')
        self.lockstep = lockstep_enabled(self)
        self.rig = load_rig(node['rig_file']) if node['rig_file'] else default_rig()
        self.clock = StepClock.from_rate(params.rate)
        core = LegServo(self.rig, params)
        self.step = ServoStep(self.rig, core, SensingFrameEstimator(self.rig, estimator),
                              self.preload, self.hold_limit)
        self.max_state_age = node['max_state_age'] or stale_state_limit(core.params)
        self.stale_states = 0
        prime(self.rig, (core.params.controller,))  # kernels loaded before the loop
        prime_estimator(self.rig, estimator)
        self._burst = BurstLog(self.get_logger())
        self._wrench_lc = np.zeros(6)
        self._sp_twist = np.zeros(6)
        self._frame_why = ''  # why the last setpoint was refused for its frame
        # lockstep: the states waiting for their inputs, and the inputs by stamp (ns)
        self._states: deque = deque()
        self._sp_poses: dict[int, np.ndarray] = {}
        self._sp_twists: dict[int, np.ndarray] = {}
        self._wrenches: dict[int, np.ndarray] = {}
        self._preloads: dict[int, float] = {}
        self._sp_used = self._preload_used = -1
        qos = QOS_LOCKSTEP if self.lockstep else QOS_CONTROL
        self.qos_stream = stream_qos(self.lockstep)
        self.pub_cmd = self.create_publisher(LegCommands, NAMES['legs_command'], self.qos_stream)
        self.faults = FaultPublisher(self)
        # an operator's ABORT (hexabio console): hold from the next state on
        self.create_subscription(Fault, NAMES['faults'], self._on_fault, QOS_EVENTS)
        self.create_subscription(TwistStamped, NAMES['setpoint_twist'], self._on_sp_twist,
                                 qos, raw=True)
        self.create_subscription(PoseStamped, NAMES['setpoint_pose'], self._on_sp_pose,
                                 qos, raw=True)
        self.create_subscription(LegStates, NAMES['legs_state'], self._on_legs, qos,
                                 raw=True)
        self._wrench_sub = None
        self._watch_wrench()
        if self.preload:
            self.create_subscription(PreloadSolution, NAMES['preload_solution'],
                                     self._on_preload, qos)
        self.commands_sent = 0
        publish_diagnostics(self, self._counts, lambda: self.core.counters.last_reason or 'ok',
                            rules=LEG_SERVO_HEALTH, hardware_id=self.rig.name)
        self.get_logger().info(f'{core.params.controller} servo on rig {self.rig.name!r}'
                               f'{" (lockstep)" if self.lockstep else ""}')

    @property
    def core(self) -> LegServo:
        return self.step.servo

    def _new_params(self, new: ServoParams) -> None:
        """Apply a change of SERVO_PARAMS, validated (declare_table).

        The new law starts from a clean state.
        """
        prime(self.rig, (new.controller,))
        self.step.servo = LegServo(self.rig, new)
        self.step.guard = OscillationGuard(new)
        self.step.estimator.reset()
        self._watch_wrench()

    def _watch_wrench(self) -> None:
        """Subscribe to the load-cell wrench only for dynamics_pd, the one law that uses it.

        A 1 kHz callback costs CPU the rig's loop needs: a change to another law
        unsubscribes (and a lockstep state no longer waits for its wrench).
        """
        wanted = self.core.params.controller == 'dynamics_pd'
        if wanted and self._wrench_sub is None:
            self._wrench_sub = self.create_subscription(
                WrenchStamped, NAMES['load_cell_wrench'], self._on_wrench,
                QOS_LOCKSTEP if self.lockstep else QOS_CONTROL, raw=True)
        elif not wanted and self._wrench_sub is not None:
            self.destroy_subscription(self._wrench_sub)
            self._wrench_sub = None
            self._wrenches.clear()

    def _on_fault(self, msg: Fault) -> None:
        if (msg.code != Fault.FAULT_OPERATOR_ABORT or msg.severity != Fault.SEVERITY_FAULT
                or self.step.aborted):
            return
        self.step.abort(f'operator abort from {msg.source or "?"}: {msg.message}')
        self.get_logger().error(f'{self.step.aborted}: holding the legs until restarted')

    # ---- inputs (raw CDR: see nodes/wire.py) -----------------------------------------
    def _refused(self, topic: str, err: Exception) -> None:
        if self._burst.report(topic, str(err)):
            self.faults.publish(Fault.FAULT_INVALID_INPUT, str(err), field=topic)

    def _wrong_frame(self, data: bytes, cls, topic: str) -> bool:
        """Whether a setpoint is in another frame than base: it is refused, never reinterpreted.

        True (and one Fault per episode naming the field) when its header.frame_id is not
        base.
        """
        frame = codec(cls).frame_of(data)
        if frame == FRAMES['base']:
            return False
        self._frame_why = (f'{topic}.header.frame_id: {frame!r}, expected '
                           f'{FRAMES["base"]!r} (the setpoint is refused)')
        if self._burst.report(f'{topic} frame {frame!r}', self._frame_why):
            self.faults.publish(Fault.FAULT_INVALID_INPUT, self._frame_why,
                                field=f'{topic}.header.frame_id')
        return True

    def _on_sp_twist(self, data: bytes) -> None:
        try:
            twist = read_spatial(data, TwistStamped)[1]
        except WireError as err:
            self._refused('setpoint/twist', err)
            return
        if self._wrong_frame(data, TwistStamped, 'setpoint/twist'):
            twist = None  # its pose is refused with it
        if self.lockstep and self.setpoint_rate is not None:
            self._sp_twists[stamp_ns(data)] = twist
            self._run_ready()
        else:  # the newest setpoint, whenever it comes
            self._sp_twist = twist

    def _on_sp_pose(self, data: bytes) -> None:
        try:
            stamp, T = read_pose(data)
        except WireError as err:
            self._refused('setpoint/pose', err)
            return
        if self._wrong_frame(data, PoseStamped, 'setpoint/pose'):
            T = None
        if self.lockstep and self.setpoint_rate is not None:
            self._sp_poses[stamp_ns(data)] = T
            self._run_ready()
        else:
            self._set_setpoint(stamp, T, self._sp_twist)

    def _set_setpoint(self, stamp: float, T, twist) -> None:
        if T is None or twist is None:  # refused for its frame: the last valid one stays
            self.core.refuse(self._frame_why)
            return
        why = self.step.set_setpoint(stamp, T, twist)
        if why and self._burst.report('setpoint', why):
            field = ('setpoint/twist.twist' if self.core.refused_field == TWIST
                     else 'setpoint/pose.pose')
            self.faults.publish(Fault.FAULT_INVALID_INPUT, why, field=field)

    def _on_wrench(self, data: bytes) -> None:
        try:
            w = read_spatial(data, WrenchStamped)[1]
        except WireError as err:
            self._refused('load_cell/wrench', err)
            return
        if not np.isfinite(w).all():
            if self._burst.report('load_cell/wrench', 'non-finite wrench refused'):
                self.faults.publish(Fault.FAULT_INVALID_INPUT, 'non-finite wrench',
                                    field='load_cell/wrench')
            w = self._wrench_lc  # the last good one
        if self.lockstep:
            self._wrenches[stamp_ns(data)] = w
            self._run_ready()
        else:
            self._wrench_lc = w

    def _on_preload(self, msg) -> None:
        if self.lockstep:
            self._preloads[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = \
                msg.redundant_force
            self._run_ready()
        else:
            self.step.set_preload(msg.redundant_force)  # held or new: always feasible

    # ---- the cycle ------------------------------------------------------------------
    def _on_legs(self, data: bytes) -> None:
        try:
            legs = LegStatesView(data)
        except WireError as err:
            self._refused('legs/state', err)
            return
        if self.lockstep:
            self._states.append(legs)
            self._run_ready()
            return
        age = time.time() - legs.stamp
        if age > self.max_state_age:  # acting on it could drive an unstable loop: hold
            self.stale_states += 1
            why = (f'stale state: {age * 1e3:.1f} ms old (limit '
                   f'{self.max_state_age * 1e3:.1f} ms)')
            if self._burst.report('stale state', why):
                self.faults.publish(Fault.FAULT_STALE_SENSOR, why, field='legs/state')
            self._publish(legs, self.step.hold(legs.actuator_length, 'stale state'))
            return
        self._answer(legs, self._wrench_lc)

    def _run_ready(self) -> None:
        """Lockstep: answer each waiting state whose inputs have all arrived, in order."""
        clock = self.clock
        while self._states:
            legs = self._states[0]
            k = legs.stamp_ns // clock.period_ns
            wrench = self._wrench_lc
            if self._wrench_sub is not None:
                wrench = self._wrenches.get(clock.stamp_ns(k))
                if wrench is None:
                    return
            sp = None
            if self.setpoint_rate is not None:
                j = self.setpoint_rate.source(k)
                if j >= 0 and j != self._sp_used:
                    ns = clock.stamp_ns(j)
                    if ns not in self._sp_poses or ns not in self._sp_twists:
                        return
                    sp = (j, ns)
            pre = None
            if self.preload and self.preload_rate is not None:
                j = self.preload_rate.source(k)
                if j >= 0 and j != self._preload_used:
                    ns = clock.stamp_ns(j)
                    if ns not in self._preloads:
                        return
                    pre = (j, ns)
            self._states.popleft()
            if sp is not None:
                j, ns = sp
                self._set_setpoint(clock.time(j), self._sp_poses[ns], self._sp_twists[ns])
                self._sp_used = j
                drop_through(self._sp_poses, ns)
                drop_through(self._sp_twists, ns)
            if pre is not None:
                j, ns = pre
                self.step.set_preload(self._preloads[ns])
                self._preload_used = j
                drop_through(self._preloads, ns)
            self._wrenches.pop(clock.stamp_ns(k), None)
            self._answer(legs, wrench)

    def _answer(self, legs, wrench_lc) -> None:
        """Estimate the platform from this state's sensing legs, run the servo, answer."""
        r = self.step.step(legs.stamp, legs.actuator_length, legs.actuator_velocity,
                           legs.sensing_length, legs.redundant_force, wrench_lc)
        est, out = r.estimate, r.command
        if not est.ok and self._burst.report('sensing FK', est.error):
            self.faults.publish(Fault.FAULT_INVALID_INPUT, est.error, field='sensing_length')
        if out.mode == MODE_HOLD and out.reason and self._burst.report('hold', out.reason):
            self.faults.publish(Fault.FAULT_LIMIT, f'holding: {out.reason}')
        self._publish(legs, r)

    def _publish(self, legs, r) -> None:
        out = r.command
        r_mode, r_len, r_vel = r.redundant
        self.pub_cmd.publish(leg_commands_bytes(legs.stamp_pair, out.mode, out.length,
                                                out.velocity, out.force, r_mode,
                                                legs.sequence, r_len, r_vel))
        self.commands_sent += 1


    def _counts(self) -> dict:
        c = self.core.counters
        return {'commands_sent': self.commands_sent, 'holds': c.holds,
                'holds_by_reason': json.dumps(c.by_reason),
                'safety_holds': c.holds - c.by_reason.get(NO_SETPOINT, 0),
                'rejected_setpoints': c.rejected_setpoints, 'saturated': c.saturated,
                'fk_failures': self.step.estimator.fk_failures,
                'waiting_states': len(self._states), 'stale_states': self.stale_states,
                'controller': self.core.params.controller}

    def close(self) -> None:
        self._burst.flush()


def main(args=None) -> int:
    return run(LegServoNode, args)


if __name__ == '__main__':
    sys.exit(main())
