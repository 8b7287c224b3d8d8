"""hexabio preload-trials: the thesis's Table 3.5, dead-mass against active preload.

Runs each protocol offline (``hexabio trial --offline``) with every preload mode and at
every servo gain set, then writes DIR/table35.json and DIR/table35.txt:

- per gain set and protocol, the RMS tracking error per axis of each mode (SI), the
  backlash crossings per leg (the true leg forces changing sign), and the analysed axes on
  which active preload is lower than the first mode (the baseline, dead mass by default);
- a limit cycle is counted when a leg crosses its backlash more than ``--limit-cycle``
  times per second of trial (a slow protocol crosses a few times per cycle at most).

The default gain sets: the shipped servo (decoupled, 25 Hz crossover) and the same loop at
50 Hz (kp and ki scaled, the integral corner kept at 3 Hz), the gain the thesis says active
preload permits. Every number in the output is computed from the trials' bags.

Both modes are under test, so every trial must be valid (hexabio_bringup.report.validity): an
invalid one is marked in the table and the command exits 1, its reasons on the last line.
A limit cycle is a result, not a reason.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from hexabio_bringup import trial
from hexabio_bringup.report import validity
from hexabio_control.protocol.files import load_protocol, protocol_file
from hexabio_control.protocol.spec import AXES, ProtocolError

PROTOCOLS = ('shear_x_1mm', 'shear_y_1mm', 'compression_z_0p4mm', 'bending_x_6deg',
             'bending_y_6deg', 'twist_z_6deg')
GAINS = {  # name -> --servo-param values
    'default': {},
    # the study measures the backlash limit cycle at this gain: leg_servo's oscillation
    # guard, which would hold the rig as it rings up, is off
    'high': {'kp': 2 * math.pi * 50.0, 'ki': 2 * math.pi * 50.0 * 2 * math.pi * 3.0,
             'oscillation_growth': 0.0},
}


def build_parser() -> argparse.ArgumentParser:
    """The ``hexabio preload-trials`` parser.

    Returns
    -------
    argparse.ArgumentParser
        Its options: --out (required), --protocols, --preload, --gains, --controller,
        --dead-mass (kg), --preload-smoothing, --limit-cycle (crossings per leg per s) and
        --quiet.
    """
    p = argparse.ArgumentParser(
        prog='hexabio preload-trials', description=__doc__.split('\n')[0],
        epilog='Exit status: 1 when any trial is invalid (hexabio trial\'s rule: it aborted, '
               'leg_servo held, the rig faulted ...; dead mass and active preload are both '
               'under test), after the whole table is written with the invalid trials marked '
               '*invalid*; the reasons on the last line. A limit cycle on the backlash is a '
               'result. 2 for bad arguments.')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--protocols', default=','.join(PROTOCOLS),
                   help='comma-separated protocol names or files (default: the six of '
                        'Table 3.5)')
    p.add_argument('--preload', default='dead-mass,active',
                   help='modes, the first one the baseline (default dead-mass,active)')
    p.add_argument('--gains', default=','.join(GAINS), help=f'of {", ".join(GAINS)}')
    p.add_argument('--controller', default='decoupled')
    p.add_argument('--dead-mass', type=float, default=150.0, help='kg (default 150)')
    p.add_argument('--preload-smoothing', type=float, metavar='RHO',
                   help='active: hexabio trial --preload-smoothing (default: least effort)')
    p.add_argument('--limit-cycle', type=float, default=1.0, metavar='PER_S',
                   help='backlash crossings per leg per second that count as a limit cycle')
    p.add_argument('--quiet', action='store_true')
    return p


def _trial_args(args, protocol: str, gain: dict, out: Path) -> list[str]:
    argv = ['--protocol', protocol, '--offline', '--controller', args.controller,
            '--preload', args.preload, '--dead-mass', str(args.dead_mass), '--out', str(out)]
    for k, v in gain.items():
        argv += ['--servo-param', f'{k}={v!r}']
    if args.preload_smoothing is not None:
        argv += ['--preload-smoothing', repr(args.preload_smoothing)]
    return argv + (['--quiet'] if args.quiet else [])


def summarise(reports: dict[str, dict], analysed: list[str], limit_cycle: float) -> dict:
    """One protocol at one gain set: each mode's figures, and where the last beats the first.

    Parameters
    ----------
    reports : dict of str to dict
        Per preload mode, in the order given (the first the baseline), its ``hexabio trial``
        report (rms_tracking_error per axis, its statistics under 'run').
    analysed : list of str
        The axes of AXES the protocol moves.
    limit_cycle : float
        Backlash crossings per leg per second of simulated time above which a mode is a
        limit cycle.

    Returns
    -------
    dict
        modes: per mode, rms_tracking_error and rms_tracking_error_true per axis (m, rad;
        None where not analysed), backlash_crossings_per_leg, limit_cycle (bool),
        servo_holds, valid and invalid_reasons (hexabio_bringup.report.validity.reasons_of);
        baseline and compared: the first and the last mode; lower_on_axes: the axes on
        which the last mode's RMS error is lower than the first's; lower_on_every_axis and
        lower_on_analysed_axes (bool).

    Raises
    ------
    KeyError
        When a report has no rms_tracking_error.
    """
    modes = list(reports)
    out = {'modes': {}}
    for mode, rep in reports.items():
        run = rep.get('run', {})
        crossings = run.get('backlash_crossings_per_leg', [])
        per_s = max(crossings, default=0) / max(run.get('sim_time', 0.0), 1e-9)
        reasons = validity.reasons_of(rep)
        out['modes'][mode] = {
            'rms_tracking_error': rep['rms_tracking_error'],
            'rms_tracking_error_true': rep.get('rms_tracking_error_true'),
            'backlash_crossings_per_leg': crossings,
            'limit_cycle': per_s > limit_cycle,
            'servo_holds': run.get('servo_holds'),
            'valid': not reasons, 'invalid_reasons': reasons,
        }
    base, last = modes[0], modes[-1]
    e0, e1 = reports[base]['rms_tracking_error'], reports[last]['rms_tracking_error']
    lower = [a for a in AXES if e0[a] is not None and e1[a] is not None and e1[a] < e0[a]]
    out['baseline'], out['compared'] = base, last
    out['lower_on_axes'] = lower
    out['lower_on_every_axis'] = len(lower) == len(AXES)
    out['lower_on_analysed_axes'] = all(a in lower for a in analysed)
    return out


def _analysed_axes(protocol) -> list[str]:
    return [a for a in AXES if any(getattr(ph.axes, a) is not None
                                   for ph in protocol.spec.phases)]


def format_summary(table: dict) -> str:
    """Table 3.5 as text: per gain set, the RMS tracking errors and crossings of each mode.

    Parameters
    ----------
    table : dict
        main's table (table35.json): servo_params and, per gain set and protocol,
        summarise's result.

    Returns
    -------
    str
        Per gain set, one row per protocol and mode (RMS error per axis in um and mdeg, the
        most backlash crossings of a leg, and whether that is a limit cycle), a row of the
        axes on which the compared mode is lower, and a note per invalid trial.
    """
    scale = {a: (1e6, 'um') if a in ('x', 'y', 'z') else (180e3 / math.pi, 'mdeg')
             for a in AXES}
    lines = []
    for gain, protocols in table['gains'].items():
        lines.append(f'gain set {gain}: {json.dumps(table["servo_params"][gain])}')
        head = ['protocol', 'mode'] + [f'{a} ({scale[a][1]})' for a in AXES] + \
            ['max crossings/leg']
        rows = []
        notes = []
        for name, res in protocols.items():
            for mode, m in res['modes'].items():
                e = m['rms_tracking_error']
                label = mode
                if m.get('invalid_reasons'):
                    label = f'{mode} {validity.INVALID_MARK}'
                    notes.append(f'{validity.INVALID_MARK} {name} {mode}: '
                                 + '; '.join(m['invalid_reasons']))
                rows.append([name, label] + [
                    '-' if e[a] is None else f'{e[a] * scale[a][0]:.4g}' for a in AXES] +
                    [str(max(m['backlash_crossings_per_leg'], default=0))
                     + (' (limit cycle)' if m['limit_cycle'] else '')])
            rows.append(['', f'{res["compared"]} lower on'] +
                        [('yes' if a in res['lower_on_axes'] else 'no') for a in AXES] + [''])
        widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
        for r in [head] + rows:
            lines.append('  '.join(c.ljust(w) for c, w in zip(r, widths)))
        if notes:
            lines += notes + [f'{validity.INVALID_MARK}: not a valid trial: its figures, and '
                              'the comparison with it, are not results']
        lines.append('')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """``hexabio preload-trials``: run the trials and write DIR/table35.json and table35.txt.

    Each protocol runs offline through hexabio_bringup.trial.main with every mode of
    --preload, per gain set, into DIR/GAIN/PROTOCOL; table35.json is rewritten after each
    protocol.

    Parameters
    ----------
    argv : list of str, optional
        The command line after ``hexabio preload-trials`` (default: sys.argv[1:]).

    Returns
    -------
    int
        0 when every trial is valid; 1 when any is invalid (the table still written, the
        reasons last on stderr); 2 for bad arguments, an unreadable protocol, or the code
        of a trial that failed otherwise.
    """
    args = build_parser().parse_args(argv)
    gains = trial.comma_list(args.gains)
    bad = [g for g in gains if g not in GAINS]
    if bad or not gains:
        print(f'hexabio preload-trials: --gains: unknown {bad}; choose from {list(GAINS)}',
              file=sys.stderr)
        return 2
    modes = [m.replace('-', '_') for m in trial.comma_list(args.preload)]
    table = {'controller': args.controller, 'dead_mass': args.dead_mass,
             'preload_smoothing': args.preload_smoothing,
             'limit_cycle_crossings_per_s': args.limit_cycle,
             'servo_params': {g: GAINS[g] for g in gains}, 'gains': {}}
    for g in gains:
        table['gains'][g] = {}
        for p in trial.comma_list(args.protocols):
            out = args.out / g / Path(p).stem
            code = trial.main(_trial_args(args, p, GAINS[g], out))
            if code not in (0, 1):  # 1: a trial is invalid, marked in the table
                return code
            reports = {m: json.loads((out / f'{args.controller}-{m}' / 'report.json')
                                     .read_text()) for m in modes} if len(modes) > 1 else \
                {modes[0]: json.loads((out / 'report.json').read_text())}
            try:
                analysed = _analysed_axes(load_protocol(protocol_file(p)))
            except (ProtocolError, OSError) as err:
                print(f'hexabio preload-trials: {err}', file=sys.stderr)
                return 2
            table['gains'][g][Path(p).stem] = {'analysed_axes': analysed,
                                               **summarise(reports, analysed,
                                                           args.limit_cycle)}
            (args.out / 'table35.json').write_text(json.dumps(table, indent=2))
    text = format_summary(table)
    (args.out / 'table35.txt').write_text(text + '\n')
    print(text)
    return validity.exit_status('hexabio preload-trials', {
        f'{g} {name} {mode}': m['invalid_reasons'] for g, protocols in table['gains'].items()
        for name, res in protocols.items() for mode, m in res['modes'].items()})


if __name__ == '__main__':
    sys.exit(main())
