"""A trial through the ROS graph: start the nodes, wait until ready, stream the setpoints.

The trial process itself is a node (``trial_runner``): it publishes setpoint/twist and
setpoint/pose and the trial events, watches faults (a FAULT aborts the trial) and collects
the nodes' diagnostics. The recorder node writes the bag; stopping the graph closes it. A
recorder that died left an unfinished bag: the runner recovers it (bag_recovery) and the
run's ``bag_recovery`` says what was lost, up to the trial's last step.

Two clocks (``hexabio trial --clock``):
- ``lockstep`` (default): every node on simulation time. The runner grants sim_rig its
  steps on sim/run_until, at most LOCKSTEP_WINDOW ahead of /clock, and publishes each
  step's setpoint (hexabio_control.protocol.timeline.SetpointStream, as offline) and event
  (timeline.trial_events) stamped in simulation time before the rig reaches it. The trial
  is exactly the offline runner's steps, and its report equals offline's.
- ``realtime``: setpoints at 1 kHz on the wall clock, as a hardware rig runs.
"""
from __future__ import annotations

from dataclasses import replace
import json
from pathlib import Path
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from hexabio_msgs.msg import Fault, LegStates, TrialEvent
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Int64, String

from hexabio_bringup.graph import default_specs, Graph, NodeSpec, with_clock
from hexabio_bringup.record.bag import BagError
from hexabio_bringup.record.bag_recovery import recover_bag
from hexabio_bringup.record.recording import STATUS_TOPIC
from hexabio_control.joint_load import abort_end_step, JOINT_LOAD_PARAMS
from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.timeline import (
    EVENT_TRIAL_END,
    EVENT_TRIAL_START,
    SetpointStream,
    trial_events,
)
from hexabio_core.lockstep import LOAD_SETPOINT, StepClock
from hexabio_core.nodes.common import (
    BackgroundSpin,
    diagnostics_values,
    make_executor,
    QOS_EVENTS,
    QOS_STREAM,
    stream_qos,
)
from hexabio_core.nodes.faults import FaultPublisher
from hexabio_core.nodes.wire import pose_bytes, stamp_pair, twist_bytes
from hexabio_core.params import values_of
from hexabio_core.streams import FRAMES, TOPICS
from hexabio_kinematics import default_rig

_READY_TIMEOUT = 60.0  # s: node start-up includes loading compiled kernels
CLOCKS = ('lockstep', 'realtime')
LOCKSTEP_WINDOW = 50  # steps the runner grants (and streams setpoints) ahead of /clock
_GRANT_EVERY = 10     # steps between grants
_END_TIMEOUT = 60.0   # wall s for the recorder to catch up after the last step
_STALL_TIMEOUT = 30.0  # wall s without a step: the trial is aborted


