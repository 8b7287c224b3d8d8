"""Joint load control on specimens it was never tuned on (issue #19): ``hexabio load-robustness``.

The benchmark draws ``--n-per-class`` random spinal units of each class of
hexabio_sim.specimens.spine_family (human lumbar, human cervical, degenerated, stiff,
coupled), runs the
Table 4.1 moment tests on each, with and without a follower load, for the controller under
test (``adaptive``) and its baselines (``fixed``, ``position``), and judges every run on the
issue's targets:

- ``completed``: the trial ran its analysed cycle, no abort;
- ``primary``: the primary's RMS load error <= 2 % of its peak target;
- ``rom``: the range of motion within 2 % of the specimen model's under ideal control;
- ``off_axis``: the off-axis RMS load errors (every DOF but the primary; the filtered
  measured load the controller sees) <= 0.5 N and <= 0.03 N*m;
- ``off_axis_true``: the same on the simulation's true load (the filtered figure understates
  it: 0.48 N filtered against 0.66 N true was seen);

``meets`` is all five on a valid trial. A moment test's amplitude is the class's test moment
(spine_family.SpineClass.test_moment: 7.5 N*m lumbar, 1.5 N*m cervical); a force test keeps
the file's. A class specimen has no failure load (spine_family drops them), so an abort
that names a specimen failure is a false alarm, counted and listed.

Output under --out: <specimen>/specimen.yaml, <specimen>/<test>_F<load>/<controller>/ (the
trial's report.json, PNGs and, per --keep-bags, its bag), robustness.txt (the table per class
and controller, the overall line per controller, the failing runs), robustness.json (every
run's row) and robustness.png. Runs are deterministic on simulation time, so --jobs changes
the wall time only.
"""
from __future__ import annotations

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
import ctypes
import json
import multiprocessing
import os
from pathlib import Path
import re
import shutil
import signal
import sys
import time
from typing import Any

import numpy as np
import yaml

from hexabio_bringup import load_trials as lt
from hexabio_bringup.report import validity
from hexabio_bringup.trial import comma_list
from hexabio_control.joint_load import load_load_protocol, load_protocol_from_dict
from hexabio_control.protocol.files import read_protocol_file
from hexabio_control.protocol.spec import ProtocolError
from hexabio_kinematics import default_rig
from hexabio_sim.specimens.spine import default_spine_path
from hexabio_sim.specimens.spine_family import class_specimens, CLASSES, TEST_SEED
from hexabio_studies import load_table

MOMENT_TESTS = ('lateral_bending_rx_7p5Nm', 'flexion_ry_7p5Nm', 'axial_rotation_rz_7p5Nm')
# the off-axis targets, N and N*m: a run's off-axis score is the larger of its worst
# force and worst moment error, each over its target (<= 1 meets both)
OFF_AXIS_TARGETS = (0.5, 0.03)
PRIMARY_TARGET = 0.02  # of the peak target load, RMS
ROM_TARGET = 0.02  # of the specimen model's range of motion under ideal control
TARGETS = ('completed', 'primary', 'rom', 'off_axis', 'off_axis_true')
KEEP_BAGS = ('none', 'failed', 'all')
FAILURE_ALARM = 'specimen failure'  # hexabio_control.joint_load's abort reason names it


# --- the protocols -----------------------------------------------------------------------

def moment_tag(value: float) -> str:
    """A number as a protocol name writes it: 7.5 -> '7p5', -1.5 -> 'm1p5'.

    Parameters
    ----------
    value : float
        The number (a moment, N*m).

    Returns
    -------
    str
        Its %g text, '.' as 'p' and '-' as 'm'.
    """
    return f'{value:g}'.replace('.', 'p').replace('-', 'm')


