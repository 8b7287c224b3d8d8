"""Is a trial a valid measurement? The reasons it is not, read from its report.

A trial is valid when its figures measure what its protocol asked of the rig, on a run that
did what the report says. Each reason names its number and its cause:

- the run aborted (a FAULT while the protocol streamed, a lost node);
- leg_servo held (its safe hold: a pose error beyond its limit, a non-finite input, an
  oscillation ...), counted per reason; the holds before the first setpoint ('no setpoint
  yet') are not a reason: a joint load trial's first step has none by design;
- leg_servo refused setpoints (beyond the rig's limits, in another frame than base);
- a FAULT on /hexabio/faults, or the offline rig ending in a fault;
- a node of the graph exited with a non-zero code, was killed or was lost;
- real time (``run['clock'] == 'realtime'``): more than LATE_FRACTION_LIMIT of the rig's
  cycles late: the loop the figures describe is not the 1 kHz loop;
- lockstep: fewer steps than the protocol's, or legs/state samples missing from the bag;
- no measured sample in an analysed cycle (nothing was measured).
A joint load trial is also invalid when it did not complete its analysed cycle or its
controller aborted, or when its primary load (filtered, measured) never reached
REACHED_FRACTION of its peak target in the analysed cycle (its errors would be fractions of a
load the specimen never saw).

Which invalid trials fail a command (exit status 1, the reasons on the last line of its
output; every report.json has ``valid`` and ``invalid_reasons`` whatever the rule):

- ``hexabio trial``, ``hexabio load-trial``, ``hexabio preload-trials``, ``hexabio
  wrist-study``: any invalid trial. Each trial they run is a measurement the command reports
  (preload-trials compares dead mass with active preload: both are under test).
- ``hexabio load-trials`` and ``hexabio load-robustness`` compare the adaptive load
  controller with baselines that are expected to miss the targets or abort (Table 4.3: the
  fixed gain aborts axial rotation under a follower load). Any invalid trial of the
  controller under test fails them; a baseline's (BASELINE_CONTROLLERS) trial that its own
  control made invalid (its controller aborted or did not complete, leg_servo held, the rig
  faulted, nothing was measured) is a result: its row is marked and the command goes on. A
  baseline trial whose run itself failed (a node, the host's timing, the recording) fails
  the command as any trial does, and so does a trial that could not run at all.

Pure: no rclpy; reports are the dicts hexabio_bringup.trial.run_one and
hexabio_bringup.load_trials.run_load_trial write to report.json.
"""
from __future__ import annotations

import json
import math
import sys
from typing import Any, Iterable

from hexabio_core.lockstep import StepClock
from hexabio_core.streams import TOPICS

LATE_FRACTION_LIMIT = 0.05  # of the rig's cycles late, real-time clock
NO_SETPOINT = 'no setpoint yet'  # hexabio_control.servo's hold before the first setpoint
BASELINE_CONTROLLERS = ('fixed', 'position')  # hexabio_bringup.load_trials' baselines
LEG_STATE = TOPICS['legs_state']
NO_SAMPLE_WARNING = 'no measured sample falls in an analysed cycle'  # make_report's
INVALID_MARK = '*invalid*'  # the tables' marker of a trial that is not valid
REACHED_FRACTION = 0.8  # of a joint load trial's peak target its primary load must reach

# the kinds of reason: what the trial's control did, and what its run did
_OUTCOME, _RUN = 'outcome', 'run'


def trial_validity(report: dict[str, Any]) -> list[str]:
    """The reasons a position trial's report is not valid; empty when it is.

    Parameters
    ----------
    report : dict
        A ``hexabio trial`` report (hexabio_bringup.report.trial_report.make_report's dict with the
        runner's statistics under 'run').

    Returns
    -------
    list of str
        One short sentence per reason, naming the number and the cause.
    """
    return [text for _, text in _trial_reasons(report)]


def load_trial_validity(report: dict[str, Any]) -> list[str]:
    """The reasons a joint load trial's report is not valid; empty when it is.

    Parameters
    ----------
    report : dict
        A joint load report (hexabio_bringup.load_trials.joint_load_report's dict with the
        runner's statistics under 'run').

    Returns
    -------
    list of str
        One short sentence per reason, naming the number and the cause.
    """
    return [text for _, text in _load_reasons(report)]


