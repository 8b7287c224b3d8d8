"""``hexabio study disc-cycles``: repetitive loading of a lumbar disc (6.3.2, Figs 6.5, 6.6).

    hexabio study disc-cycles --out DIR [--cycles N] [--frequency HZ] [--trough N]
        [--peak N] [--moment NM] [--rest S] [--rest-load N] [--reload-cycles N]
        [--specimen FILE] [--record full|split|analysed-cycles] [--analysed-cycles LIST]
        [--between N] [--split-size MIB] [--quiet]

A long cyclic compression + flexion protocol on the spinal unit with the axial
poro-viscoelastic branch (hexabio_sim/config/spine_fsu_disc_creep.yaml), run offline by the
adaptive joint load controller (issue #5) on the simulated rig:

1. ``loading``: N cycles of a haversine axial compression from the trough to the peak load
   with a flexion moment in phase (0 to the peak moment): lifting-like, compression and
   flexion rising together. Defaults: 300 -> 1000 N, 0 -> 5 N*m, 1 Hz, 1000 cycles. The
   loads of in-vitro repetitive disc tests (project choice within them: a few hundred N to
   ~1 kN, 0.5-1 Hz; 1 Hz is the ISO-waveform rate of the thesis's Table 1.1 and that of an
   in-vitro study of prolonged 1 Hz sinusoidal loading of caprine lumbar discs; its
   authors are not checked here).
2. ``rest`` (``--rest 0``: none): the compression ramps (1 s) down to the rest load (default
   50 N, the small preload that keeps a disc seated: 10-50 N, the in-vitro disc creep
   review in Materials 2022, 15:2500), is held for the rest time (default: as long as the
   loading) and ramps back to the trough.
3. ``reload``: the loading cycle again (default 3 cycles): its first peak against the last
   loading peak and the first is the recovery (O'Connell et al. 2011 reloaded after their
   unloaded recovery in the same way).

z (the axial force) and ry (flexion) are load-controlled; x, y, rx, rz are unconstrained
(zero load): the disc takes its own coupled motions (the flexion's anterior shear, the
creep's settling) as an unconstrained test lets it, where a held DOF would load it with
reaction forces that the thesis's unconstrained testing (ch. 4) exists to avoid.

Every cycle is analysed as the trial runs (OfflineConfig's observer: nothing depends on
what is recorded): the displacement (estimator's COR pose, and the simulation's truth) at
the peak and at the trough of the load (the mean over +-2 % of a period around the target's
extremes), the loads there and the load errors (the controller's filtered error on its due
steps, RMS and peak). The recording is bounded in memory (flushed to the bag every 10 s of
recorded cycles) and as the user chooses: ``full`` (every cycle, one file), ``split`` (every
cycle, a new file every --split-size MiB) or ``analysed-cycles`` (the default: every cycle
of the --analysed-cycles list, the last loading cycle, the rest's ends and the reload at
1 kHz, one cycle in --between (default 50: 20 Hz) in between).

DIR gets disc_cycles.json, disc_cycles.csv (one row per cycle), creep.png, displacement.png,
protocol.yaml and specimen.yaml (what ran) and the bag. Exit status: 0 for a valid trial, 1
when it is not (hexabio_bringup.report.validity: the controller aborted, leg_servo held, the rig
faulted, a cycle measured nothing; the reasons last), 2 for bad arguments or a DIR that
already has results.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
import resource
import shutil
import sys
import time
from typing import Any
import uuid

import numpy as np
import yaml

from hexabio_bringup.report import validity
from hexabio_core.lockstep import StepClock

WINDOW = 0.02                 # of a period either side of a target extreme
FLUSH_ROWS = 10_000           # recorded cycles held before they go to the bag (~14 MB)
PHASES_CYCLIC = ('loading', 'reload')
RAMP_TIME = 1.0               # s, the rest's ramps
AXIS_Z, AXIS_RY = 2, 4
RECORD_MODES = ('full', 'split', 'analysed-cycles')


# -- the protocol ----------------------------------------------------------------------------
def disc_protocol_dict(cycles: int = 1000, frequency: float = 1.0, trough: float = 300.0,
                       peak: float = 1000.0, moment: float = 5.0, rest: float | None = None,
                       rest_load: float = 50.0, reload_cycles: int = 3) -> dict:
    """The load protocol document of the module docstring (hexabio_control.joint_load).

    Loads are compressions in N (positive numbers, applied to the specimen along -z) and the
    flexion moment in N*m. The trough is the follower load; z and ry are LOAD DOFs (the
    others unconstrained), both haversines in phase.

    Parameters
    ----------
    cycles : int, optional
        Loading cycles, >= 1.
    frequency : float, optional
        Cycle frequency, Hz, > 0.
    trough, peak : float, optional
        Compression at the trough and at the peak, N, 0 <= trough < peak.
    moment : float, optional
        Flexion moment at the peak, N*m, >= 0 (0: no ry waveform).
    rest : float or None, optional
        The rest's hold, s: None as long as the loading (cycles / frequency), 0 no rest.
    rest_load : float, optional
        Compression during the rest, N, >= 0.
    reload_cycles : int, optional
        Loading cycles after the rest, >= 0.

    Returns
    -------
    dict
        The joint_load document (hexabio_control.joint_load.load_protocol_from_dict): the
        phases loading (after a 2 s pause), rest (when rest > 0) and reload (when
        reload_cycles > 0).

    Raises
    ------
    ValueError
        When an argument is outside the ranges above or not finite.
    """
    if not (isinstance(cycles, int) and cycles >= 1):
        raise ValueError(f'cycles must be an integer >= 1, got {cycles!r}')
    if not (isinstance(reload_cycles, int) and reload_cycles >= 0):
        raise ValueError(f'reload_cycles must be an integer >= 0, got {reload_cycles!r}')
    for name, v in (('frequency', frequency), ('peak', peak)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f'{name} must be a positive finite number, got {v!r}')
    for name, v in (('trough', trough), ('rest_load', rest_load), ('moment', moment)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f'{name} must be a finite number >= 0, got {v!r}')
    if not trough < peak:
        raise ValueError(f'trough ({trough:g} N) must be below peak ({peak:g} N)')
    rest = cycles / frequency if rest is None else rest
    if not (math.isfinite(rest) and rest >= 0):
        raise ValueError(f'rest must be a finite number >= 0 s, got {rest!r}')
    cycle_axes = {'z': {'waveform': 'haversine', 'amplitude': -(peak - trough),
                        'frequency': frequency}}
    if moment > 0:
        cycle_axes['ry'] = {'waveform': 'haversine', 'amplitude': moment,
                            'frequency': frequency}
    phases = [{'name': 'loading', 'pause_before': 2.0, 'cycles': cycles, 'axes': cycle_axes}]
    if rest > 0:
        phases.append({'name': 'rest', 'cycles': 1, 'axes': {'z': {
            'waveform': 'ramp_hold', 'amplitude': trough - rest_load, 'ramp_time': RAMP_TIME,
            'hold_time': rest}}})
    if reload_cycles:
        phases.append({'name': 'reload', 'cycles': reload_cycles, 'axes': cycle_axes})
    return {
        'kind': 'joint_load', 'name': 'disc_cycles',
        'description': (f'repetitive compression {trough:g}-{peak:g} N with flexion 0-'
                        f'{moment:g} N*m in phase, {frequency:g} Hz, {cycles} cycles; rest '
                        f'{rest:g} s at {rest_load:g} N; {reload_cycles} reload cycles'),
        'primary': 'z', 'modes': {'z': 'load', 'ry': 'load'}, 'follower_load': trough,
        'move_time': 2.0, 'preconditioning_cycles': 0, 'phases': phases}


# -- the streamed analysis -------------------------------------------------------------------
# a cycle's accumulator: per side (peak, trough) the sums of _SIDE_NAMES and the sample count,
# then the sums of squared z and ry errors, their peaks and the error sample count
_SIDE_NAMES = ('z', 'ry', 'z_true', 'ry_true', 'load_z', 'load_ry')
_SIDE = len(_SIDE_NAMES) + 1
_SQ_Z, _SQ_RY, _MAX_Z, _MAX_RY, _N_ERR = range(2 * _SIDE, 2 * _SIDE + 5)
_N_ACC = 2 * _SIDE + 5


class CycleAnalysis:
    """Per-cycle figures of a disc_cycles trial, one step at a time (run_offline's observe).

    Displacements are the COR offsets of the protocol (hexabio_control.joint_load
    offset_from_cor_pose: m in home COR axes, ry the flexion angle, rad) from the
    estimator's pose (``z``, ``ry``) and the simulation's truth (``z_true``, ``ry_true``);
    loads are those applied to the specimen (N, N*m; compression negative), the errors the
    controller's (target - filtered load) on its due steps. Snapshot cycles keep their z,
    ry and loads every ``snapshot_every`` steps (Fig 6.5-like traces).

    Parameters
    ----------
    lp : hexabio_control.joint_load.LoadProtocol
        The trial's protocol (disc_protocol_dict's, validated).
    settle : float
        The offline run's settle time before protocol time 0, s.
    rig : hexabio_kinematics.rig.Rig
        The rig (its home and COR: the offsets' reference).
    snapshot_cycles : iterable of (str, int), optional
        The (phase, 1-based cycle) whose traces are kept.
    snapshot_every : int, optional
        Steps between a snapshot's samples.

    Attributes
    ----------
    T_home_cor : (4, 4) ndarray
        The COR at home in base, m: the offsets' reference.
    settle : float
        As given, s.
    phases : dict of str to phase
        The protocol's phases by name (their motion_start, motion_end, period, cycles).
    rows : dict
        Unused (always empty); cycles() builds the rows.
    snapshot_cycles : set of (str, int)
        As given.
    snapshot_every : int
        As given.
    snapshots : dict of (str, int) to list of tuple
        Per snapshot cycle, its samples (cycle fraction, z m, ry rad, load z N, load ry
        N*m).
    rest_windows : tuple of 2 (float, float) or None
        Protocol-time windows, s, in which the rest's early and late z are averaged: the
        second from 0.5 to 1.5 s after the ramp down, and the last second before the ramp
        back; None without a rest.
    """

    def __init__(self, lp, settle: float, rig, snapshot_cycles=(), snapshot_every: int = 10):
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_control.joint_frames import offset_from_cor_pose
        self._offset = offset_from_cor_pose
        self.T_home_cor = rig.T_home @ rig.T_platform_cor
        self.settle = settle
        self.phases = {p.name: p for p in lp.targets.phases}
        self._cyclic = [(p.name, p.motion_start, p.period, p.cycles)
                        for p in lp.targets.phases if p.name in PHASES_CYCLIC]
        self.rows: dict[tuple[str, int], dict] = {}
        self._acc: dict[tuple[str, int], np.ndarray] = {}
        self.snapshot_cycles = set(snapshot_cycles)
        self.snapshot_every = snapshot_every
        self.snapshots: dict[tuple[str, int], list] = {}
        self._sq = np.zeros(6)
        self._sq_true = np.zeros(6)
        self._peak_err = np.zeros(6)
        self._n_err = 0
        rest = self.phases.get('rest')
        self.rest_windows = None
        if rest is not None:  # 1 s after the ramp down, the last second of the hold
            hold0 = rest.motion_start + RAMP_TIME
            hold1 = rest.motion_end - RAMP_TIME
            self.rest_windows = ((hold0 + 0.5, hold0 + 1.5), (hold1 - 1.0, hold1))
        self._rest = [np.zeros(3), np.zeros(3)]  # sum z, sum z_true, n

    def where(self, tp: float) -> tuple[str, int, float] | None:
        """Which cycle of a cyclic phase a protocol time is in, and where in the cycle.

        A cycle's trough window straddles its start, so the cycle runs from WINDOW of a
        period before its start.

        Parameters
        ----------
        tp : float
            Protocol time, s.

        Returns
        -------
        tuple of (str, int, float) or None
            (phase, 1-based cycle, fraction of the cycle in [-WINDOW, 1 - WINDOW)); None
            outside the loading and reload phases.
        """
        for name, t0, period, cycles in self._cyclic:
            u = (tp - t0) / period
            c = math.floor(u + WINDOW)
            if 0 <= c < cycles:
                return name, c + 1, u - c
        return None

    def __call__(self, k: int, t: float, e, sim, load) -> None:
        """Take one step of the offline run (run_offline's observe).

        On the controller's due steps (every 4th, while active) the load errors accumulate;
        within WINDOW of a period of a target's peak (fraction 0.5) or trough (0) the
        displacements and loads accumulate for the cycle; snapshot cycles keep a sample
        every snapshot_every steps; the rest windows accumulate z.

        Parameters
        ----------
        k : int
            The step.
        t : float
            Its simulation time, s.
        e : hexabio_kinematics.estimator.Estimate
            The sensing frame estimator's estimate of the step (its ok, T_base_cor and
            wrench_cor: the specimen's wrench on the platform at the COR in specimen_cor
            axes, N and N*m).
        sim : hexabio_sim.sim_rig.SimRig
            The simulated rig (its true specimen pose and wrench).
        load : hexabio_control.joint_load.LoadStep
            The joint load step (its controller ctl and target, N and N*m).
        """
        tp = t - self.settle
        ctl = load.ctl
        if k % 4 == 0 and ctl.active:  # the controller's due steps (lockstep.LOAD_SETPOINT)
            err = ctl.error
            self._sq += err * err
            err_true = load.target + sim.true_specimen_wrench()
            self._sq_true += err_true * err_true
            np.maximum(self._peak_err, np.abs(err), out=self._peak_err)
            self._n_err += 1
        else:
            err = None
        at = self.where(tp)
        if self.rest_windows is not None:
            for i, (a, b) in enumerate(self.rest_windows):
                if a <= tp < b and e.ok:
                    self._rest[i] += (self._offset(self.T_home_cor, e.T_base_cor)[AXIS_Z],
                                      self._offset(self.T_home_cor,
                                                   sim.true_specimen_pose())[AXIS_Z], 1.0)
        if at is None:
            return
        key = at[:2]
        acc = self._acc.get(key)
        if acc is None:
            acc = self._acc[key] = np.zeros(_N_ACC)
        u = at[2]
        if err is not None:
            acc[_SQ_Z] += err[AXIS_Z] ** 2
            acc[_SQ_RY] += err[AXIS_RY] ** 2
            acc[_MAX_Z] = max(acc[_MAX_Z], abs(err[AXIS_Z]))
            acc[_MAX_RY] = max(acc[_MAX_RY], abs(err[AXIS_RY]))
            acc[_N_ERR] += 1
        snap = key in self.snapshot_cycles and k % self.snapshot_every == 0
        side = 0 if abs(u - 0.5) <= WINDOW else \
            1 if abs(u) <= WINDOW else -1
        if (side < 0 and not snap) or not e.ok:
            return
        q = self._offset(self.T_home_cor, e.T_base_cor)
        q_true = self._offset(self.T_home_cor, sim.true_specimen_pose())
        load_cor = -np.asarray(e.wrench_cor)
        if snap:
            self.snapshots.setdefault(key, []).append(
                (u, q[AXIS_Z], q[AXIS_RY], load_cor[AXIS_Z], load_cor[AXIS_RY]))
        if side >= 0:
            b = _SIDE * side
            acc[b:b + _SIDE] += (q[AXIS_Z], q[AXIS_RY], q_true[AXIS_Z], q_true[AXIS_RY],
                                 load_cor[AXIS_Z], load_cor[AXIS_RY], 1.0)

    def cycles(self) -> list[dict]:
        """The figures of every cycle seen, one row each, in time order.

        Returns
        -------
        list of dict
            Per cycle: phase, cycle, t_peak (s of simulation time); per side (peak,
            trough) the means z_SIDE, ry_SIDE, z_true_SIDE, ry_true_SIDE (m, rad),
            load_z_SIDE, load_ry_SIDE (N, N*m on the specimen, compression negative) and
            samples_SIDE; rms_error_z, rms_error_ry, max_error_z, max_error_ry (N, N*m).
            NaN where a window measured nothing.
        """
        out = []
        for (phase, cycle), acc in self._acc.items():
            p = self.phases[phase]
            row = {'phase': phase, 'cycle': cycle,
                   't_peak': self.settle + p.motion_start + (cycle - 0.5) * p.period}
            for side, b in (('peak', 0), ('trough', _SIDE)):
                n = acc[b + _SIDE - 1]
                for j, name in enumerate(_SIDE_NAMES):
                    row[f'{name}_{side}'] = float(acc[b + j] / n) if n else math.nan
                row[f'samples_{side}'] = int(n)
            n = acc[_N_ERR]
            row['rms_error_z'] = float(math.sqrt(acc[_SQ_Z] / n)) if n else math.nan
            row['rms_error_ry'] = float(math.sqrt(acc[_SQ_RY] / n)) if n else math.nan
            row['max_error_z'] = float(acc[_MAX_Z]) if n else math.nan
            row['max_error_ry'] = float(acc[_MAX_RY]) if n else math.nan
            out.append(row)
        order = {name: i for i, name in enumerate(PHASES_CYCLIC)}
        return sorted(out, key=lambda r: (order[r['phase']], r['cycle']))

    def loads_held(self) -> dict:
        """How well the loads were held over the whole test, per DOF [x, y, z, rx, ry, rz].

        Returns
        -------
        dict
            rms_error and max_error: of the controller's error (target - filtered load);
            rms_error_true: of the target against the true load; each a list of 6, N and
            N*m; samples: the due steps counted.
        """
        n = max(self._n_err, 1)
        return {'rms_error': (np.sqrt(self._sq / n)).tolist(),
                'rms_error_true': (np.sqrt(self._sq_true / n)).tolist(),
                'max_error': self._peak_err.tolist(), 'samples': self._n_err}

    def rest_lengthening(self) -> dict | None:
        """The axial offset z at the rest load early and late in the rest, and the change.

        Returns
        -------
        dict or None
            z_start and z_end (m, the estimator's), lengthening = z_end - z_start (m, + =
            the disc regained height), lengthening_true (the same from the truth) and
            windows (rest_windows); None without a rest or when a window measured nothing.
        """
        if self.rest_windows is None or not (self._rest[0][2] and self._rest[1][2]):
            return None
        (a, at, na), (b, bt, nb) = self._rest
        return {'z_start': a / na, 'z_end': b / nb, 'lengthening': b / nb - a / na,
                'lengthening_true': bt / nb - at / na, 'windows': self.rest_windows}


def creep_figures(rows: list[dict], checkpoints=(10, 100, 1000)) -> dict:
    """Creep at peak and trough load since the first loading cycle, and the recovery.

    Parameters
    ----------
    rows : list of dict
        CycleAnalysis.cycles' rows: the loading cycles 1..N in order (at least one), then
        the reload cycles.
    checkpoints : iterable of int, optional
        The loading cycles to report (those beyond the last are dropped; the last is
        added).

    Returns
    -------
    dict
        cycles: the last loading cycle; at_cycle: per checkpoint (str), the creep at peak
        and trough, estimated and true (peak_true, trough_true), m, + = shortened since
        cycle 1; last: that of the last cycle; recovery (with reload cycles): the creep at
        the last loading peak (creep_before_rest) and at the first reload peak
        (residual_creep), m, and the fraction recovered in between (and its truth).
    """
    loading = [r for r in rows if r['phase'] == 'loading']
    first = loading[0]
    last = loading[-1]

    def creep(r, side, suffix=''):
        return first[f'z{suffix}_{side}'] - r[f'z{suffix}_{side}']

    at = {}
    for n in sorted(set(c for c in checkpoints if c <= last['cycle']) | {last['cycle']}):
        r = loading[n - 1]
        at[str(n)] = {'peak': creep(r, 'peak'), 'trough': creep(r, 'trough'),
                      'peak_true': creep(r, 'peak', '_true'),
                      'trough_true': creep(r, 'trough', '_true')}
    out = {'cycles': last['cycle'], 'at_cycle': at, 'last': at[str(last['cycle'])]}
    reload = [r for r in rows if r['phase'] == 'reload']
    if reload:
        built = creep(last, 'peak')
        residual = creep(reload[0], 'peak')
        built_t, residual_t = creep(last, 'peak', '_true'), creep(reload[0], 'peak', '_true')
        out['recovery'] = {
            'creep_before_rest': built, 'residual_creep': residual,
            'recovered_fraction': (built - residual) / built if built else math.nan,
            'recovered_fraction_true': ((built_t - residual_t) / built_t if built_t
                                        else math.nan)}
    return out


# -- the run ---------------------------------------------------------------------------------
def recording_windows(lp, settle: float, analysed: list[int]) -> tuple[tuple[float, float], ...]:
    """Simulation-time windows recorded at 1 kHz in analysed-cycles mode.

    Parameters
    ----------
    lp : hexabio_control.joint_load.LoadProtocol
        The trial's protocol.
    settle : float
        The settle time before protocol time 0, s.
    analysed : list of int
        Loading cycles to record, 1-based (those beyond the last are dropped).

    Returns
    -------
    tuple of (float, float)
        (start, end) windows, s of simulation time: the listed loading cycles and the last
        one, the rest's first and last RAMP_TIME + 2 s, and the whole reload.
    """
    ph = {p.name: p for p in lp.targets.phases}
    load = ph['loading']
    out = []
    for c in sorted(set(c for c in analysed if c <= load.cycles) | {load.cycles}):
        t0 = load.motion_start + (c - 1) * load.period
        out.append((settle + t0, settle + t0 + load.period))
    if 'rest' in ph:
        r = ph['rest']
        out += [(settle + r.motion_start, settle + r.motion_start + RAMP_TIME + 2.0),
                (settle + r.motion_end - RAMP_TIME - 2.0, settle + r.motion_end)]
    if 'reload' in ph:
        out.append((settle + ph['reload'].motion_start, settle + ph['reload'].motion_end))
    return tuple(out)


def progress_bar(quiet: bool):
    """A progress callback that draws a bar with the time left on stderr.

    Parameters
    ----------
    quiet : bool
        No progress: return None.

    Returns
    -------
    callable or None
        show(t, total): t of total s simulated; None when quiet.
    """
    if quiet:
        return None
    start = time.monotonic()

    def show(t: float, total: float) -> None:
        wall = time.monotonic() - start
        frac = min(max(t / total, 0.0), 1.0) if total > 0 else 1.0
        left = wall * (1 - frac) / frac if frac > 0.005 else math.nan
        bar = '#' * int(30 * frac) + '-' * (30 - int(30 * frac))
        left_text = '?' if math.isnan(left) else f'{left:.0f} s'
        print(f'\r  [{bar}] {100 * frac:5.1f} %  {t:7.0f} / {total:.0f} s simulated, '
              f'{wall:5.0f} s wall, {left_text} left   ', end='', file=sys.stderr, flush=True)
    return show


def run_study(args) -> tuple[dict, list[dict], Any]:
    """Run the trial of the parsed arguments offline with the adaptive controller.

    Writes protocol.yaml, specimen.yaml and the bag into args.out. The trial is invalid when
    hexabio_bringup.report.validity.load_trial_validity says so or a cycle measured nothing
    at its peak or trough (or, the run complete, never came).

    Parameters
    ----------
    args : argparse.Namespace
        build_parser's arguments.

    Returns
    -------
    summary : dict
        protocol (the document and its duration, s), specimen, record, runtime (wall and
        simulated s, peak memory bytes), loads_held, rest (CycleAnalysis), creep
        (creep_figures; when every cycle measured), run (run_offline's statistics), valid
        and invalid_reasons.
    rows : list of dict
        CycleAnalysis.cycles.
    analysis : CycleAnalysis
        The analysis (its snapshots).

    Raises
    ------
    hexabio_control.protocol.spec.ProtocolError
        When the protocol is invalid or the rig cannot run it.
    hexabio_sim.specimens.base.SpecimenError
        When the specimen file is invalid.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.load_trials import INTERLOCK_MARGIN
    from hexabio_bringup.offline import OfflineConfig, run_offline
    from hexabio_control.joint_load import JointLoadParams, load_protocol_from_dict
    from hexabio_kinematics import default_rig
    from hexabio_sim.params import load_sim_params, with_specimen_load_limits
    from hexabio_sim.specimens import load_specimen
    from hexabio_sim.specimens.spine import disc_creep_spine_path

    doc = disc_protocol_dict(args.cycles, args.frequency, args.trough, args.peak, args.moment,
                             args.rest, args.rest_load, args.reload_cycles)
    lp = load_protocol_from_dict(doc, 'disc_cycles')
    rig = default_rig()
    spec_path = Path(args.specimen) if args.specimen else disc_creep_spine_path()
    specimen = load_specimen(rig, spec_path)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / 'protocol.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))
    shutil.copyfile(spec_path, out / 'specimen.yaml')
    params = JointLoadParams()
    settle = 0.5
    cfg = dict(rig=rig, specimen=specimen, joint_load=params, settle_time=settle,
               sim_params=with_specimen_load_limits(
                   load_sim_params(), INTERLOCK_MARGIN * np.asarray(params.load_limit)),
               flush_rows=FLUSH_ROWS)
    if args.record == 'split':
        cfg['split_bytes'] = int(args.split_size * 2**20)
    elif args.record == 'analysed-cycles':
        cfg['record_windows'] = recording_windows(lp, settle, args.analysed_cycles)
        cfg['record_between'] = args.between
    snapshots = [('loading', c) for c in sorted(set(args.analysed_cycles) | {args.cycles})
                 if c <= args.cycles] + ([('reload', 1)] if args.reload_cycles else [])
    analysis = CycleAnalysis(lp, settle, rig, snapshots)
    meta = {'trial_id': uuid.uuid4().hex[:12], 'protocol': lp.name,
            'protocol_source': 'hexabio study disc-cycles', 'controller': 'adaptive',
            'specimen': specimen.name, 'specimen_source': str(spec_path),
            'joint_load_params': params.model_dump_json(), 'mode': 'offline',
            'record': args.record, 'study': 'disc-cycles',
            'started': time.strftime('%Y-%m-%dT%H:%M:%S%z')}
    offline_cfg = OfflineConfig(**cfg)
    wall0 = time.perf_counter()
    stats = run_offline(offline_cfg, lp, out / 'bag', meta,
                        progress_bar(args.quiet), observe=analysis)
    runtime = time.perf_counter() - wall0
    if not args.quiet:
        print(file=sys.stderr)
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    rows = analysis.cycles()
    bag_bytes = sum(p.stat().st_size for p in (out / 'bag').glob('*.mcap'))
    summary = {
        'protocol': {**doc, 'duration': lp.duration},
        'specimen': specimen.name, 'specimen_source': str(spec_path),
        'record': {'mode': args.record, 'analysed_cycles': args.analysed_cycles,
                   'between': args.between if args.record == 'analysed-cycles' else None,
                   'split_size_mib': args.split_size if args.record == 'split' else None,
                   'recorded_cycles': stats.get('recorded_cycles'),
                   'bag_files': stats.get('bag_files'), 'bag_bytes': bag_bytes},
        'runtime': {'wall': runtime, 'simulated': stats['sim_time'],
                    'realtime_factor': stats['sim_time'] / runtime,
                    'peak_memory_bytes': peak_rss},
        'loads_held': analysis.loads_held(),
        'rest': analysis.rest_lengthening(),
    }
    complete = stats['cycles'] >= StepClock.from_rate(offline_cfg.servo.rate).steps(
        settle + lp.duration)
    empty = [f'{r["phase"]} {r["cycle"]}' for r in rows
             if not (r['samples_peak'] and r['samples_trough'])]
    expected_cycles = args.cycles + args.reload_cycles
    if complete and len(rows) < expected_cycles:
        empty.append(f'{expected_cycles - len(rows)} cycles never reached')
    if rows and any(r['phase'] == 'loading' for r in rows) and not empty:
        summary['creep'] = creep_figures(rows)
    report = {'aborts': ([stats['load_control_abort_reason']]
                         if stats.get('load_control_aborted') else []),
              'complete': complete, 'analysed_window': [0.0, settle + lp.duration],
              'run': {**stats, 'clock': 'offline'}}
    reasons = validity.load_trial_validity(report)
    if empty:
        reasons.append(f'nothing measured at the peak or trough of {len(empty)} cycles '
                       f'({", ".join(empty[:5])}{" ..." if len(empty) > 5 else ""})')
    summary['run'] = stats
    validity.mark(summary, reasons)
    return summary, rows, analysis


def write_outputs(out: Path, summary: dict, rows: list[dict], analysis) -> None:
    """Write disc_cycles.json, disc_cycles.csv and, with rows, creep.png and displacement.png.

    Parameters
    ----------
    out : Path
        The output directory.
    summary : dict
        run_study's summary (disc_cycles.json gets it and the rows under 'cycles').
    rows : list of dict
        The cycle rows (disc_cycles.csv: one row per cycle).
    analysis : CycleAnalysis
        Its snapshots (displacement.png's loops).
    """
    # the figures' module loads matplotlib (~0.5 s): on use
    from hexabio_studies.disc_plots import plot_creep, plot_displacement
    (out / 'disc_cycles.json').write_text(json.dumps(
        {**summary, 'cycles': rows}, indent=2, default=_json_default))
    with (out / 'disc_cycles.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ['phase', 'cycle'])
        w.writeheader()
        w.writerows(rows)
    if rows:
        plot_creep(out / 'creep.png', rows, summary.get('creep'))
        plot_displacement(out / 'displacement.png', rows, analysis.snapshots)


def _json_default(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


def summary_lines(summary: dict) -> list[str]:
    """The terminal summary: protocol, creep, recovery, loads held, runtime (mm, N, N*m).

    Parameters
    ----------
    summary : dict
        run_study's summary.

    Returns
    -------
    list of str
        The lines.
    """
    p = summary['protocol']
    loading = p['phases'][0]['axes']
    lines = [f'disc-cycles: {p["phases"][0]["cycles"]} cycles at '
             f'{loading["z"]["frequency"]:g} Hz, compression {p["follower_load"]:g}-'
             f'{p["follower_load"] - loading["z"]["amplitude"]:g} N, flexion 0-'
             f'{loading.get("ry", {}).get("amplitude", 0.0):g} N*m; {summary["specimen"]}']
    creep = summary.get('creep')
    if creep:
        at = ', '.join(f'{n}: {1e3 * v["peak"]:.3f} mm' for n, v in creep['at_cycle'].items())
        lines.append(f'creep at peak load (shortening since cycle 1) after cycle {at}')
        last = creep['last']
        lines.append(f'  at trough load after cycle {creep["cycles"]}: '
                     f'{1e3 * last["trough"]:.3f} mm; truth {1e3 * last["peak_true"]:.3f} / '
                     f'{1e3 * last["trough_true"]:.3f} mm')
        rec = creep.get('recovery')
        if rec:
            lines.append(f'recovery after the rest: {100 * rec["recovered_fraction"]:.1f} % '
                         f'of {1e3 * rec["creep_before_rest"]:.3f} mm (residual '
                         f'{1e3 * rec["residual_creep"]:.3f} mm at the first reload peak)')
    rest = summary.get('rest')
    if rest:
        lines.append(f'  during the rest the disc regained {1e3 * rest["lengthening"]:.3f} mm')
    held = summary['loads_held']
    rms, peak = held['rms_error'], held['max_error']
    lines.append(f'loads held (RMS / peak error): z {rms[2]:.2f} / {peak[2]:.2f} N, ry '
                 f'{rms[4]:.4f} / {peak[4]:.4f} N*m; off-axis x, y {max(rms[0], rms[1]):.2f} N,'
                 f' rx, rz {max(rms[3], rms[5]):.4f} N*m RMS')
    run, rec = summary['runtime'], summary['record']
    lines.append(f'runtime {run["wall"]:.0f} s for {run["simulated"]:.0f} s simulated '
                 f'({run["realtime_factor"]:.1f}x real time), peak memory '
                 f'{run["peak_memory_bytes"] / 2**20:.0f} MiB; bag {rec["bag_bytes"] / 2**20:.0f}'
                 f' MiB in {rec["bag_files"]} file(s), {rec["mode"]}')
    return lines


# -- the command -----------------------------------------------------------------------------
def _cycle_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected comma-separated cycle numbers, got '
                                         f'{text!r}') from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f'cycle numbers must be >= 1, got {text!r}')
    return values


def build_parser() -> argparse.ArgumentParser:
    """The ``hexabio study disc-cycles`` parser (the options of the module docstring).

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    p = argparse.ArgumentParser(
        prog='hexabio study disc-cycles',
        description='Repetitive loading of a lumbar disc (thesis 6.3.2, Figs 6.5, 6.6): creep '
                    'and recovery under a long cyclic compression + flexion protocol.',
        epilog='Exit status: 0 for a valid trial; 1 when it is not (the reasons last); 2 for '
               'bad arguments or an --out that already has results.')
    p.add_argument('--out', required=True, type=Path, help='output directory (new or empty)')
    p.add_argument('--cycles', type=int, default=1000, help='loading cycles (default 1000)')
    p.add_argument('--frequency', type=float, default=1.0, help='Hz (default 1)')
    p.add_argument('--trough', type=float, default=300.0,
                   help='compression at the trough, N (default 300)')
    p.add_argument('--peak', type=float, default=1000.0,
                   help='compression at the peak, N (default 1000)')
    p.add_argument('--moment', type=float, default=5.0,
                   help='flexion moment at the peak, N*m (default 5; 0: none)')
    p.add_argument('--rest', type=float, default=None,
                   help='rest after the loading, s (default: as long as the loading; 0: none)')
    p.add_argument('--rest-load', type=float, default=50.0,
                   help='compression during the rest, N (default 50)')
    p.add_argument('--reload-cycles', type=int, default=3,
                   help='cycles after the rest, which measure the recovery (default 3)')
    p.add_argument('--specimen', help='spine specimen YAML (default: the shipped '
                                      'spine_fsu_disc_creep.yaml)')
    p.add_argument('--record', choices=RECORD_MODES, default='analysed-cycles',
                   help='full: every cycle in one file; split: every cycle, a new file every '
                        '--split-size MiB; analysed-cycles (default): every cycle only in '
                        'the --analysed-cycles, the last, the rest and the reload')
    p.add_argument('--analysed-cycles', type=_cycle_list, default=[1, 10, 100, 1000],
                   help='loading cycles recorded in full and plotted (default 1,10,100,1000; '
                        'the last is always added)')
    p.add_argument('--between', type=int, default=50,
                   help='analysed-cycles: one cycle in N recorded between them (default 50; '
                        '0: none)')
    p.add_argument('--split-size', type=float, default=256.0,
                   help='split: MiB per bag file (default 256)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    return p


def main(argv: list[str] | None = None) -> int:
    """``hexabio study disc-cycles``: run the trial, write DIR and print the summary.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio study disc-cycles`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0 for a valid trial, 1 when it is not (the reasons last on stderr), 2 when --out
        already has results or the protocol or specimen is invalid.

    Raises
    ------
    SystemExit
        With 2 from argparse for bad arguments.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    if args.between < 0:
        parser.error(f'--between must be >= 0, got {args.between}')
    if not (math.isfinite(args.split_size) and args.split_size > 0):
        parser.error(f'--split-size must be a positive number of MiB, got {args.split_size}')
    try:
        disc_protocol_dict(args.cycles, args.frequency, args.trough, args.peak, args.moment,
                           args.rest, args.rest_load, args.reload_cycles)
    except ValueError as err:
        parser.error(str(err))
    if args.out.exists() and any(args.out.iterdir()):
        print(f'{prog}: {args.out} already has results: choose another --out', file=sys.stderr)
        return 2
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.protocol.spec import ProtocolError
    from hexabio_sim.specimens.base import SpecimenError
    try:
        summary, rows, analysis = run_study(args)
    except (ProtocolError, SpecimenError) as err:
        print(f'{prog}: {err}', file=sys.stderr)
        return 2
    write_outputs(args.out, summary, rows, analysis)
    print('\n'.join(summary_lines(summary)))
    print(f'wrote {args.out}/disc_cycles.json, disc_cycles.csv, creep.png, displacement.png')
    return validity.exit_status(prog, {'disc-cycles': summary['invalid_reasons']})


if __name__ == '__main__':
    sys.exit(main())