def class_protocol(test: str, test_moment: float, follower_load: float | None = None):
    """The load protocol ``test`` for a class tested at its test moment.

    A moment test's primary amplitudes are scaled by test_moment over the file's peak
    amplitude and its name's number replaced (flexion_ry_7p5Nm -> flexion_ry_1p5Nm; a name
    without one gets _<moment>Nm appended); a force test (shear, compression) is as the file
    has it.

    Parameters
    ----------
    test : str
        A shipped load protocol's name or a file.
    test_moment : float
        The class's test moment, N*m.
    follower_load : float, optional
        N, overriding the file's.

    Returns
    -------
    hexabio_control.joint_load.LoadProtocol
        The validated protocol.

    Raises
    ------
    ProtocolError
        No such protocol, an invalid one, or a moment test whose primary amplitude is 0;
        it names the file and the field.
    """
    lp = load_load_protocol(test, follower_load)  # resolves the name, validates the file
    if lp.primary < 3:
        return lp
    doc = read_protocol_file(lp.source)
    axis = lt.AXES[lp.primary]
    waveforms = [ph['axes'][axis] for ph in doc['phases'] if axis in (ph.get('axes') or {})]
    peak = max((abs(float(w.get('amplitude', 0.0))) for w in waveforms), default=0.0)
    if peak <= 0:
        raise ProtocolError(lp.source, [(f'phases.*.axes.{axis}.amplitude',
                                         'a moment test needs a non-zero primary amplitude '
                                         'to scale to the class test moment')])
    scale = test_moment / peak
    if scale == 1.0:  # the class's moment is the file's
        return lp
    for w in waveforms:
        w['amplitude'] = float(w.get('amplitude', 0.0)) * scale
    name, n = re.subn(r'_\d+(p\d+)?Nm$', f'_{moment_tag(test_moment)}Nm', lp.name)
    doc['name'] = name if n else f'{lp.name}_{moment_tag(test_moment)}Nm'
    doc['description'] = (f'{doc.get("description", lp.name)}; primary amplitude scaled '
                          f'x{scale:.4g} to the class test moment {test_moment:g} N*m')
    if follower_load is not None:
        doc['follower_load'] = follower_load
    return load_protocol_from_dict(doc, f'{lp.source} (scaled to {test_moment:g} N*m)')


# --- judging -----------------------------------------------------------------------------

def off_axis_score(off: dict[str, float] | None) -> float | None:
    """The off-axis score of a run: max(force / 0.5 N, moment / 0.03 N*m).

    Parameters
    ----------
    off : dict of str to float or None
        The largest off-axis RMS errors, {'force': N, 'moment': N*m}
        (load_trials.off_axis_max).

    Returns
    -------
    float or None
        The score, dimensionless: <= 1 meets both OFF_AXIS_TARGETS; None without figures.
    """
    if off is None:
        return None
    return max(off['force'] / OFF_AXIS_TARGETS[0], off['moment'] / OFF_AXIS_TARGETS[1])


def judge(report: dict[str, Any] | None) -> dict[str, Any]:
    """The targets one run met (module docstring).

    Every target needs a completed trial (an aborted one's figures are over what ran).

    Parameters
    ----------
    report : dict or None
        The run's report (load_trials.run_load_trial's); None for a run that could not run.

    Returns
    -------
    dict
        targets: per name of TARGETS, whether it was met; meets: all of them on a valid
        trial; false_alarm: an abort named a specimen failure; off_axis_score and
        off_axis_score_true (off_axis_score of the filtered and of the true load).
    """
    if report is None:
        return {'targets': dict.fromkeys(TARGETS, False), 'meets': False,
                'false_alarm': False, 'off_axis_score': None, 'off_axis_score_true': None}
    aborts = [str(a) for a in report.get('aborts') or []]
    done = bool(report.get('complete')) and not aborts
    score = off_axis_score(report.get('off_axis_rms'))
    score_true = off_axis_score(report.get('off_axis_rms_true'))
    primary, rom = report.get('primary_rms_error_fraction'), report.get('rom_error_fraction')
    targets = {
        'completed': done,
        'primary': done and primary is not None and primary <= PRIMARY_TARGET,
        'rom': done and rom is not None and rom <= ROM_TARGET,
        'off_axis': done and score is not None and score <= 1.0,
        'off_axis_true': done and score_true is not None and score_true <= 1.0}
    return {'targets': targets,
            'meets': all(targets.values()) and report.get('valid', True) is True,
            'false_alarm': any(FAILURE_ALARM in a.lower() for a in aborts),
            'off_axis_score': score, 'off_axis_score_true': score_true}


ROW_FIELDS = ('complete', 'aborts', 'primary_rms_error_fraction', 'rom_error_fraction',
              'peak_target_load', 'peak_primary_load', 'off_axis_rms', 'off_axis_rms_true',
              'rms_load_error', 'rms_load_error_true', 'valid', 'invalid_reasons')


