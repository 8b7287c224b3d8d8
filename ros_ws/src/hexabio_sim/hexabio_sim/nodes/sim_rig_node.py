"""sim_rig: the simulated rig as a node, in real time at 1 kHz.

Each cycle, on a precise schedule (the FPGA's clock): read the sensors and publish
legs/state, load_cell/wrench and the ground truth sim/specimen_pose_true, stamped with the
scheduled sample time; then apply the newest leg command that arrived (if any) and advance
the physics by one period. The watchdog in the core brakes the legs when commands stop.
Cycle statistics go to /hexabio/diagnostics once a second: cycles, late cycles (no command
for the previous sample yet), overruns and the sensor-to-command latency (state published
-> its command received).
"""
from __future__ import annotations

import sys
import threading
import time

from geometry_msgs.msg import PoseStamped, WrenchStamped
from hexabio_msgs.msg import Fault, LegCommands, LegStates
import numpy as np
import rclpy
from rclpy.node import Node

from hexabio_kinematics import default_rig, load_rig
from hexabio_kinematics.nodes.common import (declare, FRAMES, publish_diagnostics,
                                             QOS_CONTROL, QOS_EVENTS, QOS_STREAM, run, TOPICS)
from hexabio_kinematics.nodes.wire import (LegCommandsView, legs_state_bytes, pose_bytes,
                                           stamp_pair, WireError, wrench_bytes)
from hexabio_sim.hardware import LegCommand, STATUS_FAULT
from hexabio_sim.params import load_sim_params, with_dead_mass, with_watchdog
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimen import load_specimen
from hexabio_sim.warmup import prime

_RING = 4096  # publish times kept for latency matching, cycles


