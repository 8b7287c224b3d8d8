"""``hexabio spec --rig FILE --out DIR``: a rig file's specification sheet (thesis ch. 6.2.3).

Every figure is computed from the rig file, the simulation parameters and trials on the
simulated rig; nothing is entered by hand. The sheet (Table 6.1's rows and more):

- workspace: each DOF's reach from home in both directions, the limit that binds it (either
  leg set's stroke or joints, distance to singularity, the redundant leg), the translation
  range at +-``--tilt`` about x and y, the rotation range at +-``--offset`` along x, y, z,
  and two slices (x-y, rx-ry) as a plot (hexabio_kinematics.workspace);
- load capacity per DOF at the COR: the legs' force limit, backlash-free without preload,
  backlash-free with the redundant leg, the load cell's full scale; at home and the worst
  over reachable poses sampled in the DOF ranges (hexabio_preload.capacity);
- stiffness at the COR, collocated and non-collocated (hexabio_kinematics.stiffness);
- accuracy (Table 6.1): RMS and peak error per axis on a ``--amplitude`` mm / deg sinusoid,
  one axis at a time, with the shipped controller in lockstep (``--mode``), as the rig
  measures it (sensing frame) and against the simulation's truth;
- verification (Table 6.2): ramp-and-hold set points per axis on a linear verification
  specimen; per set point the commanded displacement, the reference's (the simulation's
  truth, standing for the accredited facility's instruments), the error and its expanded
  uncertainty (k = 2: the hold's batch-means scatter and the reference instrument's stated
  uncertainty); the same for the load the rig's load cell reads against the reference load
  (the specimen model at the true pose);
- load-cell noise (Fig 6.2): the Welch spectrum of every channel at rest with the rig
  holding home, resampled to ``--fs`` (50 Hz), ``--nfft`` 512 points, Hann, 0.75 overlap, in
  dB re 1 unit^2/Hz, for the conditions chosen (``holding``: the drives' position loops;
  ``braked``: the legs braked, no loop; ``preload``: holding with the redundant leg's force
  control; ``filtered``: holding, through the joint load controller's load filter), and
  the RMS noise per channel;
- output: DIR/spec.json, spec.txt (also printed), spec.html (one page: tables and plots),
  workspace.png, noise.png, and each trial's bag and report under DIR/trials/.

Exit status: 0 when every trial of the sheet is valid; 1 when one is not (its reasons on
the last lines; the sheet is still written, its figures marked); 2 for bad arguments.
"""
from __future__ import annotations

import argparse
import base64
from fractions import Fraction
import html
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np
from scipy import signal
import yaml

from hexabio_bringup.record.bag import read_series
from hexabio_bringup.report import validity
from hexabio_core.streams import NS, TOPICS

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
CHANNELS = ('Fx', 'Fy', 'Fz', 'Tx', 'Ty', 'Tz')
CHANNEL_UNITS = ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')
NOISE_CONDITIONS = ('holding', 'braked', 'preload', 'filtered')
# display: mm and deg for motions; N/um and N*m/deg for stiffness
_MOTION = np.array([1e3] * 3 + [180 / math.pi] * 3)
_MOTION_UNIT = ('mm',) * 3 + ('deg',) * 3
_LOAD_UNIT = ('N',) * 3 + ('N*m',) * 3
_STIFF = np.array([1e-6] * 3 + [math.pi / 180] * 3)
_STIFF_UNIT = ('N/um',) * 3 + ('N*m/deg',) * 3


class SpecError(ValueError):
    """The sheet cannot be made as asked (the message says why)."""


# -- the load-cell noise spectrum (pure) -------------------------------------------------------

def resample(x: np.ndarray, fs_in: float, fs_out: float) -> np.ndarray:
    """Resample a signal with an anti-aliasing polyphase filter (scipy.signal.resample_poly).

    Parameters
    ----------
    x : (N, ...) ndarray
        The samples, along the first axis.
    fs_in, fs_out : float
        The rates in and out, Hz; their ratio must be a fraction of denominator <= 10000 to
        1e-9.

    Returns
    -------
    ndarray
        x at fs_out (x itself, as float, when the rates are equal).

    Raises
    ------
    SpecError
        When the ratio is not such a fraction.
    """
    if fs_out == fs_in:
        return np.asarray(x, dtype=float)
    r = Fraction(fs_out / fs_in).limit_denominator(10000)
    if abs(float(r) - fs_out / fs_in) > 1e-9 * fs_out / fs_in:
        raise SpecError(f'cannot resample {fs_in:g} Hz to {fs_out:g} Hz (not a simple ratio)')
    return signal.resample_poly(np.asarray(x, dtype=float), r.numerator, r.denominator, axis=0)


def noise_spectrum(x: np.ndarray, fs: float, nfft: int = 512, window: str = 'hann',
                   overlap: float = 0.75) -> dict[str, np.ndarray]:
    """Welch power spectral density of each column of x sampled at fs.

    Parameters
    ----------
    x : (N, k) or (N,) ndarray
        The samples, at least nfft.
    fs : float
        The sample rate, Hz.
    nfft : int, optional
        Points per segment (and of the FFT).
    window : str, optional
        The window, a scipy.signal name.
    overlap : float, optional
        The segments' overlap, in [0, 1).

    Returns
    -------
    dict of str to ndarray
        f (M,) Hz; psd (M, k) unit^2/Hz (one-sided, mean removed per segment); db (M, k) =
        10 log10(psd / 1 unit^2/Hz); rms (k,) = sqrt of the PSD's integral (the noise's
        standard deviation within 0 .. fs / 2).

    Raises
    ------
    SpecError
        When overlap is outside [0, 1) or x has fewer than nfft samples.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if not 0.0 <= overlap < 1.0:
        raise SpecError(f'overlap must be in [0, 1), got {overlap!r}')
    if len(x) < nfft:
        raise SpecError(f'{len(x)} samples at {fs:g} Hz: the spectrum needs at least '
                        f'nfft = {nfft} ({nfft / fs:.1f} s); lengthen --noise-duration')
    f, psd = signal.welch(x, fs=fs, window=window, nperseg=nfft, noverlap=int(overlap * nfft),
                          nfft=nfft, detrend='constant', scaling='density', axis=0)
    with np.errstate(divide='ignore'):
        db = 10.0 * np.log10(psd)
    rms = np.sqrt(np.trapezoid(psd, f, axis=0))
    return {'f': f, 'psd': psd, 'db': db, 'rms': rms}


def batch_mean(x: np.ndarray, batches: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The mean of x and its standard uncertainty by batch means.

    The uncertainty is the spread of ``batches`` consecutive batch means / sqrt(batches),
    robust to the samples' correlation (noise filtered by the cell, the loop's motion).

    Parameters
    ----------
    x : (N, k) ndarray
        The samples.
    batches : int, optional
        The number of batches (the samples beyond batches * (N // batches) are in the mean
        only).

    Returns
    -------
    mean : (k,) ndarray
        The mean of all samples.
    u : (k,) ndarray
        The standard uncertainty of the mean.

    Raises
    ------
    SpecError
        When a batch would have fewer than 2 samples.
    """
    x = np.asarray(x, dtype=float)
    n = len(x) // batches
    if n < 2:
        raise SpecError(f'{len(x)} samples cannot make {batches} batches')
    means = x[:n * batches].reshape(batches, n, -1).mean(axis=1)
    return x.mean(axis=0), means.std(axis=0, ddof=1) / math.sqrt(batches)


