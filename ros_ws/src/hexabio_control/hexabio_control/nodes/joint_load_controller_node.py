"""joint_load_controller: joint load control (hexabio_control.joint_load) at 250 Hz.

Subscribes specimen/wrench (WrenchStamped, specimen_cor) and specimen/pose (PoseStamped,
base) from sensing_frame_estimator (newest sample only) and trial/events. Until a
TRIAL_START event it holds the platform at home; from the event's stamp on it runs the load
protocol (parameter ``protocol``: a load protocol file or a shipped name), each cycle turning
the load on the specimen (the negative of specimen/wrench) and the COR pose into a pose
setpoint for leg_servo: publishes setpoint/pose and setpoint/twist (base) and
load_control/status. An abort (a load or motion limit, a specimen failure, a stale or
non-finite input) holds the command where it is and publishes a FAULT and a TrialEvent
ABORT naming the reason; after the protocol's end the command holds.

In lockstep (use_sim_time) it runs hexabio_control.joint_load.LoadStep on the states of its
due steps (hexabio_core.lockstep.LOAD_SETPOINT: specimen/wrench and specimen/pose of
the same stamp) instead of a timer, from the simulation time ``start_time`` on; each
setpoint is stamped with its state's time, and leg_servo waits for it. An abort there is a
FAULT (stamped with the state) that the trial runner turns into the ABORT event.
"""
from __future__ import annotations

import sys
import time

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LoadControlStatus, TrialEvent
import numpy as np
from rclpy.node import Node

from hexabio_control.ilc import load_ilc_params
from hexabio_control.joint_frames import coordinates_for, read_joint_frames
from hexabio_control.joint_load import (
    JOINT_LOAD_NODE_PARAMS,
    JOINT_LOAD_PARAMS,
    JointLoadController,
    JointLoadParams,
    load_load_protocol,
    LoadStep,
    position_targets,
)
from hexabio_control.protocol.timeline import EVENT_ABORT, EVENT_TRIAL_START
from hexabio_core.health import ALIVE, ERROR, late_rule, Rule, VALUE
from hexabio_core.lockstep import LOAD_SETPOINT, StepClock
from hexabio_core.nodes.common import (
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
    pose_bytes,
    read_pose,
    read_spatial,
    stamp_ns,
    stamp_pair,
    twist_bytes,
    WireError,
)
from hexabio_core.streams import FRAMES, NAMES
from hexabio_kinematics import default_rig, load_rig

# the level of its /diagnostics status (hexabio_core.health)
JOINT_LOAD_HEALTH = (
    Rule('cycles', 'control cycle', ALIVE),
    Rule('aborted', 'aborted', VALUE, ERROR),
    Rule('held_cycles', 'cycles held (an input missing)'),
    late_rule('late_cycles', 'cycles'),
)


