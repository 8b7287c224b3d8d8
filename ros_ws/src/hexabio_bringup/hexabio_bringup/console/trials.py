"""The console's trial manager: shipped choices, uploads, one trial at a time, earlier trials.

No rclpy. A trial is the ordinary CLI command run as a subprocess (``hexabio trial ...`` for
a position protocol, ``hexabio load-trial ...`` for a load protocol) with its output under
``<out>/console/<id>``, so its bag and report are exactly the CLI's. An upload is checked
with the loaders the CLI uses (the same messages, naming the field) and starts nothing.
"""
from __future__ import annotations

import hashlib
from importlib import resources
import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time
from typing import Any
import uuid

from hexabio_control.protocol.files import (
    available_protocols,
    load_protocol,
    protocol_from_dict,
    protocol_path,
    read_protocol_file,
)
from hexabio_control.protocol.spec import ProtocolError
from hexabio_kinematics.rig import default_rig, load_rig, RigError

POSITION, LOAD = 'position', 'load'
KINDS = (POSITION, LOAD)
CLOCKS = ('lockstep', 'realtime')
SETTLE = 0.5  # s: the CLI's default hold before the protocol (hexabio trial --settle)
# what the CLI takes for each kind (hexabio trial / hexabio load-trial --help); load trials
# through the graph run the adaptive and fixed controllers (position: offline only)
PRELOADS = {POSITION: ('none', 'active', 'dead-mass'), LOAD: ('active', 'none')}
UPLOAD_KINDS = ('protocol', 'load_protocol', 'rig', 'specimen')
_SAFE_NAME = re.compile(r'[^A-Za-z0-9_.-]+')
LOG_TAIL = 30  # lines of a trial's output the status carries