# -- protocols the sheet runs -------------------------------------------------------------------

def accuracy_protocol(amplitude: tuple[float, float], frequency: float, cycles: int) -> dict:
    """Table 6.1's test protocol: a sinusoid on each axis in turn.

    Each phase is a lead-in cycle (its start is a velocity step, not tracking), then
    ``cycles`` analysed, with 0.5 s pauses either side.

    Parameters
    ----------
    amplitude : (float, float)
        The translations' amplitude, m, and the rotations', rad.
    frequency : float
        Hz.
    cycles : int
        Analysed cycles per axis.

    Returns
    -------
    dict
        The position protocol document (without schema_version), phases sine_<axis>.
    """
    phases = [{'name': f'sine_{a}', 'pause_before': 0.5, 'pause_after': 0.5, 'cycles': cycles,
               'axes': {a: {'waveform': 'sine', 'frequency': frequency,
                            'amplitude': amplitude[0] if i < 3 else amplitude[1]}}}
              for i, a in enumerate(AXES)]
    return {'name': 'spec_accuracy', 'description': 'hexabio spec: Table 6.1 accuracy sinusoids',
            'move_time': 1.0, 'preconditioning_cycles': 1, 'phases': phases}


VERIFY_RAMP, VERIFY_HOLD, VERIFY_REST, VERIFY_WINDOW = 0.5, 1.5, 0.25, 1.0  # s


def verification_points(points: list[float]) -> list[tuple[int, float]]:
    """The verification set points: each value of points with both signs, on each axis.

    Parameters
    ----------
    points : list of float
        The set points' sizes, mm for x, y, z and deg for rx, ry, rz.

    Returns
    -------
    list of (int, float)
        (axis index, offset m or rad) per set point, axis by axis, - before +.
    """
    out = []
    for i in range(6):
        for p in points:
            for sign in (-1.0, 1.0):
                out.append((i, float(sign * p / _MOTION[i])))
    return out


def verification_protocol(points: list[tuple[int, float]]) -> dict:
    """Table 6.2's protocol: ramp to each set point, hold, ramp back.

    Each set point ramps in VERIFY_RAMP s, holds VERIFY_HOLD s (its last VERIFY_WINDOW s
    analysed) and rests VERIFY_REST s.

    Parameters
    ----------
    points : list of (int, float)
        verification_points' (axis index, offset m or rad).

    Returns
    -------
    dict
        The position protocol document (without schema_version), one phase per set point.
    """
    phases = [{'name': f'verify_{AXES[i]}_{k}', 'cycles': 1,
               'axes': {AXES[i]: {'waveform': 'ramp_hold', 'amplitude': q,
                                  'ramp_time': VERIFY_RAMP, 'hold_time': VERIFY_HOLD,
                                  'rest_time': VERIFY_REST}}}
              for k, (i, q) in enumerate(points)]
    return {'name': 'spec_verification', 'description': 'hexabio spec: Table 6.2 set points',
            'move_time': 0.0, 'phases': phases}


def hold_protocol(duration: float) -> dict:
    """The noise records' protocol: holding home for duration.

    Parameters
    ----------
    duration : float
        s.

    Returns
    -------
    dict
        The position protocol document (without schema_version): one hold phase.
    """
    return {'name': 'spec_noise_hold', 'description': 'hexabio spec: at rest, holding home',
            'move_time': 0.0, 'phases': [{'name': 'hold', 'cycles': 1, 'axes': {
                'z': {'waveform': 'hold', 'amplitude': 0.0, 'duration': duration}}}]}


# -- the sheet ----------------------------------------------------------------------------------

