"""``hexabio study tibial-tray``: primary stability of a cementless tibial tray (6.3.3, Fig 6.7).

    hexabio study tibial-tray --out DIR [--cycles N] [--time-scale S] [--specimen FILE]
        [--mode offline|processes|composed] [--no-baseline] [--no-ilc] [--draw SEED]
        [--seed N] [--digitising-noise M] [--quiet]

The stance phase of gait (hexabio_control.gait: ISO 14243-1's curves, compression to 2.6 kN
with its two peaks, flexion in position, the AP force and IE torque in load, varus and the
medial shift unconstrained) applied to a knee whose tibia carries a cementless tray
(``model: knee`` with a ``tray``; default config/specimen_knee_tray.yaml), all targets in
the knee's joint coordinate system (hexabio_control.joint_frames; the frames from the
landmarks digitised on the mounted knee, with --digitising-noise of SD per coordinate).
One preconditioning cycle, then N analysed cycles, learned by iterative learning control
(hexabio_control.ilc on the compression; CycleLearning), and (unless --no-baseline) the same
trial without ILC.

Measured from each trial's bag only: the JCS loads and kinematics (the estimator's
specimen wrench and pose, through the joint's frames) against the demanded; per analysed
cycle the RMS error of each load DOF, over the whole band and within the ILC's Q-filter
band; and the tray's anterior and posterior lift-off over the stance, from the simulation's
true pose of the tibia through the specimen's seat model (``KneeSpecimen.tray_state``, the
LVDTs at the rim of a lab's tray). The ILC aim is a first-to-learned error ratio of 5 within
10 cycles; the report says whether it was met.

A baseline trial that its own control makes invalid (the loop alone trips leg_servo's
oscillation hold, the controller aborts) is a result, marked in its ``invalid_reasons``, as
in the load-trials table; the study fails on the ILC trial's reasons and on a baseline whose
run failed (a node, the recording).

DIR gets tibial_tray.json (the report), liftoff.png (Fig 6.7: lift-off over the stance,
per cycle), kinematics.png (the JCS coordinates over the stance), loads.png (achieved vs
demanded), ilc.png (the RMS error per cycle, ILC and baseline), protocol.yaml,
joint_frames.yaml, specimen.yaml, ilc.yaml and a bag per trial. Exit status: 0 when the
study is valid (above), 1 when it is not (hexabio_bringup.report.validity; the reasons last), 2 for
bad arguments or a DIR that already has results.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any
import uuid

import numpy as np
import yaml

from hexabio_bringup.report import validity
from hexabio_core.streams import TOPICS

# the knee's joint load controller (JointLoadParams fields; the slots are the JCS's
# [medial shift, AP, distraction, flexion, varus, internal]), project choices:
# - limits: 3.5 kN compression, 600 N shear, 40 N*m; motions from home 15 mm / 8 mm / 0.4
#   rad (flexion: the stance's 21 deg from the 12 deg mount) / 0.3 / 0.6 rad;
# - compliances: AP 3e-5 m/N about the dished insert's ~3e4 N/m under load; the axial 1e-7
#   (the construct's ~5 MN/m at 2.6 kN, ~0.7 MN/m at 168 N); varus at most 0.05 rad/(N*m)
#   (a condyle pair 44 mm apart under compression is stiff in varus; 1 rad/(N*m) rang the
#   varus loop at 12 Hz, measured);
# - no coupled feed-forward (coupling_dofs: the spine's coupled rotations are not a knee's);
# - failures judged only on the compression above 1 kN: the shears follow the compression's
#   coupling in the dished insert, which read as a failure of the AP DOF (measured).
KNEE_PARAMS: dict[str, Any] = dict(
    load_limit=[600.0, 600.0, 3500.0, 40.0, 40.0, 40.0],
    motion_limit=[0.015, 0.015, 0.008, 0.4, 0.3, 0.6],
    compliance_min=[1e-6, 1e-6, 5e-8, 1e-3, 1e-4, 1e-3],
    compliance_max=[5e-4, 5e-4, 1e-5, 1.0, 0.05, 1.0],
    compliance_initial=[3e-5, 3e-5, 1e-7, 0.05, 0.005, 0.05],
    coupling_dofs=[], failure_min_load=[1000.0, 1000.0, 1000.0, 20.0, 20.0, 20.0])
LOAD_DOFS = ('anterior_drawer', 'distraction', 'internal_rotation')  # the gait's LOAD DOFs
LOAD_UNITS = {'anterior_drawer': 'N', 'distraction': 'N', 'internal_rotation': 'N*m'}
AIM = 5.0          # the ILC aim: first cycle's RMS error / a learned cycle's
LIFTOFF_SEEN = 1e-6  # m: a lift-off the rim's LVDTs resolve (~1 um)


def ilc_params(time_scale: float):
    """The study's ILC, measured on the default tray knee at --time-scale 10.

    The compression is learned (the AP force and IE torque follow the compression's
    coupling in the dished insert and are left to the inner loop: learned, their
    corrections rang the servo into its oscillation hold); gain 0.4 and a Q-filter at 1 Hz
    at time scale 10, scaled with it (the stance's content is the same in its own time;
    gain 0.6 at 1.5 Hz rang the servo as well); lead 0.05 s (the load loop's lag); the
    divergence guard at 2x the best cycle's error (the inner loop's own cycle-to-cycle
    scatter is +-30 %, measured without ILC) and three cycles of patience.

    Parameters
    ----------
    time_scale : float
        The gait cycle's time stretch (--time-scale).

    Returns
    -------
    hexabio_control.ilc.ILCParams
        Gain 0.4, lead 0.005 * time_scale s, q_cutoff 10 / time_scale Hz, divergence
        factor 2, patience 3, the DOF distraction.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.ilc import ILCParams
    return ILCParams(gain=0.4, lead=0.05 * time_scale / 10.0, q_cutoff=10.0 / time_scale,
                     divergence_factor=2.0, patience=3, dofs=['distraction'])


