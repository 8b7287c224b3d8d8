"""``hexabio load-trials``: the thesis's Table 4.3 (Ding 2013 ch. 4) from joint load trials.

``hexabio load-trials --out DIR`` runs the six unconstrained tests of
hexabio_control/load_protocols with and without a follower load for the chosen controllers
(hexabio_bringup.load_trials.run_load_trial, offline) and writes table43.txt / table43.json:
RMS load error on all six axes per test. Exit status: ``TABLE_EXIT_RULE``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from hexabio_bringup.load_trials import (
    AXES,
    BASELINES,
    load_trial_specimen,
    percent,
    run_load_trial,
    UNITS,
)
from hexabio_bringup.report import validity
from hexabio_bringup.trial import comma_list
from hexabio_control.joint_load import available_load_protocols, load_load_protocol
from hexabio_kinematics import default_rig

# the exit rule of the table commands (hexabio_bringup.report.validity), their --help epilog
TABLE_EXIT_RULE = (
    'Every invalid trial is marked *invalid* (its reasons in a footnote and in its '
    'report.json). Exit status 1 when a trial of the controller under test (adaptive) is '
    f"invalid, when a trial could not run, or when a baseline's ({', '.join(BASELINES)}) "
    'run itself failed (a node, the timing, the recording); a baseline that its own control '
    'made invalid (it aborted on a limit, leg_servo held, the rig faulted) is a result, as '
    "the fixed gain's abort of axial rotation under a follower load is: the row is marked "
    'and the exit status stays 0. The reasons of a failure are on the last line of the '
    'output.')


def format_table(rows: list[dict]) -> str:
    """Table 4.3: RMS load error on all six axes per test, one line per test and controller.

    Parameters
    ----------
    rows : list of dict
        One per trial: run_load_trial's report (rms_load_error per axis, N and N*m; modes
        per axis; primary_rms_error_fraction; rom_error_fraction or None), or {'error':
        why} for a trial that could not run or aborted; each with test, follower_load (N),
        controller and, once judged (table_row_verdict), invalid_reasons.

    Returns
    -------
    str
        A header and a rule, then one line per row (a held DOF's error starred, an invalid
        row marked validity.INVALID_MARK, a failed one FAILED and its error), then the
        footnotes: the held DOF's and invalid_notes'.
    """
    head = f'{"test":34s} {"follower":>8s} {"ctl":>8s} ' + ' '.join(
        f'{a + " (" + u + ")":>11s}' for a, u in zip(AXES, UNITS)) + \
        f' {"prim %":>7s} {"ROM err %":>9s}'
    lines = [head, '-' * len(head)]
    for r in rows:
        mark = f'  {validity.INVALID_MARK}' if r.get('invalid_reasons') else ''
        if 'error' in r:
            lines.append(f'{r["test"]:34s} {r["follower_load"]:8.0f} {r["controller"]:>8s} '
                         f'FAILED: {r["error"]}{mark}')
            continue
        e = r['rms_load_error']
        cells = ' '.join(f'{e[a]:11.4f}' + ('*' if r['modes'][a] == 'held' else ' ')
                         for a in AXES)
        rom = r['rom_error_fraction']
        lines.append(f'{r["test"]:34s} {r["follower_load"]:8.0f} {r["controller"]:>8s} '
                     f'{cells}{percent(r["primary_rms_error_fraction"], 7)} '
                     f'{"" if rom is None else percent(rom, 9)}{mark}')
    lines.append('* held DOF (partially unconstrained): its load, not an error')
    lines += invalid_notes(rows, lambda r: f'{r["test"]} F{r["follower_load"]:.0f} '
                                            f'{r["controller"]}')
    return '\n'.join(lines)


def invalid_notes(rows: list[dict], label) -> list[str]:
    """Footnotes of a table's invalid rows: each row's reasons, then the rule.

    Parameters
    ----------
    rows : list of dict
        The table's rows; those with a non-empty invalid_reasons get a footnote.
    label : callable
        Row -> the text that names it in its footnote.

    Returns
    -------
    list of str
        One line per invalid row, then the line that says what the mark means; empty when
        no row is invalid.
    """
    notes = [f'{validity.INVALID_MARK} {label(r)}: {"; ".join(r["invalid_reasons"])}'
             for r in rows if r.get('invalid_reasons')]
    if notes:
        notes.append(f'{validity.INVALID_MARK}: not a valid trial (its figures are not a '
                     f'result); a baseline\'s ({", ".join(BASELINES)}) own abort is a '
                     'reported result')
    return notes


def table_row_verdict(r: dict, report: dict | None) -> list[str]:
    """Set a table row's valid and invalid_reasons; the reasons it fails its table for.

    Parameters
    ----------
    r : dict
        The row, updated in place: its report's invalid_reasons, or [its error] when the
        trial could not run.
    report : dict or None
        The trial's report (run_load_trial's, with its invalid_reasons), None when it could
        not run.

    Returns
    -------
    list of str
        The reasons the row fails the table command for (validity.load_table_failures: a
        baseline controller's own abort is a result, not a failure); [its error] when it
        could not run.
    """
    if report is None:
        validity.mark(r, [r['error']])
        return [r['error']]
    validity.mark(r, report['invalid_reasons'])
    return validity.load_table_failures(report, r['controller'] in BASELINES)


def main(argv: list[str] | None = None) -> int:
    """``hexabio load-trials``: run the tests, print and write table43.txt / table43.json.

    Each test runs per follower load and controller into DIR/NAME_F<load>/CONTROLLER (the
    compression test, primary axis z, only without a follower load); a trial that raises
    ValueError or RuntimeError is a FAILED row, not the end of the table.

    Parameters
    ----------
    argv : list of str, optional
        The command line after ``hexabio load-trials`` (default: sys.argv[1:]).

    Returns
    -------
    int
        validity.exit_status's: 0, or 1 when a row fails (TABLE_EXIT_RULE), its reasons
        last on stderr.

    Raises
    ------
    SystemExit
        Status 2 (a usage error, before any trial runs) when a --tests name is no load
        protocol, a --follower-load value is not a number or the specimen is not valid.
    """
    p = argparse.ArgumentParser(prog='hexabio load-trials',
                                description='Table 4.3: the six unconstrained tests, with '
                                            'and without a follower load (offline).',
                                epilog=TABLE_EXIT_RULE)
    p.add_argument('--out', required=True, type=Path)
    p.add_argument('--specimen')
    p.add_argument('--controller', default='adaptive,fixed,position')
    p.add_argument('--follower-load', default='0,300', help='N, comma-separated')
    p.add_argument('--tests', default=','.join(available_load_protocols()))
    args = p.parse_args(argv)
    rig = default_rig()
    try:  # every input checked before the first trial runs (a usage error, exit 2)
        loads = [float(v) for v in comma_list(args.follower_load)]
        protocols = {(name, F): load_load_protocol(name, F)
                     for name in comma_list(args.tests) for F in loads}
        specimen = load_trial_specimen(rig, args.specimen)
    except ValueError as err:  # ProtocolError, SpecimenError, a follower load not a number
        p.error(str(err))
    rows, failures = [], {}
    for name in comma_list(args.tests):
        for F in loads:
            lp = protocols[name, F]
            if F > 0 and lp.primary == 2:  # a follower load on the compression test is
                continue                   # more of the same axial load: skipped
            for c in comma_list(args.controller):
                out = args.out / f'{lp.name}_F{F:.0f}' / c
                report = None
                try:  # one trial that cannot run must not cost the table
                    r = report = run_load_trial(lp, specimen, c, out, rig=rig)
                except (ValueError, RuntimeError) as err:
                    r = {'error': f'{type(err).__name__}: {err}'}
                else:
                    if not r['complete']:
                        r = {'error': 'aborted: ' + '; '.join(r['aborts'])}
                r.update(test=lp.name, follower_load=F, controller=c)
                failures[f'{lp.name} F{F:.0f} {c}'] = table_row_verdict(r, report)
                rows.append(r)
                print(format_table([r]).splitlines()[2], flush=True)
    text = format_table(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'table43.txt').write_text(text + '\n')
    (args.out / 'table43.json').write_text(json.dumps(
        [{k: r.get(k) for k in ('test', 'follower_load', 'controller', 'rms_load_error',
                                'rms_load_error_raw', 'rms_load_error_true',
                                'primary_rms_error_fraction', 'rom_error_fraction',
                                'primary_axis', 'modes', 'error', 'valid',
                                'invalid_reasons')} for r in rows], indent=2))
    print(text)
    return validity.exit_status('hexabio load-trials', failures)