class Sheet:
    """Computes the sheet's sections for one rig; trials go to out/trials.

    Parameters
    ----------
    args : argparse.Namespace
        build_parser's arguments, checked (_check).

    Attributes
    ----------
    args : argparse.Namespace
        As given.
    rig : hexabio_kinematics.rig.Rig
        The rig of --rig (default: the shipped default rig).
    sim_params : hexabio_sim.params.SimParams
        The simulation parameters of --sim-params (default: the shipped ones).
    specimen_file : Path or None
        --specimen.
    specimen : hexabio_sim.specimens.base.Specimen
        The trials' specimen (default: the shipped linear specimen).
    out : Path
        The output directory.
    invalid : dict of str to list of str
        Per trial that was not valid, its reasons.
    timing : dict of str to float
        Per trial (and the braked record), its wall time, s.

    Raises
    ------
    hexabio_kinematics.rig.RigError
        When the rig file is invalid.
    hexabio_sim.params.SimParamsError
        When the simulation parameter file cannot be read or is malformed.
    hexabio_sim.specimens.base.SpecimenError
        When the specimen file is invalid.
    """

    def __init__(self, args):
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        import hexabio_kinematics as hk
        from hexabio_sim.params import load_sim_params
        from hexabio_sim.specimens import load_specimen
        self.args = args
        self.rig = hk.load_rig(args.rig) if args.rig else hk.default_rig()
        self.sim_params = load_sim_params(args.sim_params)
        self.specimen_file = args.specimen
        self.specimen = load_specimen(self.rig, args.specimen)
        self.out = args.out
        self.invalid: dict[str, list[str]] = {}
        self.timing: dict[str, float] = {}

    # workspace --------------------------------------------------------------------------------
    def workspace(self) -> dict[str, Any]:
        """The workspace section: each DOF's reach from home and the combined ranges.

        Also keeps the x-y and rx-ry slices for workspace.png.

        Returns
        -------
        dict
            from_home: per DOF and direction, its travel (m or rad, from home at the COR)
            and the binding limits; translation_at_tilt (tilt_rad, ranges) and
            rotation_at_offset (offset_m, ranges): the translation ranges at +- --tilt of
            rx and ry, the rotation ranges at +- --offset along x, y and z; limits: the
            legs' strokes (m) and joint angles (rad), the redundant leg's stroke (m) and the
            largest condition number.
        """
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_kinematics import workspace as ws
        rig, a = self.rig, self.args
        ranges = ws.dof_ranges(rig)
        tilt, offset = math.radians(a.tilt), a.offset * 1e-3

        def rows(r):
            return {ax: {d: {'travel': e.travel, 'binding': list(e.binding)}
                         for d, e in v.items() if isinstance(e, ws.Extent)}
                    for ax, v in r.items()}
        u, v, code, families = ws.slice_grid(rig, (0, 1), (ranges['x']['positive'].travel * 1.3,
                                                           ranges['y']['positive'].travel * 1.3))
        ur, vr, coder, _ = ws.slice_grid(rig, (3, 4), (ranges['rx']['positive'].travel * 1.3,
                                                       ranges['ry']['positive'].travel * 1.3))
        self._slices = ((u, v, code), (ur, vr, coder), families)
        return {
            'from_home': rows(ranges),
            'translation_at_tilt': {'tilt_rad': tilt, 'ranges': rows(
                ws.combined_ranges(rig, (0, 1, 2), (3, 4), tilt))},
            'rotation_at_offset': {'offset_m': offset, 'ranges': rows(
                ws.combined_ranges(rig, (3, 4, 5), (0, 1, 2), offset))},
            'limits': {'actuator_stroke_m': list(rig.stroke('actuator')),
                       'sensing_stroke_m': list(rig.stroke('sensing')),
                       'actuator_max_joint_angle_rad': list(rig.max_joint_angle('actuator')),
                       'sensing_max_joint_angle_rad': list(rig.max_joint_angle('sensing')),
                       'redundant_stroke_m': (None if rig.redundant_leg is None
                                              else list(rig.redundant_leg.stroke)),
                       'max_condition_number': rig.max_condition_number},
        }

    # load capacity ----------------------------------------------------------------------------
    def capacity(self, ranges: dict) -> dict[str, Any]:
        """The load capacity section: per DOF at the COR, at home and the worst over poses.

        The poses are drawn uniformly (seed --seed) in --capacity-span of the DOF ranges'
        box, the reachable ones kept, at most --capacity-poses.

        Parameters
        ----------
        ranges : dict
            workspace()['from_home'].

        Returns
        -------
        dict
            max_leg_force_N, preload_margin_N, redundant_force_limits_N (or None),
            load_cell_full_scale (N, N*m); home: per DOF, direction and kind of
            hexabio_preload.capacity.KINDS its load (N or N*m on the specimen) and binding
            limit; over_workspace: the same at the worst pose, with at_offset (m, rad) and
            share_of_poses_carrying (the share of poses where it carries a load), None
            where no pose gives one; workspace_poses, workspace_span.
        """
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_kinematics import workspace as ws
        from hexabio_preload.capacity import KINDS, LoadCapacity
        from hexabio_preload.dynamics import PayloadParams
        from hexabio_preload.optimizer import PreloadParams
        p = self.sim_params
        payload = PayloadParams(mass=p.platform.mass, com=tuple(p.platform.com),
                                inertia_diagonal=tuple(p.platform.inertia_diagonal),
                                gravity=tuple(p.physics.gravity))
        cap = LoadCapacity(self.rig, p.limits.max_leg_force, PreloadParams().margin,
                           p.load_cell.full_scale, payload)

        def plain(c):
            return {ax: {d: {k: {'load': x.load, 'binding': x.binding} for k, x in row.items()}
                         for d, row in v.items()} for ax, v in c.items()}
        home = cap.capacities(self.rig.T_home)
        # reachable poses sampled in the box of the DOF ranges (seeded)
        rng = np.random.default_rng(self.args.seed)
        lo = np.array([-ranges[a]['negative']['travel'] for a in AXES])
        hi = np.array([ranges[a]['positive']['travel'] for a in AXES])
        span = self.args.capacity_span
        Q = rng.uniform(lo, hi, size=(20 * self.args.capacity_poses, 6)) * span
        Q = Q[ws.reachable(self.rig, Q)][:self.args.capacity_poses]
        worst: dict = {}
        carried: dict = {}  # poses at which the kind carries a load (> 0) in the direction
        for q, T in zip(Q, ws.platform_poses(self.rig, Q)):
            c = cap.capacities(T)
            for ax in AXES:
                for d in ('negative', 'positive'):
                    for k in KINDS:
                        x = c[ax][d].get(k)
                        if x is None or not np.isfinite(x.load):
                            continue
                        key = (ax, d, k)
                        carried[key] = carried.get(key, 0) + (x.load > 0.0)
                        if key not in worst or x.load < worst[key][0]:
                            worst[key] = (x.load, x.binding, q.tolist())
        over = {ax: {d: {k: ({'load': worst[(ax, d, k)][0], 'binding': worst[(ax, d, k)][1],
                              'at_offset': worst[(ax, d, k)][2],
                              'share_of_poses_carrying': carried[(ax, d, k)] / len(Q)}
                             if (ax, d, k) in worst else None) for k in KINDS}
                     for d in ('negative', 'positive')}
                for ax in AXES}
        return {'max_leg_force_N': p.limits.max_leg_force,
                'preload_margin_N': PreloadParams().margin,
                'redundant_force_limits_N': (None if self.rig.redundant_leg is None
                                             else list(self.rig.redundant_leg.force_limits)),
                'load_cell_full_scale': list(p.load_cell.full_scale),
                'home': plain(home), 'over_workspace': over,
                'workspace_poses': int(len(Q)), 'workspace_span': self.args.capacity_span}

    # stiffness --------------------------------------------------------------------------------
    def stiffness(self) -> dict[str, Any]:
        """The stiffness section: the directional stiffness at the COR at home.

        Returns
        -------
        dict
            Per design (collocated, non_collocated), per DOF its 1 / C_ii, N/m or N*m/rad.
        """
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_kinematics.stiffness import axis_stiffness, DESIGNS, system_compliance
        return {d: dict(zip(AXES, axis_stiffness(system_compliance(
            self.rig, self.rig.T_home, d)).tolist())) for d in DESIGNS}

    # trials -----------------------------------------------------------------------------------
    def _trial(self, name: str, protocol: dict, extra: list[str] = ()) -> dict:
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_bringup.trial import run_trial
        out = self.out / 'trials' / name
        out.mkdir(parents=True, exist_ok=True)
        path = out / 'protocol.yaml'
        path.write_text(yaml.safe_dump({'schema_version': 1, **protocol}, sort_keys=False))
        argv = ['--protocol', str(path), '--out', str(out), '--controller',
                self.args.controller, '--quiet', *extra]
        if self.args.rig:
            argv += ['--rig', str(self.args.rig)]
        if self.args.sim_params:
            argv += ['--sim-params', str(self.args.sim_params)]
        argv += ['--offline'] if self.args.mode == 'offline' else ['--clock', 'lockstep']
        t0 = time.monotonic()
        print(f'  {name}: {self.args.mode} ...', file=sys.stderr, flush=True)
        report = run_trial(argv)
        self.timing[name] = time.monotonic() - t0
        if not report.get('valid', False):
            self.invalid[name] = list(report.get('invalid_reasons') or ['invalid'])
        return report

    def accuracy(self) -> dict[str, Any]:
        """The accuracy section (Table 6.1): the sinusoid trial's errors per axis.

        Returns
        -------
        dict
            amplitude (m, rad), frequency_hz, cycles, controller, mode, preload, valid,
            report (its path); measured and true: per axis the RMS and peak tracking error
            of its own phase, m or rad (None when missing).

        Raises
        ------
        ValueError, OSError, FileExistsError
            From the trial's inputs and output (hexabio_bringup.trial.run_trial).
        RuntimeError, TimeoutError
            When the node graph did not run the trial.
        """
        a = self.args
        amp = (a.amplitude[0] * 1e-3, math.radians(a.amplitude[1]))
        extra = ['--specimen', str(self.specimen_file)] if self.specimen_file else []
        extra += ['--preload', a.preload]
        r = self._trial('accuracy', accuracy_protocol(amp, a.frequency, a.cycles), extra)
        out = {'amplitude': list(amp), 'frequency_hz': a.frequency, 'cycles': a.cycles,
               'controller': a.controller, 'mode': a.mode, 'preload': a.preload,
               'valid': r.get('valid', False),
               'report': str(self.out / 'trials' / 'accuracy' / 'report.json')}
        for src, key in (('measured', 'phases'), ('true', 'phases_true')):
            phases = r.get(key) or {}
            out[src] = {ax: {'rms': (phases.get(f'sine_{ax}') or {}).get('rms', {}).get(ax),
                             'peak': (phases.get(f'sine_{ax}') or {}).get('peak', {}).get(ax)}
                        for ax in AXES}
        return out

    def verification(self) -> dict[str, Any]:
        """The verification section (Table 6.2): every set point against the reference.

        Per set point, over the last VERIFY_WINDOW s of its hold: the commanded offset (the
        setpoint's median), the reference's (the simulation's true COR offset) and the
        indicated (the rig's estimate), by batch means; the load the load cell indicates
        against the reference load (the specimen model at the true pose).

        Returns
        -------
        dict
            points: per set point its axis, commanded, reference, indicated, error
            (reference - commanded), indication_error (indicated - reference) and
            expanded_uncertainty (k = 2), m or rad; load_reference, load_indicated,
            load_error and load_expanded_uncertainty, N or N*m; valid, coverage_factor,
            reference_displacement_uncertainty (m, rad), reference_load_uncertainty_fraction,
            specimen, window_s and load_convention.

        Raises
        ------
        SpecError
            When a set point is outside the workspace.
        ValueError, OSError, FileExistsError
            From the trial's inputs and output (hexabio_bringup.trial.run_trial).
        RuntimeError, TimeoutError
            When the node graph did not run the trial.
        """
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_bringup.report.trial_report import cor_offsets
        from hexabio_control.protocol.files import protocol_from_dict
        from hexabio_kinematics import workspace as ws
        from hexabio_kinematics.transforms import poses_from_xyzrpy
        a = self.args
        points = verification_points(a.verify_points)
        Q = np.zeros((len(points), 6))
        for k, (i, q) in enumerate(points):
            Q[k, i] = q
        outside = [f'{AXES[i]} {q * _MOTION[i]:+g} {_MOTION_UNIT[i]}'
                   for (i, q), ok in zip(points, ws.reachable(self.rig, Q)) if not ok]
        if outside:
            raise SpecError(f'--verify-points: outside the workspace: {", ".join(outside)}')
        spec = verification_protocol(points)
        protocol = protocol_from_dict({'schema_version': 1, **spec})
        extra = ['--specimen', str(self.specimen_file)] if self.specimen_file else []
        r = self._trial('verification', spec, extra + ['--preload', a.preload])
        bag = self.out / 'trials' / 'verification' / 'bag'
        s = read_series(bag, [TOPICS['setpoint_pose'], TOPICS['specimen_pose'],
                              TOPICS['sim_specimen_pose_true'], TOPICS['specimen_wrench']])
        t0 = r['time_origin']['stamp_ns']

        def series(topic, frame='cor'):
            d = s[f'{NS}/{topic}']
            return (d['stamp_ns'] - t0) * 1e-9, cor_offsets(self.rig, d['xyzrpy'], frame), d
        t_cmd, q_cmd, _ = series('setpoint/pose', 'platform')
        t_ind, q_ind, _ = series('specimen/pose')
        t_ref, q_ref, d_ref = series('sim/specimen_pose_true')
        w = s[TOPICS['specimen_wrench']]
        t_w = (w['stamp_ns'] - t0) * 1e-9
        u_disp = np.array(a.reference_displacement_uncertainty)
        u_disp = np.r_[[u_disp[0] * 1e-6] * 3, [math.radians(u_disp[1])] * 3]
        u_load = a.reference_load_uncertainty / 100.0
        rows = []
        for (i, q), ph in zip(points, protocol.phases):
            t_end = ph.motion_start + VERIFY_RAMP + VERIFY_HOLD
            t_beg = t_end - VERIFY_WINDOW

            def win(t):
                return (t >= t_beg) & (t < t_end)
            cmd = float(np.median(q_cmd[win(t_cmd), i]))
            ref, u_ref_a = batch_mean(q_ref[win(t_ref)][:, [i]])
            ind, u_ind_a = batch_mean(q_ind[win(t_ind)][:, [i]])
            load_ind, u_li = batch_mean(w['wrench'][win(t_w)][:, [i]])
            # the reference load: the specimen model at the true pose, in the window only
            w_ref = np.array([self.specimen.wrench(T, np.zeros(6))
                              for T in poses_from_xyzrpy(d_ref['xyzrpy'][win(t_ref)])])
            load_ref, u_lr = batch_mean(w_ref[:, [i]])
            err = ref[0] - cmd
            U = 2.0 * math.hypot(u_ref_a[0], u_disp[i])
            U_load = 2.0 * math.sqrt(u_li[0] ** 2 + u_lr[0] ** 2
                                     + (u_load * load_ref[0]) ** 2)
            rows.append({'axis': AXES[i], 'commanded': cmd, 'reference': float(ref[0]),
                         'indicated': float(ind[0]), 'error': float(err),
                         'indication_error': float(ind[0] - ref[0]),
                         'expanded_uncertainty': U,
                         'load_reference': float(load_ref[0]),
                         'load_indicated': float(load_ind[0]),
                         'load_error': float(load_ind[0] - load_ref[0]),
                         'load_expanded_uncertainty': U_load})
        return {'points': rows, 'valid': r.get('valid', False), 'coverage_factor': 2.0,
                'reference_displacement_uncertainty': u_disp.tolist(),
                'reference_load_uncertainty_fraction': u_load,
                'specimen': self.specimen.name, 'window_s': VERIFY_WINDOW,
                'load_convention': "the specimen's wrench on the platform at the COR"}

    # noise ------------------------------------------------------------------------------------
    def _braked_wrench(self, duration: float) -> tuple[np.ndarray, float]:
        """The load cell at rest with the legs braked: samples (N, 6) and their rate, Hz.

        The simulated rig alone, every cycle a MODE_HOLD command (no loop runs); the first
        --settle s are dropped.
        """
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_core.hardware import LegCommand, MODE_HOLD
        from hexabio_sim.sim_rig import SimRig
        sim = SimRig(self.rig, self.sim_params, self.specimen)
        sim.configure()
        rate = self.sim_params.load_cell.sample_rate
        dt = 1.0 / rate
        n = int(round((self.args.settle + duration) * rate))
        zeros = np.zeros(6)
        w = np.empty((n, 6))
        t0 = time.monotonic()
        for k in range(n):
            t = k * dt
            w[k] = sim.read(t, dt).wrench_load_cell
            sim.write(t, dt, LegCommand(stamp=t, mode=MODE_HOLD, length=zeros,
                                        velocity=zeros, force=zeros))
        self.timing['noise_braked'] = time.monotonic() - t0
        return w[int(round(self.args.settle * rate)):], rate

    def _holding_wrench(self, name: str, preload: str) -> tuple[np.ndarray, float, dict]:
        extra = ['--preload', preload, '--settle', str(self.args.settle)]
        if self.specimen_file:
            extra += ['--specimen', str(self.specimen_file)]
        r = self._trial(name, hold_protocol(self.args.noise_duration), extra)
        d = read_series(self.out / 'trials' / name / 'bag',
                        [TOPICS['load_cell_wrench']])[TOPICS['load_cell_wrench']]
        t = (d['stamp_ns'] - r['time_origin']['stamp_ns']) * 1e-9
        keep = t >= 0.0
        period = np.median(np.diff(d['stamp_ns'])) * 1e-9
        return d['wrench'][keep], 1.0 / period, r

    def noise(self) -> dict[str, Any]:
        """The load-cell noise section (Fig 6.2): per condition the spectrum and RMS noise.

        Every condition's record is resampled to --fs and its Welch spectrum taken
        (noise_spectrum); 'filtered' is the holding record at the joint load controller's
        rate through its load filter.

        Returns
        -------
        dict
            settings (fs_hz, nfft, window, overlap, duration_s, psd_units), channels,
            units and, per condition, rms per channel (N, N*m), std_at_source_rate,
            source_rate_hz, samples, mean_db (over the bins above 0 Hz), f_hz and db (per
            channel, dB re 1 unit^2/Hz).

        Raises
        ------
        SpecError
            When the condition 'preload' is asked of a rig without a redundant leg, or a
            record is too short for the spectrum.
        ValueError, OSError, FileExistsError
            From the trials' inputs and output (hexabio_bringup.trial.run_trial).
        RuntimeError, TimeoutError
            When the node graph did not run a trial.
        """
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_control.joint_load import JointLoadParams
        a = self.args
        raw: dict[str, tuple[np.ndarray, float]] = {}
        for c in a.noise_conditions:
            if c == 'braked':
                raw[c] = self._braked_wrench(a.noise_duration)
            elif c == 'preload':
                if self.rig.redundant_leg is None:
                    raise SpecError(f'--noise-conditions preload: rig {self.rig.name!r} has '
                                    'no redundant leg')
                w, fs, _ = self._holding_wrench('noise_preload', 'active')
                raw[c] = (w, fs)
            elif c in ('holding', 'filtered') and 'holding' not in raw:
                w, fs, _ = self._holding_wrench('noise_holding', 'none')
                raw['holding'] = (w, fs)
        if 'filtered' in a.noise_conditions:  # as the joint load controller sees the load
            p = JointLoadParams()
            w, fs = raw['holding']
            step = int(round(fs / p.rate))
            b, den = signal.butter(2, p.filter_cutoff, fs=p.rate)
            x = w[::step]
            raw['filtered'] = (signal.lfilter(b, den, x - x[0], axis=0) + x[0], fs / step)
        out = {'settings': {'fs_hz': a.fs, 'nfft': a.nfft, 'window': a.window,
                            'overlap': a.overlap, 'duration_s': a.noise_duration,
                            'psd_units': 'unit^2/Hz, dB re 1 unit^2/Hz'},
               'channels': list(CHANNELS), 'units': list(CHANNEL_UNITS), 'conditions': {}}
        self._spectra = {}
        for c in a.noise_conditions:
            w, fs = raw[c]
            x = resample(w, fs, a.fs)
            sp = noise_spectrum(x, a.fs, a.nfft, a.window, a.overlap)
            self._spectra[c] = sp
            out['conditions'][c] = {
                'rms': dict(zip(CHANNELS, sp['rms'].tolist())),
                'std_at_source_rate': dict(zip(CHANNELS, np.std(w, axis=0, ddof=1).tolist())),
                'source_rate_hz': fs, 'samples': int(len(x)),
                'mean_db': dict(zip(CHANNELS, np.mean(sp['db'][1:], axis=0).tolist())),
                'f_hz': sp['f'].tolist(), 'db': sp['db'].T.tolist()}
        return out


