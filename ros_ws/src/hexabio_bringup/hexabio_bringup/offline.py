'''Offline trial: the graph's core objects stepped in one process, no DDS.

Each 1 kHz cycle does what the nodes do, in their order: the rig is read (sim_rig), the
sensing frame estimates the pose (sensing_frame_estimator), the protocol gives the setpoint
(trial runner) and the servo computes the command (leg_servo), which reaches the rig
``latency_cycles`` later (1 by default: in the graph a command crosses three processes and
arrives within the next cycle). The same topics as in the graph are recorded to a bag, so
one report serves both; stamps are simulation time from 0.
'''
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import time
from typing import Any, Callable

import numpy as np
from scipy.spatial.transform import Rotation

from hexabio_bringup.bag import BagWriter, TOPICS, typestore
from hexabio_bringup.cdr import FixedLayout
from hexabio_control.protocol import EVENT_TRIAL_END, EVENT_TRIAL_START, platform_setpoint
from hexabio_control.servo import LegServo, ServoParams
from hexabio_kinematics.estimator import EstimatorParams, SensingFrameEstimator
from hexabio_sim.hardware import LegCommand, MODE_HOLD
from hexabio_sim.sim_rig import SimRig

NS = '/hexabio'


@dataclass
class OfflineConfig:
    '''Everything a trial needs besides the protocol (SI).'''

    rig: Any
    sim_params: Any
    specimen: Any
    servo: ServoParams = field(default_factory=ServoParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    settle_time: float = 0.5          # s the rig holds home before the protocol starts
    latency_cycles: int = 1
    external_wrench_cor: np.ndarray | None = None  # N, N*m at the COR, e.g. a large load
    record_every: int = 1             # record one cycle in N (1: every cycle, as the graph)

    def __post_init__(self):
        if not (isinstance(self.record_every, int) and self.record_every >= 1):
            raise ValueError(f'record_every must be an integer >= 1, got {self.record_every!r}')
        if not (isinstance(self.latency_cycles, int) and self.latency_cycles >= 0):
            raise ValueError(f'latency_cycles must be an integer >= 0, '
                             f'got {self.latency_cycles!r}')


class _Columns:
    '''Preallocated per-topic columns, encoded to CDR in one go at the end.'''

    def __init__(self, store, topic: str, frame_id: str, n: int):
        self.topic = topic
        self.msgtype = TOPICS[topic]
        self.layout = FixedLayout(store, self.msgtype, {'header.frame_id': frame_id})
        self.cols = {name: np.zeros((n,) + self.layout.dtype[name].shape,
                                    dtype=self.layout.dtype[name].base)
                     for name in self.layout.fields}
        self.log_ns = np.zeros(n, dtype=np.int64)
        self.n = 0

    def row(self, t_stamp: float, t_log: float) -> int:
        i = self.n
        ns = int(round(t_stamp * 1e9))
        self.cols['header.stamp.sec'][i] = ns // 1_000_000_000
        self.cols['header.stamp.nanosec'][i] = ns % 1_000_000_000
        self.log_ns[i] = int(round(t_log * 1e9))
        self.n += 1
        return i

    def write(self, bag: BagWriter) -> None:
        bag.add_topic(self.topic, self.msgtype)
        payloads = self.layout.encode({k: v[:self.n] for k, v in self.cols.items()})
        for t_ns, data in zip(self.log_ns[:self.n].tolist(), payloads):
            bag.write_raw(self.topic, t_ns, data)


class _PoseColumns(_Columns):
    '''A PoseStamped stream: rows keep the 4x4 pose; quaternions are made in one batch.'''

    def __init__(self, store, topic: str, frame_id: str, n: int):
        super().__init__(store, topic, frame_id, n)
        self.T = np.zeros((n, 4, 4))

    def add(self, t: float, T: np.ndarray) -> None:
        self.T[self.row(t, t)] = T

    def write(self, bag: BagWriter) -> None:
        T = self.T[:self.n]
        q = Rotation.from_matrix(T[:, :3, :3]).as_quat()  # x, y, z, w
        for k, axis in enumerate('xyz'):
            self.cols[f'pose.position.{axis}'][:self.n] = T[:, k, 3]
        for k, axis in enumerate('xyzw'):
            self.cols[f'pose.orientation.{axis}'][:self.n] = q[:, k]
        super().write(bag)


def _set_spatial(c: _Columns, i: int, v: np.ndarray, group: str, lin: str, ang: str) -> None:
    cols = c.cols
    for k, axis in enumerate('xyz'):
        cols[f'{group}.{lin}.{axis}'][i] = v[k]
        cols[f'{group}.{ang}.{axis}'][i] = v[3 + k]


def run_offline(cfg: OfflineConfig, protocol, bag_path, metadata: dict[str, Any],
                progress: Callable[[float, float], None] | None = None) -> dict[str, Any]:
    '''Run the protocol on the simulated rig; write the bag; return run statistics.'''
    rig = cfg.rig
    sim = SimRig(rig, cfg.sim_params, cfg.specimen)
    sim.configure()
    if cfg.external_wrench_cor is not None:
        sim.set_external_wrench(cfg.external_wrench_cor)
    est = SensingFrameEstimator(rig, cfg.estimator)
    servo = LegServo(rig, cfg.servo)
    dt = 1.0 / cfg.servo.rate
    n = int(np.ceil((cfg.settle_time + protocol.duration) / dt)) + 1
    n_rec = (n + cfg.record_every - 1) // cfg.record_every
    store = typestore()
    c = {
        'state': _Columns(store, f'{NS}/legs/state', '', n_rec),
        'command': _Columns(store, f'{NS}/legs/command', '', n_rec),
        'wrench': _Columns(store, f'{NS}/load_cell/wrench', 'load_cell', n_rec),
        'platform_pose': _PoseColumns(store, f'{NS}/platform/pose', 'base', n_rec),
        'platform_twist': _Columns(store, f'{NS}/platform/twist', 'base', n_rec),
        'specimen_pose': _PoseColumns(store, f'{NS}/specimen/pose', 'base', n_rec),
        'specimen_wrench': _Columns(store, f'{NS}/specimen/wrench', 'specimen_cor', n_rec),
        'setpoint': _PoseColumns(store, f'{NS}/setpoint/pose', 'base', n_rec),
        'truth': _PoseColumns(store, f'{NS}/sim/specimen_pose_true', 'base', n_rec),
    }
    pending: deque[LegCommand] = deque()
    holds = rejected = 0
    wall0 = time.perf_counter()
    next_report = 0.0
    for k in range(n):
        t = k * dt
        s = sim.read(t, dt)
        e = est.update(t, s.sensing_length, s.wrench_load_cell)
        offset, rate = protocol.setpoint(t - cfg.settle_time)
        T_sp, twist_sp = platform_setpoint(rig, offset, rate)
        if servo.set_setpoint(T_sp, twist_sp):
            rejected += 1
        out = servo.update(s.actuator_length, s.actuator_velocity,
                           e.T_base_platform if e.ok else None,
                           e.twist_platform if e.ok else None, e.wrench_cor)
        holds += out.mode == MODE_HOLD
        pending.append(LegCommand(stamp=t, mode=out.mode, length=out.length,
                                  velocity=out.velocity, force=out.force))
        if k % cfg.record_every == 0:
            _record(c, k, t, t + cfg.latency_cycles * dt, s, e, T_sp, out,
                    sim.true_specimen_pose())
        sim.write(t, dt, pending.popleft() if len(pending) > cfg.latency_cycles else None)
        if progress is not None and t >= next_report:
            progress(t, n * dt)
            next_report += 1.0
    loop_wall = time.perf_counter() - wall0
    with BagWriter(bag_path, metadata, store) as bag:
        for col in c.values():
            col.write(bag)
        _write_events(bag, store, protocol, cfg.settle_time, metadata)
    wall = time.perf_counter() - wall0  # the bag is part of the run
    return {'sim_time': n * dt, 'wall_time': wall, 'realtime_factor': n * dt / wall,
            'loop_wall_time': loop_wall,
            'cycles': n, 'recorded_every': cfg.record_every, 'servo_holds': int(holds),
            'setpoints_rejected': int(rejected),
            'servo_counters': vars(servo.counters), 'sim_status': sim.status,
            'sim_fault': sim.fault, 'estimator_fk_failures': est.fk_failures}


def _record(c: dict, k: int, t: float, t_arrive: float, s, e, T_sp, out, T_true) -> None:
    """One cycle's messages into the columns (the graph's topics and stamps)."""
    i = c['state'].row(t, t)
    cols = c['state'].cols
    for name in ('actuator_length', 'actuator_velocity', 'actuator_force',
                 'sensing_length', 'sensing_velocity'):
        cols[name][i] = getattr(s, name)
    cols['redundant_length'][i] = s.redundant_length
    cols['redundant_velocity'][i] = s.redundant_velocity
    cols['redundant_force'][i] = s.redundant_force
    cols['status'][i], cols['sequence'][i] = s.status, k
    i = c['wrench'].row(t, t)
    _set_spatial(c['wrench'], i, s.wrench_load_cell, 'wrench', 'force', 'torque')
    c['truth'].add(t, T_true)
    if e.ok:
        c['platform_pose'].add(t, e.T_base_platform)
        c['specimen_pose'].add(t, e.T_base_cor)
        i = c['specimen_wrench'].row(t, t)
        _set_spatial(c['specimen_wrench'], i, e.wrench_cor, 'wrench', 'force', 'torque')
        i = c['platform_twist'].row(t, t)
        _set_spatial(c['platform_twist'], i, e.twist_platform, 'twist', 'linear', 'angular')
    c['setpoint'].add(t, T_sp)
    i = c['command'].row(t, t_arrive)
    cols = c['command'].cols
    cols['mode'][i], cols['length'][i] = out.mode, out.length
    cols['velocity'][i], cols['force'][i] = out.velocity, out.force
    cols['redundant_mode'][i], cols['sequence'][i] = MODE_HOLD, k


def _write_events(bag: BagWriter, store, protocol, t0: float, metadata: dict) -> None:
    topic = f'{NS}/trial/events'
    msgtype = TOPICS[topic]
    bag.add_topic(topic, msgtype)
    Event = store.types[msgtype]
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    trial_id = str(metadata.get('trial_id', ''))
    events = list(protocol.events())
    if not any(ev.event == EVENT_TRIAL_START for ev in events):
        events.insert(0, (0.0, EVENT_TRIAL_START, '', 0, ''))
    if not any(ev[1] == EVENT_TRIAL_END for ev in events):
        events.append((protocol.duration, EVENT_TRIAL_END, '', 0, ''))
    for t, event, phase, cycle, message in events:
        ns = int(round((t + t0) * 1e9))
        msg = Event(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=''),
                    event=event, trial_id=trial_id, phase=phase, cycle=max(cycle, 0),
                    message=message)
        bag.write_raw(topic, ns, bytes(store.serialize_cdr(msg, msgtype)))