class JointLoadControllerNode(Node):

    def __init__(self):
        super().__init__('joint_load_controller')
        node = declare_table(self, JOINT_LOAD_NODE_PARAMS)
        self.params = declare_table(self, JOINT_LOAD_PARAMS, JointLoadParams)
        self.stale_timeout = node['stale_timeout']
        rig_file, follower = node['rig_file'], node['follower_load']
        self.rig = load_rig(rig_file) if rig_file else default_rig()
        # the targets checked against this controller's own limits, not the defaults
        self.lp = load_load_protocol(node['protocol'], follower if follower >= 0 else None,
                                     load_limit=self.params.load_limit,
                                     motion_limit=self.params.motion_limit)
        frames_file, ilc_file = node['joint_frames_file'], node['ilc_params_file']
        frames = read_joint_frames(frames_file) if frames_file else None
        ilc = load_ilc_params(ilc_file) if ilc_file else None
        self.lockstep = lockstep_enabled(self)
        self.clock = StepClock()
        if self.lockstep:
            if abs(self.params.rate * LOAD_SETPOINT.every - 1.0 / self.clock.dt) > 1e-6:
                raise ValueError(f'rate: must be {1.0 / self.clock.dt / 4:g} Hz '
                                 'in lockstep (the due steps of LOAD_SETPOINT)')
            self.load_step = LoadStep(self.rig, self.lp, self.params, self.clock,
                                      StepClock.seconds(int(round(node['start_time'] * 1e9))),
                                      frames, ilc)
            self.ctl = self.load_step.ctl
            self.coords = self.load_step.coords
            self._next_due = 0
            self._wrenches: dict[int, np.ndarray] = {}
            self._poses: dict[int, np.ndarray] = {}
        else:
            if ilc is not None:
                raise ValueError('ilc_params_file: learning runs in lockstep only (a cycle '
                                 'on the wall clock is not a repeatable cycle)')
            self.ctl = JointLoadController(self.lp.modes, self.params)
            self.coords = coordinates_for(self.rig, self.lp, frames)
        self._home, self._targets = position_targets(self.lp, self.coords)
        self.q, self.u = np.zeros(6), np.zeros(6)
        self.target = np.zeros(6)
        self._wrench = self._T_cor = None
        self._t_wrench = self._t_pose = -np.inf
        self._stamp_wrench = 0.0
        self.t0: float | None = None  # protocol time 0, wall s
        self.cycles = self.late = self.held = 0
        self._last_tick = None
        self.qos_stream = stream_qos(self.lockstep)
        self.pub_pose = self.create_publisher(PoseStamped, NAMES['setpoint_pose'], self.qos_stream)
        self.pub_twist = self.create_publisher(TwistStamped, NAMES['setpoint_twist'],
                                               self.qos_stream)
        self.pub_status = self.create_publisher(LoadControlStatus,
                                                NAMES['load_control_status'], self.qos_stream)
        self.pub_event = self.create_publisher(TrialEvent, NAMES['trial_events'], QOS_EVENTS)
        self.faults = FaultPublisher(self)
        qos = QOS_LOCKSTEP if self.lockstep else QOS_CONTROL
        self.create_subscription(WrenchStamped, NAMES['specimen_wrench'], self._on_wrench,
                                 qos, raw=True)
        self.create_subscription(PoseStamped, NAMES['specimen_pose'], self._on_pose,
                                 qos, raw=True)
        if not self.lockstep:
            self.create_subscription(TrialEvent, NAMES['trial_events'], self._on_event,
                                     QOS_EVENTS)
            self.create_timer(1.0 / self.params.rate, self._tick)
        publish_diagnostics(self, lambda: {
            'cycles': self.cycles, 'late_cycles': self.late, 'held_cycles': self.held,
            'active': self.ctl.active, 'bandwidth_cap': round(self.ctl.bandwidth_cap, 2),
            'abort_reason': self.ctl.abort_reason, 'aborted': int(bool(self.ctl.abort_reason)),
            'gain': list(np.round(self.ctl.gain, 9)), **self._learning_diagnostics()},
            rules=JOINT_LOAD_HEALTH, hardware_id=self.rig.name)
        self.get_logger().info(f'load protocol {self.lp.name!r} ({self.lp.duration:.1f} s), '
                               f'adaptive {self.params.adaptive}, {self.params.rate:g} Hz')

    def _learning_diagnostics(self) -> dict:
        learning = getattr(getattr(self, 'load_step', None), 'learning', None)
        if learning is None:
            return {}
        ilc = learning.ilc
        return {'ilc_cycles': ilc.cycles, 'ilc_learning': int(ilc.learning),
                'ilc_best_cycle': -1 if ilc.best_cycle is None else ilc.best_cycle,
                'ilc_stop_reason': ilc.stop_reason or ''}

    def _on_wrench(self, data: bytes) -> None:
        try:
            stamp, w = read_spatial(data, WrenchStamped)
        except WireError:
            return
        self._wrench, self._t_wrench, self._stamp_wrench = w, time.monotonic(), stamp
        if self.lockstep:
            self._wrenches[stamp_ns(data)] = w
            self._run_ready()

    def _on_pose(self, data: bytes) -> None:
        try:
            _, T = read_pose(data)
        except WireError:
            return
        self._T_cor, self._t_pose = T, time.monotonic()
        if self.lockstep:
            self._poses[stamp_ns(data)] = T
            self._run_ready()

    def _run_ready(self) -> None:
        """Lockstep: each due step once its wrench and pose are in, in order."""
        while True:
            k = self._next_due
            ns = self.clock.stamp_ns(k)
            if ns not in self._wrenches or ns not in self._poses:
                return
            w, T = self._wrenches[ns], self._poses[ns]
            drop_through(self._wrenches, ns)
            drop_through(self._poses, ns)
            self._next_due += LOAD_SETPOINT.every
            was_active = self.ctl.active
            T_sp, twist = self.load_step.update(k, w, T)
            self.q, self.u, self.target = self.load_step.q, self.load_step.u, \
                self.load_step.target
            self.cycles += 1
            stamp = self.clock.stamp_pair(k)
            self.pub_twist.publish(twist_bytes(twist, stamp, FRAMES['base']))
            self.pub_pose.publish(pose_bytes(T_sp, stamp, FRAMES['base']))
            self._publish_status(stamp)
            if was_active and self.ctl.abort_reason and self.load_step.abort_time is not None:
                self._fault_abort(self.ctl.abort_reason, stamp)

    def _on_event(self, msg: TrialEvent) -> None:
        if msg.event == EVENT_TRIAL_START and self.t0 is None:
            self.t0 = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.get_logger().info('trial start: running the load protocol')

    def _tick(self) -> None:
        now_m = time.monotonic()
        if self._last_tick is not None and now_m - self._last_tick > 1.5 / self.params.rate:
            self.late += 1
        self._last_tick = now_m
        self.cycles += 1
        now = time.time()
        tp = None if self.t0 is None else now - self.t0
        if tp is not None and 0.0 <= tp <= self.lp.duration and self.ctl.abort_reason == '':
            if not self.ctl.active:
                self.ctl.start(self.q)
            stale = max(now_m - self._t_wrench, now_m - self._t_pose)
            if stale > self.stale_timeout:
                self._abort(f'stale input: no specimen/wrench or pose for {stale * 1e3:.0f} ms',
                            Fault.FAULT_STALE_SENSOR)
            elif stale > 2.0 / self.params.rate:  # nothing new: hold, do not extrapolate
                self.u = np.zeros(6)
                self.held += 1
            else:
                target, rate = self._targets.setpoint(tp)
                target = target - self._home
                self.target = target
                load, offset = self.coords.measure(self._wrench, self._T_cor)
                self.q, self.u = self.ctl.update(
                    target, rate, load, offset,
                    input_age=now - self._stamp_wrench + 1.0 / self.params.rate)
                if not self.ctl.active:
                    self._abort(self.ctl.abort_reason, self.ctl.abort_code)
        elif self.ctl.active and tp is not None and tp > self.lp.duration:
            self.ctl.active = False  # the protocol is over: hold
            self.u = np.zeros(6)
        if not self.ctl.active:
            self.u = np.zeros(6)
        T_sp, twist = self.coords.setpoint(self.q, self.u)
        stamp = stamp_pair(now)
        self.pub_twist.publish(twist_bytes(twist, stamp, FRAMES['base']))
        self.pub_pose.publish(pose_bytes(T_sp, stamp, FRAMES['base']))
        self._publish_status(stamp)

    def _publish_status(self, stamp) -> None:
        c = self.ctl
        m = LoadControlStatus()
        m.header.stamp.sec, m.header.stamp.nanosec = stamp
        m.header.frame_id = FRAMES['specimen_cor']
        m.mode = [int(v) for v in c.modes]
        m.target = [float(v) for v in self.target]
        m.measured = [float(v) for v in c.load_filtered]
        m.error = [float(v) for v in c.error]
        m.gain = [float(v) for v in c.gain]
        m.velocity_command = [float(v) for v in self.u]
        if self._wrench is not None:
            w = self._wrench
            m.wrench_cor.force.x, m.wrench_cor.force.y, m.wrench_cor.force.z = map(float, w[:3])
            m.wrench_cor.torque.x, m.wrench_cor.torque.y, m.wrench_cor.torque.z = \
                map(float, w[3:])
        m.active = bool(c.active)
        self.pub_status.publish(m)

    def _abort(self, reason: str, code: int = Fault.FAULT_LIMIT) -> None:
        self.ctl.abort(reason, code)
        self.u = np.zeros(6)
        ev = TrialEvent(event=EVENT_ABORT, message=reason)
        ev.header.stamp = self.get_clock().now().to_msg()
        self.pub_event.publish(ev)
        self._fault_abort(reason, (ev.header.stamp.sec, ev.header.stamp.nanosec))

    def _fault_abort(self, reason: str, stamp: tuple[int, int]) -> None:
        self.get_logger().error(f'load control aborted: {reason}')
        self.faults.publish(self.ctl.abort_code, reason, field='load_control',
                            severity=Fault.SEVERITY_FAULT, stamp=stamp)


def main(args=None) -> int:
    return run(JointLoadControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