# -- presentation -------------------------------------------------------------------------------

def _fmt(v, scale=1.0, digits=4) -> str:
    return '-' if v is None or not np.isfinite(v) else f'{v * scale:.{digits}g}'


def format_sheet(sheet: dict) -> str:
    """spec.txt: the sheet's sections as text tables, in display units.

    Motions in mm and deg, stiffness in N/um and N*m/deg, accuracy errors in um and mdeg,
    loads in N and N*m.

    Parameters
    ----------
    sheet : dict
        main's sheet: rig, rig_source, workspace and the sections computed.

    Returns
    -------
    str
        The sheet.
    """
    L = [f"hexabio specification sheet: {sheet['rig']} ({sheet['rig_source']})", '']
    ws = sheet['workspace']
    L.append('Workspace at the COR (from home, one DOF at a time): reach, binding limit')
    for i, a in enumerate(AXES):
        r = ws['from_home'][a]
        L.append(f"  {a:3s} {_fmt(-r['negative']['travel'], _MOTION[i]):>9s} .. "
                 f"{_fmt(r['positive']['travel'], _MOTION[i]):>8s} {_MOTION_UNIT[i]:3s}  "
                 f"- {(r['negative']['binding'] or ['none'])[0]}; "
                 f"+ {(r['positive']['binding'] or ['none'])[0]}")
    for key, label, idx in (('translation_at_tilt', 'translation at +-{:g} deg tilt (rx, ry)',
                             (0, 1, 2)),
                            ('rotation_at_offset', 'rotation at +-{:g} mm offset (x, y, z)',
                             (3, 4, 5))):
        c = ws[key]
        hold = math.degrees(c['tilt_rad']) if 'tilt_rad' in c else c['offset_m'] * 1e3
        L.append('  ' + label.format(round(hold, 6)) + ':')
        for i in idx:
            r = c['ranges'][AXES[i]]
            L.append(f"    {AXES[i]:3s} {_fmt(-r['negative']['travel'], _MOTION[i]):>9s} .. "
                     f"{_fmt(r['positive']['travel'], _MOTION[i]):>8s} {_MOTION_UNIT[i]}"
                     f"  ({(r['positive']['binding'] or ['none'])[0]})")
    cap = sheet.get('capacity')
    L += [''] if cap else []
    L += [] if not cap else ['Load capacity at the COR (load on the specimen, - / +): home | '
                             f"worst over {cap['workspace_poses']} reachable poses"]
    kinds = (('legs', "the legs' force limit"), ('backlash_free', 'no backlash, no preload'),
             ('backlash_free_preloaded', 'no backlash, redundant leg preloading'),
             ('load_cell', "the load cell's full scale"))
    for k, label in kinds if cap else ():
        L.append(f'  {label}:  axis  home - / +   worst - / +   (share of poses > 0)')
        for i, a in enumerate(AXES):
            h = [cap['home'][a][d].get(k) for d in ('negative', 'positive')]
            w = [cap['over_workspace'][a][d].get(k) for d in ('negative', 'positive')]
            if h[0] is None:
                continue
            share = '/'.join(f"{100 * x['share_of_poses_carrying']:.0f}%" if x else '-'
                             for x in w)
            worst = [_fmt(x and x['load'], digits=4) for x in w]
            binding = h[1]['binding'] if len(h[1]['binding']) < 40 else \
                h[1]['binding'][:37] + '...'
            L.append(f"    {a:3s} {_fmt(h[0]['load'], digits=4):>9s} / "
                     f"{_fmt(h[1]['load'], digits=4):<9s} {worst[0]:>9s} / {worst[1]:<9s} "
                     f"{_LOAD_UNIT[i]:4s} ({share})  + {binding}")
    st = sheet.get('stiffness')
    if st:
        L += ['', 'Stiffness at the COR (directional, 1/C_ii): collocated | non-collocated']
    for i, a in enumerate(AXES if st else ()):
        L.append(f"  {a:3s} {_fmt(st['collocated'][a], _STIFF[i]):>10s} | "
                 f"{_fmt(st['non_collocated'][a], _STIFF[i]):>10s} {_STIFF_UNIT[i]}")
    acc = sheet.get('accuracy')
    if acc:
        L += ['', f"Accuracy (Table 6.1): {acc['amplitude'][0] * 1e3:g} mm / "
              f"{math.degrees(acc['amplitude'][1]):g} deg sinusoid at {acc['frequency_hz']:g} Hz, "
              f"{acc['controller']}, preload {acc['preload']}, {acc['mode']}: RMS / peak, "
              'measured | true']
        for i, a in enumerate(AXES):
            m, t = acc['measured'][a], acc['true'][a]
            unit = 'um' if i < 3 else 'mdeg'
            s = 1e6 if i < 3 else 180e3 / math.pi
            L.append(f"  {a:3s} {_fmt(m['rms'], s):>8s} / {_fmt(m['peak'], s):>8s} | "
                     f"{_fmt(t['rms'], s):>8s} / {_fmt(t['peak'], s):>8s} {unit}")
    ver = sheet.get('verification')
    if ver:
        L += ['', 'Verification (Table 6.2): commanded, reference, error +- U (k=2); load '
              'indicated, reference, error +- U']
        for p in ver['points']:
            i = AXES.index(p['axis'])
            L.append(f"  {p['axis']:3s} {p['commanded'] * _MOTION[i]:+8.3f} "
                     f"{p['reference'] * _MOTION[i]:+9.4f} {_MOTION_UNIT[i]:3s} "
                     f"{p['error'] * _MOTION[i] * 1e3:+8.2f} +- "
                     f"{p['expanded_uncertainty'] * _MOTION[i] * 1e3:.2f} "
                     f"{'um' if i < 3 else 'mdeg':4s}  "
                     f"{p['load_indicated']:+10.3f} {p['load_reference']:+10.3f} "
                     f"{p['load_error']:+8.3f} +- {p['load_expanded_uncertainty']:.3f} "
                     f"{_LOAD_UNIT[i]}")
    nz = sheet.get('noise')
    if nz:
        s = nz['settings']
        L += ['', f"Load-cell noise (Fig 6.2): RMS per channel at {s['fs_hz']:g} Hz, Welch "
              f"{s['nfft']} points, {s['window']}, overlap {s['overlap']:g}, "
              f"{s['duration_s']:g} s"]
        L.append('  condition ' + ''.join(f'{c + " " + u:>12s}'
                                          for c, u in zip(CHANNELS, CHANNEL_UNITS)))
        for c, v in nz['conditions'].items():
            L.append(f'  {c:9s} ' + ''.join(f"{_fmt(v['rms'][ch]):>12s}" for ch in CHANNELS))
    return '\n'.join(L)