def make_row(job: dict[str, Any], report: dict[str, Any] | None,
             error: str | None = None) -> dict[str, Any]:
    """robustness.json's row of one run: what it was, its report's figures, its verdict.

    Parameters
    ----------
    job : dict
        The run (_plan's job: class, specimen, test, protocol, test_moment, follower_load,
        controller, preload, dir).
    report : dict or None
        Its report; None when it could not run.
    error : str, optional
        Why it could not run.

    Returns
    -------
    dict
        The job's fields, the report's ROW_FIELDS (or error, valid and invalid_reasons
        when it could not run) and judge's verdict.
    """
    row = {k: job[k] for k in ('class', 'specimen', 'test', 'protocol', 'test_moment',
                               'follower_load', 'controller', 'preload', 'dir')}
    if report is None:
        row['error'] = error or 'the run did not report'
        validity.mark(row, [row['error']])
    else:
        row.update({k: report.get(k) for k in ROW_FIELDS})
    row.update(judge(report))
    return row


# --- the table ---------------------------------------------------------------------------

def _share(k: int, n: int) -> str:
    return f'{100 * k / n:5.1f}' if n else '  n/a'


def _label(r: dict) -> str:
    return f'{r["specimen"]} {r["test"]} F{r["follower_load"]:.0f} {r["controller"]}'


def _worst(rows: list[dict]) -> str:
    scored = [r for r in rows if r.get('off_axis_score_true') is not None]
    if not scored:
        return 'n/a'
    w = max(scored, key=lambda r: r['off_axis_score_true'])
    return (f'{w["off_axis_score_true"]:.2f} {w["specimen"]} {w["test"]} '
            f'F{w["follower_load"]:.0f}')


def robustness_summary(rows: list[dict]) -> list[str]:
    """The table of robustness.txt, one line per class and controller.

    Each line has the runs, the share (%) meeting each target and all of them, the false
    failure alarms and the worst run by its true off-axis score.

    Parameters
    ----------
    rows : list of dict
        make_row's rows.

    Returns
    -------
    list of str
        The header, the lines per class and controller, one line per controller over all
        classes, a sentence per controller and the targets.
    """
    widths = [max(len(t) + 2, 7) for t in TARGETS]
    head = (f'{"class":16s} {"controller":>10s} {"runs":>4s} ' + ' '.join(
        f'{t + " %":>{w}s}' for t, w in zip(TARGETS, widths)) + f' {"all %":>7s} '
        f'{"alarms":>6s}  worst (true off-axis score, specimen, test)')
    lines = [head, '-' * len(head)]
    classes = list(dict.fromkeys(r['class'] for r in rows))
    controllers = list(dict.fromkeys(r['controller'] for r in rows))

    def line(label: str, c: str, rs: list[dict]) -> str:
        cells = ' '.join(f'{_share(sum(r["targets"][t] for r in rs), len(rs)):>{w}s}'
                         for t, w in zip(TARGETS, widths))
        return (f'{label:16s} {c:>10s} {len(rs):4d} {cells} '
                f'{_share(sum(r["meets"] for r in rs), len(rs)):>7s} '
                f'{sum(r["false_alarm"] for r in rs):6d}  {_worst(rs)}')
    for k in classes:
        for c in controllers:
            rs = [r for r in rows if r['class'] == k and r['controller'] == c]
            if rs:
                lines.append(line(k, c, rs))
    lines.append('-' * len(head))
    for c in controllers:
        lines.append(line('all classes', c, [r for r in rows if r['controller'] == c]))
    for c in controllers:
        rs = [r for r in rows if r['controller'] == c]
        meets = sum(r['meets'] for r in rs)
        alarms = sum(r['false_alarm'] for r in rs)
        lines.append(f'{c}: meets every target on {meets} of {len(rs)} runs '
                     f'({_share(meets, len(rs)).strip()} %); {alarms} false specimen-failure '
                     f'alarm{"" if alarms == 1 else "s"}')
    lines.append(f'targets: no abort, primary RMS <= {100 * PRIMARY_TARGET:g} % of its peak, '
                 f'ROM error <= {100 * ROM_TARGET:g} %, off-axis RMS <= '
                 f'{OFF_AXIS_TARGETS[0]:g} N and <= {OFF_AXIS_TARGETS[1]:g} N*m (filtered '
                 'measured, and true); score = max(force / '
                 f'{OFF_AXIS_TARGETS[0]:g} N, moment / {OFF_AXIS_TARGETS[1]:g} N*m)')
    return lines