def load_table_failures(report: dict[str, Any], baseline: bool) -> list[str]:
    """The reasons a joint load trial fails a table command (load-trials, load-robustness).

    Parameters
    ----------
    report : dict
        A joint load report (as load_trial_validity's).
    baseline : bool
        False (the controller under test): every reason of load_trial_validity. True (a
        BASELINE_CONTROLLERS trial): only the reasons its run failed for (a node, the
        host's timing, the recording); what its own control did (an abort, a hold, a rig
        fault) is a result.

    Returns
    -------
    list of str
        The reasons; empty when the trial does not fail the command.
    """
    return [text for kind, text in _load_reasons(report) if not baseline or kind == _RUN]


def mark(report: dict[str, Any], reasons: list[str]) -> dict[str, Any]:
    """Set a report's verdict from its reasons, in place.

    Parameters
    ----------
    report : dict
        The report.
    reasons : list of str
        Why it is not valid (empty: valid).

    Returns
    -------
    dict
        The report, with 'valid' (no reasons) and 'invalid_reasons' (a copy of reasons).
    """
    report['valid'] = not reasons
    report['invalid_reasons'] = list(reasons)
    return report


def reasons_of(report: dict[str, Any]) -> list[str]:
    """The reasons a report is not valid, as it carries them.

    Parameters
    ----------
    report : dict
        A trial report.

    Returns
    -------
    list of str
        Its invalid_reasons; for an older report that has a 'run' but no verdict,
        trial_validity's; [] for one that has neither.
    """
    if 'invalid_reasons' in report:
        return list(report['invalid_reasons'] or [])
    return trial_validity(report) if 'run' in report else []


def invalid_line(prog: str, label: str, reasons: Iterable[str]) -> str:
    """The line a command prints for an invalid trial.

    E.g. 'hexabio trial: decoupled: invalid: leg_servo held 6512 cycles (pose error)'.

    Parameters
    ----------
    prog : str
        The command ('hexabio trial').
    label : str
        The trial's label (its controller, a table row).
    reasons : iterable of str
        Why it is not valid, joined with '; '.

    Returns
    -------
    str
        The line.
    """
    return f'{prog}: {label}: invalid: {"; ".join(reasons)}'


def exit_status(prog: str, failures: dict[str, list[str]]) -> int:
    """A command's exit status from its trials' failures; writes them to stderr.

    One invalid_line per failing label goes to stderr, after stdout is flushed, so that
    they stay the last lines of the output.

    Parameters
    ----------
    prog : str
        The command ('hexabio trial').
    failures : dict of str to list of str
        Label to the reasons it fails the command (empty: it does not).

    Returns
    -------
    int
        1 when any label fails, 0 when none does.
    """
    failing = {label: r for label, r in failures.items() if r}
    if not failing:
        return 0
    sys.stdout.flush()
    for label, reasons in failing.items():
        print(invalid_line(prog, label, reasons), file=sys.stderr, flush=True)
    return 1


# -- the reasons -----------------------------------------------------------------------------
def _trial_reasons(report: dict) -> list[tuple[str, str]]:
    run = report.get('run') or {}
    out = _run_reasons(run, report)
    out += _fault_reasons(report, run)
    samples = report.get('samples_analysed')
    if samples == 0 or NO_SAMPLE_WARNING in (report.get('warnings') or []):
        out.append((_OUTCOME, f'no measured sample falls in an analysed cycle '
                              f'({samples or 0} samples analysed)'))
    return _ordered(out)


def _load_reasons(report: dict) -> list[tuple[str, str]]:
    run = report.get('run') or {}
    out: list[tuple[str, str]] = []
    aborts = [str(a) for a in report.get('aborts') or []]
    if aborts:
        out.append((_OUTCOME, f'the load controller aborted: {"; ".join(aborts)}'))
    elif report.get('complete') is False:
        window = report.get('analysed_window') or []
        end = f' at {float(window[1]):.1f} s' if len(window) == 2 else ''
        out.append((_OUTCOME, f'the trial ended before its analysed cycle{end}'))
    else:
        out += _reached_reasons(report)
    out += _run_reasons(run, report, load_aborted=bool(aborts))
    return _ordered(out)


def _reached_reasons(report: dict) -> list[tuple[str, str]]:
    """A completed load trial whose primary load stayed below REACHED_FRACTION of its peak.

    The peak target's; a report without peak_primary_load, older, is not judged on it.
    """
    peak, reached = (_number(report.get(k)) for k in ('peak_target_load', 'peak_primary_load'))
    if peak is None or reached is None or peak <= 0 or reached >= REACHED_FRACTION * peak:
        return []
    primary = str(report.get('primary') or '')
    unit = (report.get('units') or {}).get(primary, '')
    unit = f' {unit}' if unit else ''
    return [(_OUTCOME, f'the primary load{" on " + primary if primary else ""} reached '
                       f'{reached:.4g}{unit}, {100 * reached / peak:.0f} % of its peak target '
                       f'{peak:.4g}{unit} (at least {100 * REACHED_FRACTION:.0f} % needed)')]