def _plots(sheet_obj: Sheet, out: Path, sheet: dict) -> list[str]:
    # matplotlib (~0.5 s): on use, only the figures need it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    names = []
    (u, v, code), (ur, vr, coder), families = sheet_obj._slices
    fig = Figure(figsize=(10, 4.5))
    FigureCanvasAgg(fig)
    cmap = ListedColormap(['#d9f0d3', '#e08080', '#8080e0', '#e0c060', '#a0a0a0'])
    for k, (x, y, c, lab) in enumerate(((u * 1e3, v * 1e3, code, ('x (mm)', 'y (mm)')),
                                        (np.degrees(ur), np.degrees(vr), coder,
                                         ('rx (deg)', 'ry (deg)')))):
        ax = fig.add_subplot(1, 2, k + 1)
        ax.pcolormesh(x, y, c + 1, cmap=cmap, vmin=0, vmax=4, shading='auto')
        ax.set_xlabel(lab[0])
        ax.set_ylabel(lab[1])
        ax.set_aspect('equal')
        ax.set_title(f"{'x-y' if k == 0 else 'rx-ry'} slice through home")
    handles = [Patch(color=cmap(i), label=lab) for i, lab in enumerate(['reachable'] + [
            f'bound by {f}' for f in families])]
    fig.legend(handles=handles, loc='lower center', ncol=5, fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(out / 'workspace.png', dpi=110)
    names.append('workspace.png')
    if getattr(sheet_obj, '_spectra', None):
        fig = Figure(figsize=(10, 6))
        FigureCanvasAgg(fig)
        for j, ch in enumerate(CHANNELS):
            ax = fig.add_subplot(2, 3, j + 1)
            for c, sp in sheet_obj._spectra.items():
                ax.plot(sp['f'][1:], sp['db'][1:, j], label=c, lw=0.9)
            ax.set_title(f'{ch} ({CHANNEL_UNITS[j]})')
            ax.set_xlabel('frequency (Hz)')
            if j % 3 == 0:
                ax.set_ylabel('PSD (dB re 1 unit^2/Hz)')
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / 'noise.png', dpi=110)
        names.append('noise.png')
    return names


