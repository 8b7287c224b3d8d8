"""Trial report: tracking errors at the specimen COR, cycle timing, faults and events.

Coordinates. Poses are compared as protocol offsets (hexabio_control.protocol): the
[x, y, z, rx, ry, rz] (m, rad) of the COR in its home frame, T_base_cor_home = T_home @
T_platform_cor. The command is ``/hexabio/setpoint/pose`` (a platform pose in base, moved to
the COR with rig.T_platform_cor); the measurement is ``/hexabio/specimen/pose`` (the COR in
base, from the sensing legs); the ground truth, when recorded, ``/hexabio/sim/
specimen_pose_true``. Errors are measured - command per coordinate (angles wrapped to
[-pi, pi)), the command linearly interpolated at each measurement's header stamp (the command
that was active when the measurement was valid); measurements outside the command's time span
are left out. Statistics are over the protocol's analysed cycles, located from the trial
start: the first EVENT_TRIAL_START on ``/hexabio/trial/events``, else the first setpoint.

report.json is SI (m, rad, s); the plots show mm and deg.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import numpy.typing as npt

from hexabio_bringup.record.bag import read_metadata, read_series, typestore
from hexabio_bringup.report import plots
from hexabio_bringup.report.validity import INVALID_MARK, reasons_of
from hexabio_control.protocol.files import load_protocol, protocol_file
from hexabio_control.protocol.spec import AXES
from hexabio_control.protocol.timeline import EVENT_TRIAL_START, Protocol
from hexabio_core.streams import TOPICS
from hexabio_kinematics.rig import load_rig
from hexabio_kinematics.transforms import poses_from_xyzrpy, xyzrpy_from_poses

SETPOINT = TOPICS['setpoint_pose']
MEASURED = TOPICS['specimen_pose']
TRUE = TOPICS['sim_specimen_pose_true']
LEG_COMMAND = TOPICS['legs_command']
LEG_STATE = TOPICS['legs_state']
EVENTS = TOPICS['trial_events']
FAULTS = TOPICS['faults']
DEFAULT_PERIOD = 1e-3  # s, the 1 kHz loop of docs/architecture.md
LATE_FACTOR = 1.5  # a period longer than LATE_FACTOR x nominal is late
ANGULAR = np.array([False] * 3 + [True] * 3)


class ReportError(RuntimeError):
    """The bag lacks what a report needs."""


# -- poses -----------------------------------------------------------------------------------
def cor_offsets(rig: Any, xyzrpy_base: np.ndarray, frame: str = 'cor') -> np.ndarray:
    """Poses in base as protocol offsets of the COR from its home, m and rad.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig (its T_home and T_platform_cor).
    xyzrpy_base : (N, 6) array_like
        Poses in base as [x, y, z, rx, ry, rz] (X-Y-Z fixed angles,
        hexabio_kinematics.transforms), m and rad.
    frame : str, optional
        'cor': the poses are of the COR; 'platform': of the platform (moved to the COR with
        rig.T_platform_cor).

    Returns
    -------
    (N, 6) ndarray
        The COR's offsets [x, y, z, rx, ry, rz] in its home frame (T_home @
        T_platform_cor), m and rad.

    Raises
    ------
    ValueError
        A frame other than 'cor' or 'platform'.
    """
    T = poses_from_xyzrpy(np.asarray(xyzrpy_base, dtype=float).reshape(-1, 6))
    if frame == 'platform':
        T = T @ np.asarray(rig.T_platform_cor)
    elif frame != 'cor':
        raise ValueError(f"frame must be 'cor' or 'platform', got {frame!r}")
    T_home_inv = np.linalg.inv(np.asarray(rig.T_home) @ np.asarray(rig.T_platform_cor))
    return xyzrpy_from_poses(T_home_inv @ T)


def wrap_angles(e: np.ndarray) -> np.ndarray:
    """Wrap the angular columns of offset differences to [-pi, pi).

    Parameters
    ----------
    e : (N, 6) array_like
        Differences of offsets, m and rad.

    Returns
    -------
    (N, 6) ndarray
        A copy with columns 3..5 (rad) wrapped.
    """
    e = np.array(e, dtype=float)
    e[:, ANGULAR] = (e[:, ANGULAR] + np.pi) % (2 * np.pi) - np.pi
    return e


def interpolate_command(t_cmd: np.ndarray, q_cmd: np.ndarray,
                        t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The command at other stamps: linear between the bracketing commands.

    The command's stamps are sorted and duplicates keep the last command; its angles are
    unwrapped first.

    Parameters
    ----------
    t_cmd : (N,) ndarray
        The command's stamps, s.
    q_cmd : (N, 6) ndarray
        The command, offsets in m and rad.
    t : (M,) ndarray
        The stamps to interpolate at, s.

    Returns
    -------
    q : (M, 6) ndarray
        The command at t, m and rad (angles unwrapped); NaN outside [t_cmd[0], t_cmd[-1]].
    inside : (M,) ndarray of bool
        The stamps within the command's span.
    """
    order = np.argsort(t_cmd, kind='stable')
    t_cmd, q_cmd = t_cmd[order], q_cmd[order]
    keep = np.append(np.diff(t_cmd) > 0, True)
    t_cmd, q_cmd = t_cmd[keep], q_cmd[keep].copy()
    q_cmd[:, ANGULAR] = np.unwrap(q_cmd[:, ANGULAR], axis=0)
    inside = (t >= t_cmd[0]) & (t <= t_cmd[-1])
    q = np.full((t.size, 6), np.nan)
    for j in range(6):
        q[inside, j] = np.interp(t[inside], t_cmd, q_cmd[:, j])
    return q, inside


