"""Joint load trials (issue #5, Ding 2013 ch. 4): ``hexabio load-trial`` and ``load-trials``.

(``hexabio load-robustness``, the benchmark on specimen classes, is
hexabio_studies.load_robustness.)

``hexabio load-trial --protocol flexion_ry_7p5Nm --out DIR`` runs one unconstrained test of
hexabio_control/load_protocols on the simulated rig with a spine specimen (default: the
ovine lumbar FSU), offline, and writes DIR/<controller>/{bag, report.json,
load_displacement.png, load_error.png}. Controllers:

- ``adaptive``: the adaptive velocity-based load controller (hexabio_control.joint_load);
- ``fixed``: the same with a fixed gain (JointLoadParams.fixed_gain), the baseline;
- ``position``: pure position control of the primary axis (the other DOFs held, z under
  the follower load if any), its motion the specimen's ideal response to the load.

``hexabio load-trials`` (the thesis's Table 4.3 from these trials) is
hexabio_studies.load_table.

Reports (report.json): ``rms_load_error`` per axis (N, N*m) of the analysed (third) cycle,
computed on the measured specimen/wrench low-passed at the controller's cutoff
(JointLoadParams.filter_cutoff; forwards and backwards, so without the filter's lag),
with ``rms_load_error_raw`` (unfiltered: the load cell's noise, ~0.3 N and, at the COR,
~0.03 N*m, is its floor) and ``rms_load_error_true``
(simulation ground truth) beside it; for POSITION DOFs the load itself (their target is a
motion). ``off_axis_rms`` / ``off_axis_rms_true``: the largest of these RMS errors over the
off-axis DOFs (not the primary, not held), ``force`` N and ``moment`` N*m (0 when no DOF of
that kind is off-axis). ``primary_rms_error_fraction``: the primary's RMS error over the
analysed window's peak target (None when that peak is 0: an abort before any load);
``peak_primary_load``: how far the filtered measured primary load went in the direction of
that peak, a magnitude as peak_target_load (a 500 N compression reached: 500; validity: a
trial that reaches less than 80 % of its peak target is invalid). The primary axis: range
of motion, neutral zone and elastic-zone stiffness per direction, measured (sensing-frame
pose, deformation coordinates of hexabio_sim.specimens.base) and true (the specimen model under
ideal load control, same protocol). ``valid`` and ``invalid_reasons``:
hexabio_bringup.report.validity.load_trial_validity.

Exit status (hexabio_bringup.report.validity): ``load-trial`` exits 1 when any trial it ran is
invalid. ``load-trials`` and ``load-robustness`` compare the adaptive controller with the
baselines: they mark every invalid row and exit 1 when a trial of the controller under test
is invalid, when a trial could not run, or when a baseline's run itself failed; a
baseline's own abort (the fixed gain on axial rotation under a follower load) is a result.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time
from typing import Any
import uuid

import numpy as np
from scipy.signal import butter, sosfiltfilt

from hexabio_bringup.graph import add_viewer_options
from hexabio_bringup.record.bag import read_series
from hexabio_bringup.report import validity
from hexabio_control.joint_load import (
    available_load_protocols,
    DOF_POSITION,
    JointLoadParams,
    load_load_protocol,
    load_protocol_from_dict,
)
from hexabio_control.protocol.spec import ProtocolError
from hexabio_control.protocol.timeline import EVENT_ABORT
from hexabio_core.streams import TOPICS

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
CONTROLLERS = ('adaptive', 'fixed', 'position')
BASELINES = validity.BASELINE_CONTROLLERS  # expected to miss the targets, or to abort
UNITS = ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')
DISP_UNITS = ('m', 'm', 'm', 'rad', 'rad', 'rad')


# --- ground truth: the specimen under ideal control ---------------------------------------

def ideal_response(lp, specimen, dt: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """The specimen model's deformation under ideal control of a load protocol.

    LOAD/UNCONSTRAINED DOFs at their target load exactly, POSITION DOFs at their target
    motion (offset angles ~ deformation coordinates at these sizes).

    Parameters
    ----------
    lp : hexabio_control.joint_load.LoadProtocol
        The protocol.
    specimen : hexabio_sim specimen
        The specimen model (its ideal_response; a spine's runs on a fresh copy).
    dt : float, optional
        Sample period, s.

    Returns
    -------
    t : (N,) ndarray
        s from the trial start (protocol time 0), over [0, lp.duration).
    delta : (N, 6) ndarray
        The deformation coordinates (hexabio_sim.specimens.base.displacement), m and rad.
    """
    t = np.arange(0.0, lp.duration, dt)
    s = lp.targets.sample(t)
    fixed = lp.modes == DOF_POSITION
    load = np.where(fixed, 0.0, s.offset)
    return t, specimen.ideal_response(load, dt, fixed, np.where(fixed, s.offset, 0.0))


def curve_metrics(t: np.ndarray, load: np.ndarray, disp: np.ndarray, target: np.ndarray,
                  window: tuple[float, float]) -> dict[str, Any]:
    """Range of motion, neutral zone and elastic-zone stiffness of one axis in one cycle.

    Per direction (``pos``: positive target load, ``neg``: negative; the samples whose
    target exceeds 5 % of the cycle's peak |target| that way): range of motion = the
    extreme deformation; neutral zone = the deformation left when the target load returns
    to zero after that direction's peak (the laxity of the unloaded joint, Panjabi's NZ
    measured on the third cycle); elastic-zone stiffness = the slope of a line fitted to
    the loading part above half the peak load (at least 5 samples).

    Parameters
    ----------
    t : (N,) ndarray
        Sample times, s.
    load : (N,) ndarray
        The load on the specimen, N or N*m.
    disp : (N,) ndarray
        The deformation, m or rad.
    target : (N,) ndarray
        The load target, N or N*m.
    window : tuple of (float, float)
        The cycle [t0, t1), s.

    Returns
    -------
    dict of str to Any
        rom_pos, rom_neg (m or rad), neutral_zone_pos, neutral_zone_neg (m or rad),
        ez_stiffness_pos, ez_stiffness_neg (N/m, N*m/rad), each None for a direction the
        test does not load (or that cannot be measured); rom = rom_pos - rom_neg (a missing
        side counts 0); neutral_zone = neutral_zone_pos - neutral_zone_neg (None when
        either is).
    """
    m = (t >= window[0]) & (t < window[1])
    t, L, d, r = t[m], load[m], disp[m], target[m]
    out: dict[str, Any] = {}
    peak = np.max(np.abs(r)) if len(r) else 0.0
    for name, sg in (('pos', 1.0), ('neg', -1.0)):
        side = sg * r > 0.05 * peak
        if peak <= 0 or not side.any():
            out.update({f'rom_{name}': None, f'neutral_zone_{name}': None,
                        f'ez_stiffness_{name}': None})
            continue
        out[f'rom_{name}'] = float(d[side][np.argmax(sg * d[side])])
        # NZ: after the peak, first sample where the target is back at zero (or crossed)
        k_peak = int(np.argmax(sg * r))
        after = np.flatnonzero(sg * r[k_peak:] <= 0.0)
        if len(after):  # the last sample before the target crosses zero
            out[f'neutral_zone_{name}'] = float(d[k_peak + after[0] - 1])
        else:  # the cycle ends at zero load (within the sampling)
            out[f'neutral_zone_{name}'] = float(d[-1]) if abs(r[-1]) < 0.05 * peak else None
        rate = np.gradient(r, t)
        loading = side & (sg * rate > 0) & (sg * L > 0.5 * peak)
        if np.count_nonzero(loading) >= 5 and np.ptp(d[loading]) > 0:
            out[f'ez_stiffness_{name}'] = float(np.polyfit(d[loading], L[loading], 1)[0])
        else:
            out[f'ez_stiffness_{name}'] = None
    pos, neg = out['rom_pos'], out['rom_neg']
    out['rom'] = (pos if pos is not None else 0.0) - (neg if neg is not None else 0.0)
    nzp, nzn = out['neutral_zone_pos'], out['neutral_zone_neg']
    out['neutral_zone'] = None if nzp is None or nzn is None else nzp - nzn
    return out


# --- the report --------------------------------------------------------------------------

def joint_load_report(bag: Path, out_dir: Path, lp, specimen, reference=None,
                      filter_cutoff: float = 40.0, rig=None) -> dict[str, Any]:
    """The report.json content of a joint load trial (module docstring); writes the PNGs.

    The analysed window is the reference's first analysed interval; a trial aborted before
    it is reported over what ran. The measured load is the negated specimen/wrench (the
    load on the specimen) low-passed with a zero-phase 2nd-order Butterworth at
    filter_cutoff; the displacement is the specimen/pose's from the specimen's neutral pose
    (plus the fixture's deflection when the rig is given), interpolated at the wrench's
    stamps. The plots load_displacement.png and load_error.png go to out_dir.

    Parameters
    ----------
    bag : Path
        The trial's bag.
    out_dir : Path
        Where the plots go.
    lp : hexabio_control.joint_load.LoadProtocol
        The protocol run.
    specimen : hexabio_sim specimen
        The specimen model (its neutral pose; the ideal response, the ground truth).
    reference : hexabio_control.joint_load.LoadProtocol, optional
        The load protocol the loads are judged against (the position baseline runs a
        motion protocol, judged against the load test it stands in for; default lp).
    filter_cutoff : float, optional
        The measured load's low-pass, Hz.
    rig : hexabio_kinematics.Rig, optional
        Corrects the displacement for the fixture's deflection (fixture_deflection); None:
        not corrected.

    Returns
    -------
    dict of str to Any
        The report (JSON-ready), without the runner's statistics and the verdict
        (run_load_trial adds them).

    Raises
    ------
    RuntimeError
        The bag has no specimen/wrench after the trial start.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.report.trial_report import EVENTS, json_ready, SETPOINT, trial_start
    from hexabio_kinematics.transforms import poses_from_xyzrpy
    from hexabio_sim.specimens.base import displacement

    ref = reference or lp
    # the topics it uses only (the bag's 1 kHz leg streams are most of its messages)
    series = read_series(bag, [TOPICS['specimen_wrench'], TOPICS['specimen_pose'],
                               TOPICS['sim_specimen_wrench_true'], EVENTS])
    if EVENTS not in series:  # no trial start event: the first setpoint starts it
        series.update(read_series(bag, [SETPOINT]))
    t0, _ = trial_start(series)
    wr = series[TOPICS['specimen_wrench']]
    pose = series[TOPICS['specimen_pose']]
    t = (wr['stamp_ns'] - t0) * 1e-9
    L_raw = -wr['wrench']
    fs = 1.0 / np.median(np.diff(t))
    sos = butter(2, filter_cutoff, fs=fs, output='sos')
    L_f = sosfiltfilt(sos, L_raw, axis=0) if len(t) > 20 else L_raw
    tp = (pose['stamp_ns'] - t0) * 1e-9
    delta = displacement(specimen.T_base_neutral, poses_from_xyzrpy(pose['xyzrpy']))
    delta = np.array([np.interp(t, tp, delta[:, i]) for i in range(6)]).T
    if rig is not None:  # the sensing hub -> specimen mount deflection, known from the rig
        delta_hub = delta
        delta = delta + fixture_deflection(rig, -L_f)
    target = ref.targets.sample(t).offset
    held = ref.modes == DOF_POSITION
    target = np.where(held, 0.0, target)
    true = series.get(TOPICS['sim_specimen_wrench_true'])
    window = ref.targets.analysed_intervals()[0]
    m = (t >= window[0]) & (t < window[1])
    ev = series.get(TOPICS['trial_events'])
    aborts = [] if ev is None else [str(msg) for e, msg in zip(ev['event'], ev['message'])
                                    if e == EVENT_ABORT]
    complete = bool(m.any()) and t[-1] >= window[1] - 0.01 and not aborts
    if not m.any():  # aborted before the analysed cycle: what ran of the protocol
        window = (0.0, float(t[-1]))
        m = t >= 0.0
        if not m.any():
            raise RuntimeError(f'{bag}: no specimen/wrench after the trial start')

    def rms(e):
        return {a: float(np.sqrt(np.mean(e[m, i] ** 2))) for i, a in enumerate(AXES)}
    i = ref.primary
    peak_target = float(np.max(np.abs(target[m, i])))
    k_peak = int(np.argmax(np.abs(target[m, i])))
    side = 1.0 if target[m, i][k_peak] >= 0 else -1.0  # the direction of the peak target
    off_axis = [a for k, a in enumerate(AXES) if k != i and not held[k]]
    report: dict[str, Any] = {
        'protocol': lp.summary(), 'reference_protocol': ref.name,
        'modes': {a: ('held' if held[i] else ('load' if i == ref.primary else 'unconstrained'))
                  for i, a in enumerate(AXES)},
        'primary': AXES[ref.primary], 'follower_load': ref.follower_load,
        'complete': complete, 'aborts': aborts, 'analysed_window': list(window),
        'units': dict(zip(AXES, UNITS)),
        'rms_load_error': rms(L_f - target), 'rms_load_error_raw': rms(L_raw - target),
        'peak_target_load': peak_target,
        'peak_primary_load': float(np.max(side * L_f[m, i])),
    }
    # a fraction of a load that was asked for: none before any load (an early abort)
    report['primary_rms_error_fraction'] = (report['rms_load_error'][AXES[i]] / peak_target
                                            if peak_target > 0 else None)
    report['off_axis_rms'] = off_axis_max(report['rms_load_error'], off_axis)
    if true is not None and len(true['t']):
        tt = (true['stamp_ns'] - t0) * 1e-9
        L_true = -np.array([np.interp(t, tt, true['wrench'][:, i]) for i in range(6)]).T
        report['rms_load_error_true'] = rms(L_true - target)
        report['max_load_error_true'] = {a: float(np.max(np.abs(L_true[m, k] - target[m, k])))
                                         for k, a in enumerate(AXES)}
        report['off_axis_rms_true'] = off_axis_max(report['rms_load_error_true'], off_axis)
    meas = curve_metrics(t, L_f[:, i], delta[:, i], target[:, i], window)
    t_id, d_id = ideal_response(ref, specimen)
    r_id = ref.targets.sample(t_id).offset[:, i]
    ideal = curve_metrics(t_id, r_id, d_id[:, i], r_id, window)
    report['primary_axis'] = {'measured': meas, 'true': ideal, 'units': {
        'rom': DISP_UNITS[i], 'neutral_zone': DISP_UNITS[i],
        'ez_stiffness': f'{UNITS[i]}/{DISP_UNITS[i]}'}}
    report['rom_error_fraction'] = (abs(meas['rom'] - ideal['rom']) / ideal['rom']
                                    if ideal['rom'] else None)
    if rig is not None:
        raw = curve_metrics(t, L_f[:, i], delta_hub[:, i], target[:, i], window)['rom']
        report['primary_axis']['rom_without_fixture_correction'] = raw
    report['coupled_motion'] = {a: float(np.ptp(delta[m, k])) for k, a in enumerate(AXES)}
    out_dir = Path(out_dir)
    _plot(out_dir, t, L_f, target, delta, window, t_id, d_id, r_id, i, held, lp.name)
    return json_ready(report)


def off_axis_max(rms_error: dict[str, float], off_axis: list[str]) -> dict[str, float]:
    """The largest RMS error over the off-axis DOFs of each kind.

    Parameters
    ----------
    rms_error : dict of str to float
        RMS error per axis name (x ... rz), N and N*m.
    off_axis : list of str
        The off-axis DOFs' names.

    Returns
    -------
    dict of str to float
        {'force': N, 'moment': N*m}; 0.0 for a kind none of whose DOFs is off-axis.
    """
    return {'force': max([rms_error[a] for a in off_axis if a in AXES[:3]], default=0.0),
            'moment': max([rms_error[a] for a in off_axis if a in AXES[3:]], default=0.0)}


def percent(fraction: float | None, width: int = 0, unit: bool = False) -> str:
    """A fraction as a percentage with 2 decimals, right-aligned in ``width``.

    Parameters
    ----------
    fraction : float or None
        The fraction (0.05: '5.00'); None: 'n/a'.
    width : int, optional
        The least width, characters.
    unit : bool, optional
        Append ' %'.

    Returns
    -------
    str
        The text.
    """
    text = 'n/a' if fraction is None else f'{100 * fraction:.2f}{" %" if unit else ""}'
    return f'{text:>{width}s}'


def fixture_deflection(rig, wrench_cor: np.ndarray) -> np.ndarray:
    """Deflection of the specimen mount from the sensing hub under the specimen's wrench.

    The platform assembly's sensing-path compliance of the rig file (Ad(T_pc^-1) C_ps w_p,
    first order). The sensing frame measures the hub, so a lab adds this to the measured
    COR motion (the rig's compliance correction); the default rig's is ~0.01 um at 300 N
    axial, far below an ovine FSU's 0.4 mm.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig (T_platform_cor, platform_compliance_sensing).
    wrench_cor : (N, 6) ndarray
        The specimen's wrench on the platform at the COR, COR axes, N and N*m.

    Returns
    -------
    (N, 6) ndarray
        The deflection in deformation coordinates at the COR, m and rad.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_kinematics.transforms import force_transform, motion_transform
    T_pc = np.asarray(rig.T_platform_cor)
    A = motion_transform(np.linalg.inv(T_pc)) @ np.asarray(rig.platform_compliance_sensing) \
        @ force_transform(T_pc)
    return np.asarray(wrench_cor) @ A.T


def _plot(out_dir, t, L, target, delta, window, t_id, d_id, r_id, i, held, title) -> None:
    # matplotlib (~0.5 s): on use, only the figures need it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scale = 1e3 if i < 3 else 180 / np.pi
    unit = 'mm' if i < 3 else 'deg'
    m = (t >= window[0]) & (t < window[1])
    mi = (t_id >= window[0]) & (t_id < window[1])
    fig = Figure(figsize=(7, 5), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.plot(d_id[mi, i] * scale, r_id[mi], lw=1.5, color='0.6', label='specimen model, ideal')
    ax.plot(delta[m, i] * scale, L[m, i], lw=0.8, label='trial (measured, analysed cycle)')
    ax.set_xlabel(f'{AXES[i]} ({unit})')
    ax.set_ylabel(f'load on the specimen ({UNITS[i]})')
    ax.set_title(f'{title}: load-displacement')
    ax.grid(True, lw=0.3)
    ax.legend(fontsize='small')
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_dir / 'load_displacement.png', dpi=100)
    fig = Figure(figsize=(10, 11), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(6, 1, sharex=True)
    for k, a in enumerate(axes):
        a.axvspan(*window, color='0.9', zorder=0)
        a.plot(t, L[:, k] - target[:, k], lw=0.6)
        a.set_ylabel(f'{AXES[k]} ({UNITS[k]}){" held" if held[k] else ""}')
        a.grid(True, lw=0.3)
    axes[0].set_title(f'{title}: load error (filtered measured - target)')
    axes[-1].set_xlabel('time from trial start (s)')
    fig.savefig(out_dir / 'load_error.png', dpi=100)


# --- running trials ----------------------------------------------------------------------

def position_baseline(lp, specimen):
    """The load test as pure position control of its primary axis.

    The same waveform type with the specimen's ideal motion amplitude (ideal_response: half
    its range for a sine or triangle, else its extreme in the direction of the load), the
    other DOFs held (z stays under the follower load, unconstrained, if there is one and the
    test is not axial).

    Parameters
    ----------
    lp : hexabio_control.joint_load.LoadProtocol
        The load test.
    specimen : hexabio_sim specimen
        The specimen model.

    Returns
    -------
    hexabio_control.joint_load.LoadProtocol
        The baseline, named ``<name>_position``.

    Raises
    ------
    ProtocolError
        The baseline is beyond the protocol limits.
    """
    spec = lp.spec
    i = lp.primary
    _, d = ideal_response(lp, specimen)
    motion = d[:, i]  # the whole trial's
    phases = []
    for ph in spec.phases:
        wf = dict(ph['axes'][AXES[i]])
        sgn = np.sign(wf['amplitude'])
        if wf['waveform'] in ('sine', 'triangle'):
            wf['amplitude'] = float(0.5 * (motion.max() - motion.min()))
        else:
            wf['amplitude'] = float(motion.max() if sgn > 0 else motion.min())
        phases.append(dict(ph, axes={AXES[i]: wf}))
    modes = {a: 'position' for a in AXES}
    follower = lp.follower_load if i != 2 else 0.0  # an axial test positions z itself
    if follower > 0:
        modes['z'] = 'unconstrained'
    doc = {'kind': 'joint_load', 'name': f'{spec.name}_position', 'primary': AXES[i],
           'description': f'position-control baseline of {spec.name}', 'modes': modes,
           'follower_load': follower, 'move_time': spec.move_time,
           'preconditioning_cycles': spec.preconditioning_cycles, 'phases': phases}
    return load_protocol_from_dict(doc, f'{lp.source} (position baseline)')


# The rig's specimen-load interlock in a joint load trial: this many times the controller's
# own abort limit (JointLoadParams.load_limit, on the filtered load): a backstop that brakes
# the legs whatever the controller does, clear of the raw reading's noise and transients.
INTERLOCK_MARGIN = 2.0


def run_load_trial(lp, specimen, controller: str, out: Path, rig=None, sim_params=None,
                   params=None, metadata: dict | None = None, progress=None,
                   mode: str = 'offline', specimen_file=None,
                   watchdog: float | None = None, clock: str = 'lockstep',
                   preload: str = 'active', view: bool = False,
                   foxglove: bool = False) -> dict[str, Any]:
    """Run one joint load trial, offline or through the graph; write and return its report.

    Checks the trial first (check_load_trial), then writes out/{bag, report.json, *.png};
    the report is joint_load_report's with the controller, the specimen, the run's
    statistics and the verdict (validity.load_trial_validity).

    Parameters
    ----------
    lp : hexabio_control.joint_load.LoadProtocol
        The load test.
    specimen : hexabio_sim specimen
        The specimen: simulated offline, and the report's ground truth.
    controller : str
        One of CONTROLLERS: 'adaptive', 'fixed' (the same with JointLoadParams.fixed_gain)
        or 'position' (position_baseline; offline only).
    out : Path
        The trial's directory; its bag must not exist yet.
    rig : hexabio_kinematics.Rig, optional
        The rig (default: the default rig).
    sim_params : hexabio_sim SimParams, optional
        The simulation parameters (default: the shipped ones); the trial's interlock
        replaces their specimen-load limits.
    params : hexabio_control.joint_load.JointLoadParams, optional
        The controller's parameters (default: the defaults).
    metadata : dict, optional
        Added to the bag's custom_data.
    progress : callable, optional
        Called with the run's progress.
    mode : str, optional
        'offline', or through the graph: 'processes' or 'composed'.
    specimen_file : str or Path, optional
        Graph: the specimen file the sim_rig node reads, the same specimen as ``specimen``.
    watchdog : float, optional
        Graph: the rig's stale-command watchdog, s (None: the sim parameter file's).
    clock : str, optional
        Graph: 'lockstep' or 'realtime'.
    preload : str, optional
        'active' (the rig as designed: the redundant leg keeps every actuator leg's force
        one-signed, so the ballscrews' 20 um backlash never opens) or 'none'. Measured on a
        human cervical unit in flexion under 300 N: the true axial load error 3.29 N RMS
        without the preload, 0.90 N with it (the stiff disc turns um of backlash into N).
    view : bool, optional
        Graph: also rig_view.
    foxglove : bool, optional
        Graph: also the Foxglove bridge.

    Returns
    -------
    dict of str to Any
        The report, as written to out/report.json.

    Raises
    ------
    ValueError
        An unknown controller; a graph trial without specimen_file, or of the position
        baseline.
    ProtocolError
        The rig cannot run the trial (refused before anything moves).
    FileExistsError
        out/bag exists.
    RuntimeError
        The bag has no specimen/wrench after the trial start.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.offline import OfflineConfig, run_offline
    from hexabio_bringup.report.trial_report import json_ready
    from hexabio_kinematics import default_rig

    if controller not in CONTROLLERS:
        raise ValueError(f'controller must be one of {CONTROLLERS}, got {controller!r}')
    rig = rig or default_rig()
    params = params or JointLoadParams()
    if controller == 'fixed':
        params = params.model_copy(update={'adaptive': False})
    run = position_baseline(lp, specimen) if controller == 'position' else lp
    interlock, trial_params = check_load_trial(rig, run, params, sim_params, preload)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / 'bag'
    if bag.exists():
        raise FileExistsError(f'{bag} exists: choose another --out')
    specimen.reset()
    meta = {'trial_id': uuid.uuid4().hex[:12], 'protocol': run.name,
            'protocol_source': run.source, 'controller': controller,
            'specimen': specimen.name, 'follower_load': str(lp.follower_load),
            'joint_load_params': params.model_dump_json(), 'mode': mode, 'preload': preload,
            'started': time.strftime('%Y-%m-%dT%H:%M:%S%z'), **(metadata or {})}
    if mode == 'offline':
        cfg = OfflineConfig(rig=rig, sim_params=trial_params, specimen=specimen,
                            joint_load=params, preload=preload)
        stats = run_offline(cfg, run, bag, meta, progress)
    else:  # the graph: the sim_rig node loads the specimen from its file
        # the ROS graph (rclpy, messages): on use, an offline trial needs none of it
        from hexabio_bringup.graph_trial import run_graph_load_trial
        if specimen_file is None:
            raise ValueError('a graph trial needs specimen_file (the sim_rig node reads it)')
        if controller == 'position':
            raise ValueError('the position baseline runs offline only')
        stats = run_graph_load_trial(run, str(specimen_file), params, bag, out, meta,
                                     mode=mode, progress=progress, watchdog=watchdog,
                                     clock=clock, load_limits=interlock, preload=preload,
                                     view=view, foxglove=foxglove)
    report = joint_load_report(bag, out, run, specimen, reference=lp,
                               filter_cutoff=params.filter_cutoff, rig=rig)
    stats.setdefault('clock', 'offline')  # the graph runner names its own
    report['controller'] = controller
    report['specimen'] = specimen.name
    report['run'] = stats
    validity.mark(report, validity.load_trial_validity(report))
    # JSON values only (a numpy bool through default=str was the string "False")
    report = json_ready(report)
    (out / 'report.json').write_text(json.dumps(report, indent=2, default=str))
    return report


def check_load_trial(rig, lp, params=None, sim_params=None, preload: str = 'active',
                     joint_frames=None):
    """Check a load trial before anything moves; its interlock and simulation parameters.

    The targets against the legs, the load cell and the interlock, the POSITION DOFs
    against the workspace (hexabio_bringup.feasibility.check_trial, with the default
    ServoParams); a JCS protocol through its joint_frames.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    lp : hexabio_control.joint_load.LoadProtocol
        The protocol the trial runs.
    params : hexabio_control.joint_load.JointLoadParams, optional
        The controller's parameters (default: the defaults): its load_limit sets the
        interlock.
    sim_params : hexabio_sim SimParams, optional
        The simulation parameters (default: the shipped ones).
    preload : str, optional
        'active': the trial drives the redundant leg, so its limits refuse too.
    joint_frames : hexabio_control.joint_frames.JointFrames, optional
        The joint's frames, for a JCS protocol.

    Returns
    -------
    interlock : (6,) ndarray
        The rig's specimen-load interlock, INTERLOCK_MARGIN times params.load_limit, N and
        N*m.
    trial_params : hexabio_sim SimParams
        sim_params with that interlock as their specimen-load limits.

    Raises
    ------
    ProtocolError
        The rig cannot run the trial.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.feasibility import check_trial
    from hexabio_control.servo import ServoParams
    from hexabio_sim.params import load_sim_params, with_specimen_load_limits

    params = params or JointLoadParams()
    # the rig's interlock backs the controller's own load limit up, on the raw reading
    interlock = INTERLOCK_MARGIN * np.asarray(params.load_limit, dtype=float)
    trial_params = with_specimen_load_limits(sim_params or load_sim_params(), interlock)
    check_trial(rig, lp, trial_params, ServoParams(), preload == 'active', joint_frames)
    return interlock, trial_params


def load_trial_specimen(rig, path: str | None):
    """Load a joint load trial's specimen: a file, or the default spine.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig the specimen is mounted on.
    path : str or None
        The specimen file; None or '': the default spine (the ovine lumbar FSU).

    Returns
    -------
    hexabio_sim specimen
        The specimen.

    Raises
    ------
    SpecimenError
        The file cannot be read or is malformed.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_sim.specimens import load_specimen
    from hexabio_sim.specimens.spine import default_spine_path
    return load_specimen(rig, path or default_spine_path())


def summary_line(report: dict) -> str:
    """A joint load report as one line for a person.

    Parameters
    ----------
    report : dict
        run_load_trial's report.

    Returns
    -------
    str
        The controller, the RMS load error per axis, the primary's as a percentage of its
        peak target, the measured and true ROM of the primary axis, any abort and the
        verdict.
    """
    e = report['rms_load_error']
    cells = ', '.join(f'{a} {e[a]:.3g} {u}' for a, u in zip(AXES, UNITS))
    p = report['primary_axis']
    primary = report['primary_rms_error_fraction']
    return (f'{report["controller"]}: RMS load error {cells}; primary '
            f'{percent(primary, unit=True)} of peak; ROM '
            f'{p["measured"]["rom"]:.4g} (true {p["true"]["rom"]:.4g}) '
            f'{DISP_UNITS[AXES.index(report["primary"])]}'
            + (f'; ABORTED: {"; ".join(report["aborts"])} (the analysed cycle was not '
               f'reached: errors over what ran)' if not report['complete'] else '')
            + ('; valid' if report.get('valid', True) else
               f'; INVALID: {"; ".join(report["invalid_reasons"])}'))


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``hexabio load-trial``'s options."""
    p = argparse.ArgumentParser(prog='hexabio load-trial',
                                description='Run a joint load test (offline), write its '
                                            'bag and report.',
                                epilog='Exit status: 1 when any trial it ran is invalid (its '
                                       'controller aborted or did not complete the analysed '
                                       'cycle, leg_servo held, the rig faulted, a node failed, '
                                       'the timing failed: '
                                       'hexabio_bringup.report.validity), baselines '
                                       'included: each is a trial asked for; the reasons are '
                                       'in report.json and on the last line. 2 for bad '
                                       'arguments.')
    p.add_argument('--protocol', required=True,
                   help='load protocol YAML or shipped name: '
                        + ', '.join(available_load_protocols()))
    p.add_argument('--out', required=True, type=Path)
    p.add_argument('--specimen', help='specimen YAML (default: the ovine lumbar FSU)')
    p.add_argument('--controller', default='adaptive',
                   help=f'one of {", ".join(CONTROLLERS)}, or a comma-separated list')
    p.add_argument('--follower-load', type=float, metavar='N',
                   help='compressive follower load, N (overrides the protocol)')
    p.add_argument('--offline', action='store_true',
                   help='step the cores in this process without DDS (faster than real time; '
                        'default: the ROS graph, one process per node)')
    p.add_argument('--composed', action='store_true',
                   help='graph mode: all nodes in one process')
    add_viewer_options(p, 'graph mode: ')
    p.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep',
                   help='graph mode: lockstep (default: simulation time, results as '
                        '--offline) or realtime (the wall clock)')
    p.add_argument('--watchdog', type=float, metavar='S',
                   help="graph: the rig's stale-command watchdog, s (default 0.02; a VM whose "
                        'host preempts it for tens of ms needs more)')
    p.add_argument('--preload', choices=('active', 'none'), default='active',
                   help='the redundant leg: active (default: the preload optimiser keeps '
                        "every leg's force one-signed, no backlash) or none")
    p.add_argument('--quiet', action='store_true')
    return p