def _pair(off: dict | None) -> str:
    return 'n/a' if off is None else f'{off["force"]:.3f} N {off["moment"]:.4f} N*m'


def robust_line(r: dict) -> str:
    """One run as text: its label, verdict and figures.

    Printed as the run finishes, and in the list of failing runs.

    Parameters
    ----------
    r : dict
        make_row's row.

    Returns
    -------
    str
        The label and, for a run that could not run, FAILED and its error; else the
        verdict, the off-axis RMS errors (N, N*m; filtered and true) and score, the primary
        and ROM errors (%) and any abort; an invalid run is marked.
    """
    mark = f'  {validity.INVALID_MARK}' if r.get('invalid_reasons') else ''
    if 'error' in r:
        return f'{_label(r)}: FAILED: {r["error"]}{mark}'
    missed = [t for t in TARGETS if not r['targets'][t]]
    verdict = 'meets' if r['meets'] else ('misses ' + ', '.join(missed) if missed else 'invalid')
    score = r['off_axis_score_true']
    text = (f'{_label(r)}: {verdict}; off-axis {_pair(r.get("off_axis_rms"))} (true '
            f'{_pair(r.get("off_axis_rms_true"))}, score '
            f'{"n/a" if score is None else f"{score:.2f}"}), primary '
            f'{lt.percent(r["primary_rms_error_fraction"], unit=True)}, ROM error '
            f'{lt.percent(r["rom_error_fraction"], unit=True)}')
    if r.get('aborts'):
        text += f'; ABORTED: {"; ".join(r["aborts"])}'
        if r['false_alarm']:
            text += ' (false alarm: a class specimen cannot fail)'
    return text + mark


def format_report(rows: list[dict]) -> str:
    """robustness.txt: the table, then every run that missed a target, with its figures.

    Parameters
    ----------
    rows : list of dict
        make_row's rows.

    Returns
    -------
    str
        robustness_summary's table, the failing runs (robust_line), the false alarms and
        the invalid runs' footnotes (load_table.invalid_notes).
    """
    lines = robustness_summary(rows)
    failing = [r for r in rows if not r['meets']]
    lines += ['', f'runs that missed a target or are invalid: {len(failing)} of {len(rows)}']
    lines += [f'  {robust_line(r)}' for r in failing]
    alarms = [r for r in rows if r['false_alarm']]
    if alarms:
        lines += ['', 'false specimen-failure alarms (no class specimen has a failure load):']
        lines += [f'  {_label(r)}: {"; ".join(r["aborts"])}' for r in alarms]
    notes = load_table.invalid_notes(rows, _label)
    return '\n'.join(lines + ([''] + notes if notes else []))


def plot_robustness(rows: list[dict], path: Path) -> None:
    """robustness.png: the share meeting every target, and each run's true off-axis score.

    Top: per class a bar per controller, the share of runs meeting every target. Bottom:
    each run's true off-axis score per class on a log scale with the target at 1 (a run
    without one drawn as x at 1e-3).

    Parameters
    ----------
    rows : list of dict
        make_row's rows.
    path : Path
        The PNG to write.
    """
    # matplotlib (~0.5 s): on use, only the figures need it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    classes = list(dict.fromkeys(r['class'] for r in rows))
    controllers = list(dict.fromkeys(r['controller'] for r in rows))
    fig = Figure(figsize=(max(7.0, 1.6 * len(classes) + 3), 8), constrained_layout=True)
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1)
    width = 0.8 / max(len(controllers), 1)
    x = np.arange(len(classes))
    floor = 1e-3  # log scale: a zero score, or a run without one, drawn at the floor
    drawn = []  # every score drawn, floored
    for j, c in enumerate(controllers):
        share, counts = [], []
        for k in classes:
            rs = [r for r in rows if r['class'] == k and r['controller'] == c]
            met = sum(r['meets'] for r in rs)
            share.append(100.0 * met / len(rs) if rs else np.nan)
            counts.append(f'{met}/{len(rs)}' if rs else '')
        offset = (j - 0.5 * (len(controllers) - 1)) * width
        bars = top.bar(x + offset, share, width, label=c, color=f'C{j}')
        top.bar_label(bars, counts, fontsize='small')  # a 0 % bar is still labelled
        xs, ys, lost = [], [], []
        for i, k in enumerate(classes):
            for r in rows:
                if r['class'] == k and r['controller'] == c:
                    s = r.get('off_axis_score_true')
                    (xs if s is not None else lost).append(i + offset)
                    if s is not None:
                        ys.append(max(s, floor))
        drawn += ys + [floor] * len(lost)
        bottom.scatter(xs, ys, s=14, color=f'C{j}', label=c, zorder=3)
        if lost:
            bottom.scatter(lost, [floor] * len(lost), s=30, marker='x', color=f'C{j}',
                           zorder=3, label=f'{c}: no true load (did not run)')
    top.set_xticks(x, classes)
    top.set_ylim(0, 110)
    top.set_ylabel('runs meeting every target (%)')
    top.set_title('load-robustness: share of runs meeting every target')
    top.legend(fontsize='small')
    top.grid(True, axis='y', lw=0.3)
    bottom.axhline(1.0, color='k', lw=0.8, ls='--', label='target (score 1)')
    bottom.set_yscale('log')
    # the target line with a decade either side at least, every point inside
    bottom.set_ylim(min([0.1] + [0.5 * v for v in drawn]), max([10.0] + [2 * v for v in drawn]))
    bottom.set_xticks(x, classes)
    bottom.set_ylabel('true off-axis score')
    bottom.set_title(f'max(force / {OFF_AXIS_TARGETS[0]:g} N, moment / '
                     f'{OFF_AXIS_TARGETS[1]:g} N*m), true load, per run')
    bottom.legend(fontsize='small')
    bottom.grid(True, which='both', axis='y', lw=0.3)
    fig.savefig(path, dpi=100)


