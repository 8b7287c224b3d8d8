"""sim_rig: the simulated rig as a node at 1 kHz, in lockstep (default) or in real time.

``clock:=lockstep`` (simulation time; run every node with use_sim_time): sim_rig publishes
/clock and step k's sample (legs/state with sequence k, load_cell/wrench, the ground truth),
stamped k periods from 0, then waits for leg_servo's command for that state (the loop's
answer: leg_servo itself waits for every input its step needs) before it advances the
physics one period (and while the estimator or the recorder lag it by more than
lockstep_window or recorder_window steps: nothing of the trial is lost), with the command
``command_latency`` steps old (hexabio_core.lockstep). It steps only up to the last
step granted on sim/run_until (std_msgs/Int64; parameter ``run_until`` grants steps from the
start, e.g. for a standalone rig). A host that is slow or preempted changes how long a run
takes, never its result. No command for ``lockstep_timeout`` wall seconds is a FAULT naming
the step (a node lost): the physics stays frozen, so nothing moves.

Standalone (``ros2 run`` without a trial runner): every node with ``use_sim_time:=true``,
sim_rig with ``run_until:=N`` (N steps granted), and leg_servo with ``setpoint_every:=0``
unless something publishes a setpoint for every step; or ``clock:=realtime`` throughout.

``clock:=realtime``: each cycle, on a precise schedule (the FPGA's clock): read the sensors
and publish, stamped with the scheduled sample time (wall clock); then apply the newest leg
command that arrived (if any) and advance the physics by one period. The watchdog in the
core brakes the legs when commands stop.

Cycle statistics go to /diagnostics once a second (wall clock): cycles, late cycles
(no command for the previous sample yet), overruns and the sensor-to-command latency (state
published -> its command received).
"""
from __future__ import annotations

from collections import deque
import sys
import threading
import time

from geometry_msgs.msg import PoseStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LegCommands, LegStates
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Int64

from hexabio_core.hardware import LegCommand, STATUS_FAULT
from hexabio_core.health import ALIVE, ERROR, late_rule, Rule, VALUE
from hexabio_core.lockstep import StepClock
from hexabio_core.nodes.common import (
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
    LegCommandsView,
    legs_state_bytes,
    pose_bytes,
    stamp_ns,
    stamp_pair,
    WireError,
    wrench_bytes,
)
from hexabio_core.streams import FRAMES, NAMES
from hexabio_sim.faults import FAULT_INJECTION_PARAMS, FaultInjection
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.sim_rig_config import SIM_RIG_PARAMS, SimRigConfig
from hexabio_sim.warmup import prime

_RING = 4096  # publish times kept for latency matching, cycles
MATCH_SETTLE = 0.5  # s every subscription has been matched before lockstep's step 0
# the level of its /diagnostics status (hexabio_core.health)
SIM_RIG_HEALTH = (
    Rule('cycles', 'cycle run', ALIVE),
    Rule('status', 'rig status (1 holding, 2 fault)', VALUE, above=0.5, error_above=1.5),
    Rule('timed_out', 'lockstep stopped: a node lost', VALUE, ERROR),
    Rule('interlock_trips', 'specimen-load interlock trips', level=ERROR),
    late_rule('late_cycles', 'cycles'),
    Rule('overruns', 'overruns (cycles skipped)'),
    Rule('invalid_commands', 'commands refused'),
    Rule('invalid_messages', 'messages refused'),
)


