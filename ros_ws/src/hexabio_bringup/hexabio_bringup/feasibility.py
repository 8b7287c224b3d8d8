"""Before anything moves: whether the rig can run this protocol as written.

A protocol file is validated for its form (hexabio_control.protocol: fields, a generic
+-50 mm / 30 deg box, steps); this module checks it against the rig it is about to run on,
so that a protocol beyond the rig is refused with the phase, the time and the limit instead
of starting motion and then having its setpoints refused one by one (a 25 deg rx bend is
within the generic box; the default rig reaches 14.5 deg: 1,215 setpoints were refused
mid-trial, issue #18).

The setpoints are evaluated on the trial's own 1 ms grid (``Envelope.period``, the servo's
rate), from the trial start through the end, and each is checked the way the leg servo will
check it (hexabio_control.servo.LegServo.set_setpoint), plus the limits the servo does not
see:

- workspace (hexabio_kinematics.workspace.limit_margins): both leg sets' strokes, joint
  angles and distance to singularity (the actuator strokes less the servo's
  ``stroke_margin``), and in a trial that drives the redundant leg (active preload) its
  stroke and joint angles. A trial that does not drive it gets its first violation as a
  note in the report instead: the wrist study's RUD replays tilt 14-15 deg about the wrist
  COR, past the redundant leg's 0.35 rad platform joint (the default rig's tilt reach is
  14.5 deg with it, 22.5 deg without), which a real rig runs with that leg unmounted;
- leg velocities J @ twist against the legs' velocity limit (the smaller of the rig's
  ``limits.max_leg_velocity`` and the servo's ``max_velocity``);
- the legs' acceleration as the servo judges it: within any max_velocity /
  max_setpoint_acceleration window (19.6 ms) a leg's velocity J @ twist may change by
  max_velocity at most (``ServoParams.max_setpoint_acceleration``);
- load protocols (hexabio_control.joint_load): the target loads at the COR (the follower
  load included, all DOFs at once) against the legs' force limit at home
  (hexabio_preload.capacity.LoadCapacity.leg_forces), the load cell's full scale and the
  rig's specimen-load interlock; their POSITION DOFs' motion as above (the LOAD DOFs'
  motion is the specimen's answer, bounded on line by the controller's motion_limit).

A refusal is a ProtocolError, one entry per kind of limit, at its first violation, e.g.
``phases.0: phase bend_rx at t = 3.420 s: rx 25.0 deg: actuator leg 2 stroke exceeded``.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable

import numpy as np

from hexabio_control.joint_frames import coordinates_for
from hexabio_control.joint_load import check_jcs_targets, DOF_POSITION
from hexabio_control.protocol.spec import AXES, ProtocolError
from hexabio_kinematics.workspace import limit_margins, platform_poses, violated

CHUNK = 20000  # samples evaluated at once (memory: ~20 MB of poses and margins)
WORKSPACE_STRIDE = 10  # every 10 ms: see _first_unreachable


@dataclass(frozen=True)
class Envelope:
    """What a trial must stay within (SI).

    Build it from the trial's inputs with ``envelope``; the defaults are the shipped
    sim_default.yaml's and ServoParams'.

    Attributes
    ----------
    max_leg_velocity : float
        The legs' velocity limit, m/s.
    max_leg_acceleration : float
        The servo's setpoint acceleration limit, m/s^2 (judged over a window:
        acceleration_time).
    stroke_margin : float
        Kept from each end of an actuator's stroke, m.
    period : float
        Time between setpoints, s.
    max_leg_force : float
        The legs' force limit, N.
    load_cell_full_scale : tuple of 6 float or None
        The load cell's full scale [Fx, Fy, Fz, Tx, Ty, Tz], N and N*m (None: not checked).
    specimen_load : tuple of 6 float or None
        The specimen-load interlock at the COR, N and N*m (None: not checked).
    redundant_leg : bool
        The trial drives the redundant leg (active preload): its limits refuse a protocol;
        false: they only make a note.
    """

    max_leg_velocity: float = 0.2                      # m/s
    max_leg_acceleration: float = 9000.0 / 884.0       # m/s^2 (servo: over a window, below)
    stroke_margin: float = 1e-3                        # m kept from each actuator stroke end
    period: float = 1e-3                               # s between setpoints
    max_leg_force: float = 9000.0                      # N
    load_cell_full_scale: tuple[float, ...] | None = None   # Fx..Tz, N and N*m
    specimen_load: tuple[float, ...] | None = None      # the interlock, N and N*m at the COR
    # the redundant leg's limits refuse a protocol only in a trial that drives that leg
    # (active preload); otherwise they are a note (see check)
    redundant_leg: bool = True

    @property
    def acceleration_time(self) -> float:
        """The servo's window of the legs' acceleration (LegServo), s.

        Returns
        -------
        float
            max_leg_velocity / max_leg_acceleration, s: within it a leg's velocity may
            change by max_leg_velocity at most.
        """
        return self.max_leg_velocity / self.max_leg_acceleration


def envelope(sim_params: Any, servo: Any, redundant_leg: bool = True) -> Envelope:
    """The Envelope of a trial from its simulation and servo parameters.

    Parameters
    ----------
    sim_params : hexabio_sim SimParams
        Its limits (leg velocity and force, the specimen-load interlock) and load cell (full
        scale).
    servo : hexabio_control ServoParams
        Its max_velocity, max_setpoint_acceleration, stroke_margin, rate and max_force.
    redundant_leg : bool, optional
        The trial drives the redundant leg (active preload).

    Returns
    -------
    Envelope
        The smaller of the rig's and the servo's leg velocity and force limits, the servo's
        acceleration limit, stroke margin and setpoint period (1 / rate), the load cell's full
        scale and the interlock.
    """
    lim = sim_params.limits
    return Envelope(redundant_leg=redundant_leg,
                    max_leg_velocity=min(lim.max_leg_velocity, servo.max_velocity),
                    max_leg_acceleration=servo.max_setpoint_acceleration,
                    stroke_margin=servo.stroke_margin, period=1.0 / servo.rate,
                    max_leg_force=min(lim.max_leg_force, servo.max_force),
                    load_cell_full_scale=tuple(sim_params.load_cell.full_scale),
                    specimen_load=tuple(lim.specimen_load))


def leg_velocities(rig: Any, offsets: np.ndarray, rates: np.ndarray,
                   T_base_platform: np.ndarray | None = None) -> np.ndarray:
    """Actuator leg velocities of COR offsets moving at their rates.

    Per leg i, u_i . v: u_i the unit vector from its base joint to its platform joint, v the
    platform's velocity at that joint.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    offsets : (N, 6) ndarray
        COR offsets from home (protocol coordinates), m and rad.
    rates : (N, 6) ndarray
        Their rates: m/s and the X-Y-Z fixed-angle rates, rad/s.
    T_base_platform : (N, 4, 4) ndarray, optional
        The platform poses of the offsets in base, if already computed (default:
        platform_poses).

    Returns
    -------
    (N, 6) ndarray
        The actuator legs' velocities, m/s (+ = lengthening).
    """
    q, dq = np.asarray(offsets, dtype=float), np.asarray(rates, dtype=float)
    T = platform_poses(rig, q) if T_base_platform is None else T_base_platform
    R_hc = (rig.T_home @ rig.T_platform_cor)[:3, :3]
    c4, s4, c5, s5 = np.cos(q[:, 4]), np.sin(q[:, 4]), np.cos(q[:, 5]), np.sin(q[:, 5])
    # COR angular velocity in home COR axes: drx Rz Ry e_x + dry Rz e_y + drz e_z
    w_local = (dq[:, 3:4] * np.stack([c5 * c4, s5 * c4, -s4], axis=1)
               + dq[:, 4:5] * np.stack([-s5, c5, np.zeros_like(c5)], axis=1))
    w_local[:, 2] += dq[:, 5]
    w = w_local @ R_hc.T
    v_cor = dq[:, :3] @ R_hc.T
    p_cor = T[:, :3, :3] @ rig.T_platform_cor[:3, 3] + T[:, :3, 3]
    joints = _joints(rig, T)
    v = v_cor[:, None, :] + np.cross(w[:, None, :], joints - p_cor[:, None, :])
    d = joints - rig.base_points
    u = d / np.linalg.norm(d, axis=2, keepdims=True)
    return (u * v).sum(axis=2)


def _joints(rig: Any, T: np.ndarray) -> np.ndarray:
    """Platform joint centres (N, 6, 3) in base of poses T (N, 4, 4).

    With matmul: einsum's generic loop is ~10x slower here.
    """
    return np.swapaxes(T[:, :3, :3] @ rig.platform_points.T, 1, 2) + T[:, None, :3, 3]


def _where(protocol: Any, k: int, t: float) -> tuple[str, str]:
    """(field path, "phase NAME at t = T s") of sample phase index k at protocol time t."""
    if k >= 0:
        return f'phases.{k}', f'phase {protocol.phases[k].name} at t = {t:.3f} s'
    if t <= protocol.move_time:
        return 'move_time', f'the move to start_pose at t = {t:.3f} s'
    return 'start_pose', f'holding start_pose at t = {t:.3f} s'


def _values(q: np.ndarray, units: tuple[str, ...] | None = None) -> str:
    """"rx 25.0 deg, z -0.30 mm" of the nonzero entries of an offset or rate (6,)."""
    parts = []
    for i, a in enumerate(AXES):
        if abs(q[i]) > 1e-12:
            if units is not None:
                parts.append(f'{a} {q[i]:.4g} {units[i]}')
            elif i < 3:
                parts.append(f'{a} {q[i] * 1e3:.2f} mm')
            else:
                parts.append(f'{a} {math.degrees(q[i]):.1f} deg')
    return ', '.join(parts) or 'home'


def _rate_units(q: np.ndarray) -> str:
    return ', '.join(f'{a} {q[i] * 1e3:.3g} mm/s' if i < 3 else
                     f'{a} {math.degrees(q[i]):.3g} deg/s'
                     for i, a in enumerate(AXES) if abs(q[i]) > 1e-12) or 'at rest'


def _stroke_ok(rig: Any, T: np.ndarray, margin: float) -> np.ndarray:
    """(N, 6) bool: each actuator leg of poses T (N, 4, 4) at least margin m inside its stroke.

    The leg servo's own check of a setpoint.
    """
    L = np.linalg.norm(_joints(rig, T) - rig.base_points, axis=2)
    lo, hi = rig.stroke('actuator')
    return (L >= lo + margin) & (L <= hi - margin)


def _first_unreachable(rig: Any, q: np.ndarray, T: np.ndarray, margin: float,
                       mine: Callable[[str], bool]) -> int | None:
    """Index of the first offset of q (N, 6) (poses T) beyond a limit that is mine, or None.

    The limits are limit_margins' whose name is mine(name). The actuator strokes (what the
    servo checks) less margin m are checked at every sample when they are mine. The other
    limits (joint angles and singularity vary smoothly and are never the servo's) at every
    WORKSPACE_STRIDE-th sample, the extremes of each DOF and the first stroke failure, then
    at every sample up to the first failure.
    """
    def bad_of(idx: np.ndarray) -> np.ndarray:
        m = [v for k, v in limit_margins(rig, q[idx]).items() if mine(k)]
        return idx[~np.all(np.stack(m) >= 0.0, axis=0)] if m else idx[:0]
    stroke_bad = (np.flatnonzero(~_stroke_ok(rig, T, margin).all(axis=1))
                  if mine('actuator leg 0 stroke') else np.zeros(0, dtype=int))
    extremes = np.r_[q.argmin(axis=0), q.argmax(axis=0)]
    idx = np.unique(np.r_[np.arange(0, len(q), WORKSPACE_STRIDE), len(q) - 1, extremes,
                          stroke_bad[:1]])
    bad = bad_of(idx)
    if len(bad) and bad[0] > 0:  # the first failing sample at full resolution
        lo = idx[max(np.searchsorted(idx, bad[0]) - 1, 0)]
        bad = bad_of(np.arange(lo, bad[0] + 1))
    first = [int(x[0]) for x in (bad, stroke_bad) if len(x)]
    return min(first) if first else None


def motion_problems(rig: Any, protocol: Any, env: Envelope,
                    moving: np.ndarray | None = None,
                    notes: list[str] | None = None) -> list[tuple[str, str]]:
    """The first sample of a protocol beyond each kind of limit, on its setpoint grid.

    The kinds: the workspace (limit_margins, the actuator strokes less env.stroke_margin),
    the leg velocity and the leg acceleration (as Envelope), each at its first violation.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    protocol : hexabio_control.protocol.Protocol
        The motion, sampled every env.period s from 0 through its duration.
    env : Envelope
        The limits.
    moving : (6,) array_like of bool, optional
        The DOFs whose offsets are motions (a load protocol's POSITION DOFs; default all);
        the others are held at 0.
    notes : list of str, optional
        Without env.redundant_leg, the redundant leg's first violation is appended here
        instead of refused (None: its limits are not checked then).

    Returns
    -------
    list of tuple of (str, str)
        (field path, message) per kind of limit exceeded, e.g. ('phases.0', 'phase bend_rx
        at t = 3.420 s: rx 25.0 deg: actuator leg 2 stroke exceeded'); [] when it fits.
    """
    mask = np.ones(6, dtype=bool) if moving is None else np.asarray(moving, dtype=bool)
    if not mask.any():
        return []
    n = int(math.floor(protocol.duration / env.period + 1e-9)) + 1
    found: dict[str, tuple[str, str]] = {}
    window = int(math.floor(env.acceleration_time / env.period * (1.0 + 1e-9)))
    Ld_prev = np.zeros((window, 6))  # the settling hold before the trial: at rest
    for start in range(0, n, CHUNK):
        t = np.arange(start, min(start + CHUNK, n)) * env.period
        s = protocol.sample(t)
        q = np.where(mask, s.offset, 0.0)
        dq = np.where(mask, s.velocity, 0.0)
        T = platform_poses(rig, q)
        for kind in ('workspace', 'redundant'):
            # the six legs' limits and, when the trial drives it, the redundant leg's: refused;
            # the redundant leg's when it does not: a note
            if kind in found or (kind == 'redundant' and (env.redundant_leg or notes is None)):
                continue
            mine = ((lambda k: env.redundant_leg or not k.startswith('redundant'))
                    if kind == 'workspace' else (lambda k: k.startswith('redundant')))
            j = _first_unreachable(rig, q, T, env.stroke_margin, mine)
            if j is None:
                continue
            names = [k for k in violated(rig, q[j]) if mine(k)] or [
                f"actuator leg {i} stroke (less the servo's {env.stroke_margin * 1e3:g} mm "
                'stroke_margin)' for i in range(6)
                if not _stroke_ok(rig, T[j:j + 1], env.stroke_margin)[0, i]]
            field, where = _where(protocol, s.phase_index[j], t[j])
            found[kind] = (field, f'{where}: {_values(q[j])}: ' + ', '.join(names[:3])
                           + ' exceeded')
            if kind == 'redundant':
                notes.append(f'{found.pop(kind)[1]} (not refused: this trial does not drive '
                             'the redundant leg; a real rig runs it with that leg unmounted)')
                found['redundant note'] = ('', '')
        Ld = leg_velocities(rig, q, dq, T)
        if 'velocity' not in found:
            v = np.abs(Ld).max(axis=1)
            bad = np.flatnonzero(v > env.max_leg_velocity)
            if len(bad):
                j = bad[0]
                i = int(np.abs(Ld[j]).argmax())
                field, where = _where(protocol, s.phase_index[j], t[j])
                found['velocity'] = (field, f'{where}: {_rate_units(dq[j])}: actuator leg {i} '
                                     f'velocity {Ld[j, i]:.4g} m/s beyond the legs\' limit '
                                     f'{env.max_leg_velocity:g} m/s')
        if 'acceleration' not in found and window > 0:
            # the leg velocities' largest change within the servo's window (LegServo)
            both = np.vstack([Ld_prev, Ld])
            change = np.zeros_like(Ld)
            for lag in range(1, window + 1):
                np.maximum(change, np.abs(Ld - both[window - lag:window - lag + len(Ld)]),
                           out=change)
            bad = np.flatnonzero(change.max(axis=1) > env.max_leg_velocity)
            if len(bad):
                j = bad[0]
                i = int(change[j].argmax())
                field, where = _where(protocol, s.phase_index[j], t[j])
                found['acceleration'] = (
                    field, f'{where}: {_rate_units(dq[j])}: actuator leg {i} acceleration: its '
                    f'velocity changes by {change[j, i]:.3g} m/s within '
                    f'{env.acceleration_time * 1e3:.3g} ms, beyond the legs\' '
                    f'{env.max_leg_acceleration:.3g} m/s^2')
        Ld_prev = np.vstack([Ld_prev, Ld])[-window:] if window > 0 else Ld_prev
        if {'workspace', 'velocity', 'acceleration'} <= set(found) and (
                env.redundant_leg or notes is None or 'redundant note' in found):
            break
    return [v for k, v in found.items() if k != 'redundant note']


LOAD_CELL_CHANNELS = ('Fx', 'Fy', 'Fz', 'Tx', 'Ty', 'Tz')
LOAD_UNITS = ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')


def load_problems(rig: Any, load_protocol: Any, env: Envelope, capacity: Any,
                  load_map: np.ndarray | None = None) -> list[tuple[str, str]]:
    """The first target load of a load protocol beyond each limit, on its setpoint grid.

    The limits: the legs' force at home, the load cell's full scale and the specimen-load
    interlock, for the targets of the LOAD and UNCONSTRAINED DOFs (the follower load
    included, all DOFs at once; the POSITION DOFs' load 0).

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig (its home pose).
    load_protocol : hexabio_control.joint_load.LoadProtocol
        The protocol; its targets are sampled every env.period s.
    env : Envelope
        The limits (max_leg_force; load_cell_full_scale and specimen_load when not None).
    capacity : hexabio_preload.capacity.LoadCapacity
        The rig's leg forces and load-cell readings of a load at the COR.
    load_map : (6, 6) ndarray, optional
        Maps a JCS protocol's loads to the COR's, N and N*m
        (joint_frames.JcsCoordinates.cor_load_map); None: the loads are the COR's.

    Returns
    -------
    list of tuple of (str, str)
        (field path, message) per limit exceeded; [] when the loads fit.
    """
    targets = load_protocol.targets
    loading = load_protocol.modes != DOF_POSITION
    n = int(math.floor(targets.duration / env.period + 1e-9)) + 1
    found: dict[str, tuple[str, str]] = {}
    # both are linear in the load at one pose: f = f0 + load @ F, reading = load @ C
    f0 = capacity.leg_forces(rig.T_home, np.zeros((1, 6)))[0]
    F = capacity.leg_forces(rig.T_home, np.eye(6)) - f0
    C = capacity.load_cell_reading(np.eye(6))
    for start in range(0, n, CHUNK):
        t = np.arange(start, min(start + CHUNK, n)) * env.period
        s = targets.sample(t)
        loads = np.where(loading, s.offset, 0.0)  # N, N*m applied to the specimen
        if load_map is not None:  # a JCS protocol's loads at the COR (at home)
            loads = loads @ load_map.T
        checks = []
        if 'legs' not in found:
            f = f0 + loads @ F
            checks.append(('legs', np.abs(f), env.max_leg_force,
                           lambda j, i: f'actuator leg {i} force {f[j, i]:.4g} N beyond the '
                           f'legs\' limit {env.max_leg_force:g} N (at home)'))
        if env.load_cell_full_scale is not None and 'load cell' not in found:
            r = loads @ C
            fs = np.asarray(env.load_cell_full_scale)
            checks.append(('load cell', np.abs(r) / fs, 1.0,
                           lambda j, i: f'load cell {LOAD_CELL_CHANNELS[i]} reads '
                           f'{r[j, i]:.4g} beyond its full scale {fs[i]:g}'))
        if env.specimen_load is not None and 'interlock' not in found:
            lim = np.asarray(env.specimen_load)
            checks.append(('interlock', np.abs(loads) / lim, 1.0,
                           lambda j, i: f'{AXES[i]} beyond the specimen-load interlock '
                           f'{lim[i]:g} {LOAD_UNITS[i]}'))
        for kind, x, limit, why in checks:
            bad = np.flatnonzero(x.max(axis=1) > limit)
            if len(bad):
                j = bad[0]
                i = int(x[j].argmax())
                field, where = _where(targets, s.phase_index[j], t[j])
                found[kind] = (field, f'{where}: load {_values(loads[j], LOAD_UNITS)}: '
                               + why(j, i))
    return list(found.values())


# (ids, envelope) -> (the objects, which keeps the ids valid; the notes)
_checked: dict[tuple, tuple] = {}


def check(rig: Any, protocol: Any, env: Envelope, capacity: Any = None,
          joint_frames: Any = None) -> list[str]:
    """Refuse a protocol the rig cannot run; the notes of one it can.

    A motion protocol is checked with motion_problems; a load protocol's POSITION DOFs so
    too and, with a capacity, its loads with load_problems. A ``coordinates: jcs`` load
    protocol needs joint_frames: its position targets are checked through the joint's JCS
    (joint_load.check_jcs_targets, the workspace only), its loads at the COR. A protocol
    once passed on a rig with an envelope (and a capacity, joint frames) is not checked
    again.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    protocol : hexabio_control.protocol.Protocol or hexabio_control.joint_load.LoadProtocol
        The protocol.
    env : Envelope
        The limits.
    capacity : hexabio_preload.capacity.LoadCapacity, optional
        A load protocol's loads are checked only with it.
    joint_frames : hexabio_control.joint_frames.JointFrames, optional
        The joint's frames, for a JCS load protocol.

    Returns
    -------
    list of str
        The notes: the redundant leg's first violation, passed in a trial that does not
        drive it (env.redundant_leg false).

    Raises
    ------
    ProtocolError
        The rig cannot run it: one entry per kind of limit, naming the phase, the time and
        the limit; or a JCS protocol without joint frames, or its targets beyond the
        workspace.
    """
    objects = (rig, protocol, capacity, joint_frames)
    key = (*map(id, objects), env)
    if key in _checked:
        return list(_checked[key][1])
    notes: list[str] = []
    targets = getattr(protocol, 'targets', None)
    if targets is None:
        problems = motion_problems(rig, protocol, env, notes=notes)
    elif getattr(protocol, 'coordinates', 'cor') == 'jcs':
        coords = coordinates_for(rig, protocol, joint_frames)
        check_jcs_targets(protocol, coords, None, rig)
        problems = ([] if capacity is None else
                    load_problems(rig, protocol, env, capacity, coords.cor_load_map()))
    else:
        problems = motion_problems(rig, targets, env, protocol.modes == DOF_POSITION, notes)
        if capacity is not None:
            problems += load_problems(rig, protocol, env, capacity)
    if problems:
        raise ProtocolError(f'{protocol.source} on rig {rig.name!r}', problems)
    if len(_checked) > 32:
        _checked.clear()
    _checked[key] = (objects, tuple(notes))
    return notes


def load_capacity(rig: Any, sim_params: Any) -> Any:
    """The LoadCapacity (hexabio_preload) of a rig with its simulation's limits.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    sim_params : hexabio_sim SimParams
        Its limits.max_leg_force (N) and load_cell.full_scale (N and N*m).

    Returns
    -------
    hexabio_preload.capacity.LoadCapacity
        With no preload margin (it plays no part in leg_forces).
    """
    # scipy.optimize and the preload model (~0.1 s): on use, only load protocols need them
    from hexabio_preload.capacity import LoadCapacity
    return LoadCapacity(rig, sim_params.limits.max_leg_force, 0.0,
                        sim_params.load_cell.full_scale)


def check_trial(rig: Any, protocol: Any, sim_params: Any, servo: Any,
                redundant_leg: bool = False, joint_frames: Any = None) -> list[str]:
    """Check a protocol against the envelope of a trial's simulation and servo parameters.

    check() with envelope(sim_params, servo, redundant_leg) and, for a load protocol (one
    with targets), the rig's load_capacity.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    protocol : hexabio_control.protocol.Protocol or hexabio_control.joint_load.LoadProtocol
        The protocol.
    sim_params : hexabio_sim SimParams
        The trial's simulation parameters.
    servo : hexabio_control ServoParams
        The trial's servo parameters.
    redundant_leg : bool, optional
        The trial drives the redundant leg (active preload), so its limits refuse too.
    joint_frames : hexabio_control.joint_frames.JointFrames, optional
        The joint's frames, for a JCS load protocol.

    Returns
    -------
    list of str
        The notes (see check).

    Raises
    ------
    ProtocolError
        The rig cannot run the protocol (see check).
    """
    cap = load_capacity(rig, sim_params) if hasattr(protocol, 'targets') else None
    return check(rig, protocol, envelope(sim_params, servo, redundant_leg), cap, joint_frames)