# --- running -----------------------------------------------------------------------------

def run_job(job: dict[str, Any]) -> tuple[dict[str, Any] | None, str | None, float]:
    """One run in a worker; every argument is in job (picklable), so a process can run it.

    Parameters
    ----------
    job : dict
        _plan's job (its protocol, test_moment, follower_load, doc, specimen_file,
        controller, dir and preload).

    Returns
    -------
    report : dict or None
        load_trials.run_load_trial's report; None when the run could not run.
    error : str or None
        Why it could not run (the exception's type and message); None when it ran.
    wall : float
        The run's wall time, s.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_sim.specimens import specimen_from_dict

    t = time.perf_counter()
    try:  # one run that cannot run must not cost the benchmark
        rig = default_rig()
        lp = class_protocol(job['protocol'], job['test_moment'], job['follower_load'])
        specimen = specimen_from_dict(rig, job['doc'], job['specimen_file'])
        report = lt.run_load_trial(lp, specimen, job['controller'], Path(job['dir']), rig=rig,
                                   preload=job['preload'])
    except Exception as err:  # noqa: BLE001 (named in its row, and it fails the command)
        return None, f'{type(err).__name__}: {err}', time.perf_counter() - t
    return report, None, time.perf_counter() - t


def _drop_bag(run_dir: Path) -> bool:
    """Remove a run's bag; True when there was one."""
    bag = run_dir / 'bag'
    if bag.is_dir():
        shutil.rmtree(bag)
    elif bag.exists():
        bag.unlink()
    else:
        return False
    return True


def _share_arg(text: str) -> float:
    v = float(text)
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f'must be a share in [0, 1], got {text}')
    return v


def _positive_int(text: str) -> int:
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f'must be at least 1, got {text}')
    return v