def main(argv: list[str] | None = None) -> int:
    """``hexabio load-trial``: run a joint load test with each controller asked for.

    Writes OUT/<controller>/ per controller and prints each report's summary_line.

    Parameters
    ----------
    argv : list of str, optional
        The options (build_parser; default: sys.argv[1:]).

    Returns
    -------
    int
        0 when every trial is valid; 1 when any is invalid (validity.exit_status); 2 for bad
        arguments, a protocol or specimen that cannot be loaded, a JCS protocol, or a trial
        the rig cannot run.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.trial import comma_list
    from hexabio_kinematics import default_rig
    from hexabio_sim.specimens.base import SpecimenError

    args = build_parser().parse_args(argv)
    controllers = comma_list(args.controller)
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        print(f'hexabio load-trial: --controller {args.controller!r}: each must be one of '
              f'{", ".join(CONTROLLERS)}', file=sys.stderr)
        return 2
    rig = default_rig()
    mode = 'offline' if args.offline else ('composed' if args.composed else 'processes')
    if mode != 'offline' and 'position' in controllers:
        print('hexabio load-trial: the position baseline runs with --offline only',
              file=sys.stderr)
        return 2
    try:
        lp = load_load_protocol(args.protocol, args.follower_load)
        specimen = load_trial_specimen(rig, args.specimen)
    except (ProtocolError, SpecimenError) as err:
        print(f'hexabio load-trial: {err}', file=sys.stderr)
        return 2
    if lp.coordinates != 'cor':  # its report is the spine's (ROM, NZ, the ideal response)
        print(f'hexabio load-trial: {lp.source}: coordinates: {lp.coordinates} protocols are '
              f'not reported here; a knee in its JCS: hexabio study tibial-tray',
              file=sys.stderr)
        return 2
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_sim.specimens.spine import default_spine_path
    failures = {}
    for c in controllers:
        try:
            report = run_load_trial(lp, specimen, c, args.out / c, rig=rig, mode=mode,
                                    specimen_file=args.specimen or default_spine_path(),
                                    watchdog=args.watchdog, clock=args.clock,
                                    preload=args.preload, view=args.view,
                                    foxglove=args.foxglove)
        except ProtocolError as err:  # beyond the rig: refused before anything moved
            print(f'hexabio load-trial: {err}', file=sys.stderr)
            return 2
        print(summary_line(report), flush=True)
        failures[f'{lp.name} {c}'] = report['invalid_reasons']
    return validity.exit_status('hexabio load-trial', failures)
