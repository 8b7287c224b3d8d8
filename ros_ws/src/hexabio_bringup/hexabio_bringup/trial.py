"""hexabio trial: run a protocol on the rig, record the bag, write the report.

    hexabio trial --protocol FILE|NAME [--rig FILE] [--specimen FILE] [--sim-params FILE]
                  [--controller NAME[,NAME...]] --out DIR [--offline] [--composed]
                  [--external-load FX FY FZ MX MY MZ]

With several controllers the protocol runs once per controller (DIR/<controller>/) and
DIR/comparison.txt holds the thesis Table 2.7-style comparison of their RMS errors.

Every report.json says whether the trial is a valid measurement (``valid``,
``invalid_reasons``: hexabio_bringup.report.validity); the command exits 1 when any trial is not,
its reasons on the last line of the output. A protocol the rig cannot run as written
(hexabio_bringup.feasibility) exits 2 before anything moves, with no bag.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
import subprocess
import sys
import time
from typing import Any
import uuid

import numpy as np

from hexabio_bringup.feasibility import check_trial
from hexabio_bringup.graph import add_viewer_options
from hexabio_bringup.report import validity
from hexabio_control.protocol.files import load_protocol, protocol_file
from hexabio_control.protocol.spec import ProtocolError
from hexabio_control.servo import CONTROLLERS, SERVO_PARAMS, ServoParams
import hexabio_kinematics as hk
from hexabio_preload.optimizer import PreloadParams
from hexabio_sim.params import (
    load_sim_params,
    with_dead_mass,
    with_specimen_load_limits,
    with_watchdog,
)


def project_revision() -> str:
    """The ``git describe --always --dirty`` of the checkout this file lives in.

    Returns
    -------
    str
        The revision; "unknown" outside a git checkout or when git fails (10 s timeout).
    """
    for parent in Path(__file__).resolve().parents:
        if (parent / '.git').exists():
            try:
                out = subprocess.run(['git', '-C', str(parent), 'describe', '--always',
                                      '--dirty'], capture_output=True, text=True, timeout=10)
                return out.stdout.strip() or 'unknown'
            except (OSError, subprocess.SubprocessError):
                break
    return 'unknown'


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``hexabio trial``'s options (its description: the module's first line)."""
    p = argparse.ArgumentParser(
        prog='hexabio trial', description=__doc__.split('\n')[0],
        epilog='Exit status: 0 when every trial is valid; 1 when any is not (it aborted, '
               'leg_servo held, a FAULT was reported, the rig faulted, a node exited or was '
               f'lost, real time with more than {100 * validity.LATE_FRACTION_LIMIT:g} % of '
               "the rig's cycles late, lockstep steps or samples missing, nothing measured "
               'in an analysed cycle, setpoints refused: the reasons are in its report.json '
               'and on the last line of the output); 2 for bad arguments and for a protocol '
               "beyond the rig's workspace, leg velocity or acceleration (naming the phase, "
               'the time and the limit; no bag is written).')
    p.add_argument('--protocol', required=True, help='protocol YAML file or shipped name')
    p.add_argument('--rig', help='rig YAML file (default: the shipped default rig)')
    p.add_argument('--specimen', help='specimen YAML file (default: the linear default)')
    p.add_argument('--sim-params', help='simulation parameter YAML file (default: shipped)')
    p.add_argument('--controller', default='decoupled',
                   help=f'one of {", ".join(CONTROLLERS)}, or a comma-separated list')
    p.add_argument('--out', required=True, type=Path, help='output directory')
    p.add_argument('--offline', action='store_true',
                   help='step the cores in this process without DDS (faster than real time)')
    p.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep',
                   help='graph mode: lockstep (default: simulation time, the rig steps when '
                        'the loop has answered; results as --offline) or realtime (the wall '
                        'clock, as a hardware rig runs)')
    p.add_argument('--composed', action='store_true',
                   help='graph mode: all nodes in one process instead of one per node')
    add_viewer_options(p, 'graph mode: ')
    p.add_argument('--external-load', type=float, nargs=6, metavar='W',
                   help='constant wrench on the specimen at the COR, N and N*m '
                        '(e.g. 0 0 -20000 0 0 0 for a 20 kN axial load)')
    p.add_argument('--settle', type=float, default=0.5, help='hold before the protocol, s')
    p.add_argument('--preload', default='none',
                   help="backlash prevention: none, active (the redundant leg) or dead-mass, "
                        "or a comma-separated list")
    p.add_argument('--preload-smoothing', type=float, default=None, metavar='RHO',
                   help='active: weight of the change of the redundant force against the '
                        "legs' effort (hexabio_preload PreloadParams.smoothing; default 0, "
                        'least effort; 1e6 holds the preload steady)')
    p.add_argument('--dead-mass', type=float, default=150.0,
                   help='kg on the platform for --preload dead-mass (default 150: ~1.5 kN)')
    p.add_argument('--watchdog', type=float, metavar='S',
                   help="the rig's stale-command watchdog, s (default: the sim parameter "
                        "file's, 0.02); a virtual machine whose host preempts it for tens "
                        "of ms needs more for graph trials")
    p.add_argument('--load-limits', type=float, nargs=6, metavar='L',
                   help="the rig's specimen-protection interlock for this trial: |fx| |fy| "
                        "|fz| N, |mx| |my| |mz| N*m at the COR (default: the sim parameter "
                        "file's)")
    p.add_argument('--fault-stalls', type=float, default=0.0, metavar='P',
                   help='real time, fault injection: probability per cycle that the rig\'s '
                        'state stalls 20-100 ms on its way to the loop (sim_rig)')
    p.add_argument('--fault-drops', type=float, default=0.0, metavar='P',
                   help='real time, fault injection: probability that a command is dropped')
    p.add_argument('--fault-seed', type=int, default=0, help='seed of the injected faults')
    p.add_argument('--servo-param', action='append', default=[], metavar='KEY=VALUE',
                   help='a leg servo gain or limit (hexabio_control.servo.ServoParams), '
                        'e.g. kp=314.16; repeatable')
    p.add_argument('--record-every', type=int, default=1, metavar='N',
                   help='offline: record one cycle in N (default 1: all, as the graph does)')
    p.add_argument('--quiet', action='store_true', help='no progress output')
    return p