def knee_params():
    """The knee's joint load controller parameters (KNEE_PARAMS over the defaults).

    Returns
    -------
    hexabio_control.joint_load.JointLoadParams
        The parameters.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.joint_load import JointLoadParams
    return JointLoadParams(**KNEE_PARAMS)


# --- one trial ------------------------------------------------------------------------------

def run_trial(label: str, out: Path, rig, lp, knee, spec_path: Path, frames, frames_path,
              params, ilc, ilc_path, mode: str, progress=None) -> dict[str, Any]:
    """One trial, offline or through the graph in lockstep, into out/label/bag.

    The trial is checked first (hexabio_bringup.load_trials.check_load_trial, the JCS
    targets against the controller's motion limits); the redundant leg preloads.

    Parameters
    ----------
    label : str
        The trial's name ('ilc', 'baseline'): its directory in out.
    out : Path
        The study's directory.
    rig : hexabio_kinematics.rig.Rig
        The rig.
    lp : hexabio_control.joint_load.LoadProtocol
        The gait protocol (JCS coordinates).
    knee : hexabio_sim.specimens.knee.KneeSpecimen
        The specimen (reset before the trial).
    spec_path : Path
        Its file (the graph's sim_rig reads it).
    frames : joint_frames.JointFrames
        The knee's anatomical frames.
    frames_path : Path
        Their file (for the graph).
    params : hexabio_control.joint_load.JointLoadParams
        The controller's parameters.
    ilc : hexabio_control.ilc.ILCParams or None
        The learning; None: no ILC.
    ilc_path : Path
        Its file (for the graph).
    mode : {'offline', 'processes', 'composed'}
        How the trial runs.
    progress : callable, optional
        progress(t, total) of the simulated time, s.

    Returns
    -------
    dict
        The runner's statistics (with clock).

    Raises
    ------
    hexabio_control.protocol.spec.ProtocolError
        When the protocol is beyond the rig, the load cell, the interlock or the
        controller's motion limits.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.load_trials import check_load_trial
    from hexabio_control.joint_frames import coordinates_for
    from hexabio_control.joint_load import check_jcs_targets
    interlock, trial_params = check_load_trial(rig, lp, params, None, 'active', frames)
    # the workspace and the loads checked there; the controller's motion limits here
    check_jcs_targets(lp, coordinates_for(rig, lp, frames), params)
    run_dir = out / label
    run_dir.mkdir(parents=True, exist_ok=True)
    bag = run_dir / 'bag'
    meta = {'trial_id': uuid.uuid4().hex[:12], 'protocol': lp.name,
            'protocol_source': str(out / 'protocol.yaml'), 'controller': 'adaptive',
            'specimen': knee.name, 'study': 'tibial-tray', 'ilc': 'on' if ilc else 'off',
            'mode': mode, 'joint_load_params': params.model_dump_json(),
            'started': time.strftime('%Y-%m-%dT%H:%M:%S%z')}
    knee.reset()
    if mode == 'offline':
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_bringup.offline import OfflineConfig, run_offline
        cfg = OfflineConfig(rig=rig, sim_params=trial_params, specimen=knee, joint_load=params,
                            joint_frames=frames, ilc=ilc, preload='active')
        stats = run_offline(cfg, lp, bag, meta, progress)
        stats.setdefault('clock', 'offline')
    else:
        # the ROS graph (rclpy, messages): on use, an offline trial needs none of it
        from hexabio_bringup.graph_trial import run_graph_load_trial
        stats = run_graph_load_trial(lp, str(spec_path), params, bag, run_dir, meta,
                                     mode=mode, progress=progress, clock='lockstep',
                                     load_limits=interlock, preload='active',
                                     joint_frames_file=str(frames_path),
                                     ilc_params_file=str(ilc_path) if ilc else None)
    return stats


# --- the analysis (from the bag) ----------------------------------------------------------

def analyse(bag: Path, lp, coords, knee, cycle: dict, q_cutoff: float,
            liftoff_every: int = 5) -> dict[str, Any]:
    """The JCS loads and kinematics of a trial against the demanded, and the tray's lift-off.

    Loads and coordinates are the estimator's (specimen wrench and pose, through the
    joint's frames); the lift-off is the seat model's at the simulation's true pose.

    Parameters
    ----------
    bag : Path
        The trial's bag.
    lp : hexabio_control.joint_load.LoadProtocol
        The gait protocol.
    coords : joint_frames.JcsCoordinates
        The protocol's coordinates (coordinates_for).
    knee : hexabio_sim.specimens.knee.KneeSpecimen
        The specimen (its tray_state).
    cycle : dict of str to ndarray
        The protocol's stance_cycle (percent of the gait cycle).
    q_cutoff : float
        The ILC's Q-filter cutoff, Hz: the in-band errors are low-passed there.
    liftoff_every : int, optional
        Every how many true poses the lift-off is evaluated.

    Returns
    -------
    dict
        cycles: per analysed cycle (0-based) rms_<dof> and rms_in_band_<dof> of each of
        LOAD_DOFS (demanded - measured, N or N*m) and rms_flexion (rad); tray (None without
        a tray or truth): per_cycle percent, anterior_m and posterior_m over the stance
        (m), their peaks, anterior_liftoff_fraction (of the stance above LIFTOFF_SEEN) and
        percent_at_peak_anterior; aborts; complete; series and first_series (the last and
        the first analysed cycle's percent, load, demand and q); peak_compression (N).
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from scipy.signal import butter, sosfiltfilt

    from hexabio_bringup.record.bag import read_series
    from hexabio_bringup.report.trial_report import EVENTS, trial_start
    from hexabio_control.gait import percent_of_cycle
    from hexabio_control.joint_load import position_targets
    from hexabio_control.protocol.timeline import EVENT_ABORT
    from hexabio_kinematics.transforms import poses_from_xyzrpy

    series = read_series(bag, [TOPICS['specimen_wrench'], TOPICS['specimen_pose'],
                               TOPICS['sim_specimen_pose_true'], EVENTS, TOPICS['setpoint_pose']])
    t0, _ = trial_start(series)
    wr, po = series[TOPICS['specimen_wrench']], series[TOPICS['specimen_pose']]
    t_w = (wr['stamp_ns'] - t0) * 1e-9
    t_p = (po['stamp_ns'] - t0) * 1e-9
    T = poses_from_xyzrpy(po['xyzrpy'])
    k = np.clip(np.searchsorted(t_p, t_w), 0, len(t_p) - 1)  # the pose of each wrench
    meas = [coords.measure(wr['wrench'][i], T[k[i]]) for i in range(len(t_w))]
    load = np.array([m[0] for m in meas])
    q = np.array([coords.absolute(m[1]) for m in meas])
    _, targets = position_targets(lp, coords)
    demand = targets.sample(t_w).offset  # loads, and absolute JCS values on POSITION DOFs
    phase = max(lp.targets.phases, key=lambda p: p.cycles)
    first = phase.motion_start + phase.preconditioning_cycles * phase.period
    P = phase.period
    idx = {n: i for i, n in enumerate(lp.dof_names)}
    sos = butter(2, q_cutoff, fs=1.0 / float(np.median(np.diff(t_w))), output='sos')
    cycles = []
    for c in range(phase.cycles):
        m = (t_w >= first + c * P) & (t_w < first + (c + 1) * P)
        if np.count_nonzero(m) < 20:
            break
        row: dict[str, Any] = {'cycle': c}
        for name in LOAD_DOFS:
            e = demand[m, idx[name]] - load[m, idx[name]]
            row[f'rms_{name}'] = float(np.sqrt(np.mean(e ** 2)))
            row[f'rms_in_band_{name}'] = float(np.sqrt(np.mean(sosfiltfilt(sos, e) ** 2)))
        e = q[m, idx['flexion']] - demand[m, idx['flexion']]
        row['rms_flexion'] = float(np.sqrt(np.mean(e ** 2)))
        cycles.append(row)
    # lift-off, from the truth of the tibia's pose
    tray = None
    true = series.get(TOPICS['sim_specimen_pose_true'])
    if knee.spec.tray is not None and true is not None and len(true['t']):
        t_t = (true['stamp_ns'] - t0) * 1e-9
        T_true = poses_from_xyzrpy(true['xyzrpy'])
        sel = np.arange(0, len(t_t), liftoff_every)
        states = [knee.tray_state(T_true[i]) for i in sel]
        ant = np.array([s['anterior_liftoff'] for s in states])
        post = np.array([s['posterior_liftoff'] for s in states])
        ts = t_t[sel]
        tray = {'per_cycle': []}
        for c in range(len(cycles)):
            m = (ts >= first + c * P) & (ts < first + (c + 1) * P)
            pct = percent_of_cycle(ts[m] - first - c * P, cycle)
            stance = np.isfinite(pct)
            a, b = ant[m][stance], post[m][stance]
            tray['per_cycle'].append({
                'cycle': c, 'percent': pct[stance].tolist(), 'anterior_m': a.tolist(),
                'posterior_m': b.tolist(),
                'peak_anterior_m': float(a.max()) if a.size else 0.0,
                'peak_posterior_m': float(b.max()) if b.size else 0.0,
                'anterior_liftoff_fraction': float(np.mean(a > LIFTOFF_SEEN)) if a.size
                else 0.0,
                'percent_at_peak_anterior': float(pct[stance][np.argmax(a)]) if a.size
                else None})
    ev = series.get(EVENTS)
    aborts = [] if ev is None else [str(msg) for e, msg in zip(ev['event'], ev['message'])
                                    if e == EVENT_ABORT]
    def series(start):  # one cycle's samples over its percent of the gait cycle
        m = (t_w >= start) & (t_w < start + P)
        return {'percent': percent_of_cycle(t_w[m] - start, cycle).tolist(),
                'load': load[m].tolist(), 'demand': demand[m].tolist(), 'q': q[m].tolist()}
    return {'cycles': cycles, 'tray': tray, 'aborts': aborts,
            'complete': len(cycles) == phase.cycles and not aborts,
            'series': series(first + (len(cycles) - 1) * P), 'first_series': series(first),
            'peak_compression': float(-np.min(load[:, idx['distraction']]))}


def ilc_figures(rows: list[dict]) -> dict[str, Any]:
    """The learning figures per load DOF, and whether the aim (AIM x in 10 cycles) was met.

    Parameters
    ----------
    rows : list of dict
        analyse's cycles (at least one).

    Returns
    -------
    dict
        Per name of LOAD_DOFS: rms and rms_in_band per cycle, unit, first_over_best (the
        first cycle's RMS over the least of cycles 2-10), first_over_last,
        first_over_best_in_band (each None when undefined) and aim_met (first_over_best
        >= AIM).
    """
    out = {}
    for name in LOAD_DOFS:
        r = [row[f'rms_{name}'] for row in rows]
        rb = [row[f'rms_in_band_{name}'] for row in rows]
        learned = r[1:10]
        out[name] = {'rms': r, 'rms_in_band': rb, 'unit': LOAD_UNITS[name],
                     'first_over_best': r[0] / min(learned) if learned and min(learned) > 0
                     else None,
                     'first_over_last': r[0] / r[-1] if len(r) > 1 and r[-1] > 0 else None,
                     'first_over_best_in_band': rb[0] / min(rb[1:10])
                     if len(rb) > 1 and min(rb[1:10]) > 0 else None}
        out[name]['aim_met'] = bool((out[name]['first_over_best'] or 0.0) >= AIM)
    return out


# --- figures --------------------------------------------------------------------------------

def plot(out: Path, analyses: dict[str, dict], lp) -> list[str]:
    """Write the study's figures (of the ILC trial, or the baseline without one).

    liftoff.png (Fig 6.7, um; with a tray), kinematics.png (the last analysed cycle's JCS
    coordinates, mm and deg), loads.png (the first and last analysed cycles' loads against
    the demanded, compression positive) and ilc.png (the RMS error per cycle of every
    trial).

    Parameters
    ----------
    out : Path
        The directory to write to.
    analyses : dict of str to dict
        Per trial label, analyse's result.
    lp : hexabio_control.joint_load.LoadProtocol
        The protocol (its DOF names).

    Returns
    -------
    list of str
        The file names written.
    """
    # matplotlib (~0.5 s): on use, only the figures need it
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    written = []
    main = analyses.get('ilc') or analyses.get('baseline')
    tray = main['tray']
    if tray is not None:
        fig, axs = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
        for row in tray['per_cycle']:
            for ax, key in zip(axs, ('anterior_m', 'posterior_m')):
                ax.plot(row['percent'], np.asarray(row[key]) * 1e6, lw=1,
                        label=f'cycle {row["cycle"] + 1}')
        for ax, side in zip(axs, ('anterior', 'posterior')):
            ax.set_xlabel('% of the gait cycle')
            ax.set_title(f'{side} lift-off of the tray')
            ax.grid(alpha=0.3)
        axs[0].set_ylabel('lift-off, um')
        axs[0].legend(fontsize=7)
        written.append(_save(fig, out / 'liftoff.png'))
    names = lp.dof_names
    s = main['series']
    pct = np.asarray(s['percent'])
    fig, axs = plt.subplots(2, 3, figsize=(12, 6))
    q = np.asarray(s['q'])
    for i, ax in enumerate(axs.flat):
        scale, unit = (1e3, 'mm') if i < 3 else (180 / math.pi, 'deg')
        ax.plot(pct, q[:, i] * scale)
        ax.set_title(f'{names[i]}, {unit}')
        ax.set_xlabel('% of the gait cycle')
        ax.grid(alpha=0.3)
    fig.suptitle('JCS kinematics, last analysed cycle (measured)')
    written.append(_save(fig, out / 'kinematics.png'))
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    for ax, name in zip(axs, LOAD_DOFS):
        i = names.index(name)
        sign = -1.0 if name == 'distraction' else 1.0  # compression shown positive
        for label, ser, style in (('first analysed cycle', main['first_series'], ':'),
                                  ('last analysed cycle', s, '-')):
            ax.plot(ser['percent'], sign * np.asarray(ser['load'])[:, i], style, label=label)
        ax.plot(s['percent'], sign * np.asarray(s['demand'])[:, i], 'k--', lw=1,
                label='demanded')
        ax.set_title(('compression' if name == 'distraction' else name)
                     + f', {LOAD_UNITS[name]}')
        ax.set_xlabel('% of the gait cycle')
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    written.append(_save(fig, out / 'loads.png'))
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    for ax, name in zip(axs, LOAD_DOFS):
        for label, a in analyses.items():
            r = [row[f'rms_{name}'] for row in a['cycles']]
            ax.plot(np.arange(1, len(r) + 1), r, 'o-', label=label)
        ax.set_title(f'RMS error, {name} ({LOAD_UNITS[name]})')
        ax.set_xlabel('analysed cycle')
        ax.set_yscale('log')
        ax.grid(alpha=0.3)
    axs[0].legend()
    written.append(_save(fig, out / 'ilc.png'))
    return written


def _save(fig, path: Path) -> str:
    # matplotlib (~0.5 s): on use, only the figures need it
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


# --- the study ------------------------------------------------------------------------------

def run_study(args) -> dict[str, Any]:
    """Run the study of the parsed arguments and write DIR (module docstring).

    Parameters
    ----------
    args : argparse.Namespace
        build_parser's arguments, checked by main.

    Returns
    -------
    dict
        The report (as tibial_tray.json, JSON-ready): study, specimen, specimen_file, draw,
        specimen_description, mode, cycles, time_scale, jcs, gait_profile, ilc_params;
        trials: per trial its cycles, errors (ilc_figures), complete, aborts,
        invalid_reasons, run, controller_ilc and liftoff (the per-cycle figures); ilc_aim;
        figures; invalid_reasons (those that fail the study) and valid.

    Raises
    ------
    hexabio_control.protocol.spec.ProtocolError
        When the protocol is invalid or beyond the rig.
    hexabio_sim.specimens.base.SpecimenError
        When the specimen file is invalid.
    hexabio_control.joint_frames.JointFramesError
        When the joint's frames cannot be made from the landmarks.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_biomech import jcs
    from hexabio_control.gait import gait_protocol_dict, KEY_POINTS, SOURCE, stance_cycle
    from hexabio_control.joint_frames import coordinates_for, read_joint_frames, write_joint_frames
    from hexabio_control.joint_load import load_protocol_from_dict
    from hexabio_kinematics import default_rig
    from hexabio_sim.specimens import specimen_from_dict
    from hexabio_sim.specimens.knee import random_knee_dict, read_knee_dict, tray_knee_path

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    rig = default_rig()
    spec_path = Path(args.specimen) if args.specimen else tray_knee_path()
    doc = read_knee_dict(spec_path)
    if args.draw is not None:  # a random knee of that base (one the tuning never saw)
        doc = random_knee_dict(np.random.default_rng(args.draw), doc,
                               name=f'{doc["name"]}-draw{args.draw}')
    knee = specimen_from_dict(rig, doc, str(spec_path))
    (out / 'specimen.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))
    rng = np.random.default_rng(args.seed)
    femur, tibia = knee.landmarks(rng, args.digitising_noise)
    frames_path = write_joint_frames(out / 'joint_frames.yaml', knee.side, femur, tibia)
    frames = read_joint_frames(frames_path)
    params = knee_params()
    cycle_args = dict(time_scale=args.time_scale)
    pdoc = gait_protocol_dict(cycles=args.cycles, **cycle_args)
    (out / 'protocol.yaml').write_text(yaml.safe_dump(pdoc, sort_keys=False))
    lp = load_protocol_from_dict(pdoc, str(out / 'protocol.yaml'),
                                 load_limit=params.load_limit,
                                 motion_limit=params.motion_limit)
    cycle = stance_cycle(**cycle_args)
    ilc = ilc_params(args.time_scale)
    ilc_path = out / 'ilc.yaml'
    ilc_path.write_text(yaml.safe_dump(ilc.model_dump(mode='json'), sort_keys=False))
    coords = coordinates_for(rig, lp, frames)
    labels = ([] if args.no_ilc else ['ilc']) + ([] if args.no_baseline else ['baseline'])
    analyses, runs, invalid, failures = {}, {}, {}, {}
    for label in labels:
        progress = None if args.quiet else _progress(label)
        stats = run_trial(label, out, rig, lp, knee, out / 'specimen.yaml', frames,
                          frames_path, params, ilc if label == 'ilc' else None, ilc_path,
                          args.mode, progress)
        a = analyse(out / label / 'bag', lp, coords, knee, cycle, ilc.q_cutoff)
        analyses[label], runs[label] = a, stats
        judged = {'run': stats, 'aborts': a['aborts'], 'complete': a['complete'],
                  'primary': 'distraction', 'units': {'distraction': 'N'},
                  'peak_target_load': float(np.max(cycle['axial_force'])),
                  'peak_primary_load': a['peak_compression']}
        invalid[label] = validity.load_trial_validity(judged)
        # the baseline's own control failing (a hold, an abort) is a result, as in the
        # load-trials table; only a failure of its run (a node, the recording) fails the study
        failures[label] = validity.load_table_failures(judged, baseline=label == 'baseline')
    report: dict[str, Any] = {
        'study': 'tibial-tray', 'specimen': knee.summary(), 'specimen_file': str(spec_path),
        'draw': args.draw, 'specimen_description': doc.get('description', ''),
        'mode': args.mode, 'cycles': args.cycles, 'time_scale': args.time_scale,
        'jcs': {'conventions': jcs.__doc__.strip().split('\n\n')[0],
                'coordinates': list(jcs.JCS_COORDINATES), 'loads': list(jcs.JCS_LOADS),
                'side': knee.side, 'digitising_noise_m': args.digitising_noise,
                'home_coordinates': coords.q_home.tolist()},
        'gait_profile': {'source': SOURCE, 'key_points_percent': KEY_POINTS,
                         'stance_end_percent': 55.0, 'cycle_time_s': float(cycle['t'][-1]),
                         'peak_compression_N': float(np.max(cycle['axial_force'])),
                         'flexion_range_deg': [float(np.degrees(cycle['flexion'].min())),
                                               float(np.degrees(cycle['flexion'].max()))]},
        'ilc_params': ilc.model_dump(mode='json'),
        'trials': {}, 'invalid_reasons': [f'{k}: {r}' for k, v in failures.items() for r in v],
    }
    for label, a in analyses.items():
        entry = {'cycles': a['cycles'], 'errors': ilc_figures(a['cycles']),
                 'complete': a['complete'], 'aborts': a['aborts'],
                 'invalid_reasons': invalid[label],
                 'run': {k: v for k, v in runs[label].items() if k != 'ilc'}}
        if runs[label].get('ilc'):
            entry['controller_ilc'] = runs[label]['ilc']
        if a['tray'] is not None:
            entry['liftoff'] = [{k: v for k, v in row.items()
                                 if k not in ('percent', 'anterior_m', 'posterior_m')}
                                for row in a['tray']['per_cycle']]
        report['trials'][label] = entry
    if 'ilc' in analyses:
        report['ilc_aim'] = {n: report['trials']['ilc']['errors'][n]['aim_met']
                             for n in ('distraction',)}
    report['figures'] = plot(out, analyses, lp)
    report['valid'] = not report['invalid_reasons']
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.report.trial_report import json_ready
    report = json_ready(report)
    (out / 'tibial_tray.json').write_text(json.dumps(report, indent=2, default=str))
    return report


def _progress(label):
    def show(done: float, total: float) -> None:
        print(f'\r{label}: {done:6.1f} / {total:.1f} s', end='', file=sys.stderr, flush=True)
    return show


def summary_lines(report: dict) -> list[str]:
    """The terminal summary: RMS errors per cycle, lift-off peaks (um), the ILC's ratio.

    Parameters
    ----------
    report : dict
        run_study's report.

    Returns
    -------
    list of str
        The lines.
    """
    lines = []
    for label, tr in report['trials'].items():
        e = tr['errors']
        for name in LOAD_DOFS:
            r = ', '.join(f'{v:.3g}' for v in e[name]['rms'])
            lines.append(f'{label:8s} {name:16s} RMS per cycle ({e[name]["unit"]}): {r}')
        if tr.get('liftoff'):
            peaks = ', '.join(f'{row["peak_anterior_m"] * 1e6:.1f}' for row in tr['liftoff'])
            lines.append(f'{label:8s} anterior lift-off peak per cycle (um): {peaks}')
    if 'ilc' in report['trials']:
        d = report['trials']['ilc']['errors']['distraction']
        fb, fb_band = (f'{v:.2f}x' if v is not None else 'n/a (too few cycles)'
                       for v in (d['first_over_best'], d['first_over_best_in_band']))
        lines.append(f'ILC on the compression: first / best learned cycle {fb} '
                     f'(in band {fb_band}); aim {AIM:g}x: '
                     f'{"met" if d["aim_met"] else "not met"}')
    return lines


def build_parser() -> argparse.ArgumentParser:
    """The ``hexabio study tibial-tray`` parser (the options of the module docstring).

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    p = argparse.ArgumentParser(prog='hexabio study tibial-tray', description=__doc__.split(
        '\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--out', type=Path, required=True, help='output directory (new or empty)')
    p.add_argument('--cycles', type=int, default=10, help='analysed gait cycles (default 10)')
    p.add_argument('--time-scale', type=float, default=10.0,
                   help='quasi-static stretch of a 1 s gait cycle (default 10)')
    p.add_argument('--specimen', help='knee specimen file with a tray (default: the shipped)')
    p.add_argument('--mode', choices=('offline', 'processes', 'composed'), default='offline',
                   help='offline (the graph\'s cores in one process) or the lockstep graph')
    p.add_argument('--no-baseline', action='store_true', help='skip the trial without ILC')
    p.add_argument('--no-ilc', action='store_true', help='skip the trial with ILC')
    p.add_argument('--draw', type=int, metavar='SEED',
                   help='test a random knee drawn from the specimen (hexabio_sim.specimens.knee.'
                        'random_knee_dict with this seed) instead of the specimen itself')
    p.add_argument('--seed', type=int, default=0, help='digitising noise seed')
    p.add_argument('--digitising-noise', type=float, default=0.0005,
                   help='SD of each landmark coordinate, m (default 0.5 mm)')
    p.add_argument('--quiet', action='store_true')
    return p


def main(argv: list[str] | None = None) -> int:
    """``hexabio study tibial-tray``: run the study, write DIR and print the summary.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio study tibial-tray`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0 when the study is valid, 1 when it is not (the reasons last on stderr), 2 when
        --out already has results or the protocol, specimen or frames are invalid.

    Raises
    ------
    SystemExit
        With 2 from argparse for bad arguments.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    if args.cycles < 2:
        parser.error(f'--cycles must be at least 2 (ILC learns from one to the next), got '
                     f'{args.cycles}')
    if not (math.isfinite(args.time_scale) and 2.0 <= args.time_scale <= 100.0):
        parser.error(f'--time-scale must be in [2, 100], got {args.time_scale}')
    if not (math.isfinite(args.digitising_noise) and 0.0 <= args.digitising_noise <= 0.01):
        parser.error(f'--digitising-noise must be in [0, 0.01] m, got {args.digitising_noise}')
    if args.no_ilc and args.no_baseline:
        parser.error('--no-ilc with --no-baseline leaves no trial')
    if args.out.exists() and any(args.out.iterdir()):
        print(f'{prog}: {args.out} already has results: choose another --out', file=sys.stderr)
        return 2
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_control.joint_frames import JointFramesError
    from hexabio_control.protocol.spec import ProtocolError
    from hexabio_sim.specimens.base import SpecimenError
    try:
        report = run_study(args)
    except (ProtocolError, SpecimenError, JointFramesError) as err:
        print(f'{prog}: {err}', file=sys.stderr)
        return 2
    if not args.quiet:
        print(file=sys.stderr)
    print('\n'.join(summary_lines(report)))
    print(f'wrote {args.out}/tibial_tray.json, ' + ', '.join(report['figures']))
    return validity.exit_status(prog, {'tibial-tray': report['invalid_reasons']})


if __name__ == '__main__':
    sys.exit(main())