class SimRigNode(Node):

    def __init__(self):
        super().__init__('sim_rig')
        rig_file = declare(self, 'rig_file', '', 'rig YAML file; empty = the default rig')
        params_file = declare(self, 'sim_params_file', '',
                              'simulation parameter YAML; empty = the shipped default')
        specimen_file = declare(self, 'specimen_file', '',
                                'specimen YAML; empty = the default linear specimen')
        self.rate = declare(self, 'rate', 1000.0, 'publish and control rate, Hz')
        self.wrench_truth = declare(self, 'publish_wrench_truth', False,
                                    'also publish sim/specimen_wrench_true (1 kHz; joint load '
                                    'trials report against it)')
        watchdog = declare(self, 'watchdog_timeout', 0.0,
                           'stale-command watchdog, s; 0 = the sim parameter file\'s')
        dead_mass = declare(self, 'dead_mass', 0.0,
                            'kg added at the platform origin (dead-mass preload)')
        external = declare(self, 'external_wrench', [0.0] * 6,
                           'constant wrench on the specimen at the COR, N and N*m')
        self.rig = load_rig(rig_file) if rig_file else default_rig()
        params = load_sim_params(params_file or None)
        if watchdog:
            params = with_watchdog(params, watchdog)  # raises naming a bad value
        if dead_mass:
            params = with_dead_mass(params, dead_mass)
        specimen = load_specimen(self.rig, specimen_file or None)
        prime(self.rig, params, specimen)  # kernels loaded before the loop starts
        self.core = SimRig(self.rig, params, specimen)
        self.core.configure()
        if len(external) != 6 or not np.all(np.isfinite(external)):
            raise ValueError('external_wrench: must be 6 finite numbers (N, N*m)')
        if np.any(external):
            self.core.set_external_wrench(np.array(external, dtype=float))
        self.pub_state = self.create_publisher(LegStates, TOPICS['legs_state'], QOS_STREAM)
        self.pub_wrench = self.create_publisher(WrenchStamped, TOPICS['load_cell_wrench'],
                                                QOS_STREAM)
        self.pub_truth = self.create_publisher(PoseStamped, TOPICS['sim_specimen_pose_true'],
                                               QOS_STREAM)
        self.pub_truth_wrench = self.create_publisher(
            WrenchStamped, TOPICS['sim_specimen_wrench_true'], QOS_STREAM) \
            if self.wrench_truth else None
        self.pub_fault = self.create_publisher(Fault, TOPICS['faults'], QOS_EVENTS)
        self.create_subscription(LegCommands, TOPICS['legs_command'], self._on_command,
                                 QOS_CONTROL, raw=True)
        self._lock = threading.Lock()
        self._cmd: LegCommand | None = None
        self._cmd_seq = -1
        self._published_at = np.zeros(_RING)
        self._latency: list[float] = []
        self.cycles = self.late = self.overruns = self.invalid_messages = 0
        publish_diagnostics(self, self.diagnostics, lambda: self.core.fault or 'ok')
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='sim_rig_loop', daemon=True)
        self._thread.start()
        self.get_logger().info(f'simulating rig {self.rig.name!r} at {self.rate:g} Hz')

    def _on_command(self, data: bytes) -> None:
        received = time.monotonic()
        try:
            msg = LegCommandsView(data)
        except WireError as err:
            self.invalid_messages += 1
            self.get_logger().warning(f'legs/command refused: {err}', throttle_duration_sec=1.0)
            return
        seq = msg.sequence
        cmd = LegCommand(stamp=msg.stamp, mode=msg.mode, length=msg.length,
                         velocity=msg.velocity, force=msg.force,
                         redundant_mode=msg.redundant_mode,
                         redundant_length=msg.redundant_length,
                         redundant_velocity=msg.redundant_velocity,
                         redundant_force=msg.redundant_force)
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
        """Sample k is due at t0 + k dt. A late loop does not burst through the missed
        samples (that would starve the command path): it publishes the newest one and
        advances the physics over the whole elapsed time, counting the skipped cycles as
        overruns. Simulated time stays wall time."""
        dt = 1.0 / self.rate
        frame_lc, frame_base = FRAMES['load_cell'], FRAMES['base']
        t0_wall = time.time()
        t0 = time.monotonic()
        last_status = None
        k_prev, seq = -1, 0
        while not self._stop.is_set():
            delay = t0 + (k_prev + 1) * dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            k = max(k_prev + 1, int((time.monotonic() - t0) / dt))
            self.overruns += k - k_prev - 1 if k_prev >= 0 else 0
            t = k * dt
            s = self.core.read(t, dt)
            stamp = stamp_pair(t0_wall + t)
            state = legs_state_bytes(stamp, s, seq)
            self._published_at[seq % _RING] = time.monotonic()
            self.pub_state.publish(state)
            self.pub_wrench.publish(wrench_bytes(s.wrench_load_cell, stamp, frame_lc))
            self.pub_truth.publish(pose_bytes(self.core.true_specimen_pose(), stamp,
                                              frame_base))
            if self.pub_truth_wrench is not None:
                self.pub_truth_wrench.publish(wrench_bytes(self.core.true_specimen_wrench(),
                                                           stamp, FRAMES['specimen_cor']))
            if (s.status, s.fault) != last_status:
                last_status = (s.status, s.fault)
                if s.fault:
                    self._fault(s.fault, s.status)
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

    def _fault(self, text: str, status: int) -> None:
        code = (Fault.FAULT_STALE_COMMAND if text.startswith('stale') else
                Fault.FAULT_LIMIT if text.startswith('limit') else Fault.FAULT_INVALID_INPUT)
        f = Fault(severity=Fault.SEVERITY_FAULT if status == STATUS_FAULT or
                  code == Fault.FAULT_STALE_COMMAND else Fault.SEVERITY_WARN,
                  code=code, source=self.get_name(), field='', message=text)
        f.header.stamp = self.get_clock().now().to_msg()
        self.pub_fault.publish(f)
        self.get_logger().warning(text)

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
                'status': self.core.status}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.get_logger().info(f'stopped: {self.diagnostics()}')


def main(args=None) -> int:
    return run(SimRigNode, args)


if __name__ == '__main__':
    sys.exit(main())