class ChoiceError(ValueError):
    """A start request names something the console does not offer; ``field`` names it.

    Also raised for an upload of an unknown kind and a request that is not a JSON object.

    Parameters
    ----------
    field : str
        The request's field ('kind', 'protocol', 'rig', 'specimen', 'controller', ...).
    message : str
        What is wrong with it; the error's text is ``<field>: <message>``.

    Attributes
    ----------
    field : str
        As given.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f'{field}: {message}')


def _package_files(package: str, folder: str, pattern: str = '*.yaml') -> list[Path]:
    return sorted(Path(str(resources.files(package) / folder)).glob(pattern))


def controllers() -> dict[str, tuple[str, ...]]:
    """The controllers each kind of trial offers.

    Returns
    -------
    dict of str to tuple of str
        POSITION: the servo's laws (hexabio_control.servo.CONTROLLERS); LOAD: the load
        trials' controllers but the 'position' baseline.
    """
    # on use, not when the console starts: the trial stack (numba kernels, ~1 s)
    from hexabio_bringup.load_trials import CONTROLLERS as LOAD_CONTROLLERS
    from hexabio_control.servo import CONTROLLERS as SERVO_CONTROLLERS
    return {POSITION: tuple(SERVO_CONTROLLERS),
            LOAD: tuple(c for c in LOAD_CONTROLLERS if c != 'position')}


def shipped_files() -> dict[str, dict[str, Path]]:
    """{'rig': {name: path}, 'specimen': {name: path}} of the files the packages ship."""
    return {
        'rig': {p.stem: p for p in _package_files('hexabio_kinematics', 'rigs')},
        'specimen': {p.stem: p for p in _package_files('hexabio_sim', 'config')
                     if p.stem != 'sim_default'},
    }


def shipped() -> dict[str, Any]:
    """Everything the page offers (the /api/shipped answer).

    Returns
    -------
    dict
        'protocols' ({kind: shipped names}), 'rigs' and 'specimens' (the shipped files'
        names, shipped_files), 'controllers' ({kind: names}), 'default_controller'
        ({kind: name}), 'preloads' ({kind: modes}, the CLI's default first), 'clocks',
        'kinds' and 'settle' (the CLI's hold before the protocol, s).
    """
    # on use, not when the console starts: the trial stack (numba kernels, ~1 s)
    from hexabio_control.joint_load import available_load_protocols

    files = shipped_files()
    ctl = controllers()
    return {
        'protocols': {POSITION: available_protocols(), LOAD: available_load_protocols()},
        'rigs': sorted(files['rig']), 'specimens': sorted(files['specimen']),
        'controllers': {k: list(v) for k, v in ctl.items()},
        'default_controller': {POSITION: 'decoupled', LOAD: 'adaptive'},
        'preloads': {k: list(v) for k, v in PRELOADS.items()},
        'clocks': list(CLOCKS), 'kinds': list(KINDS), 'settle': SETTLE,
    }


def _duration(kind: str, ref: str) -> float:
    """The protocol's duration, s (move and phases; the settling hold not included)."""
    if kind == LOAD:
        # on use, not when the console starts: the trial stack (numba kernels, ~1 s)
        from hexabio_control.joint_load import load_load_protocol
        return float(load_load_protocol(ref).duration)
    path = Path(ref)
    return float(load_protocol(path if path.suffix in ('.yaml', '.yml')
                               else protocol_path(ref)).duration)


def validate_file(kind: str, path: Path, name: str) -> dict[str, Any]:
    """Check a file with the loader the CLI uses.

    Parameters
    ----------
    kind : str
        One of UPLOAD_KINDS: 'protocol' (also checked feasible on the default rig with the
        default simulation parameters), 'load_protocol' (refused unless its coordinates
        are 'cor', as hexabio load-trial refuses it), 'rig' or 'specimen' (loaded for the
        default rig).
    path : Path
        The file.
    name : str
        The file's name: a protocol's name, and the specimen's in the answer.

    Returns
    -------
    dict
        {'ok': True, 'name', and for a protocol of either kind 'duration' (s)}, or
        {'ok': False, 'error': the CLI's message, 'fields': [[field, message], ...]}.

    Raises
    ------
    ChoiceError
        When ``kind`` is not one of UPLOAD_KINDS.
    """
    # on use, not when the console starts: the trial stack (numba kernels, ~1 s)
    from hexabio_sim.specimens import load_specimen
    from hexabio_sim.specimens.base import SpecimenError

    try:
        if kind == 'protocol':
            # on use, not when the console starts: the trial stack (numba kernels, ~1 s)
            from hexabio_bringup.trial import check_feasible
            from hexabio_sim.params import load_sim_params
            protocol = protocol_from_dict(read_protocol_file(path), name)
            check_feasible(default_rig(), protocol, load_sim_params(None), {}, False)
            return {'ok': True, 'name': protocol.name, 'duration': protocol.duration}
        if kind == 'load_protocol':
            # on use, not when the console starts: the trial stack (numba kernels, ~1 s)
            from hexabio_control.joint_load import load_protocol_from_dict
            lp = load_protocol_from_dict(read_protocol_file(path), name)
            if lp.coordinates != 'cor':  # as hexabio load-trial refuses it
                return {'ok': False, 'fields': [['coordinates', 'not cor']], 'error':
                        f'{name}: coordinates: {lp.coordinates} protocols are not reported '
                        'by hexabio load-trial; a knee in its JCS: hexabio study tibial-tray'}
            return {'ok': True, 'name': lp.name, 'duration': lp.duration}
        if kind == 'rig':
            rig = load_rig(path)
            return {'ok': True, 'name': rig.name}
        if kind == 'specimen':
            load_specimen(default_rig(), path)
            return {'ok': True, 'name': name}
    except ProtocolError as err:
        return {'ok': False, 'error': str(err), 'fields': [list(f) for f in err.fields]}
    except (RigError, SpecimenError, ValueError, OSError) as err:
        return {'ok': False, 'error': str(err), 'fields': _fields_of(str(err))}
    raise ChoiceError('kind', f'{kind!r} is not one of {", ".join(UPLOAD_KINDS)}')


def _fields_of(text: str) -> list[list[str]]:
    """(field, message) pairs of an error whose lines read "  field: message"."""
    out = []
    for line in text.splitlines()[1:]:
        field, sep, message = line.strip().partition(': ')
        if sep:
            out.append([field, message])
    return out or [['', text]]


class TrialManager:
    """Starts trials (one at a time), keeps the uploads, lists the reports under ``out``.

    Parameters
    ----------
    out : Path
        The output root: trials go to out/console/<id>, uploads to out/console/uploads.
    on_start : callable, optional
        Called with the trial's info dict (``start``'s) once its process has started.
    python : str
        The interpreter that runs the CLI (``python -m hexabio_bringup.cli``).

    Attributes
    ----------
    out : Path
        ``out``, resolved.
    console_dir, uploads_dir : Path
        out/console and out/console/uploads.
    on_start, python
        As given.
    process : subprocess.Popen or None
        The last trial's process (None before the first).
    trial : dict or None
        The last trial's info (None before the first).
    """

    def __init__(self, out: Path, on_start=None, python: str = sys.executable):
        self.out = Path(out).resolve()
        self.console_dir = self.out / 'console'
        self.uploads_dir = self.console_dir / 'uploads'
        self.on_start = on_start
        self.python = python
        self._lock = threading.Lock()
        self._uploads: dict[str, dict[str, Any]] = {}  # ref -> {'kind', 'path', 'name'}
        self.process: subprocess.Popen | None = None
        self.trial: dict[str, Any] | None = None

    # ---- uploads -------------------------------------------------------------------------
    def upload(self, kind: str, filename: str, data: bytes) -> dict[str, Any]:
        """Validate an uploaded file; it is kept only when valid.

        The file is written to uploads_dir as ``<sha256 prefix>-<sanitised name>.yaml``;
        a valid one's ``ref`` names it in a start request.

        Parameters
        ----------
        kind : str
            One of UPLOAD_KINDS.
        filename : str
            The client's file name (only its sanitised base name is used).
        data : bytes
            The file's content.

        Returns
        -------
        dict
            validate_file's answer with 'kind' and 'file' (the name kept), and 'ref'
            (``upload:<file>``) when valid.

        Raises
        ------
        ChoiceError
            When ``kind`` is not one of UPLOAD_KINDS.
        """
        if kind not in UPLOAD_KINDS:
            raise ChoiceError('kind', f'{kind!r} is not one of {", ".join(UPLOAD_KINDS)}')
        name = _SAFE_NAME.sub('_', Path(filename or 'upload.yaml').name) or 'upload.yaml'
        if not name.endswith(('.yaml', '.yml')):
            name += '.yaml'
        self.uploads_dir.mkdir(parents=True, exist_ok=True)
        digest = hashlib.sha256(data).hexdigest()[:12]
        path = self.uploads_dir / f'{digest}-{name}'
        path.write_bytes(data)
        result = validate_file(kind, path, name)
        if not result['ok']:
            path.unlink(missing_ok=True)
            return {**result, 'kind': kind, 'file': name}
        ref = f'upload:{digest}-{name}'
        with self._lock:
            self._uploads[ref] = {'kind': kind, 'path': path, 'name': name}
        return {**result, 'kind': kind, 'file': name, 'ref': ref}

    def _resolve(self, field: str, value: str, kind: str, names) -> tuple[str, str]:
        """A start request's choice -> (argument for the CLI, label); ChoiceError."""
        if value.startswith('upload:'):
            with self._lock:  # upload() writes it from another HTTP thread
                up = self._uploads.get(value)
            if up is None or up['kind'] != kind:
                raise ChoiceError(field, f'no valid {kind} upload {value!r}')
            return str(up['path']), up['name']
        if value not in names:
            raise ChoiceError(field, f'{value!r} is not one of {", ".join(names)}')
        return value, value

    # ---- trials --------------------------------------------------------------------------
    def running(self) -> bool:
        """Whether the last trial's process is still running."""
        return self.process is not None and self.process.poll() is None

    def start(self, request: dict[str, Any]) -> dict[str, Any]:
        """Start a trial from a page's request, as the CLI command in a subprocess.

        Its output (and the command's stdout and stderr, console.log) goes to a new
        out/console/<id>.

        Parameters
        ----------
        request : dict
            {'kind' (default POSITION), 'protocol' (a shipped name or an upload's ref),
            'rig', 'specimen' (a shipped name or a ref; empty: the default; no rig for a
            load trial), 'controller', 'preload', 'clock' (empty: the defaults)}.

        Returns
        -------
        dict
            The trial's info: 'id', the choices, 'command', 'dir' (relative to ``out``),
            'duration', 'settle' and 'total' (s), 'started' (epoch s), 'pid', 'rig_file'
            and 'aborted_by_operator'.

        Raises
        ------
        ChoiceError
            Naming the field that is not one of the offered choices.
        RuntimeError
            When a trial runs already.
        """
        offer = shipped()
        files = shipped_files()
        kind = str(request.get('kind', POSITION))
        if kind not in KINDS:
            raise ChoiceError('kind', f'{kind!r} is not one of {", ".join(KINDS)}')
        protocol_arg, protocol_label = self._resolve(
            'protocol', str(request.get('protocol', '')),
            'protocol' if kind == POSITION else 'load_protocol', offer['protocols'][kind])
        controller = str(request.get('controller') or offer['default_controller'][kind])
        if controller not in offer['controllers'][kind]:
            raise ChoiceError('controller', f'{controller!r} is not one of '
                              f'{", ".join(offer["controllers"][kind])}')
        preload = str(request.get('preload') or PRELOADS[kind][0])
        if preload not in PRELOADS[kind]:
            raise ChoiceError('preload', f'{preload!r} is not one of {", ".join(PRELOADS[kind])}')
        clock = str(request.get('clock') or 'lockstep')
        if clock not in CLOCKS:
            raise ChoiceError('clock', f'{clock!r} is not one of {", ".join(CLOCKS)}')
        rig_arg = specimen_arg = None
        rig = str(request.get('rig') or '')
        if rig and kind == LOAD:
            raise ChoiceError('rig', 'hexabio load-trial runs the default rig (no --rig)')
        if rig:
            rig_arg, _ = self._resolve('rig', rig, 'rig', sorted(files['rig']))
            if not rig.startswith('upload:'):
                rig_arg = str(files['rig'][rig])
        specimen = str(request.get('specimen') or '')
        if specimen:
            specimen_arg, _ = self._resolve('specimen', specimen, 'specimen',
                                            sorted(files['specimen']))
            if not specimen.startswith('upload:'):
                specimen_arg = str(files['specimen'][specimen])
        duration = _duration(kind, protocol_arg)
        with self._lock:
            if self.running():
                raise RuntimeError(f'trial {self.trial["id"]} is running: wait for it or '
                                   'ABORT it')
            trial_id = time.strftime('%Y%m%d-%H%M%S-') + uuid.uuid4().hex[:4]
            out = self.console_dir / trial_id
            out.mkdir(parents=True)
            if kind == POSITION:
                args = ['trial', '--protocol', protocol_arg, '--controller', controller,
                        '--preload', preload, '--clock', clock, '--out', str(out)]
                if rig_arg:
                    args += ['--rig', rig_arg]
            else:
                args = ['load-trial', '--protocol', protocol_arg, '--controller', controller,
                        '--preload', preload, '--clock', clock, '--out', str(out)]
            if specimen_arg:
                args += ['--specimen', specimen_arg]
            log = out / 'console.log'
            with open(log, 'wb') as f:
                self.process = subprocess.Popen(
                    [self.python, '-m', 'hexabio_bringup.cli', *args], stdout=f,
                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=os.environ.copy())
            self.trial = {
                'id': trial_id, 'kind': kind, 'protocol': protocol_label,
                'controller': controller, 'preload': preload, 'clock': clock,
                'rig': rig or 'default', 'specimen': specimen or 'default',
                'command': 'hexabio ' + ' '.join(args), 'dir': self.rel(out),
                'log': str(log), 'duration': duration, 'settle': SETTLE,
                'total': duration + SETTLE, 'started': time.time(), 'pid': self.process.pid,
                'rig_file': rig_arg, 'aborted_by_operator': False}
            info = dict(self.trial)
        if self.on_start is not None:
            self.on_start(info)
        return info

    def mark_aborted(self) -> None:
        """The operator pressed ABORT: mark the last trial's info 'aborted_by_operator'."""
        with self._lock:
            if self.trial is not None:
                self.trial['aborted_by_operator'] = True

    def interrupt(self) -> bool:
        """Send SIGINT to a running trial's process (it writes what it has).

        For an ABORT before the trial's graph has streamed, and when the console closes.

        Returns
        -------
        bool
            True when one was running.
        """
        if not self.running():
            return False
        self.process.send_signal(signal.SIGINT)
        return True

    def status(self, log_tail: bool = True) -> dict[str, Any]:
        """The last trial's status (the /api/status answer without 'live').

        Parameters
        ----------
        log_tail : bool
            Include the tail of its output.

        Returns
        -------
        dict
            {'running', 'trial': None before the first trial, else its info (``start``'s)
            with 'returncode' (None while it runs), 'reports' (the dirs of its report.json
            files, relative to ``out``) and, with ``log_tail``, 'output' (its last LOG_TAIL
            non-blank lines)}.
        """
        with self._lock:
            if self.trial is None:
                return {'running': False, 'trial': None}
            trial = dict(self.trial)
            code = self.process.poll() if self.process is not None else None
        trial['returncode'] = code
        out = self.out / trial['dir']
        trial['reports'] = [self.rel(p.parent) for p in sorted(out.rglob('report.json'))]
        if log_tail:
            try:
                lines = Path(trial['log']).read_text(errors='replace').replace('\r', '\n')
                trial['output'] = [x for x in lines.splitlines() if x.strip()][-LOG_TAIL:]
            except OSError:
                trial['output'] = []
        trial.pop('log', None)
        return {'running': code is None, 'trial': trial}

    def shutdown(self, timeout: float = 30.0) -> None:
        """Interrupt a running trial and wait for it (it writes what it has)."""
        if self.interrupt():
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    # ---- earlier trials ------------------------------------------------------------------
    def rel(self, path: Path) -> str:
        """A path under ``out`` as a POSIX path relative to it (ValueError when outside)."""
        return Path(path).resolve().relative_to(self.out).as_posix()

    def trial_dir(self, rel: str) -> Path:
        """A listed trial's directory from its name relative to ``out``.

        Raises
        ------
        ValueError
            When it is outside ``out`` or has no report.json.
        """
        path = (self.out / rel).resolve()
        if not path.is_relative_to(self.out) or not (path / 'report.json').is_file():
            raise ValueError(f'dir: no trial report at {rel!r}')
        return path

    def trials(self, limit: int = 200) -> list[dict[str, Any]]:
        """Every report.json under ``out``, newest first (the /api/trials answer).

        Folders named bag, logs or uploads, and hidden ones, are not searched.

        Parameters
        ----------
        limit : int
            The most trials listed.

        Returns
        -------
        list of dict
            Per report: its 'dir' (relative to ``out``), 'protocol', 'controller',
            'clock', 'valid', 'aborted', 'started', 'kind' and 'mtime' (epoch s); or its
            'dir' and 'error' when the report cannot be read.
        """
        found = []
        for root, dirs, files in os.walk(self.out):
            dirs[:] = [d for d in dirs if d not in ('bag', 'logs', 'uploads')
                       and not d.startswith('.')]
            if 'report.json' in files:
                found.append(Path(root) / 'report.json')
        found.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        return [_summary(self.rel(p.parent), p) for p in found[:limit]]


def _summary(rel: str, path: Path) -> dict[str, Any]:
    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        return {'dir': rel, 'error': f'unreadable report.json: {err}'}
    meta = report.get('metadata') or {}
    run = report.get('run') or {}
    return {'dir': rel, 'protocol': meta.get('protocol') or report.get('test'),
            'controller': meta.get('controller') or report.get('controller'),
            'clock': run.get('clock') or meta.get('clock'), 'valid': report.get('valid'),
            'aborted': bool(run.get('aborted')) or _aborted(report),
            'started': meta.get('started'),
            'kind': LOAD if 'rms_load_error' in report else POSITION,
            'mtime': path.stat().st_mtime}


def _aborted(report: dict[str, Any]) -> bool:
    return any('abort' in str(r).lower() for r in report.get('invalid_reasons') or [])


def rms_table(report: dict[str, Any]) -> dict[str, Any]:
    """The report's RMS table in display units.

    Parameters
    ----------
    report : dict
        A report.json's content: a load trial's (it has 'rms_load_error') or a position
        trial's.

    Returns
    -------
    dict
        {'units': {axis: unit}, 'rows': [[label, {axis: value or None}], ...]}: tracking
        errors in um and deg, load errors in N and N*m; a row per error the report has,
        None for a missing or non-finite value.
    """
    axes = ('x', 'y', 'z', 'rx', 'ry', 'rz')
    if 'rms_load_error' in report:
        units = dict(zip(axes, ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')))
        keys = [('RMS load error', 'rms_load_error', 1.0, 1.0),
                ('raw (unfiltered)', 'rms_load_error_raw', 1.0, 1.0),
                ('true (simulation)', 'rms_load_error_true', 1.0, 1.0)]
    else:
        units = dict(zip(axes, ('um', 'um', 'um', 'deg', 'deg', 'deg')))
        keys = [('RMS tracking error', 'rms_tracking_error', 1e6, 180 / math.pi),
                ('peak tracking error', 'peak_tracking_error', 1e6, 180 / math.pi),
                ('RMS error, true pose', 'rms_tracking_error_true', 1e6, 180 / math.pi)]
    rows = []
    for label, key, lin, ang in keys:
        values = report.get(key)
        if not isinstance(values, dict):
            continue
        rows.append([label, {a: None if values.get(a) is None or not math.isfinite(values[a])
                             else values[a] * (lin if a in 'xyz' else ang) for a in axes}])
    return {'units': units, 'rows': rows}