def _ordered(reasons: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """Without repeats, in the order found."""
    seen, out = set(), []
    for kind, text in reasons:
        if text not in seen:
            seen.add(text)
            out.append((kind, text))
    return out


def _run_reasons(run: dict, report: dict, load_aborted: bool = False
                 ) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    aborted = str(run.get('aborted') or '')
    if aborted:
        # a joint load trial through the real-time graph: the runner aborts on the load
        # controller's FAULT, which is the load controller's own abort
        own = aborted.startswith('joint_load_controller:')
        if not (own and load_aborted):
            out.append((_OUTCOME if own else _RUN, f'the run aborted: {aborted}'))
    lost = [str(n) for n in run.get('nodes_lost') or []]
    if lost and not aborted.startswith('node lost'):
        out.append((_RUN, f'{len(lost)} node{"s" if len(lost) > 1 else ""} lost during '
                          f'the trial: {", ".join(lost)}'))
    short = run.get('recorder_short') or {}
    if short:
        out.append((_RUN, 'the recorder did not write the whole trial: '
                          + ', '.join(f'{t} {c}' for t, c in short.items())))
    if run.get('bag_recovery'):
        out.append((_RUN, recovery_reason(run['bag_recovery'])))
    for name, code in (run.get('exit_codes') or {}).items():
        if code is None:
            out.append((_RUN, f'node {name} was killed (it has no exit code)'))
        elif code != 0:
            out.append((_RUN, f'node {name} exited with code {code}'))
    out += _hold_reasons(run)
    refused = refused_setpoints(run)
    if refused:
        out.append((_OUTCOME, f'leg_servo refused {refused} setpoint{"s" if refused > 1 else ""}'
                              ' (beyond the rig\'s limits or in another frame: the servo kept '
                              'the last valid one, so the motion was not the protocol\'s)'))
    if run.get('sim_fault') or run.get('sim_status') == 2:
        fault = run.get('sim_fault') or 'STATUS_FAULT'
        out.append((_OUTCOME, f'the rig ended the trial in a fault: {fault}'))
    clock = run.get('clock')
    if clock == 'realtime':
        out += _realtime_reasons(run)
    elif clock == 'lockstep':
        out += _lockstep_reasons(run, report, aborted or load_aborted)
    return out


def recovery_reason(recovery: dict) -> str:
    """The reason that names what a recovered bag lost.

    Parameters
    ----------
    recovery : dict
        The run's bag_recovery: bag_recovery.recover_bag's account (graph_trial), or
        {'error': ...} when it could not be recovered.

    Returns
    -------
    str
        One sentence: the error, or the log time recovered up to (s), the lost span (ms,
        when known) and the bytes cut off.
    """
    if recovery.get('error'):
        return f'the recorder did not finish the bag, which could not be recovered: ' \
               f'{recovery["error"]}'
    last, lost = recovery.get('last_log_time_ns'), recovery.get('lost_duration_s')
    return ('the recorder did not finish the bag: recovered up to log time '
            + ('(none)' if last is None else f'{last * 1e-9:.3f} s')
            + (f', {lost * 1e3:.0f} ms of the trial after it lost' if lost else '')
            + f' ({recovery.get("lost_bytes", 0)} bytes of the file cut off)')


def refused_setpoints(run: dict[str, Any]) -> int:
    """How many setpoints leg_servo refused in a run.

    Parameters
    ----------
    run : dict of str to Any
        The run's statistics (a report's 'run').

    Returns
    -------
    int
        The first of: the servo's counters (offline), its last diagnostics (graph), the
        run's setpoints_rejected; 0 when none is reported.
    """
    counters = run.get('servo_counters') or {}
    diag = (run.get('diagnostics') or {}).get('leg_servo') or {}
    n = next((v for v in (_number(counters.get('rejected_setpoints')),
                          _number(diag.get('rejected_setpoints')),
                          _number(run.get('setpoints_rejected'))) if v is not None), None)
    return int(n or 0)


def _hold_reasons(run: dict) -> list[tuple[str, str]]:
    """leg_servo's holds, per reason, without the holds before the first setpoint."""
    counters = run.get('servo_counters') or {}  # offline: the servo's own
    diag = (run.get('diagnostics') or {}).get('leg_servo') or {}  # graph: its last counters
    by_reason = counters.get('by_reason')
    if by_reason is None and diag.get('holds_by_reason') is not None:
        try:
            by_reason = dict(json.loads(diag['holds_by_reason'])
                             if isinstance(diag['holds_by_reason'], str)
                             else diag['holds_by_reason'])
        except (ValueError, TypeError):
            by_reason = None
    if by_reason is not None:
        counts = {str(k): int(_number(v) or 0) for k, v in by_reason.items()
                  if str(k) != NO_SETPOINT}
        counts = {k: v for k, v in sorted(counts.items(), key=lambda kv: -kv[1]) if v > 0}
        total = sum(counts.values())
        if not total:
            return []
        why = (next(iter(counts)) if len(counts) == 1 else
               ', '.join(f'{k} {v}' for k, v in counts.items()))
        return [(_OUTCOME, f'leg_servo held {_cycles(total)} ({why})')]
    # an older report: the total only, which counts the holds before the first setpoint
    holds = next((h for h in (_number(diag.get('holds')), _number(counters.get('holds')),
                              _number(run.get('servo_holds'))) if h is not None), None)
    if holds:
        return [(_OUTCOME, f'leg_servo held {_cycles(int(holds))} (reasons not reported: '
                           'the count includes any before the first setpoint)')]
    return []


def _cycles(n: int) -> str:
    return f'{n} cycle{"s" if n != 1 else ""}'


def _fault_reasons(report: dict, run: dict) -> list[tuple[str, str]]:
    """FAULT-severity entries of the report's /hexabio/faults, the abort's own left out."""
    faults = report.get('faults') or {}
    count = int((faults.get('by_severity') or {}).get('SEVERITY_FAULT', 0))
    if not count:
        return []
    aborted = str(run.get('aborted') or '')
    listed = [f for f in faults.get('list') or [] if f.get('severity') == 'SEVERITY_FAULT']
    others = [f for f in listed if aborted not in (f'{f.get("source")}: {f.get("message")}',
                                                   str(f.get('message')))]
    n = count - (len(listed) - len(others))
    if n <= 0:
        return []
    if not others:  # beyond the report's list
        return [(_OUTCOME, f'{n} FAULT{"s" if n > 1 else ""} reported')]
    first = f'{others[0].get("source")}: {others[0].get("message")}'
    return [(_OUTCOME, f'1 FAULT reported: {first}' if n == 1 else
             f'{n} FAULTs reported, the first {first}')]


def _realtime_reasons(run: dict) -> list[tuple[str, str]]:
    rig = (run.get('diagnostics') or {}).get('sim_rig') or {}
    late = _number(rig.get('late_fraction'))
    if late is None:
        return [(_RUN, "real time: sim_rig reported no cycle timing (the rig's lateness "
                       'is unknown)')]
    if late > LATE_FRACTION_LIMIT:
        return [(_RUN, f"real time: {100 * late:.1f} % of the rig's cycles late (limit "
                       f'{100 * LATE_FRACTION_LIMIT:g} %)')]
    return []


def _lockstep_reasons(run: dict, report: dict, aborted: bool) -> list[tuple[str, str]]:
    out = []
    steps = _number(run.get('steps'))
    expected = _number(run.get('steps_expected')) or _protocol_steps(report)
    if steps is not None and expected and steps < expected and not aborted:
        out.append((_RUN, f"lockstep: the rig ran {int(steps)} of the protocol's "
                          f'{int(expected)} steps'))
    timing = (report.get('timing') or {}).get(LEG_STATE)
    if timing:
        messages = int(timing.get('messages', 0))
        if steps is not None and messages < steps:
            out.append((_RUN, f'lockstep: the bag holds {messages} of the {int(steps)} '
                              'legs/state samples the rig published'))
        seq = timing.get('sequence') or {}
        missing = int(seq.get('missing', 0))
        if missing:
            out.append((_RUN, f'lockstep: {missing} legs/state sequence numbers missing from '
                              f'the bag ({int(seq.get("gaps", 0))} gaps)'))
    return out


def _protocol_steps(report: dict) -> int | None:
    """Steps of settle + protocol (hexabio_core.lockstep.StepClock.steps), or None.

    None unless the report has both the settle time and the protocol's duration.
    """
    meta = report.get('metadata') or {}
    duration = _number((report.get('protocol') or {}).get('duration'))
    settle = _number(meta.get('settle_time'))
    if duration is None or settle is None:
        return None
    period = _number(meta.get('control_period')) or 1e-3
    return StepClock.from_rate(1.0 / period).steps(settle + duration)


def _number(value: Any) -> float | None:
    """A finite float from a number or a numeric string (diagnostics are strings)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