def comma_list(text: str) -> list[str]:
    """Split a comma-separated list, dropping blanks: "a, b,,c" -> ['a', 'b', 'c'].

    Parameters
    ----------
    text : str
        The list.

    Returns
    -------
    list of str
        Its items, stripped; the empty ones left out.
    """
    return [x.strip() for x in text.split(',') if x.strip()]


def servo_overrides(items: list[str]) -> dict[str, float]:
    """Parse ``--servo-param`` KEY=VALUE strings into ServoParams overrides.

    Parameters
    ----------
    items : list of str
        KEY=VALUE strings, KEY a float field of hexabio_control.servo.ServoParams.

    Returns
    -------
    dict of str to float
        Field name to value (SI, as ServoParams); a later item overrides an earlier one.

    Raises
    ------
    ValueError
        An item without '=', a KEY that is not a float field of ServoParams, or a VALUE
        that is not a number; the message names it.
    """
    numeric = {f.name for f in dataclasses.fields(ServoParams)
               if f.type in ('float', float)}
    out = {}
    for item in items:
        key, sep, value = item.partition('=')
        key = key.strip()
        if not sep or key not in numeric:
            raise ValueError(f'--servo-param {item!r}: expected KEY=VALUE with KEY one of '
                             f'{", ".join(sorted(numeric))}')
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f'--servo-param {key}: {value!r} is not a number') from None
    return out