def build_parser() -> argparse.ArgumentParser:
    """The ``hexabio load-robustness`` parser.

    Returns
    -------
    argparse.ArgumentParser
        Its options: --out (required), --classes, --n-per-class, --seed, --tests,
        --follower-load (N), --controller, --preload, --jobs, --keep-bags and --require.
    """
    p = argparse.ArgumentParser(
        prog='hexabio load-robustness',
        description='The robustness benchmark of joint load control (issue #19): random '
                    'spinal units of each class, the moment tests at the class test moment, '
                    'with and without a follower load, adaptive against the fixed-gain and '
                    'position baselines, no retuning; a table, a JSON and a plot.',
        epilog=load_table.TABLE_EXIT_RULE + ' With --require SHARE, exit status 1 also when the '
               "adaptive controller's share of runs meeting every target is below SHARE "
               '(said on the last line).')
    p.add_argument('--out', required=True, type=Path, help='a new or empty directory')
    p.add_argument('--classes', default=','.join(CLASSES),
                   help=f'specimen classes, comma-separated (default all: {", ".join(CLASSES)})')
    p.add_argument('--n-per-class', type=_positive_int, default=6, metavar='N',
                   help='specimens drawn per class (default 6)')
    p.add_argument('--seed', type=int, default=1,
                   help=f'draw seed (default 1; the tests\' fixed set is seed {TEST_SEED}, '
                        'one a class)')
    p.add_argument('--tests', default=','.join(MOMENT_TESTS),
                   help='load protocols, shipped names or files (default the three moment '
                        'tests; their amplitude is scaled to the class test moment)')
    p.add_argument('--follower-load', default='0,300', metavar='N,..',
                   help='follower loads, N, comma-separated (default 0,300; the compression '
                        'test runs without one)')
    p.add_argument('--controller', default=','.join(lt.CONTROLLERS),
                   help='controllers, comma-separated (default adaptive,fixed,position)')
    p.add_argument('--preload', choices=('active', 'none'), default='active',
                   help='the redundant leg: active (default) or none')
    p.add_argument('--jobs', type=_positive_int, default=2,
                   help='worker processes (default 2; results do not depend on it)')
    p.add_argument('--keep-bags', choices=KEEP_BAGS, default='failed',
                   help="bags kept: none, failed (default: a run's that missed a target or "
                        'is invalid) or all; report.json and the PNGs are always kept')
    p.add_argument('--require', type=_share_arg, metavar='SHARE',
                   help="exit 1 when the adaptive controller's share of runs meeting every "
                        'target is below SHARE (0-1)')
    return p


def _plan(args) -> tuple[list[dict], dict[str, dict]] | str:
    """(jobs in table order, {specimen: document}) or the message of a bad argument."""
    classes = comma_list(args.classes)
    bad = [k for k in classes if k not in CLASSES]
    if bad or not classes:
        return f'--classes {args.classes!r}: each must be one of {", ".join(CLASSES)}'
    controllers = comma_list(args.controller)
    bad = [c for c in controllers if c not in lt.CONTROLLERS]
    if bad or not controllers:
        return f'--controller {args.controller!r}: each must be one of ' \
               f'{", ".join(lt.CONTROLLERS)}'
    if args.require is not None and 'adaptive' not in controllers:
        return '--require judges the adaptive controller: add it to --controller'
    try:
        loads = [float(v) for v in comma_list(args.follower_load)]
    except ValueError:
        return f'--follower-load {args.follower_load!r}: comma-separated numbers of N'
    if not loads or any(not np.isfinite(F) or F < 0 for F in loads):
        return f'--follower-load {args.follower_load!r}: finite loads >= 0 N'
    tests = comma_list(args.tests)
    if not tests:
        return '--tests: at least one load protocol'
    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        return f'--out {args.out}: exists and is not empty (choose another)'
    rig = default_rig()
    protocols: dict[tuple, Any] = {}
    try:  # every protocol before anything runs: a bad file, or one beyond the rig, exits 2
        for k in classes:
            for test in tests:
                for F in loads:
                    key = (test, CLASSES[k].test_moment, F)
                    if key not in protocols:
                        lp = protocols[key] = class_protocol(*key)
                        if not (F > 0 and lp.primary == 2):
                            lt.check_load_trial(rig, lp, preload=args.preload)
    except ProtocolError as err:
        return str(err)
    base = yaml.safe_load(default_spine_path().read_text())
    specimens = class_specimens(base, args.n_per_class, args.seed, classes)
    docs = {doc['name']: doc for _, doc in specimens}
    jobs = []
    for k, doc in specimens:
        for test in tests:
            for F in loads:
                lp = protocols[(test, CLASSES[k].test_moment, F)]
                if F > 0 and lp.primary == 2:  # a follower load on the compression test is
                    continue                   # more of the same axial load: skipped
                for c in controllers:
                    run_dir = args.out / doc['name'] / f'{lp.name}_F{F:.0f}' / c
                    jobs.append({'class': k, 'specimen': doc['name'], 'test': lp.name,
                                 'protocol': test, 'test_moment': CLASSES[k].test_moment,
                                 'follower_load': F, 'controller': c,
                                 'preload': args.preload, 'doc': doc,
                                 'specimen_file': str(args.out / doc['name'] / 'specimen.yaml'),
                                 'dir': str(run_dir)})
    if not jobs:  # e.g. only the compression test, with follower loads only
        return ('nothing to run: every test of --tests is skipped at every --follower-load '
                '(the compression test takes no follower load)')
    return jobs, docs