class TrialRunner(Node):
    """Setpoint streamer and observer of one trial: the node ``trial_runner``.

    It publishes setpoint/pose and setpoint/twist (in base) and the trial events, and watches
    the faults (a FAULT aborts the trial once it streams), the diagnostics, the recorder's
    status and (``graph`` set) the graph's nodes. Lockstep, it also grants sim_rig its steps
    (sim/run_until) as it follows /clock.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    protocol : hexabio_control.protocol.Protocol
        The trial's motion (a joint load trial: its targets, for the schedule and events).
    trial_id : str
        The events' trial id.
    settle : float
        The settling hold before protocol time 0, s.
    setpoints : bool, optional
        Stream the setpoints; false: another node (joint_load_controller) streams them and
        the runner keeps the schedule, publishes the events and watches the faults.
    clock : str, optional
        'lockstep' (simulation time, stream_lockstep) or 'realtime' (the wall clock,
        stream).

    Attributes
    ----------
    rig, protocol, trial_id, settle, setpoints
        As given.
    lockstep : bool
        The clock is 'lockstep'.
    faults : list of str
        Every fault seen, 'source: message'.
    abort : str
        Why the trial was aborted ('' while it runs).
    operator_abort : str
        Lockstep: the operator's ABORT, which the trial holds out to its end ('': none).
    streaming : bool
        The protocol runs (faults abort the trial only then).
    diagnostics : dict of str to dict of str to str
        Node name to its last diagnostics values.
    recorder_status : dict
        The recorder's last status (recording.STATUS_TOPIC).
    graph : Graph or None
        The graph watched while the trial runs (None: not watched).
    nodes_lost : list of str
        The graph's nodes that died.
    legs_seen, pose_seen : int
        legs/state and platform/pose messages received before the trial started.
    steps : hexabio_core.lockstep.StepClock
        Lockstep: the step grid.
    n_steps : int
        Lockstep: the trial's steps (the settling hold and the protocol).
    step_now : int
        Lockstep: the newest step on /clock (-1: none yet).
    last_step : int
        Lockstep: the trial's last step (earlier after an abort held out).
    load_abort : tuple of (float, str) or None
        Lockstep: (protocol time s, message) of the abort that ends the events (load
        control's or the operator's).
    """

    def __init__(self, rig, protocol, trial_id: str, settle: float, setpoints: bool = True,
                 clock: str = 'lockstep'):
        super().__init__('trial_runner')
        self.rig, self.protocol, self.trial_id, self.settle = rig, protocol, trial_id, settle
        self.setpoints = setpoints
        self.cor_setpoint = CorSetpoint(rig)  # the real-time loop's; lockstep: the stream's
        self.lockstep = clock == 'lockstep'
        qos = stream_qos(clock == 'lockstep')
        self.pub_pose = self.create_publisher(PoseStamped, TOPICS['setpoint_pose'], qos)
        self.pub_twist = self.create_publisher(TwistStamped, TOPICS['setpoint_twist'], qos)
        self.pub_event = self.create_publisher(TrialEvent, TOPICS['trial_events'], QOS_EVENTS)
        self.legs_seen = self.pose_seen = 0
        self.faults: list[str] = []
        self.abort: str = ''
        self.operator_abort: str = ''  # lockstep: the operator's ABORT, held out to its end
        self.streaming = False  # faults abort the trial only once the protocol runs
        self.diagnostics: dict[str, dict[str, str]] = {}  # node -> its last counters
        self.graph: Graph | None = None  # watched while the trial runs
        self.nodes_lost: list[str] = []
        self.fault_publisher = FaultPublisher(self, topic=TOPICS['faults'])
        # 1 kHz streams, watched only until the trial starts (each callback costs CPU the
        # rig's loop needs on a 2-core machine)
        self._start_watch = [
            self.create_subscription(LegStates, TOPICS['legs_state'], self._on_legs,
                                     QOS_STREAM),
            self.create_subscription(PoseStamped, TOPICS['platform_pose'], self._on_pose,
                                     QOS_STREAM)]
        self.create_subscription(Fault, TOPICS['faults'], self._on_fault, QOS_EVENTS)
        self.create_subscription(DiagnosticArray, TOPICS['diagnostics'], self._on_diag,
                                 QOS_EVENTS)
        self.recorder_status: dict = {}
        self.create_subscription(String, STATUS_TOPIC, self._on_recorder_status, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        if self.lockstep:
            self.steps = StepClock()
            self.n_steps = self.steps.steps(settle + protocol.duration)
            self.step_now = -1  # the newest step on /clock
            self.last_step = self.n_steps - 1
            self.load_abort: tuple[float, str] | None = None
            self._granted = self._streamed = -1
            self._stream = SetpointStream(rig, protocol, self.steps, settle)
            self.pub_grant = self.create_publisher(Int64, TOPICS['sim_run_until'], QOS_EVENTS)
            self.create_subscription(ClockMsg, TOPICS['clock'], self._on_clock, 10)

    def _on_recorder_status(self, msg: String) -> None:
        self.recorder_status = json.loads(msg.data)

    # ---- lockstep ----------------------------------------------------------------------
    def _on_clock(self, msg: ClockMsg) -> None:
        k = self.steps.step_of(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
        self.step_now = k
        if self.streaming and not self.abort:
            self._feed(k)

    def _feed(self, k: int) -> None:
        """Setpoints and events up to LOCKSTEP_WINDOW steps ahead of step k, and the grant."""
        last = min(k + LOCKSTEP_WINDOW, self.last_step)
        base = FRAMES['base']
        if self.setpoints:
            for j in range(self._streamed + 1, last + 1):
                T_sp, twist = self._stream.at(j)
                stamp = self.steps.stamp_pair(j)
                self.pub_twist.publish(twist_bytes(twist, stamp, base))
                self.pub_pose.publish(pose_bytes(T_sp, stamp, base))
        self._streamed = max(self._streamed, last)
        if last > self._granted and (last - self._granted >= _GRANT_EVERY
                                     or last == self.last_step):
            self.pub_grant.publish(Int64(data=last))
            self._granted = last

    def stream_lockstep(self, progress: Callable[[float, float], None] | None
                        ) -> dict[str, Any]:
        """Run the trial's steps in lockstep.

        Streams the setpoints (when the runner streams them) and grants the steps up to
        LOCKSTEP_WINDOW ahead of /clock, until the rig has run the last step or the trial
        is aborted (a fault, a node lost, or no step for 30 s of wall time); then publishes
        the trial's events, stamped in simulation time (an abort ends them, as offline),
        and waits until the recorder has written the trial (at most 60 s).

        Parameters
        ----------
        progress : callable or None
            Called about every simulated second with (t, total), s of simulation time.

        Returns
        -------
        dict of str to Any
            clock ('lockstep'), steps (run) and steps_expected, sim_time (s),
            stream_wall_time (s), realtime_factor (None when no wall time passed), aborted
            (the reason, '' when completed), nodes_lost, and recorder_short (topics the
            recorder had not written in full, {} when it had).
        """
        for sub in self._start_watch:
            self.destroy_subscription(sub)
        self._start_watch = []
        self.streaming = True
        wall0 = time.monotonic()
        self._feed(0)
        next_report = 0.0
        last_step, last_change = self.step_now, time.monotonic()
        while self.watch_graph() and self.step_now < self.last_step:
            time.sleep(0.02)
            if self.step_now != last_step:
                last_step, last_change = self.step_now, time.monotonic()
            elif time.monotonic() - last_change > _STALL_TIMEOUT:  # sim_rig's own is 10 s
                self.abort = (f'lockstep stalled: no step for {_STALL_TIMEOUT:.0f} s at step '
                              f'{self.step_now} (sim_rig: {self.diagnostics.get("sim_rig")})')
            t = max(self.step_now, 0) * self.steps.dt
            if progress is not None and t >= next_report:
                progress(t, self.n_steps * self.steps.dt)
                next_report += 1.0
        wall = time.monotonic() - wall0
        time.sleep(0.1)  # a grant in flight: the rig runs it out, then stops
        # The events, stamped in simulation time, once the trial's end is known (the
        # recorder writes them at their stamps): an abort ends the list, as offline.
        abort = self.load_abort
        if self.abort:
            abort = (self.steps.time(max(self.step_now, 0)) - self.settle, self.abort)
        for ns, ev, phase, cycle, message in trial_events(self.protocol, self.settle, abort):
            self.event(ev, phase, cycle, message, stamp_ns=ns)
        self.recorder_short: dict = {}
        self._wait_recorded()
        steps = self.step_now + 1
        return {'clock': 'lockstep', 'steps': steps, 'steps_expected': self.n_steps,
                'sim_time': steps * self.steps.dt, 'stream_wall_time': wall,
                'realtime_factor': steps * self.steps.dt / wall if wall > 0 else None,
                'aborted': self.abort or self.operator_abort, 'nodes_lost': self.nodes_lost,
                'recorder_short': self.recorder_short}

    def _wait_recorded(self) -> None:
        """Wait until the recorder has written every sample of the trial (its status).

        The rig's, the servo's and the runner's streams one per step, the estimator's one per
        estimate (its diagnostics) once it has worked through the last state. At most
        _END_TIMEOUT s; then recorder_short names what was missing.
        """
        n = self.step_now + 1
        per_step = ['legs_state', 'legs_command', 'load_cell_wrench', 'sim_specimen_pose_true']
        if self.setpoints:
            per_step += ['setpoint_pose', 'setpoint_twist']
        estimates = ['platform_pose', 'platform_twist', 'specimen_pose', 'specimen_wrench']
        due = {}  # a joint load trial: the controller's stream, one per due step
        if not self.setpoints:
            per_step.append('sim_specimen_wrench_true')
            due['load_control_status'] = (n - 1) // LOAD_SETPOINT.every + 1
        deadline = time.monotonic() + _END_TIMEOUT
        while time.monotonic() < deadline:
            if self.graph is not None and not self.graph.alive().get('recorder', True):
                return
            written = self.recorder_status.get('topics', {})
            est = self.diagnostics.get('sensing_frame_estimator', {})
            servo = self.diagnostics.get('leg_servo', {})  # counters that saw the last step
            servo_done = (int(servo.get('commands_sent', 0)) >= n or self.graph is None
                          or not self.graph.alive().get('leg_servo', False))
            estimated = int(est.get('estimates', 0))
            done = estimated if estimated + int(est.get('fk_failures', 0)) >= n else -1
            if (servo_done and all(written.get(TOPICS[t], 0) >= n for t in per_step)
                    and all(written.get(TOPICS[t], 0) >= done >= 0 for t in estimates)
                    and all(written.get(TOPICS[t], 0) >= c for t, c in due.items())):
                return
            time.sleep(0.05)
        short = {t: written.get(TOPICS[t], 0) for t in per_step + list(due)
                 if written.get(TOPICS[t], 0) < max(n, due.get(t, 0))}
        self.recorder_short = short or {'diagnostics': 'no final counters'}
        self.get_logger().warning(f'the recorder had not written the trial after '
                                  f'{_END_TIMEOUT:.0f} s: {self.recorder_status.get("topics")}')

    def _on_legs(self, _msg) -> None:
        self.legs_seen += 1

    def _on_pose(self, _msg) -> None:
        self.pose_seen += 1

    def _on_fault(self, msg: Fault) -> None:
        text = f'{msg.source}: {msg.message}'
        self.faults.append(text)
        if msg.severity != Fault.SEVERITY_FAULT or not self.streaming or self.abort:
            return
        if self.lockstep and msg.code == Fault.FAULT_OPERATOR_ABORT:
            # the operator's ABORT: leg_servo holds from its next state; the rig runs the
            # trial's last HOLD_AFTER_ABORT in that hold (recorded), from the step it came at
            # (its stamp may be of any clock)
            if not self.operator_abort:
                self.operator_abort = text
                t_abort = self.steps.time(max(self.step_now, 0))
                self._hold_out(t_abort, msg.message, keep=self.load_abort is not None)
        elif (self.lockstep and msg.source == 'joint_load_controller'
                and self.load_abort is None):
            # the trial holds on for HOLD_AFTER_ABORT, as offline: its last step is known
            self._hold_out(StepClock.seconds(msg.header.stamp.sec * 1_000_000_000
                                             + msg.header.stamp.nanosec), msg.message)
        else:
            self.abort = text

    def _hold_out(self, t_abort: float, message: str, keep: bool = False) -> None:
        """Lockstep: end the trial HOLD_AFTER_ABORT after the abort at simulation time t_abort.

        t_abort in s; the events end with it (``keep``: an earlier abort's stay).
        """
        t0 = StepClock.seconds(int(round(self.settle * 1e9)))
        if not keep:
            self.load_abort = (t_abort - t0, message)
        self.last_step = min(self.last_step, abort_end_step(self.steps, t0, t_abort - t0))

    def watch_graph(self) -> bool:
        """Check the graph's nodes; abort the trial once one has died.

        A trial without its rig, estimator, servo or recorder says so: the abort names the
        lost nodes and a FAULT_NODE_LOST is published (lockstep: stamped at the current
        step).

        Returns
        -------
        bool
            The trial goes on: not aborted (True too when no graph is watched).
        """
        if self.graph is None or self.abort:
            return not self.abort
        lost = [n for n, ok in self.graph.alive().items() if not ok]
        if not lost:
            return True
        self.nodes_lost = lost
        self.abort = f'node lost: {", ".join(lost)}'
        self.fault_publisher.publish(
            Fault.FAULT_NODE_LOST, self.abort, field=','.join(lost),
            severity=Fault.SEVERITY_FAULT,
            stamp=self.steps.stamp_pair(max(self.step_now, 0)) if self.lockstep else None)
        self.faults.append(f'{self.get_name()}: {self.abort}')
        return False

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diagnostics.update(diagnostics_values(msg))

    def event(self, event: int, phase: str = '', cycle: int = 0, message: str = '',
              stamp: float | None = None, stamp_ns: int | None = None) -> None:
        """Publish a TrialEvent of this trial.

        Parameters
        ----------
        event : int
            TrialEvent.EVENT_*.
        phase : str, optional
            The phase's name.
        cycle : int, optional
            The cycle (negative: 0).
        message : str, optional
            The event's text.
        stamp : float, optional
            Its stamp, wall time, s.
        stamp_ns : int, optional
            Its stamp, ns (before stamp); neither: the node's clock now.
        """
        m = TrialEvent(event=event, trial_id=self.trial_id, phase=phase,
                       cycle=max(int(cycle), 0), message=message)
        if stamp_ns is not None:
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        elif stamp is None:
            m.header.stamp = self.get_clock().now().to_msg()
        else:
            m.header.stamp.sec, m.header.stamp.nanosec = stamp_pair(stamp)
        self.pub_event.publish(m)

    def stream(self, progress: Callable[[float, float], None] | None) -> dict[str, Any]:
        """Run the trial on the wall clock: setpoints at 1 kHz until the protocol ends.

        Publishes the setpoints (when the runner streams them) and the protocol's events at
        their wall times, the settling hold first; missed 1 ms slots are skipped, never made
        up in a burst. Ends early when the trial is aborted (a fault, a node lost: the graph
        is checked every 100 slots); EVENT_TRIAL_END then carries the reason.

        Parameters
        ----------
        progress : callable or None
            Called about every second with (t, total), s from the start of the settling hold.

        Returns
        -------
        dict of str to Any
            setpoint_period_mean_s and setpoint_period_max_s (s), setpoint_late_fraction
            (periods beyond 1.5 ms; None without periods), aborted ('' when completed) and
            nodes_lost.
        """
        dt = 1e-3
        total = self.settle + self.protocol.duration
        events = sorted(self.protocol.events(), key=lambda ev: ev[0])
        events = [ev for ev in events if ev[1] not in (EVENT_TRIAL_START, EVENT_TRIAL_END)]
        for sub in self._start_watch:
            self.destroy_subscription(sub)
        self._start_watch = []
        self.streaming = True
        t0_wall, t0 = time.time(), time.monotonic()
        # protocol time 0 (after the settling hold) is the report's time origin, as offline
        events.insert(0, (0.0, EVENT_TRIAL_START, '', 0, self.protocol.name))
        periods, last, k, next_event, next_report = [], t0, 0, 0, 0.0
        while not self.abort:
            deadline = t0 + k * dt
            delay = deadline - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            now = time.monotonic()
            periods.append(now - last)
            last = now
            t = now - t0
            if t > total:
                break
            if self.setpoints:
                offset, rate = self.protocol.setpoint(t - self.settle)
                T_sp, twist = self.cor_setpoint(offset, rate)
                stamp = stamp_pair(t0_wall + t)
                self.pub_twist.publish(twist_bytes(twist, stamp, FRAMES['base']))
                self.pub_pose.publish(pose_bytes(T_sp, stamp, FRAMES['base']))
            while next_event < len(events) and events[next_event][0] <= t - self.settle:
                t_ev, ev, phase, cycle, message = events[next_event]
                self.event(ev, phase, cycle, message, stamp=t0_wall + self.settle + t_ev)
                next_event += 1
            if progress is not None and t >= next_report:
                progress(t, total)
                next_report += 1.0
            if k % 100 == 0:
                self.watch_graph()
            k = max(k + 1, int((now - t0) / dt))  # skip missed slots, never burst
        self.event(EVENT_TRIAL_END, message=self.abort or 'completed')
        p = np.array(periods[1:])
        return {'setpoint_period_mean_s': float(p.mean()) if p.size else None,
                'setpoint_period_max_s': float(p.max()) if p.size else None,
                'setpoint_late_fraction': float((p > 1.5 * dt).mean()) if p.size else None,
                'aborted': self.abort, 'nodes_lost': self.nodes_lost}


def run_graph_trial(args, loaded: dict[str, Any], controller: str, bag, out, metadata,
                    progress=None) -> dict[str, Any]:
    """Run one trial through the graph; the bag is written by the recorder node.

    Parameters
    ----------
    args : argparse.Namespace
        hexabio trial's options: rig, sim_params, specimen, preload_mode, dead_mass,
        external_load, fault_stalls, fault_drops, fault_seed, clock, composed, settle (s),
        view, foxglove.
    loaded : dict of str to Any
        The loaded inputs: rig, protocol, sim_params (its watchdog and specimen-load
        interlock go to sim_rig) and servo (leg_servo's parameters).
    controller : str
        leg_servo's controller.
    bag : str or Path
        The bag directory the recorder writes.
    out : Path
        The trial's output directory (the nodes' logs go to out/logs).
    metadata : dict
        The bag's custom_data; its trial_id names the trial's events.
    progress : callable, optional
        Called with (t, total), s, as the trial runs.

    Returns
    -------
    dict of str to Any
        The run's statistics (TrialRunner.stream_lockstep's or stream's, and diagnostics,
        cpu_time_s, faults, exit_codes, wall_time; bag_recovery when the recorder left the
        bag unfinished).

    Raises
    ------
    ValueError
        Fault injection (--fault-stalls, --fault-drops) in lockstep.
    GraphError
        The graph cannot be started or did not come up.
    RuntimeError
        A node died while the graph was starting.
    TimeoutError
        The graph did not get ready to run the trial in 30 s.
    """
    specs = default_specs(rig_file=args.rig or '', sim_params_file=args.sim_params or '',
                          specimen_file=args.specimen or '', controller=controller,
                          record_to=str(bag), metadata=metadata,
                          active_preload=args.preload_mode == 'active', clock=args.clock,
                          view=getattr(args, 'view', False),
                          foxglove=getattr(args, 'foxglove', False))
    rig_parameters = {'watchdog_timeout': loaded['sim_params'].limits.watchdog_timeout,
                      'specimen_load_limits': [float(v) for v in
                                               loaded['sim_params'].limits.specimen_load]}
    if args.preload_mode == 'dead_mass':
        rig_parameters['dead_mass'] = float(args.dead_mass)
    if args.external_load:
        rig_parameters['external_wrench'] = [float(v) for v in args.external_load]
    if args.fault_stalls or args.fault_drops:
        if args.clock != 'realtime':
            raise ValueError('--fault-stalls/--fault-drops: real time only (--clock realtime)')
        rig_parameters.update(fault_stall_probability=float(args.fault_stalls),
                              fault_drop_probability=float(args.fault_drops),
                              fault_seed=int(args.fault_seed))
    specs = [replace(s, parameters={**s.parameters, **rig_parameters})
             if s.executable == 'sim_rig' else s for s in specs]
    specs = [replace(s, parameters={**s.parameters, **loaded['servo']})
             if s.executable == 'leg_servo' else s for s in specs]
    mode = 'composed' if args.composed else 'processes'
    return _run(specs, lambda: TrialRunner(loaded['rig'], loaded['protocol'],
                                           metadata['trial_id'], args.settle,
                                           clock=args.clock),
                out, mode, progress, bag)


def _run(specs, make_runner, out, mode: str, progress, bag=None) -> dict[str, Any]:
    """Start the graph, wait until it streams, run the trial runner's schedule; its stats.

    The stats have ``bag_recovery`` when the recorder left ``bag`` unfinished.
    """
    rclpy.init()
    runner = make_runner()
    executor = make_executor()
    executor.add_node(runner)
    spin = BackgroundSpin(executor)
    wall0 = time.monotonic()
    try:
        with Graph(specs, log_dir=out / 'logs', mode=mode) as graph:
            graph.wait_ready(_READY_TIMEOUT)
            runner.graph = graph
            if runner.lockstep:
                _wait_lockstep_ready(runner, graph)
                stats = runner.stream_lockstep(progress)
                end_ns = runner.steps.stamp_ns(max(runner.step_now, 0))  # the last step
            else:
                _wait_streams(runner, graph)
                stats = runner.stream(progress)
                end_ns = time.time_ns()  # receive times: the streams end with the trial
                time.sleep(0.3)  # the last samples reach the recorder
            stats['diagnostics'] = dict(runner.diagnostics)
            stats['cpu_time_s'] = {'recorder': runner.recorder_status.get('cpu_time_s'),
                                   'trial_runner': time.process_time(),
                                   **{n: float(d['cpu_time_s'])
                                      for n, d in runner.diagnostics.items()
                                      if 'cpu_time_s' in d}}
            stats['faults'] = runner.faults[:50]
            stats['exit_codes'] = graph.stop()
    finally:
        spin.stop()
        runner.destroy_node()
        rclpy.try_shutdown()
    stats['wall_time'] = time.monotonic() - wall0
    if bag is not None and not (Path(bag) / 'metadata.yaml').exists():
        stats['bag_recovery'] = _recover(Path(bag), end_ns)
    stats.setdefault('clock', 'realtime')
    stats.setdefault('realtime_factor', 1.0)
    return stats


def run_graph_load_trial(lp, specimen_file: str, params, bag, out, metadata: dict,
                         settle: float = 0.5, mode: str = 'processes', progress=None,
                         watchdog: float | None = None, clock: str = 'lockstep',
                         load_limits=None, preload: str = 'none',
                         joint_frames_file: str | None = None,
                         ilc_params_file: str | None = None,
                         view: bool = False, foxglove: bool = False) -> dict[str, Any]:
    """Run a joint load trial through the graph.

    The rig graph (the default rig) plus joint_load_controller, which streams the setpoints
    from the trial start on; the trial runner keeps the schedule, publishes the events and
    watches the faults. sim_rig publishes the specimen's true wrench; in lockstep leg_servo
    takes the controller's setpoints every LOAD_SETPOINT.every steps, LOAD_SETPOINT.delay
    late. The bag is the recorder's.

    Parameters
    ----------
    lp : hexabio_control.joint_load.LoadProtocol
        The protocol (its file is the controller's ``protocol`` parameter).
    specimen_file : str
        sim_rig's specimen YAML file ('': its default).
    params : hexabio_control.joint_load.JointLoadParams
        The controller's parameters (those not the default are passed).
    bag : str or Path
        The bag directory the recorder writes.
    out : Path
        The trial's output directory (the nodes' logs go to out/logs).
    metadata : dict
        The bag's custom_data; its trial_id names the trial's events.
    settle : float, optional
        The settling hold before protocol time 0, s.
    mode : str, optional
        'processes' or 'composed' (Graph).
    progress : callable, optional
        Called with (t, total), s, as the trial runs.
    watchdog : float, optional
        The rig's stale-command watchdog, s (None: the sim parameter file's).
    clock : str, optional
        'lockstep' or 'realtime'.
    load_limits : (6,) array_like, optional
        The rig's specimen-load interlock at the COR, N and N*m (None: the file's).
    preload : str, optional
        'active' runs the preload optimiser on the redundant leg; 'none' leaves it.
    joint_frames_file : str, optional
        The joint's landmarks (a ``coordinates: jcs`` protocol).
    ilc_params_file : str, optional
        Learn the repeated cycles (hexabio_control.ilc; lockstep).
    view : bool, optional
        Also rig_view.
    foxglove : bool, optional
        Also the Foxglove bridge.

    Returns
    -------
    dict of str to Any
        The run's statistics, as run_graph_trial's.

    Raises
    ------
    GraphError
        The graph cannot be started or did not come up.
    RuntimeError
        A node died while the graph was starting.
    TimeoutError
        The graph did not get ready to run the trial in 30 s.
    """
    rig_parameters = {'publish_wrench_truth': True}
    if load_limits is not None:  # the rig's interlock, N and N*m at the COR
        rig_parameters['specimen_load_limits'] = [float(v) for v in load_limits]
    if watchdog is not None:
        rig_parameters['watchdog_timeout'] = float(watchdog)
    servo_parameters = ({'setpoint_every': LOAD_SETPOINT.every,
                         'setpoint_delay': LOAD_SETPOINT.delay} if clock == 'lockstep' else {})
    specs = default_specs(specimen_file=specimen_file, record_to=str(bag), metadata=metadata,
                          clock=clock, active_preload=preload == 'active', view=view,
                          foxglove=foxglove)
    specs.append(NodeSpec('hexabio_control', 'joint_load_controller',
                          {'protocol': lp.source, 'follower_load': float(lp.follower_load),
                           'start_time': settle, 'joint_frames_file': joint_frames_file or '',
                           'ilc_params_file': ilc_params_file or '',
                           # its JointLoadParams as typed parameters, those not the default
                           **values_of(params, JOINT_LOAD_PARAMS, changed_only=True)},
                          'hexabio_control.nodes.joint_load_controller_node:'
                          'JointLoadControllerNode'))
    specs = with_clock([replace(s, parameters={
        **s.parameters, **(rig_parameters if s.executable == 'sim_rig' else {}),
        **(servo_parameters if s.executable == 'leg_servo' else {})}) for s in specs], clock)
    return _run(specs, lambda: TrialRunner(default_rig(), lp.targets, metadata['trial_id'],
                                           settle, setpoints=False, clock=clock),
                out, mode, progress, bag)


def _recover(bag: Path, end_ns: int) -> dict[str, Any]:
    """Recover a bag the recorder did not finish (it died) from its intact chunks.

    Returns what was recovered and lost up to ``end_ns`` (the trial's last log time), or the
    error when it could not be recovered.
    """
    try:
        return recover_bag(bag, end_ns)
    except (BagError, OSError) as err:
        return {'bag': str(bag), 'error': f'{type(err).__name__}: {err}'}


# what the recorder must have matched a publisher of before the first lockstep step
_RECORDED_BEFORE_START = tuple(TOPICS[k] for k in (
    'legs_state', 'legs_command', 'load_cell_wrench', 'platform_pose', 'specimen_pose',
    'sim_specimen_pose_true', 'trial_events'))


def _wait_lockstep_ready(runner: TrialRunner, graph: Graph, timeout: float = 30.0) -> None:
    """Wait until every subscription the first lockstep step needs has matched its publisher.

    The recorder's (from its status), leg_servo's and the recorder's setpoint subscriptions
    and sim_rig's grant subscription (from the runner's publishers). sim_rig itself waits
    for its state's subscriptions before step 0. RuntimeError when a node dies meanwhile,
    TimeoutError after ``timeout`` s.
    """
    needed = list(_RECORDED_BEFORE_START)
    if runner.setpoints:
        needed += [TOPICS['setpoint_pose'], TOPICS['setpoint_twist']]
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if not all(graph.alive().values()):
            raise RuntimeError(f'a node died while starting: {graph.alive()}')
        matched = runner.recorder_status.get('publishers', {})
        missing = [t for t in needed if matched.get(t, 0) < 1]
        if runner.setpoints and runner.pub_pose.get_subscription_count() < 2:
            missing.append('setpoint/pose subscribers (leg_servo, recorder)')
        if runner.pub_grant.get_subscription_count() < 1:
            missing.append('sim/run_until subscriber (sim_rig)')
        if runner.pub_event.get_subscription_count() < 1:
            missing.append('trial/events subscriber (recorder)')
        if not missing:
            time.sleep(0.3)
            return
        time.sleep(0.05)
    raise TimeoutError(f'lockstep graph not ready after {timeout:.0f} s: waiting for {missing}')


def _wait_streams(runner: TrialRunner, graph: Graph, timeout: float = 30.0) -> None:
    """Wait until the rig streams, the estimator answers, and the servo and recorder listen.

    RuntimeError when a node dies meanwhile, TimeoutError after ``timeout`` s.
    """
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if not all(graph.alive().values()):
            raise RuntimeError(f'a node died while starting: {graph.alive()}')
        recorded = runner.recorder_status.get('publishers', {})
        if (runner.legs_seen > 10 and runner.pose_seen > 10
                and runner.pub_pose.get_subscription_count() >= 2  # servo + recorder
                and all(recorded.get(t, 0) >= 1 for t in _RECORDED_BEFORE_START
                        if t != TOPICS['trial_events'])):
            return
        time.sleep(0.05)
    raise TimeoutError(f'graph not streaming after {timeout:.0f} s: legs/state '
                       f'{runner.legs_seen}, platform/pose {runner.pose_seen}, setpoint '
                       f'subscribers {runner.pub_pose.get_subscription_count()}')