def load_inputs(args: argparse.Namespace) -> dict[str, Any]:
    """Return what a trial runs on, loaded and checked from the command's arguments.

    Parameters
    ----------
    args : argparse.Namespace
        ``build_parser()``'s arguments (rig, sim_params, watchdog, load_limits,
        servo_param, protocol, preload, specimen).

    Returns
    -------
    dict
        'rig' (hexabio_kinematics.Rig), 'protocol' (Protocol), 'sim_params', 'specimen'
        and 'servo' (the servo parameter overrides, SI).

    Raises
    ------
    ProtocolError
        The protocol is malformed or the rig cannot run it (checked before anything moves).
    ValueError, OSError
        Another input is invalid or cannot be read.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_sim.specimens import load_specimen

    rig = hk.load_rig(args.rig) if args.rig else hk.default_rig()
    params = load_sim_params(args.sim_params)
    if args.watchdog is not None:
        params = with_watchdog(params, args.watchdog)
    if args.load_limits is not None:
        params = with_specimen_load_limits(params, args.load_limits)
    servo = servo_overrides(args.servo_param)
    for c in CONTROLLERS:  # the overrides must make valid parameters
        ServoParams(controller=c, **servo)
    protocol = load_protocol(protocol_file(args.protocol))
    # before anything moves: ProtocolError (the redundant leg's limits if a trial drives it)
    check_feasible(rig, protocol, params, servo, 'active' in comma_list(args.preload))
    return {'rig': rig, 'protocol': protocol, 'sim_params': params,
            'specimen': load_specimen(rig, args.specimen), 'servo': servo}


def check_feasible(rig, protocol, sim_params, servo: dict[str, float],
                   redundant_leg: bool) -> list[str]:
    """Check that the rig can run the protocol as written; the notes for the report.

    hexabio_bringup.feasibility.check_trial: the workspace, leg velocity and acceleration,
    and the redundant leg's limits when the trial drives it. Once passed, a protocol is not
    checked again.

    Parameters
    ----------
    rig : hexabio_kinematics.Rig
        The rig.
    protocol : hexabio_control.protocol.Protocol
        The protocol.
    sim_params : hexabio_sim SimParams
        The trial's simulation parameters.
    servo : dict of str to float
        The servo parameter overrides (servo_overrides).
    redundant_leg : bool
        The trial drives the redundant leg (active preload).

    Returns
    -------
    list of str
        The notes: the redundant leg's limits exceeded in a trial that does not drive it.

    Raises
    ------
    ProtocolError
        The rig cannot run it, naming the phase, the time and the limit.
    """
    return check_trial(rig, protocol, sim_params, ServoParams(**servo), redundant_leg)


def _progress(quiet: bool):
    if quiet:
        return None
    start = time.monotonic()

    def show(t: float, total: float) -> None:
        print(f'\r  {t:6.1f} / {total:.1f} s simulated, {time.monotonic() - start:6.1f} s wall',
              end='', file=sys.stderr, flush=True)
    return show


def run_one(args, loaded: dict[str, Any], controller: str, out: Path) -> dict[str, Any]:
    """Run one trial, offline or through the graph, and write its report.

    Writes out/bag and out/report.json (and the report's plots): trial_report.make_report
    with the run's statistics (``run``), the feasibility notes and refused setpoints as
    warnings, and the verdict (validity.trial_validity; a bag that cannot be read makes a
    minimal, invalid report).

    Parameters
    ----------
    args : argparse.Namespace
        build_parser()'s arguments, with ``preload_mode`` set: 'none', 'active' or
        'dead_mass'.
    loaded : dict of str to Any
        load_inputs' result.
    controller : str
        leg_servo's controller (one of hexabio_control.servo.CONTROLLERS).
    out : Path
        The trial's directory; its bag must not exist yet.

    Returns
    -------
    dict of str to Any
        The report, as written.

    Raises
    ------
    ProtocolError
        The rig cannot run the protocol.
    FileExistsError
        out/bag exists.
    ValueError
        Invalid trial parameters (e.g. OfflineConfig's, or fault injection in lockstep).
    RuntimeError, TimeoutError
        The graph did not run the trial (GraphError is a RuntimeError).
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.report.trial_report import make_report

    rig, protocol = loaded['rig'], loaded['protocol']
    notes = check_feasible(rig, protocol, loaded['sim_params'], loaded['servo'],
                           args.preload_mode == 'active')
    out.mkdir(parents=True, exist_ok=True)
    bag = out / 'bag'
    if bag.exists():
        raise FileExistsError(f'{bag} exists: choose another --out')
    metadata = {
        'trial_id': uuid.uuid4().hex[:12], 'protocol': protocol.name,
        'protocol_source': protocol.source, 'rig': rig.name, 'rig_source': rig.source,
        'specimen': str(args.specimen or 'default'), 'controller': controller,
        'mode': 'offline' if args.offline else ('composed' if args.composed else 'processes'),
        'clock': 'offline' if args.offline else args.clock,
        'external_load': json.dumps(args.external_load), 'preload': args.preload_mode,
        'servo_params': json.dumps(loaded['servo']),
        'preload_smoothing': json.dumps(args.preload_smoothing),
        'watchdog_timeout': loaded['sim_params'].limits.watchdog_timeout,
        'settle_time': args.settle,
        'project_revision': project_revision(),
        'started': time.strftime('%Y-%m-%dT%H:%M:%S%z'),
    }
    print(f'trial {metadata["trial_id"]}: {protocol.name} ({protocol.duration:.1f} s), '
          f'controller {controller}, {metadata["mode"]}, preload {args.preload_mode}',
          file=sys.stderr)
    external = None if args.external_load is None else np.array(args.external_load)
    if args.offline:
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_bringup.offline import OfflineConfig, run_offline
        params = loaded['sim_params']
        if args.preload_mode == 'dead_mass':
            params = with_dead_mass(params, args.dead_mass)
        preload_params = None
        if args.preload_smoothing is not None:
            preload_params = PreloadParams(smoothing=args.preload_smoothing)
        cfg = OfflineConfig(rig=rig, sim_params=params, specimen=loaded['specimen'],
                            preload=args.preload_mode, preload_params=preload_params,
                            servo=ServoParams(controller=controller, **loaded['servo']),
                            settle_time=args.settle, external_wrench_cor=external,
                            record_every=args.record_every)
        stats = run_offline(cfg, protocol, bag, metadata, _progress(args.quiet))
    else:
        # the ROS graph (rclpy, messages): on use, an offline trial needs none of it
        from hexabio_bringup.graph_trial import run_graph_trial
        stats = run_graph_trial(args, loaded, controller, bag, out, metadata,
                                _progress(args.quiet))
    if not args.quiet:
        print(file=sys.stderr)
    stats.setdefault('clock', metadata['clock'])
    try:
        report = make_report(bag, out, protocol, rig)
        unreadable = []
    except Exception as err:  # noqa: BLE001 - a lost recorder leaves no readable bag
        report = {'bag': str(bag), 'metadata': metadata, 'protocol': protocol.summary(),
                  'rms_tracking_error': dict.fromkeys(('x', 'y', 'z', 'rx', 'ry', 'rz')),
                  'samples_analysed': 0, 'faults': {'count': 0, 'list': []}, 'warnings': []}
        unreadable = [f'no report: the bag cannot be read ({type(err).__name__}: {err})']
    report['run'] = stats
    refused = validity.refused_setpoints(stats)
    report.setdefault('warnings', []).extend(notes)
    if refused:  # never "faults 0, warnings []" for a trial that did not run as written
        report['warnings'].append(
            f'leg_servo refused {refused} setpoints: the last valid one was kept')
    validity.mark(report, unreadable + validity.trial_validity(report))
    (out / 'report.json').write_text(json.dumps(report, indent=2, default=str))
    return report


def run_trial(argv: list[str]) -> dict[str, Any]:
    """Run one trial from ``hexabio trial`` arguments, as other commands run theirs.

    One controller and one preload mode (e.g. ``hexabio spec``).

    Parameters
    ----------
    argv : list of str
        ``hexabio trial``'s arguments.

    Returns
    -------
    dict of str to Any
        Its report (run_one's, with 'valid' and 'invalid_reasons').

    Raises
    ------
    ProtocolError, ValueError, OSError
        Bad inputs (also several controllers or preload modes).
    FileExistsError
        The bag exists.
    RuntimeError, TimeoutError
        A graph did not run the trial.
    SystemExit
        Arguments argparse refuses.
    """
    args = build_parser().parse_args(argv)
    if args.controller not in CONTROLLERS or ',' in args.preload:
        raise ValueError(f'run_trial runs one trial: --controller {args.controller!r}, '
                         f'--preload {args.preload!r}')
    args.preload_mode = args.preload.replace('-', '_')
    return run_one(args, load_inputs(args), args.controller, args.out)


def summary(report: dict[str, Any]) -> str:
    """A trial report as one line: valid or not, RMS tracking errors, real-time factor, clock.

    Parameters
    ----------
    report : dict of str to Any
        run_one's report.

    Returns
    -------
    str
        The verdict, the RMS tracking error per axis (um and deg; 'no analysed samples' when
        any is missing), the run's real-time factor and its clock.
    """
    e = report['rms_tracking_error']
    run = report.get('run', {})
    if any(v is None for v in e.values()):
        figures = 'no analysed samples'
    else:
        figures = 'RMS tracking error: ' + ', '.join(
            f'{a} {e[a] * (1e6 if a in "xyz" else 180 / np.pi):.3g}'
            f'{" um" if a in "xyz" else " deg"}' for a in e)
    factor = run.get('realtime_factor')
    speed = f'{factor:.2f}x real time' if isinstance(factor, (int, float)) else \
        'real time factor unknown'
    verdict = 'valid' if report.get('valid', True) else 'INVALID'
    return f'{verdict}: {figures}; {speed}, clock {run.get("clock", "unknown")}'


def main(argv: list[str] | None = None) -> int:
    """``hexabio trial``: run the protocol once per controller and preload mode.

    Each trial goes to OUT (one trial) or OUT/<controller> (OUT/<controller>-<preload> with
    several preload modes); with several, OUT/comparison.txt holds the comparison table.

    Parameters
    ----------
    argv : list of str, optional
        The options (build_parser; default: sys.argv[1:]).

    Returns
    -------
    int
        0 when every trial is valid; 1 when any is not, or a graph did not run a trial; 2
        for bad arguments or inputs, a protocol the rig cannot run (before anything moves)
        or an existing bag.
    """
    args = build_parser().parse_args(argv)
    controllers = comma_list(args.controller)
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad or not controllers:
        print(f'hexabio trial: --controller: unknown {bad}; choose from {CONTROLLERS}',
              file=sys.stderr)
        return 2
    try:
        loaded = load_inputs(args)
    except (ProtocolError, ValueError, OSError) as err:
        print(f'hexabio trial: {err}', file=sys.stderr)
        return 2
    preloads = [m.replace('-', '_') for m in comma_list(args.preload)]
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.offline import PRELOAD_MODES
    bad = [m for m in preloads if m not in PRELOAD_MODES]
    if bad or not preloads:
        print(f'hexabio trial: --preload: unknown {bad}; choose from none, active, dead-mass',
              file=sys.stderr)
        return 2
    if args.preload_smoothing is not None and not args.offline:
        print('hexabio trial: --preload-smoothing: offline only (the graph has no preload '
              'solver parameters yet)', file=sys.stderr)
        return 2
    if args.preload_smoothing is not None and not (
            np.isfinite(args.preload_smoothing) and args.preload_smoothing >= 0):
        print('hexabio trial: --preload-smoothing must be >= 0', file=sys.stderr)
        return 2
    if 'active' in preloads and not args.offline:
        # six processes (the preload_optimiser node added, leg_servo force-controlling the
        # redundant leg); measured on a 2-core VM, see README "Preload"
        print('hexabio trial: --preload active through the graph adds the preload_optimiser '
              'process: on a 2-core machine watch the report\'s late cycles',
              file=sys.stderr)
    if not args.offline:
        graph = [p.name for p in SERVO_PARAMS if p.kind == 'float']  # leg_servo declares them
        bad = sorted(set(loaded['servo']) - set(graph))
        if bad:
            print(f'hexabio trial: --servo-param {", ".join(bad)}: offline only (leg_servo '
                  f'takes {", ".join(graph)})', file=sys.stderr)
            return 2
    reports = {}
    for c in controllers:
        for mode in preloads:
            name = c if len(preloads) == 1 else f'{c}-{mode}'
            out = args.out if len(controllers) * len(preloads) == 1 else args.out / name
            args.preload_mode = mode
            try:
                reports[name] = run_one(args, loaded, c, out)
            except (FileExistsError, ValueError) as err:
                print(f'hexabio trial: {err}', file=sys.stderr)
                return 2
            except (RuntimeError, TimeoutError) as err:  # the graph did not come up
                print(f'hexabio trial: {name}: invalid: the graph did not run the trial: '
                      f'{err}', file=sys.stderr)
                return 1
            print(f'{name}: {summary(reports[name])}; report {out / "report.json"}',
                  flush=True)
            for reason in reports[name]['invalid_reasons']:
                print(f'  invalid: {reason}', flush=True)
    if len(reports) > 1:
        # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
        from hexabio_bringup.report.trial_report import format_table
        table = format_table(reports)
        (args.out / 'comparison.txt').write_text(table + '\n')
        print(table)
    return validity.exit_status('hexabio trial', {n: r['invalid_reasons']
                                                  for n, r in reports.items()})


if __name__ == '__main__':
    sys.exit(main())