def _die_with_parent() -> None:
    """Make a worker end when the command does, however it ends: Linux's PR_SET_PDEATHSIG.

    Without it, a SIGTERM or SIGKILL of the command left its workers running their trials.
    """
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown only
        return
    if os.getppid() == 1:  # the command died before this worker asked
        os._exit(1)


def robustness_main(argv: list[str] | None = None) -> int:
    """``hexabio load-robustness`` (module docstring): run the benchmark, write its outputs.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio load-robustness`` (default: sys.argv[1:]).

    Returns
    -------
    int
        validity.exit_status's (0, or 1 when a run fails its table: TABLE_EXIT_RULE); 1
        also when, with --require, the adaptive controller's share of runs meeting every
        target is below it; 2 for a bad argument or protocol.
    """
    # on use, so that --help stays fast: the trial stack (numba kernels, ~1-2 s)
    from hexabio_bringup.report.trial_report import json_ready
    prog = 'hexabio load-robustness'
    args = build_parser().parse_args(argv)
    plan = _plan(args)
    if isinstance(plan, str):
        print(f'{prog}: {plan}', file=sys.stderr)
        return 2
    jobs, docs = plan
    for name, doc in docs.items():
        (args.out / name).mkdir(parents=True, exist_ok=True)
        (args.out / name / 'specimen.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))
    print(f'{prog}: {len(jobs)} runs ({len(docs)} specimens, seed {args.seed}) on '
          f'{min(args.jobs, len(jobs))} worker{"s" if min(args.jobs, len(jobs)) > 1 else ""}',
          flush=True)
    rows: list[dict | None] = [None] * len(jobs)
    failures: dict[str, list[str]] = {}
    t_start = time.perf_counter()

    def finished(n: int, report, error, wall: float) -> None:
        run_dir = Path(jobs[n]['dir'])
        row = make_row(dict(jobs[n], dir=str(run_dir.relative_to(args.out))), report, error)
        row['wall_time'] = wall  # s, this run in its worker
        # the report and its PNGs are written: a bag that is not kept goes now
        if not (args.keep_bags == 'all' or (args.keep_bags == 'failed' and not row['meets'])):
            _drop_bag(run_dir)
        row['bag_kept'] = (run_dir / 'bag').exists()
        rows[n] = row
        failures[_label(row)] = ([row['error']] if report is None else
                                 validity.load_table_failures(
                                     report, row['controller'] in lt.BASELINES))
        done = sum(r is not None for r in rows)
        print(f'[{done}/{len(jobs)}] {robust_line(row)} ({wall:.0f} s)', flush=True)

    if args.jobs == 1 or len(jobs) == 1:
        for n, job in enumerate(jobs):
            finished(n, *run_job(job))
    else:
        ctx = multiprocessing.get_context('spawn')  # no forked numba / BLAS threads
        with ProcessPoolExecutor(min(args.jobs, len(jobs)), mp_context=ctx,
                                 initializer=_die_with_parent) as pool:
            futures = {pool.submit(run_job, job): n for n, job in enumerate(jobs)}
            try:
                for fut in as_completed(futures):
                    try:
                        result = fut.result()
                    except BrokenProcessPool as err:  # a worker died (killed, out of memory)
                        result = (None, f'the worker process died: {err}', float('nan'))
                    finished(futures[fut], *result)
            except KeyboardInterrupt:  # not the queued runs first (the with's shutdown waits)
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    text = format_report(rows)
    (args.out / 'robustness.txt').write_text(text + '\n')
    (args.out / 'robustness.json').write_text(json.dumps(json_ready(rows), indent=2))
    plot_robustness(rows, args.out / 'robustness.png')
    print(text)
    print(f'{prog}: {len(jobs)} runs in {time.perf_counter() - t_start:.0f} s wall; '
          f'{args.out}/robustness.txt, robustness.json, robustness.png', flush=True)
    status = validity.exit_status(prog, failures)
    if args.require is not None:
        rs = [r for r in rows if r['controller'] == 'adaptive']
        share = sum(r['meets'] for r in rs) / len(rs)
        if share < args.require:
            sys.stdout.flush()
            print(f'{prog}: adaptive meets every target on {sum(r["meets"] for r in rs)} of '
                  f'{len(rs)} runs ({100 * share:.1f} %), below --require {args.require:g}',
                  file=sys.stderr, flush=True)
            status = 1
    return status