def _axis_stats(error: np.ndarray, mask: np.ndarray) -> tuple[dict, dict]:
    e = error[mask]
    if not len(e):
        nan = dict.fromkeys(AXES, math.nan)
        return nan, dict(nan)
    rms = np.sqrt(np.mean(e ** 2, axis=0))
    peak = np.max(np.abs(e), axis=0)
    return dict(zip(AXES, rms.tolist())), dict(zip(AXES, peak.tolist()))


# -- timing ----------------------------------------------------------------------------------
def _period_stats(t: np.ndarray, nominal: float) -> dict:
    d = np.diff(t)
    if not len(d):
        return {'count': 0}
    late = d > LATE_FACTOR * nominal
    return {'count': int(len(d)), 'mean': float(d.mean()), 'std': float(d.std()),
            'min': float(d.min()), 'max': float(d.max()),
            'p99': float(np.percentile(d, 99)), 'late_count': int(late.sum()),
            'late_fraction': float(late.mean())}


def timing_stats(stamp: np.ndarray, receive: np.ndarray, sequence: np.ndarray | None,
                 nominal_period: float) -> dict:
    """Cycle timing of one stream of N messages, in receive order.

    Parameters
    ----------
    stamp : (N,) ndarray
        The header stamps, s.
    receive : (N,) ndarray
        The bag's receive (log) times, s.
    sequence : (N,) ndarray of uint32 or None
        The messages' sequence counter (None: not judged).
    nominal_period : float
        The stream's period, s.

    Returns
    -------
    dict
        messages; nominal_period; stamp_period and receive_period, the periods of each
        clock (count, and with periods mean, std, min, max, p99 in s, late_count and
        late_fraction: late = a period > LATE_FACTOR x nominal_period); latency (mean, max,
        min of receive - stamp, s) with messages; sequence with 2 messages or more: first,
        last, missing (numbers skipped, with uint32 wrap-around), gaps (places where some
        were skipped) and out_of_order (repeated or decreasing numbers).
    """
    out = {'messages': int(len(stamp)), 'nominal_period': nominal_period,
           'stamp_period': _period_stats(np.asarray(stamp), nominal_period),
           'receive_period': _period_stats(np.asarray(receive), nominal_period)}
    if len(stamp):
        lat = np.asarray(receive) - np.asarray(stamp)
        out['latency'] = {'mean': float(lat.mean()), 'max': float(lat.max()),
                          'min': float(lat.min())}
    if sequence is not None and len(sequence) > 1:
        d = np.diff(np.asarray(sequence, dtype=np.int64)) % 2 ** 32
        back = (d == 0) | (d >= 2 ** 31)
        skip = ~back & (d > 1)
        out['sequence'] = {'first': int(sequence[0]), 'last': int(sequence[-1]),
                           'missing': int((d[skip] - 1).sum()), 'gaps': int(skip.sum()),
                           'out_of_order': int(back.sum())}
    return out


# -- events and faults -----------------------------------------------------------------------
def _constant_names(msgtype: str, prefix: str) -> dict[int, str]:
    cls = typestore().types[msgtype]
    return {getattr(cls, n): n for n in dir(cls) if n.startswith(prefix)}


def _events(series: dict | None, t0: int) -> dict:
    if not series:
        return {'count': 0, 'by_event': {}, 'list': []}
    names = _constant_names('hexabio_msgs/msg/TrialEvent', 'EVENT_')
    ev = [names.get(int(e), str(int(e))) for e in series['event']]
    rows = zip(seconds_since(series['stamp_ns'], t0), ev, series['phase'], series['cycle'],
               series['message'])
    return {'count': len(ev), 'by_event': {n: ev.count(n) for n in sorted(set(ev))},
            'list': [{'t': float(s), 'event': n, 'phase': str(p), 'cycle': int(c),
                      'message': str(m)} for s, n, p, c, m in rows]}


