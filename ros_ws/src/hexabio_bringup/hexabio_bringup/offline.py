"""Offline trial: the graph's core objects stepped in one process, no DDS.

Each 1 kHz step does what the lockstep graph's nodes do, with the graph's delays
(hexabio_core.lockstep, docs/architecture.md *Clocks*): the rig is read (sim_rig),
the trial runner's setpoint for the step (SetpointStream) or the joint load controller's
from an earlier due state (LoadStep) reaches the servo through the wire's pose conversion,
leg_servo's cycle runs (ServoStep: estimator, servo, the redundant leg's force toward the
preload optimiser's last demand, PreloadStep), and its command reaches the rig
``latency_cycles`` later (1 by default). The same topics as in the graph are recorded to
a bag, stamped in simulation time from 0, so one report serves both and a lockstep graph
trial's report equals this one's.

A long trial (thousands of cycles) is bounded in memory by OfflineConfig.flush_rows (the
recording goes to the bag as it runs, split into files past split_bytes) and may record
every cycle only in chosen windows (record_windows, decimated between them); run_offline's
``observe`` sees every step, for analyses that must not depend on what was recorded.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import time
from typing import Any, Callable

import numpy as np
from scipy.spatial.transform import Rotation

from hexabio_bringup.feasibility import check_trial
from hexabio_bringup.record.bag import BagWriter, graph_offered_qos, typestore
from hexabio_bringup.record.cdr import FixedLayout
from hexabio_control.joint_load import abort_end_step, JointLoadParams, LoadProtocol, LoadStep
from hexabio_control.protocol.timeline import SetpointStream, trial_events
from hexabio_control.servo import LegServo, ServoParams
from hexabio_control.servo_step import ServoStep
from hexabio_core.hardware import FAULT_STALE_SENSOR, LegCommand, MODE_HOLD
from hexabio_core.lockstep import LOAD_SETPOINT, PRELOAD_SOLUTION, StepClock
from hexabio_core.streams import NS, RECORDED, TOPICS
from hexabio_kinematics.estimator import EstimatorParams, SensingFrameEstimator
from hexabio_kinematics.transforms import through_wire
from hexabio_preload.optimizer import PreloadParams, PreloadStep
from hexabio_sim.sim_rig import SimRig

PRELOAD_MODES = ('none', 'active', 'dead_mass')  # OfflineConfig.preload, hexabio trial


@dataclass
class OfflineConfig:
    """Everything an offline trial needs besides the protocol (SI).

    Attributes
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    sim_params : hexabio_sim SimParams
        The simulation's parameters.
    specimen : hexabio_sim specimen
        The specimen the rig loads.
    servo : hexabio_control.servo.ServoParams
        leg_servo's parameters (its rate is the step rate).
    estimator : hexabio_kinematics.estimator.EstimatorParams
        The sensing-frame estimator's parameters.
    settle_time : float
        How long the rig holds home before the protocol starts, s.
    latency_cycles : int
        Steps between a state and the command made from it reaching the rig (>= 0).
    external_wrench_cor : (6,) ndarray or None
        A constant extra wrench on the platform at the COR, N and N*m (e.g. a large load).
    record_every : int
        Record one cycle in this many (1: every cycle, as the graph).
    preload : str
        Backlash prevention, one of PRELOAD_MODES: 'none', 'active' (the redundant leg,
        issue #4; the rig must have one) or 'dead_mass' (sim_params must then carry the
        mass: hexabio_sim.params.with_dead_mass).
    preload_params : hexabio_preload.optimizer.PreloadParams or None
        The preload optimiser's parameters (None: its defaults).
    joint_load : hexabio_control.joint_load.JointLoadParams or None
        A LoadProtocol trial's controller parameters (None: the defaults); it runs on the
        due steps of hexabio_core.lockstep.LOAD_SETPOINT, as the node does, its rate set to
        match them.
    joint_frames : hexabio_control.joint_frames.JointFrames or None
        The joint's frames, for a ``coordinates: jcs`` load protocol.
    ilc : hexabio_control.ilc.ILCParams or None
        Learn the repeated cycles of a load trial (None: no learning).
    record_windows : tuple of (float, float) or None
        [t0, t1) intervals of simulation time, s, recorded one cycle in record_every;
        outside them one cycle in record_between. None: one cycle in record_every
        throughout.
    record_between : int
        With record_windows: record one cycle in this many outside them (0: none).
    flush_rows : int
        > 0: the recorded cycles go to the bag every flush_rows of them (memory bounded by
        that) instead of at the end.
    split_bytes : int
        > 0 (with flush_rows): start a new file of the bag once the current one holds this
        many bytes.

    Raises
    ------
    ValueError
        An unknown preload, 'active' on a rig without a redundant leg, record_every not an
        integer >= 1, latency_cycles, record_between, flush_rows or split_bytes not an
        integer >= 0, or split_bytes without flush_rows.
    """

    rig: Any
    sim_params: Any
    specimen: Any
    servo: ServoParams = field(default_factory=ServoParams)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    settle_time: float = 0.5          # s the rig holds home before the protocol starts
    latency_cycles: int = 1
    external_wrench_cor: np.ndarray | None = None  # N, N*m at the COR, e.g. a large load
    record_every: int = 1             # record one cycle in N (1: every cycle, as the graph)
    # backlash prevention: 'none', 'active' (the redundant leg, issue #4) or 'dead_mass'
    # (sim_params must then carry the mass: hexabio_sim.params.with_dead_mass)
    preload: str = 'none'
    preload_params: Any = None        # hexabio_preload PreloadParams (default: its defaults)
    # joint load control (a LoadProtocol trial): the controller's parameters; it runs on
    # the due steps of hexabio_core.lockstep.LOAD_SETPOINT, as the node does
    joint_load: Any = None            # hexabio_control.joint_load JointLoadParams
    joint_frames: Any = None          # hexabio_control.joint_frames.JointFrames (jcs)
    ilc: Any = None                   # hexabio_control.ilc.ILCParams: learn the cycles
    # long trials: record_windows, [t0, t1) s of simulation time recorded one cycle in
    # record_every; outside them one cycle in record_between (0: none). None: one cycle in
    # record_every throughout. flush_rows > 0: the recorded cycles go to the bag every
    # flush_rows of them (memory bounded by that) instead of at the end; split_bytes > 0
    # then starts a new file of the bag once the current one holds that many bytes.
    record_windows: tuple[tuple[float, float], ...] | None = None
    record_between: int = 0
    flush_rows: int = 0
    split_bytes: int = 0

    def __post_init__(self):
        if self.preload not in PRELOAD_MODES:
            raise ValueError(f'preload must be one of {PRELOAD_MODES}, got {self.preload!r}')
        if self.preload == 'active' and self.rig.redundant_leg is None:
            raise ValueError(f'preload active: rig {self.rig.name!r} has no redundant_leg')
        if not (isinstance(self.record_every, int) and self.record_every >= 1):
            raise ValueError(f'record_every must be an integer >= 1, got {self.record_every!r}')
        if not (isinstance(self.latency_cycles, int) and self.latency_cycles >= 0):
            raise ValueError(f'latency_cycles must be an integer >= 0, '
                             f'got {self.latency_cycles!r}')
        for name in ('record_between', 'flush_rows', 'split_bytes'):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise ValueError(f'{name} must be an integer >= 0, got {v!r}')
        if self.split_bytes and not self.flush_rows:
            raise ValueError('split_bytes needs flush_rows > 0 (a bag written at the end is '
                             'one file)')


# One recorded cycle is one row of floats; the columns of each topic are cut from it at the
# end and encoded to CDR in one go (FixedLayout) and written in blocks: per cycle that costs
# a few slice assignments instead of one message object per topic.
_FIELDS = (  # name, width
    ('t', 1), ('t_arrive', 1), ('seq', 1), ('est_ok', 1), ('status', 1),
    ('actuator_length', 6), ('actuator_velocity', 6), ('actuator_force', 6),
    ('sensing_length', 6), ('sensing_velocity', 6), ('redundant', 3), ('wrench_lc', 6),
    ('T_true', 16), ('T_platform', 16), ('T_cor', 16), ('wrench_cor', 6), ('twist', 6),
    ('T_sp', 16), ('mode', 1), ('length', 6), ('velocity', 6), ('force', 6),
    ('w_true', 6),  # the specimen's true wrench on the platform at the COR
    # joint load control (load_control/status)
    ('lc_target', 6), ('lc_measured', 6), ('lc_error', 6), ('lc_gain', 6), ('lc_u', 6),
    ('lc_active', 1))
_COL: dict[str, slice] = {}
_w = 0
for _name, _n in _FIELDS:
    _COL[_name] = slice(_w, _w + _n)
    _w += _n
_WIDTH = _w


class _Recording:
    """The recorded cycles (rows) and their conversion to the graph's topics."""

    def __init__(self, n: int, load_modes: np.ndarray | None = None):
        self.rows = np.zeros((n, _WIDTH))
        self.n = 0
        self.load_modes = load_modes  # joint load trials: the DOF modes

    def add(self, t: float, t_arrive: float, k: int, s, e, T_sp, out, T_true) -> None:
        r = self.rows[self.n]
        self.n += 1
        c = _COL
        r[0], r[1], r[2], r[3], r[4] = t, t_arrive, k, e.ok, s.status
        r[c['actuator_length']] = s.actuator_length
        r[c['actuator_velocity']] = s.actuator_velocity
        r[c['actuator_force']] = s.actuator_force
        r[c['sensing_length']] = s.sensing_length
        r[c['sensing_velocity']] = s.sensing_velocity
        r[c['redundant']] = (s.redundant_length, s.redundant_velocity, s.redundant_force)
        r[c['wrench_lc']] = s.wrench_load_cell
        r[c['T_true']] = T_true.ravel()
        if e.ok:
            r[c['T_platform']] = e.T_base_platform.ravel()
            r[c['T_cor']] = e.T_base_cor.ravel()
            r[c['wrench_cor']] = e.wrench_cor
            r[c['twist']] = e.twist_platform
        r[c['T_sp']] = T_sp.ravel()
        r[_COL['mode'].start] = out.mode
        r[c['length']] = out.length
        r[c['velocity']] = out.velocity
        r[c['force']] = out.force

    def add_load(self, w_true, target, ctl) -> None:
        """The joint load controller's state into the row add() just wrote."""
        r = self.rows[self.n - 1]
        c = _COL
        r[c['w_true']] = w_true
        r[c['lc_target']] = target
        r[c['lc_measured']] = ctl.load_filtered
        r[c['lc_error']] = ctl.error
        r[c['lc_gain']] = ctl.gain
        r[c['lc_u']] = ctl.u
        r[_COL['lc_active'].start] = ctl.active

    def col(self, name: str) -> np.ndarray:
        return self.rows[:self.n, _COL[name]]

    def write(self, bag: BagWriter, store) -> None:
        t, t_arrive = self.col('t')[:, 0], self.col('t_arrive')[:, 0]
        ok = self.col('est_ok')[:, 0] > 0.5
        state = {f: self.col(f) for f in ('actuator_length', 'actuator_velocity',
                                          'actuator_force', 'sensing_length',
                                          'sensing_velocity')}
        red = self.col('redundant')
        state.update(redundant_length=red[:, 0], redundant_velocity=red[:, 1],
                     redundant_force=red[:, 2], status=self.col('status')[:, 0],
                     sequence=self.col('seq')[:, 0])
        _write_topic(bag, store, 'legs/state', '', t, t, state)
        _write_topic(bag, store, 'legs/command', '', t, t_arrive, {
            'mode': self.col('mode')[:, 0], 'length': self.col('length'),
            'velocity': self.col('velocity'), 'force': self.col('force'),
            'redundant_mode': np.full(self.n, MODE_HOLD), 'redundant_length': np.zeros(self.n),
            'redundant_velocity': np.zeros(self.n), 'redundant_force': np.zeros(self.n),
            'sequence': self.col('seq')[:, 0]})
        _write_topic(bag, store, 'load_cell/wrench', 'load_cell', t, t,
                     _spatial('wrench', 'force', 'torque', self.col('wrench_lc')))
        _write_topic(bag, store, 'sim/specimen_pose_true', 'base', t, t,
                     _pose(self.col('T_true')))
        _write_topic(bag, store, 'setpoint/pose', 'base', t, t, _pose(self.col('T_sp')))
        te = t[ok]
        _write_topic(bag, store, 'platform/pose', 'base', te, te,
                     _pose(self.col('T_platform')[ok]))
        _write_topic(bag, store, 'specimen/pose', 'base', te, te, _pose(self.col('T_cor')[ok]))
        _write_topic(bag, store, 'specimen/wrench', 'specimen_cor', te, te,
                     _spatial('wrench', 'force', 'torque', self.col('wrench_cor')[ok]))
        _write_topic(bag, store, 'platform/twist', 'base', te, te,
                     _spatial('twist', 'linear', 'angular', self.col('twist')[ok]))
        if self.load_modes is not None:
            _write_topic(bag, store, 'sim/specimen_wrench_true', 'specimen_cor', t, t,
                         _spatial('wrench', 'force', 'torque', self.col('w_true')))
            n = self.n
            status = {'mode': np.broadcast_to(self.load_modes, (n, 6)),
                      'target': self.col('lc_target'), 'measured': self.col('lc_measured'),
                      'error': self.col('lc_error'), 'gain': self.col('lc_gain'),
                      'velocity_command': self.col('lc_u'),
                      'active': self.col('lc_active')[:, 0] > 0.5}
            status.update(_spatial('wrench_cor', 'force', 'torque', self.col('wrench_cor')))
            _write_topic(bag, store, 'load_control/status', 'specimen_cor', t, t, status)