def write_html(out: Path, sheet: dict, table: str, images: list[str]) -> None:
    """Write out/spec.html: one page with the verdict, the text sheet and the plots inline.

    Parameters
    ----------
    out : Path
        The output directory (the images are read from it).
    sheet : dict
        main's sheet (rig, rig_source, project_revision, created, invalid).
    table : str
        format_sheet's text.
    images : list of str
        The PNGs' file names in out, embedded as base64.
    """
    imgs = ''.join(
        f'<figure><img src="data:image/png;base64,'
        f'{base64.b64encode((out / n).read_bytes()).decode()}" alt="{n}"><figcaption>{n}'
        '</figcaption></figure>' for n in images)
    verdict = ('<p class="bad">INVALID: ' + html.escape('; '.join(
        f'{k}: {", ".join(v)}' for k, v in sheet['invalid'].items())) + '</p>'
               if sheet['invalid'] else '<p>All trials of the sheet are valid.</p>')
    (out / 'spec.html').write_text(
        '<!doctype html><html><head><meta charset="utf-8"><title>hexabio spec: '
        f'{html.escape(sheet["rig"])}</title><style>body{{font-family:sans-serif;margin:1.5em}}'
        'pre{font-size:11px;background:#f6f6f6;padding:.6em}img{max-width:48%}'
        'figure{display:inline-block;margin:0 .5em}.bad{color:#b00}</style></head><body>'
        f'<h1>Specification sheet: {html.escape(sheet["rig"])}</h1>'
        f'<p>rig file {html.escape(sheet["rig_source"])}; revision '
        f'{html.escape(sheet["project_revision"])}; {html.escape(sheet["created"])}</p>'
        f'{verdict}<pre>{html.escape(table)}</pre>{imgs}</body></html>\n')