class SimRigNode(Node):

    def __init__(self):
        super().__init__('sim_rig')
        config = declare_table(self, SIM_RIG_PARAMS, SimRigConfig)
        inject = declare_table(self, FAULT_INJECTION_PARAMS, FaultInjection)
        self.rate, self.clock_mode = config.rate, config.clock
        self.lockstep_timeout = config.lockstep_timeout
        self.window, self.recorder_window = config.lockstep_window, config.recorder_window
        self.wrench_truth = config.publish_wrench_truth
        self.inject = inject if inject.active else None
        self._stall_until = 0.0
        self.stalls = self.dropped = 0
        self.rig = config.rig()
        params = config.sim_params()  # raises naming a bad file or override
        specimen = config.specimen(self.rig)
        prime(self.rig, params, specimen)  # kernels loaded before the loop starts
        self.core = SimRig(self.rig, params, specimen)
        self.core.configure()
        external = config.external()
        if external is not None:
            self.core.set_external_wrench(external)
        self.lockstep = config.lockstep
        self.qos_stream = stream_qos(self.lockstep)
        self.pub_state = self.create_publisher(LegStates, NAMES['legs_state'], self.qos_stream)
        self.pub_wrench = self.create_publisher(WrenchStamped, NAMES['load_cell_wrench'],
                                                self.qos_stream)
        self.pub_truth = self.create_publisher(PoseStamped, NAMES['sim_specimen_pose_true'],
                                               self.qos_stream)
        self.pub_truth_wrench = self.create_publisher(
            WrenchStamped, NAMES['sim_specimen_wrench_true'], self.qos_stream) \
            if self.wrench_truth else None
        self.faults = FaultPublisher(self)
        self._lock = threading.Lock()
        self._cmd: LegCommand | None = None
        self._cmd_seq = -1
        self._published_at = np.zeros(_RING)
        self._latency: list[float] = []
        self.cycles = self.late = self.overruns = self.invalid_messages = 0
        self._last_status = None
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        publish_diagnostics(self, self.diagnostics, lambda: self.core.fault or 'ok',
                            rules=SIM_RIG_HEALTH, hardware_id=self.rig.name)
        self._stop = threading.Event()
        if self.lockstep:
            self.steps = StepClock.from_rate(self.rate)
            self.k = 0  # the step whose state is out (or next out)
            self._waiting_since: float | None = None  # wall s the state went out
            self._run_until = config.run_until
            self._pending: deque[LegCommand | None] = deque()
            self._timed_out = False
            self._blocked_since: float | None = None
            self._matched_since: float | None = None
            self.wait_max = 0.0
            self.pub_clock = self.create_publisher(ClockMsg, NAMES['clock'], 10)
            self._sub_command = self.create_subscription(
                LegCommands, NAMES['legs_command'], self._on_answer, QOS_LOCKSTEP, raw=True)
            self.create_subscription(Int64, NAMES['sim_run_until'], self._on_run_until,
                                     QOS_EVENTS)
            self._followed = -1  # the newest step the estimator has published
            self.create_subscription(PoseStamped, NAMES['platform_pose'], self._on_follower,
                                     QOS_CONTROL, raw=True)
            self._recorded = -1  # the newest step the recorder has written
            self.create_subscription(Int64, NAMES['recorder_progress'], self._on_recorded, 10)
            self.create_timer(0.1, self._check_answer, clock=wall)
            self._publish_clock()
            self._maybe_step()
        else:
            self.create_subscription(LegCommands, NAMES['legs_command'], self._on_command,
                                     QOS_CONTROL, raw=True)
            self._thread = threading.Thread(target=self._loop, name='sim_rig_loop',
                                            daemon=True)
            self._thread.start()
        self.get_logger().info(f'simulating rig {self.rig.name!r} at {self.rate:g} Hz, '
                               f'{self.clock_mode}')

    # ---- lockstep ----------------------------------------------------------------------
    def _publish_clock(self) -> None:
        m = ClockMsg()
        m.clock.sec, m.clock.nanosec = self.steps.stamp_pair(self.k)
        self.pub_clock.publish(m)

    def _on_run_until(self, msg: Int64) -> None:
        if msg.data > self._run_until:
            self._run_until = int(msg.data)
            self._maybe_step()

    def _maybe_step(self) -> None:
        """Send step k's state if it is granted and not out yet.

        Step 0 goes once every subscription to the state and publisher of commands in the
        graph has matched ours, so that nothing of the trial is lost to discovery.
        """
        if self._waiting_since is None and self.k <= self._run_until and not self._timed_out:
            if self.k == 0 and not self._settled():
                return  # _check_answer retries
            if (self.k - self._followed > self.window
                    and self.count_publishers(NAMES['platform_pose'])):
                return  # _on_follower resumes
            if (self.k - self._recorded > self.recorder_window
                    and self.count_publishers(NAMES['recorder_progress'])):
                return  # _on_recorded resumes
            self._publish_clock()
            self._sample(self.k, self.steps.time(self.k), self.steps.stamp_pair(self.k))
            self._waiting_since = time.monotonic()

    def _on_follower(self, data: bytes) -> None:
        self._followed = stamp_ns(data) // self.steps.period_ns
        if self._waiting_since is None:
            self._maybe_step()

    def _on_recorded(self, msg: Int64) -> None:
        self._recorded = msg.data // self.steps.period_ns
        if self._waiting_since is None:
            self._maybe_step()

    def _on_answer(self, data: bytes) -> None:
        """The command for step k: advance the physics one period and send step k + 1."""
        cmd, seq = self._command(data)
        if cmd is None or self._waiting_since is None or seq != self.k:
            return  # refused, or not the answer awaited (a duplicate, or no state out)
        now = time.monotonic()
        self.wait_max = max(self.wait_max, now - self._waiting_since)
        self._latency.append(now - self._waiting_since)
        if len(self._latency) > 40000:
            del self._latency[:20000]
        self._pending.append(cmd)
        applied = (self._pending.popleft() if len(self._pending) > self.steps.command_latency
                   else None)
        self.core.write(self.steps.time(self.k), self.steps.dt, applied)
        self.k += 1
        self.cycles = self.k
        self._waiting_since = None
        self._maybe_step()

    def _settled(self) -> bool:
        """Whether the graph has been matched (``_matched``) for MATCH_SETTLE s running.

        A reader that has just matched may not yet take a writer's first sample (measured:
        the recorder once missed step 0's state though both sides showed the match).
        """
        if not self._matched():
            self._matched_since = None
            return False
        self._matched_since = self._matched_since or time.monotonic()
        return time.monotonic() - self._matched_since >= MATCH_SETTLE

    def _matched(self) -> bool:
        """Whether every reader of the rig's topics and every writer of commands has matched.

        Every subscription in the graph to what the rig publishes must have matched its
        publisher, and every publisher of commands its subscription: a sample sent before
        would be lost, and a lockstep node waiting for it would wait for ever.
        """
        command = NAMES['legs_command']
        pubs = [self.pub_state, self.pub_wrench, self.pub_truth, self.pub_truth_wrench]
        return (self.count_publishers(command) >= 1
                and self._sub_command.get_publisher_count() >= self.count_publishers(command)
                and all(p.get_subscription_count() >= self.count_subscribers(p.topic_name)
                        for p in pubs if p is not None))

    def _check_answer(self) -> None:
        """Wall-clock check for a lost loop: a FAULT, and the simulation stops.

        A state unanswered for lockstep_timeout is a lost loop, and so is a granted step
        that waits that long to be sent (for the graph to match, or for the estimator or
        the recorder to catch up).
        """
        since = self._waiting_since
        if since is None:
            self._maybe_step()
            if self._waiting_since is None and self.k <= self._run_until:
                self._blocked_since = self._blocked_since or time.monotonic()
                blocked = time.monotonic() - self._blocked_since
                if blocked > self.lockstep_timeout and not self._timed_out:
                    self._timed_out = True
                    self.faults.publish(
                        Fault.FAULT_NODE_LOST,
                        f'stale command: step {self.k} waited {blocked:.1f} s for its '
                        f'subscribers to match or for the estimator (step '
                        f'{self._followed}) or the recorder (step {self._recorded}) to '
                        'catch up; simulation stopped', severity=Fault.SEVERITY_FAULT,
                        stamp=self.steps.stamp_pair(self.k), log=True)
            else:
                self._blocked_since = None
            return
        self._blocked_since = None
        if self._timed_out:
            return
        waited = time.monotonic() - since
        if waited > self.lockstep_timeout:
            self._timed_out = True
            text = (f'stale command: no answer to step {self.k} for {waited:.1f} s '
                    '(leg_servo or an input it waits for is lost); simulation stopped')
            self.faults.publish(Fault.FAULT_NODE_LOST, text, severity=Fault.SEVERITY_FAULT,
                                stamp=self.steps.stamp_pair(self.k), log=True)

    # ---- both clocks -------------------------------------------------------------------
    def _command(self, data: bytes) -> tuple[LegCommand | None, int]:
        """legs/command CDR -> (LegCommand, sequence); (None, -1) when refused."""
        try:
            msg = LegCommandsView(data)
        except WireError as err:
            self.invalid_messages += 1
            self.get_logger().warning(f'legs/command refused: {err}', throttle_duration_sec=1.0)
            return None, -1
        return LegCommand(stamp=msg.stamp, mode=msg.mode, length=msg.length,
                          velocity=msg.velocity, force=msg.force,
                          redundant_mode=msg.redundant_mode,
                          redundant_length=msg.redundant_length,
                          redundant_velocity=msg.redundant_velocity,
                          redundant_force=msg.redundant_force), msg.sequence

    def _sample(self, seq: int, t: float, stamp: tuple[int, int], publish: bool = True):
        """Read the rig at t and publish step seq's sample; returns the state.

        The state is published only when ``publish`` (an injected stall holds it back).
        """
        s = self.core.read(t, 1.0 / self.rate)  # = StepClock.dt
        if publish:
            self.pub_state.publish(legs_state_bytes(stamp, s, seq))
        self.pub_wrench.publish(wrench_bytes(s.wrench_load_cell, stamp, FRAMES['load_cell']))
        self.pub_truth.publish(pose_bytes(self.core.true_specimen_pose(), stamp,
                                          FRAMES['base']))
        if self.pub_truth_wrench is not None:
            self.pub_truth_wrench.publish(wrench_bytes(self.core.true_specimen_wrench(),
                                                       stamp, FRAMES['specimen_cor']))
        if (s.status, s.fault) != self._last_status:
            self._last_status = (s.status, s.fault)
            if s.fault:
                self._fault(s, stamp)
        return s

    # ---- real time ---------------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        received = time.monotonic()
        cmd, seq = self._command(data)
        if cmd is None:
            return
        if self.inject is not None and self.inject.at(seq).drop:
            self.dropped += 1
            return
        with self._lock:
            if seq > self._cmd_seq:
                self._cmd, self._cmd_seq = cmd, seq
                if self.cycles - seq < _RING:
                    self._latency.append(received - self._published_at[seq % _RING])

    def _loop(self) -> None:
        try:
            self._run_cycles()
        except Exception:  # noqa: BLE001 - after shutdown, publishers fail: that is the end
            if rclpy.ok():
                raise

    def _run_cycles(self) -> None:
        """Run the real-time cycles until stopped: sample k is due at t0 + k dt.

        A late loop does not burst through the missed samples (that would starve the command
        path): it publishes the newest one and advances the physics over the whole elapsed
        time, counting the skipped cycles as overruns. Simulated time stays wall time.
        """
        dt = 1.0 / self.rate
        t0_wall = time.time()
        t0 = time.monotonic()
        k_prev, seq = -1, 0
        while not self._stop.is_set():
            delay = t0 + (k_prev + 1) * dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            k = max(k_prev + 1, int((time.monotonic() - t0) / dt))
            self.overruns += k - k_prev - 1 if k_prev >= 0 else 0
            t = k * dt
            now = time.monotonic()
            self._published_at[seq % _RING] = now
            stall = self.inject.at(seq).stall if self.inject is not None else 0.0
            if stall and now >= self._stall_until:  # the link to the loop stalls
                self._stall_until = now + stall
                self.stalls += 1
            self._sample(seq, t, stamp_pair(t0_wall + t), publish=now >= self._stall_until)
            with self._lock:
                cmd, answered = self._cmd, self._cmd_seq
                self._cmd = None
                self.cycles = seq + 1
            if 0 <= answered < seq - 1:  # commands flow, but not yet for the last state
                self.late += 1
            steps = 1 if k_prev < 0 else k - k_prev
            self.core.write(t, steps * dt, cmd)
            k_prev = k
            seq += 1

    def _fault(self, state, stamp: tuple[int, int]) -> None:
        code = state.fault_code
        self.faults.publish(code, state.fault, stamp=stamp, log=True, severity=(
            Fault.SEVERITY_FAULT if state.status == STATUS_FAULT
            or code == Fault.FAULT_STALE_COMMAND else Fault.SEVERITY_WARN))

    def diagnostics(self) -> dict[str, float]:
        with self._lock:
            lat = np.array(self._latency[-20000:])
        return {'cycles': self.cycles, 'late_cycles': self.late, 'overruns': self.overruns,
                'late_fraction': self.late / max(self.cycles, 1),
                'latency_p50_us': float(np.median(lat) * 1e6) if lat.size else float('nan'),
                'latency_p99_us': (float(np.percentile(lat, 99) * 1e6) if lat.size
                                   else float('nan')),
                'invalid_commands': self.core.invalid_command_count,
                'invalid_messages': self.invalid_messages,
                'status': self.core.status, 'clock': self.clock_mode,
                'interlock_trips': getattr(self.core, 'interlock_trips', 0),
                'injected_stalls': self.stalls, 'injected_drops': self.dropped,
                **({'step': self.k, 'granted': self._run_until,
                    'answer_wait_max_ms': self.wait_max * 1e3,
                    'timed_out': int(self._timed_out)} if self.lockstep else {})}

    def close(self) -> None:
        self._stop.set()
        if not self.lockstep:
            self._thread.join(timeout=1.0)
        self.get_logger().info(f'stopped: {self.diagnostics()}')


def main(args=None) -> int:
    return run(SimRigNode, args)


if __name__ == '__main__':
    sys.exit(main())