def _spatial(group: str, lin: str, ang: str, v: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for k, axis in enumerate('xyz'):
        out[f'{group}.{lin}.{axis}'] = v[:, k]
        out[f'{group}.{ang}.{axis}'] = v[:, 3 + k]
    return out


def _pose(T_rows: np.ndarray) -> dict[str, np.ndarray]:
    T = T_rows.reshape(-1, 4, 4)
    q = Rotation.from_matrix(T[:, :3, :3]).as_quat() if len(T) else np.zeros((0, 4))
    out = {f'pose.position.{a}': T[:, k, 3] for k, a in enumerate('xyz')}
    out.update({f'pose.orientation.{a}': q[:, k] for k, a in enumerate('xyzw')})
    return out


def _write_topic(bag: BagWriter, store, name: str, frame_id: str, t_stamp: np.ndarray,
                 t_log: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    """One topic's messages from columns (stamps and log times in s)."""
    topic = f'{NS}/{name}'
    layout = FixedLayout(store, RECORDED[topic], {'header.frame_id': frame_id})
    ns = np.round(t_stamp * 1e9).astype(np.int64)
    columns = {'header.stamp.sec': ns // 1_000_000_000,
               'header.stamp.nanosec': ns % 1_000_000_000, **columns}
    bag.add_topic(topic, RECORDED[topic], graph_offered_qos(topic))
    bag.write_columns(topic, np.round(t_log * 1e9).astype(np.int64), layout, columns)


def run_offline(cfg: OfflineConfig, protocol, bag_path, metadata: dict[str, Any],
                progress: Callable[[float, float], None] | None = None,
                observe: Callable | None = None) -> dict[str, Any]:
    """Run the protocol on the simulated rig; write the bag; return run statistics.

    The settling hold (cfg.settle_time) then the protocol, one step per servo cycle; the
    bag holds the graph's topics, stamped in simulation time from 0, and the trial events.

    Parameters
    ----------
    cfg : OfflineConfig
        The trial's rig, parameters and recording.
    protocol : hexabio_control.protocol.Protocol or hexabio_control.joint_load.LoadProtocol
        A position trial's protocol, or a load protocol (the joint load controller makes the
        setpoints from its targets; an abort ends the trial after a short hold,
        joint_load.HOLD_AFTER_ABORT).
    bag_path : str or Path
        The bag directory to write (BagWriter).
    metadata : dict of str to Any
        The bag's custom_data; its trial_id goes into the trial events.
    progress : callable, optional
        Called about every simulated second with (t, total), s of simulation time.
    observe : callable, optional
        Called after every step as observe(k, t, estimate, sim, load_step): the step, its
        time (s), the SensingFrameEstimator's estimate of step k, the SimRig, and the joint
        load trial's LoadStep or None.

    Returns
    -------
    dict of str to Any
        sim_time (s), wall_time (s, writing the bag included), realtime_factor,
        loop_wall_time (s), cycles (run; fewer after an abort), recorded_every,
        servo_holds, setpoints_rejected, servo_counters, sim_status, sim_fault,
        estimator_fk_failures, preload, backlash_crossings_per_leg,
        cycles_with_a_leg_in_its_backlash; with active preload the optimiser's stats, with
        a load protocol the controller's (load_control_*, ilc); with record_windows or
        flush_rows, recorded_cycles and bag_files.

    Raises
    ------
    ProtocolError
        The rig cannot run the protocol (hexabio_bringup.feasibility), before anything
        moves.
    """
    check_trial(cfg.rig, protocol, cfg.sim_params, cfg.servo, cfg.preload == 'active',
                cfg.joint_frames)
    rig = cfg.rig
    load = None
    if isinstance(protocol, LoadProtocol):
        load = protocol
        protocol = protocol.targets
    sim = SimRig(rig, cfg.sim_params, cfg.specimen)
    sim.configure()
    if cfg.external_wrench_cor is not None:
        sim.set_external_wrench(cfg.external_wrench_cor)
    clock = StepClock.from_rate(cfg.servo.rate, cfg.latency_cycles)
    if load is not None:
        load = _LoadLoop(rig, cfg, load, clock)
    step = ServoStep(rig, LegServo(rig, cfg.servo), SensingFrameEstimator(rig, cfg.estimator),
                     cfg.preload == 'active')
    servo, est = step.servo, step.estimator
    dt = clock.dt
    n = clock.steps(cfg.settle_time + protocol.duration)
    keep = _recorded_steps(cfg, clock, n)
    n_rec = (n + cfg.record_every - 1) // cfg.record_every if keep is None \
        else int(keep.sum())
    store = typestore()
    stream = _BagStream(cfg, bag_path, metadata, store, protocol) if cfg.flush_rows else None
    rec = _Recording(min(n_rec, cfg.flush_rows) if stream else n_rec,
                     None if load is None else load.ctl.modes)
    n_recorded = 0
    setpoints = SetpointStream(rig, protocol, clock, cfg.settle_time)
    active = _ActivePreload(rig, cfg, clock) if cfg.preload == 'active' else None
    crossings, last_sign, slack_cycles = np.zeros(6, dtype=int), np.zeros(6), 0
    pending: deque[LegCommand] = deque()
    holds = rejected = 0
    wall0 = time.perf_counter()
    next_report = 0.0
    k = -1  # the last step run (none: n is 0)
    for k in range(n):
        t = clock.time(k)
        s = sim.read(t, dt)
        if load is None:  # the trial runner's setpoint for this step, through the wire
            T_sp, twist_sp = setpoints.at(k)
            rejected += bool(step.set_setpoint(t, through_wire(T_sp), twist_sp))
        else:
            load.before_step(k, step)
            T_sp = rig.T_home if servo.setpoint_pose is None else servo.setpoint_pose
        if active is not None:
            active.before_step(k, step)
        r = step.step(t, s.actuator_length, s.actuator_velocity, s.sensing_length,
                      s.redundant_force, s.wrench_load_cell)
        e, out = r.estimate, r.command
        if load is not None:
            load.after_step(k, e)
        if active is not None:
            active.after_step(k, e, s.wrench_load_cell)
        holds += out.mode == MODE_HOLD
        red = r.redundant
        pending.append(LegCommand(stamp=t, mode=out.mode, length=out.length,
                                  velocity=out.velocity, force=out.force,
                                  redundant_mode=red[0], redundant_length=red[1],
                                  redundant_velocity=red[2], redundant_force=0.0))
        if observe is not None:
            observe(k, t, e, sim, None if load is None else load.core)
        if (k % cfg.record_every == 0) if keep is None else keep[k]:
            rec.add(t, t + cfg.latency_cycles * dt, k, s, e, T_sp, out, sim.true_specimen_pose())
            if load is not None:
                rec.add_load(sim.true_specimen_wrench(), load.target, load.ctl)
            n_recorded += 1
            if stream is not None and rec.n == len(rec.rows):
                stream.flush(rec, None if load is None else load.abort_event())
        sim.write(t, dt, pending.popleft() if len(pending) > cfg.latency_cycles else None)
        if t >= cfg.settle_time:  # backlash crossings of the six ballscrews (true forces)
            f_sign = np.sign(sim.true_leg_forces())
            in_gap = f_sign == 0
            slack_cycles += in_gap.any()
            crossed = ~in_gap & (last_sign != 0) & (f_sign != last_sign)
            crossings += crossed
            last_sign = np.where(in_gap, last_sign, f_sign)
        if load is not None and load.done(k):
            break
        if progress is not None and t >= next_report:
            progress(t, n * dt)
            next_report += 1.0
    loop_wall = time.perf_counter() - wall0
    n = k + 1  # cycles run (fewer after an abort)
    if stream is not None:
        stream.close(rec, None if load is None else load.abort_event())
    else:
        with BagWriter(bag_path, metadata, store) as bag:
            rec.write(bag, store)
            _write_events(bag, store, protocol, cfg.settle_time, metadata,
                          None if load is None else load.abort_event())
    wall = time.perf_counter() - wall0  # the bag is part of the run
    return {'sim_time': n * dt, 'wall_time': wall, 'realtime_factor': n * dt / wall,
            'loop_wall_time': loop_wall,
            'cycles': n, 'recorded_every': cfg.record_every, 'servo_holds': int(holds),
            'setpoints_rejected': int(rejected),
            'servo_counters': vars(servo.counters), 'sim_status': sim.status,
            'sim_fault': sim.fault, 'estimator_fk_failures': est.fk_failures,
            'preload': cfg.preload,
            'backlash_crossings_per_leg': crossings.tolist(),
            'cycles_with_a_leg_in_its_backlash': int(slack_cycles),
            **({} if active is None else active.stats()),
            **({} if load is None else load.stats()),
            **({} if keep is None and stream is None else
               {'recorded_cycles': n_recorded,
                'bag_files': 1 if stream is None else len(stream.bag.files)})}


def _recorded_steps(cfg: OfflineConfig, clock, n: int) -> np.ndarray | None:
    """(n,) bool: the steps recorded with cfg.record_windows; None without windows."""
    if cfg.record_windows is None:
        return None
    k = np.arange(n)
    t = clock.times(0, n)
    inside = np.zeros(n, dtype=bool)
    for t0, t1 in cfg.record_windows:
        inside |= (t >= t0) & (t < t1)
    keep = inside & (k % cfg.record_every == 0)
    if cfg.record_between:
        keep |= ~inside & (k % cfg.record_between == 0)
    return keep


class _BagStream:
    """A long trial's bag written as it runs (OfflineConfig.flush_rows).

    Each flush writes the recorded rows and the trial events up to their time, then splits
    the bag into a new file past split_bytes; the files are in time order.
    """

    def __init__(self, cfg: OfflineConfig, bag_path, metadata: dict, store, protocol):
        self.bag = BagWriter(bag_path, metadata, store)
        self.store, self.protocol, self.settle = store, protocol, cfg.settle_time
        self.metadata, self.split_bytes = metadata, cfg.split_bytes
        self._abort = None
        self._events = trial_events(protocol, cfg.settle_time)
        self._written = 0  # events written

    def flush(self, rec: _Recording, abort: tuple[float, str] | None,
              final: bool = False) -> None:
        t_last = rec.rows[rec.n - 1, _COL['t'].start] if rec.n else -np.inf
        if rec.n:
            rec.write(self.bag, self.store)
            rec.n = 0
        if abort is not None and abort != self._abort:  # the events after it are dropped
            self._abort = abort
            self._events = trial_events(self.protocol, self.settle, abort)
        ns_last = np.inf if final else int(round(t_last * 1e9))
        j = self._written
        while j < len(self._events) and self._events[j][0] <= ns_last:
            j += 1
        _write_event_list(self.bag, self.store, self.metadata, self._events[self._written:j])
        self._written = j
        if self.split_bytes and not final and self.bag.file_size >= self.split_bytes:
            self.bag.split()

    def close(self, rec: _Recording, abort: tuple[float, str] | None) -> None:
        try:
            self.flush(rec, abort, final=True)
        finally:
            self.bag.close()


class _LoadLoop:
    """The joint_load_controller node's cycle (hexabio_control.joint_load.LoadStep).

    With the graph's delays: the setpoint made from due state j reaches the servo at step
    j + 1 (through the wire) and is moved on along its twist until the next one.
    """

    def __init__(self, rig, cfg: OfflineConfig, protocol, clock):
        params = cfg.joint_load or JointLoadParams()
        rate = cfg.servo.rate / LOAD_SETPOINT.every
        if abs(params.rate - rate) > 1e-6 * rate:
            params = params.model_copy(update={'rate': rate})
        self.clock = clock
        self.core = LoadStep(rig, protocol, params, clock, clock.seconds(
            int(round(cfg.settle_time * 1e9))), cfg.joint_frames, cfg.ilc)
        self.ctl = self.core.ctl
        self._made: dict[int, tuple] = {}
        self._used = -1

    @property
    def target(self):
        return self.core.target

    def before_step(self, k: int, step) -> None:
        j = LOAD_SETPOINT.source(k)
        if j >= 0 and j != self._used:
            T, twist = self._made.pop(j)
            step.set_setpoint(self.clock.time(j), through_wire(T), twist)
            self._used = j

    def after_step(self, k: int, e) -> None:
        if not LOAD_SETPOINT.due(k):
            return
        if e.ok:
            self._made[k] = self.core.update(k, e.wrench_cor, through_wire(e.T_base_cor))
        else:
            self.core.abort(k, 'sensing-frame estimate lost', FAULT_STALE_SENSOR)
            self._made[k] = self.core.hold_setpoint()

    def done(self, k: int) -> bool:
        """True at the last step of the hold after an abort."""
        t = self.core.abort_time
        return t is not None and k >= abort_end_step(self.clock, self.core.t0, t)

    def abort_event(self) -> tuple[float, str] | None:
        t = self.core.abort_time
        return None if t is None else (t, self.ctl.abort_reason)

    def stats(self) -> dict:
        return {'load_control_aborted': self.core.abort_time is not None,
                'load_control_abort_reason': self.ctl.abort_reason,
                'load_control_abort_time': self.core.abort_time,
                'load_control_final_gain': self.ctl.gain.tolist(),
                'load_control_gain_changes': self.ctl.gain_changes,
                **({} if self.core.learning is None
                   else {'ilc': self.core.learning.summary()})}


class _ActivePreload:
    """The preload_optimiser node's cycle (hexabio_preload.optimizer.PreloadStep).

    With the graph's delays: the demand solved on due state j is used by the servo's force
    control of the redundant leg from step j + 1 on.
    """

    def __init__(self, rig, cfg: OfflineConfig, clock):
        self.rig, self.clock = rig, clock
        self.core = PreloadStep(rig, cfg.preload_params or PreloadParams())
        self._made: dict[int, float] = {}
        self._used = -1
        self.min_leg_force = np.inf

    def before_step(self, k: int, step) -> None:
        j = PRELOAD_SOLUTION.source(k)
        if j >= 0 and j != self._used and j in self._made:
            step.set_preload(self._made.pop(j))
            self._used = j

    def after_step(self, k: int, e, wrench_lc) -> None:
        if not e.ok:
            return
        self.core.observe_twist(self.clock.time(k), e.twist_platform)
        if PRELOAD_SOLUTION.due(k):
            sol = self.core.solve(through_wire(e.T_base_platform), e.twist_platform,
                                  wrench_lc)
            self._made[k] = float(sol.forces[6])
            self.min_leg_force = min(self.min_leg_force, float(sol.forces[:6].min()))

    def stats(self) -> dict:
        return {'preload_infeasible_solves': self.core.optimizer.infeasible_count,
                'preload_min_predicted_leg_force': self.min_leg_force}


def _write_events(bag: BagWriter, store, protocol, t0: float, metadata: dict,
                  abort: tuple[float, str] | None = None) -> None:
    _write_event_list(bag, store, metadata, trial_events(protocol, t0, abort))


def _write_event_list(bag: BagWriter, store, metadata: dict, events: list) -> None:
    topic = TOPICS['trial_events']
    msgtype = RECORDED[topic]
    bag.add_topic(topic, msgtype, graph_offered_qos(topic))
    Event = store.types[msgtype]
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    trial_id = str(metadata.get('trial_id', ''))
    for ns, event, phase, cycle, message in events:
        msg = Event(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=''),
                    event=event, trial_id=trial_id, phase=phase, cycle=cycle, message=message)
        bag.write_raw(topic, ns, bytes(store.serialize_cdr(msg, msgtype)))