# -- the command --------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The ``hexabio spec`` parser (the options of the module docstring).

    Returns
    -------
    argparse.ArgumentParser
        The parser; _check validates what it cannot.
    """
    p = argparse.ArgumentParser(
        prog='hexabio spec',
        description="A rig file's specification sheet (thesis ch. 6.2.3, Tables 6.1, 6.2, "
                    'Fig 6.2): workspace, load capacity, stiffness, accuracy, verification '
                    'and load-cell noise, computed from the rig file and the simulated rig.',
        epilog='Exit status: 0 when every trial of the sheet is valid; 1 when one is not (the '
               'sheet is written, the trial marked, its reasons on the last lines); 2 for '
               'bad arguments.')
    p.add_argument('--rig', type=Path, help='rig YAML file (default: the shipped default rig)')
    p.add_argument('--sim-params', type=Path, help='simulation parameter YAML file')
    p.add_argument('--specimen', type=Path,
                   help='specimen of the trials (default: the shipped linear specimen, the '
                        "verification's reference load)")
    p.add_argument('--out', type=Path, required=True, help='output directory (must not hold '
                   'a sheet)')
    p.add_argument('--mode', choices=('lockstep', 'offline'), default='lockstep',
                   help='trials through the node graph in lockstep (default) or offline (the '
                        'same cores in this process, the same results)')
    p.add_argument('--controller', default='decoupled', help='leg servo controller')
    p.add_argument('--preload', choices=('none', 'active'), default='none',
                   help="accuracy and verification: the redundant leg's preload (default "
                        'none: Table 6.1 is the six legs alone)')
    p.add_argument('--sections', default='workspace,capacity,stiffness,accuracy,'
                   'verification,noise', help='comma-separated sections to compute')
    p.add_argument('--tilt', type=float, default=5.0, help='deg, tilt of the combined '
                   'translation ranges')
    p.add_argument('--offset', type=float, default=10.0, help='mm, offset of the combined '
                   'rotation ranges')
    p.add_argument('--capacity-poses', type=int, default=200,
                   help='reachable poses sampled for the capacity over the workspace')
    p.add_argument('--capacity-span', type=float, default=0.5,
                   help="fraction of each DOF's range the capacity poses are drawn in")
    p.add_argument('--seed', type=int, default=0, help='seed of the sampled poses')
    p.add_argument('--amplitude', type=float, nargs=2, default=(1.0, 1.0),
                   metavar=('MM', 'DEG'), help='accuracy sinusoid amplitude: mm and deg')
    p.add_argument('--frequency', type=float, default=1.0, help='accuracy sinusoid, Hz')
    p.add_argument('--cycles', type=int, default=3, help='analysed accuracy cycles per axis')
    p.add_argument('--verify-points', type=float, nargs='+', default=[0.5, 1.0, 2.0],
                   help='verification set points, mm (x, y, z) and deg (rx, ry, rz), each '
                        'with both signs')
    p.add_argument('--reference-displacement-uncertainty', type=float, nargs=2,
                   default=(0.5, 0.001), metavar=('UM', 'DEG'),
                   help="the reference instruments' standard uncertainty: um, deg (default "
                        '0.5 um, 0.001 deg: an LVDT / laser and an electronic level)')
    p.add_argument('--reference-load-uncertainty', type=float, default=0.1, metavar='PCT',
                   help="the reference load cell's standard uncertainty, %% of reading "
                        '(default 0.1: ISO 376 class 1)')
    p.add_argument('--noise-conditions', default='holding,braked,preload,filtered',
                   help=f'comma-separated, of {", ".join(NOISE_CONDITIONS)}')
    p.add_argument('--noise-duration', type=float, default=60.0, help='s at rest per condition')
    p.add_argument('--settle', type=float, default=0.5, help='s before the noise record')
    p.add_argument('--fs', type=float, default=50.0, help='noise: sample rate, Hz (Fig 6.2)')
    p.add_argument('--nfft', type=int, default=512, help='noise: FFT points (Fig 6.2)')
    p.add_argument('--window', default='hann', help='noise: window (scipy.signal name)')
    p.add_argument('--overlap', type=float, default=0.75, help='noise: segment overlap')
    return p


SECTIONS = ('workspace', 'capacity', 'stiffness', 'accuracy', 'verification', 'noise')


def _check(args) -> None:
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.servo import CONTROLLERS
    args.sections = [s.strip() for s in args.sections.split(',') if s.strip()]
    bad = [s for s in args.sections if s not in SECTIONS]
    if bad or not args.sections:
        raise SpecError(f'--sections: unknown {bad}; choose from {", ".join(SECTIONS)}')
    args.noise_conditions = [c.strip() for c in args.noise_conditions.split(',') if c.strip()]
    bad = [c for c in args.noise_conditions if c not in NOISE_CONDITIONS]
    if bad or ('noise' in args.sections and not args.noise_conditions):
        raise SpecError(f'--noise-conditions: unknown {bad}; choose from '
                        f'{", ".join(NOISE_CONDITIONS)}')
    if args.preload == 'active' and ('accuracy' in args.sections
                                     or 'verification' in args.sections):
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        import hexabio_kinematics as hk
        rig = hk.load_rig(args.rig) if args.rig else hk.default_rig()
        if rig.redundant_leg is None:
            raise SpecError(f'--preload active: rig {rig.name!r} has no redundant leg')
    if args.controller not in CONTROLLERS:
        raise SpecError(f'--controller: {args.controller!r} is not one of {CONTROLLERS}')
    positive = {'--frequency': args.frequency, '--fs': args.fs, '--noise-duration':
                args.noise_duration, '--amplitude': min(args.amplitude),
                '--verify-points': min(args.verify_points), '--capacity-span':
                args.capacity_span, '--reference-load-uncertainty':
                args.reference_load_uncertainty + 1e-300}
    for name, v in positive.items():
        if not (np.isfinite(v) and v > 0):
            raise SpecError(f'{name}: must be > 0, got {v!r}')
    if not args.capacity_span <= 1.0:
        raise SpecError(f'--capacity-span: must be in (0, 1], got {args.capacity_span!r}')
    if not (args.cycles >= 1 and args.nfft >= 8 and args.capacity_poses >= 1):
        raise SpecError('--cycles and --capacity-poses must be >= 1, --nfft >= 8')
    if not (np.isfinite(args.settle) and args.settle >= 0 and 0 <= args.tilt < 90
            and args.offset >= 0):
        raise SpecError('--settle, --offset must be >= 0 and --tilt in [0, 90) deg')
    if not 0.0 <= args.overlap < 1.0:
        raise SpecError(f'--overlap: must be in [0, 1), got {args.overlap!r}')
    if (args.out / 'spec.json').exists() or (args.out / 'trials').exists():
        raise SpecError(f'--out {args.out}: holds a sheet already; choose another')


def main(argv: list[str] | None = None) -> int:
    """``hexabio spec``: compute the sheet, write DIR/spec.json, spec.txt, spec.html, plots.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio spec`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0 when every trial is valid; 1 when one is not (the sheet still written, the
        reasons last on stderr) or a trial did not run; 2 for bad arguments or inputs
        (nothing is written then but the trials run so far).
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.report.trial_report import json_ready
    from hexabio_bringup.trial import project_revision
    from hexabio_control.protocol.spec import ProtocolError
    from hexabio_kinematics.rig import RigError
    args = build_parser().parse_args(argv)
    t_start = time.monotonic()
    try:
        _check(args)
        args.out.mkdir(parents=True, exist_ok=True)
        s = Sheet(args)
        sheet: dict[str, Any] = {'rig': s.rig.name, 'rig_source': s.rig.source,
                                 'project_revision': project_revision(),
                                 'created': time.strftime('%Y-%m-%dT%H:%M:%S%z'),
                                 'units': 'SI: m, rad, N, N*m; loads at the COR',
                                 'sections': args.sections}
        sheet['workspace'] = s.workspace()  # the capacity samples its ranges
        if 'capacity' in args.sections:
            sheet['capacity'] = s.capacity(sheet['workspace']['from_home'])
        if 'stiffness' in args.sections:
            sheet['stiffness'] = s.stiffness()
        for name in ('accuracy', 'verification', 'noise'):
            if name in args.sections:
                sheet[name] = getattr(s, name)()
    except (SpecError, RigError, ProtocolError, FileExistsError, OSError, ValueError) as err:
        print(f'hexabio spec: {err}', file=sys.stderr)
        return 2
    except (RuntimeError, TimeoutError) as err:  # a graph did not run a trial
        print(f'hexabio spec: invalid: a trial did not run: {err}', file=sys.stderr)
        return 1
    sheet['invalid'] = s.invalid
    sheet['valid'] = not s.invalid
    sheet['runtime_s'] = {**s.timing, 'total': time.monotonic() - t_start}
    table = format_sheet(sheet)
    images = _plots(s, args.out, sheet)
    sheet['plots'] = images
    (args.out / 'spec.json').write_text(json.dumps(json_ready(sheet), indent=1) + '\n')
    (args.out / 'spec.txt').write_text(table + '\n')
    write_html(args.out, sheet, table, images)
    print(table)
    print(f'sheet: {args.out / "spec.html"} ({sheet["runtime_s"]["total"]:.0f} s)', flush=True)
    return validity.exit_status('hexabio spec', s.invalid)


if __name__ == '__main__':
    sys.exit(main())