def _faults(series: dict | None, t0: int, keep: int = 100) -> dict:
    if not series:
        return {'count': 0, 'by_severity': {}, 'by_code': {}, 'list': []}
    sev = _constant_names('hexabio_msgs/msg/Fault', 'SEVERITY_')
    code = _constant_names('hexabio_msgs/msg/Fault', 'FAULT_')
    s = [sev.get(int(v), str(int(v))) for v in series['severity']]
    c = [code.get(int(v), str(int(v))) for v in series['code']]
    rows = zip(seconds_since(series['stamp_ns'], t0), s, c, series['source'], series['field'],
               series['message'])
    return {'count': len(s), 'by_severity': {n: s.count(n) for n in sorted(set(s))},
            'by_code': {n: c.count(n) for n in sorted(set(c))},
            'list': [{'t': float(st), 'severity': a, 'code': b, 'source': str(so),
                      'field': str(f), 'message': str(m)}
                     for st, a, b, so, f, m in list(rows)[:keep]]}


# -- the report ------------------------------------------------------------------------------
def json_ready(x: Any) -> Any:
    """A value ready for json.dumps: numpy values as plain Python ones, NaN and inf as None.

    Parameters
    ----------
    x : Any
        A value: dicts (keys made str), lists and tuples (made lists) and ndarrays are
        converted throughout.

    Returns
    -------
    Any
        The converted value; other types as they are.
    """
    if isinstance(x, dict):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, np.bool_):  # json.dumps refuses it; default=str wrote "False"
        return bool(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _as_protocol(protocol: Protocol | str | Path) -> Protocol:
    if isinstance(protocol, Protocol):
        return protocol
    return load_protocol(protocol_file(protocol))


def _positive(text: str | None, default: float) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return default
    return value if math.isfinite(value) and value > 0.0 else default


def _messages(series: dict, topic: str) -> dict | None:
    """The columns of a topic, None when it has no message."""
    columns = series.get(topic)
    return columns if columns is not None and len(columns['t']) else None


def trial_start(series: dict) -> tuple[int, str]:
    """Return a recorded trial's start stamp and where it came from.

    Parameters
    ----------
    series : dict
        A bag's columns by topic (record.bag.read_series).

    Returns
    -------
    stamp_ns : int
        The start, ns of the recording's clock: the first EVENT_TRIAL_START's stamp, or the
        first setpoint's when the bag has no such event.
    source : str
        'EVENT_TRIAL_START' or 'first setpoint'.
    """
    ev = _messages(series, EVENTS)
    if ev is not None:
        starts = np.flatnonzero(ev['event'] == EVENT_TRIAL_START)
        if len(starts):
            return int(ev['stamp_ns'][starts[0]]), 'EVENT_TRIAL_START'
    return int(series[SETPOINT]['stamp_ns'][0]), 'first setpoint'


def seconds_since(t_ns: npt.ArrayLike, t0_ns: int) -> np.ndarray:
    """Return int ns stamps as s since a start, exact to 1 ns (epoch floats resolve ~0.2 us).

    Parameters
    ----------
    t_ns : (N,) array_like of int
        Stamps, ns.
    t0_ns : int
        The start (trial_start's), ns of the same clock.

    Returns
    -------
    (N,) ndarray of float
        s since ``t0_ns``.
    """
    return (np.asarray(t_ns, dtype=np.int64) - t0_ns) * 1e-9


def _tracking(rig, protocol, t0_ns, t_cmd, q_cmd, pose: dict) -> dict:
    """Errors of one pose stream against the command; t_cmd s since t0_ns."""
    q = cor_offsets(rig, pose['xyzrpy'], 'cor')
    t_all = seconds_since(pose['stamp_ns'], t0_ns)
    q_at, inside = interpolate_command(t_cmd, q_cmd, t_all)
    t = t_all[inside]
    err = wrap_angles(q[inside] - q_at[inside])
    s = protocol.sample(t)
    finite = np.all(np.isfinite(err), axis=1)
    use = s.analysed & finite
    rms, peak = _axis_stats(err, use)
    per_phase = {}
    for k, ph in enumerate(protocol.phases):
        r, p = _axis_stats(err, use & (s.phase_index == k))
        per_phase[ph.name] = {'rms': r, 'peak': p,
                              'samples': int((use & (s.phase_index == k)).sum())}
    return {'t': t, 'q': q[inside], 'command': q_at[inside], 'error': err,
            'rms': rms, 'peak': peak, 'samples': int(use.sum()),
            'nonfinite': int((s.analysed & ~finite).sum()),
            'left_out': int((~inside).sum()), 'phases': per_phase}


def make_report(bag_path: str | Path, out_dir: str | Path, protocol: Protocol | str | Path,
                rig: Any, nominal_period: float | None = None, plot: bool = True) -> dict:
    """Analyse a trial bag; write out_dir/report.json and the plots.

    The tracking errors of the measured (and, when recorded, the true) specimen pose against
    the setpoints (module docstring), overall and per phase over the analysed cycles; the
    setpoints against the protocol; the timing of legs/command and legs/state; the events
    and the faults. report.json is SI; with plot, tracking.png and error.png (mm, deg).

    Parameters
    ----------
    bag_path : str or Path
        The trial's bag.
    out_dir : str or Path
        Where report.json and the plots go (made if missing).
    protocol : Protocol or str or Path
        The protocol the trial ran: a Protocol, a protocol file or a shipped protocol name.
    rig : hexabio_kinematics.Rig or str or Path
        The trial's rig (its T_home and T_platform_cor) or its rig file.
    nominal_period : float, optional
        The loop's period, s (default: the metadata's 'control_period', else 1 ms).
    plot : bool, optional
        Write the plots.

    Returns
    -------
    dict
        The report, as written to JSON (NaN as None).

    Raises
    ------
    ReportError
        The bag has no setpoint/pose or no specimen/pose message.
    """
    bag_path, out_dir = Path(bag_path), Path(out_dir)
    protocol = _as_protocol(protocol)
    if isinstance(rig, (str, Path)):
        rig = load_rig(rig)
    metadata = read_metadata(bag_path)
    series = read_series(bag_path, [SETPOINT, MEASURED, TRUE, LEG_COMMAND, LEG_STATE,
                                    EVENTS, FAULTS])
    for topic in (SETPOINT, MEASURED):
        if _messages(series, topic) is None:
            raise ReportError(f'{bag_path}: no messages on {topic}')
    if nominal_period is None:
        nominal_period = _positive(metadata.get('control_period'), DEFAULT_PERIOD)
    t0, t0_source = trial_start(series)
    sp = series[SETPOINT]
    t_cmd = seconds_since(sp['stamp_ns'], t0)
    q_cmd = cor_offsets(rig, sp['xyzrpy'], 'platform')
    meas = _tracking(rig, protocol, t0, t_cmd, q_cmd, series[MEASURED])
    true = (_tracking(rig, protocol, t0, t_cmd, q_cmd, series[TRUE])
            if _messages(series, TRUE) is not None else None)

    s = protocol.sample(t_cmd)  # the command against the protocol it ran
    dev = wrap_angles(q_cmd - s.offset)[s.analysed]
    command_vs_protocol = (dict(zip(AXES, np.max(np.abs(dev), axis=0).tolist()))
                           if len(dev) else dict.fromkeys(AXES, math.nan))
    warnings = []
    if not meas['samples']:
        warnings.append('no measured sample falls in an analysed cycle')
    if meas['nonfinite']:
        warnings.append(f'{meas["nonfinite"]} analysed measured samples are not finite '
                        '(left out)')
    if len(dev) and max(command_vs_protocol.values()) > 1e-6:
        warnings.append('the setpoints differ from the protocol by up to '
                        f'{max(command_vs_protocol.values()):.3g} m/rad: wrong protocol, '
                        'rig (T_platform_cor) or time origin?')

    report = {
        'bag': str(bag_path), 'metadata': metadata, 'protocol': protocol.summary(),
        'rig': getattr(rig, 'name', str(rig)), 'axes': list(AXES),
        'units': 'SI: m, rad, s; offsets of the COR in its home frame',
        'time_origin': {'stamp': t0 * 1e-9, 'stamp_ns': t0, 'source': t0_source},
        'samples_analysed': meas['samples'], 'samples_outside_command': meas['left_out'],
        'rms_tracking_error': meas['rms'], 'peak_tracking_error': meas['peak'],
        'phases': meas['phases'],
        'command_vs_protocol_peak': command_vs_protocol,
        'timing': {},
        'events': _events(_messages(series, EVENTS), t0),
        'faults': _faults(_messages(series, FAULTS), t0),
        'warnings': warnings,
    }
    if true is not None:
        report.update(rms_tracking_error_true=true['rms'], peak_tracking_error_true=true['peak'],
                      samples_analysed_true=true['samples'], phases_true=true['phases'])
    for topic in (LEG_COMMAND, LEG_STATE):
        legs = _messages(series, topic)
        if legs is not None:
            report['timing'][topic] = timing_stats(
                seconds_since(legs['stamp_ns'], t0), seconds_since(legs['t_ns'], t0),
                legs.get('sequence'), nominal_period)
    out_dir.mkdir(parents=True, exist_ok=True)
    if plot:
        analysed = [(a, b) for a, b in protocol.analysed_intervals()]
        g = (true['t'], true['q']) if true is not None else None
        ge = (true['t'], true['error']) if true is not None else None
        title = f'{protocol.name}: {bag_path.name}'
        report['plots'] = [
            plots.plot_tracking(out_dir / 'tracking.png', meas['t'], meas['command'],
                                meas['q'], g, analysed, title).name,
            plots.plot_error(out_dir / 'error.png', meas['t'], meas['error'], ge, analysed,
                             title).name]
    report = json_ready(report)
    (out_dir / 'report.json').write_text(json.dumps(report, indent=2) + '\n')
    return report


# -- comparison table ------------------------------------------------------------------------
def format_table(reports: dict[str, dict], key: str = 'rms_tracking_error',
                 baseline: str | None = None) -> str:
    """Thesis Table 2.7-style comparison of RMS errors per axis between controllers.

    x, y, z in um, rx, ry, rz in deg. Each report but the baseline gets a column of the
    percent reduction per axis, (baseline - it) / baseline x 100, and its mean over the
    axes in the last row. A trial that is not valid (its report's invalid_reasons,
    hexabio_bringup.report.validity) is marked *invalid* in the head, its reasons in a
    footnote.

    Parameters
    ----------
    reports : dict of str to dict
        Label to report (make_report's dict or a loaded report.json).
    key : str, optional
        The reports' per-axis figures compared (SI: m and rad).
    baseline : str, optional
        The label the others are compared with (default: the first).

    Returns
    -------
    str
        The table, a title line first; '' without reports.
    """
    labels = list(reports)
    if not labels:
        return ''
    base = baseline or labels[0]
    others = [lb for lb in labels if lb != base]
    scale = [1e6] * 3 + [180.0 / math.pi] * 3
    units = ['um'] * 3 + ['deg'] * 3
    invalid = {lb: reasons_of(reports[lb]) for lb in labels}
    invalid = {lb: r for lb, r in invalid.items() if r}

    def value(label, axis):
        v = reports[label][key].get(axis)
        return math.nan if v is None else float(v) * scale[AXES.index(axis)]

    def named(label):
        return f'{label} {INVALID_MARK}' if label in invalid else label

    head = ['axis', named(base)] + [named(o) for o in others] + (
        ['reduction (%)'] if len(others) == 1 else [f'reduction {o} (%)' for o in others])
    rows, reductions = [], {o: [] for o in others}
    for j, axis in enumerate(AXES):
        b = value(base, axis)
        row = [f'{axis} ({units[j]})', _num(b)] + [_num(value(o, axis)) for o in others]
        for o in others:
            r = (b - value(o, axis)) / b * 100.0 if b else math.nan
            reductions[o].append(r)
            row.append(f'{r:.1f}' if math.isfinite(r) else '-')
        rows.append(row)
    means = [np.nanmean(reductions[o]) if np.isfinite(reductions[o]).any() else math.nan
             for o in others]
    rows.append(['mean'] + [''] * len(labels) + [f'{m:.1f}' if math.isfinite(m) else '-'
                                                 for m in means])
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]

    def line(cells):
        return '  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths)))

    title = f'{key.replace("_", " ")} per axis'
    notes = [f'{INVALID_MARK} {lb}: {"; ".join(r)}' for lb, r in invalid.items()]
    if notes:
        notes.append(f'{INVALID_MARK}: not a valid trial: its figures, and the reductions '
                     'that involve it, are not results')
    return '\n'.join([title, line(head), '  '.join('-' * w for w in widths)]
                     + [line(r) for r in rows] + notes)


def _num(v: float) -> str:
    if not math.isfinite(v):
        return '-'
    return f'{v:.4g}'


def load_reports(paths: Iterable[str | Path]) -> dict[str, dict]:
    """Read report.json files for format_table.

    Parameters
    ----------
    paths : iterable of str or Path
        The report.json files.

    Returns
    -------
    dict of str to dict
        Each file's parent directory name (its label) to its report.
    """
    return {Path(p).parent.name: json.loads(Path(p).read_text()) for p in paths}
