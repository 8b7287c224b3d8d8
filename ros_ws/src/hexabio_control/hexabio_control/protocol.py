"""Test protocols: validated YAML descriptions of the motion of a trial at the specimen COR.

Offsets. A protocol commands ``offset`` q = [x, y, z, rx, ry, rz] (m, rad; X-Y-Z fixed angles
as in hexabio_kinematics.transforms), the pose of the specimen centre of rotation (COR) in its
home frame::

    T_base_cor = T_base_cor_home @ pose_from_xyzrpy(q),  T_base_cor_home = T_home @ T_platform_cor

(see ``T_base_platform_setpoint``). During a trial q = start_pose + the waveform of each DOF,
added per coordinate; ``velocity`` is dq/dt (coordinate rates, m/s and rad/s, not a twist).

Timeline (s, t = 0 at the trial start):

- ``[0, move_time)``: quintic move (zero velocity and acceleration at both ends) from the
  initial offset (home, or ``Protocol.with_initial_offset``) to ``start_pose``;
- then each phase in turn: ``pause_before`` (hold at start_pose), its motion, ``pause_after``;
- before 0 the command holds the initial offset, from ``duration`` on it holds start_pose.

All axes of a phase share the phase's motion duration D = (preconditioning_cycles + cycles) * P,
P the longest period among its axes (1 / frequency; ramp_hold: 2 ramp_time + hold_time +
rest_time; hold: duration). An axis with a shorter period repeats its waveform within D;
validation refuses a phase whose axes would not start and end at their start pose (a step in
the command) unless ``ProtocolLimits.max_step`` allows it. Cycle k of a phase spans
[k P, (k + 1) P) of its motion; cycles 0 .. preconditioning_cycles - 1 precondition the
specimen and the rest are *analysed*.

``setpoint(t)`` is the 1 kHz path: tables are compiled at load and no pydantic object is
touched when it runs.
"""
from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from importlib import resources
import math
from pathlib import Path
from typing import Annotated, Any, Literal, NamedTuple, Union

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator, ValidationError
import yaml

from hexabio_core.arrays import as_f64
from hexabio_core.schema import field_path, Finite, NonNegative, Positive, StrictModel, Vec6

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
UNITS = ('m', 'm', 'm', 'rad', 'rad', 'rad')

# hexabio_msgs/msg/TrialEvent constants (no rclpy here: the values are mirrored and tested).
EVENT_TRIAL_START = 0
EVENT_PHASE_START = 1
EVENT_CYCLE_START = 2
EVENT_PHASE_END = 3
EVENT_TRIAL_END = 4
EVENT_ABORT = 5
EVENT_INFO = 6

Count = Annotated[int, Field(strict=True, ge=0)]


class ProtocolError(ValueError):
    """A protocol file is malformed or unsafe; the message names the field.

    ``fields`` lists the (dotted field path, message) pairs, e.g.
    ``('phases.1.axes.rx.frequency', 'Input should be greater than 0')``.
    """

    def __init__(self, source: str, fields: list[tuple[str, str]]):
        self.source = source
        self.fields = fields
        lines = [f'invalid protocol {source}:'] + [f'  {p}: {m}' for p, m in fields]
        super().__init__('\n'.join(lines))


@dataclass(frozen=True)
class ProtocolLimits:
    """Validation limits per axis [x, y, z, rx, ry, rz].

    max_offset: largest |start_pose + waveform| per axis, m and rad (default 50 mm, 30 deg;
    pass the rig's workspace when it is smaller or larger).
    max_step: largest jump allowed in the command at a segment boundary, m and rad (default:
    continuous; a nonzero ``hold`` or a sine with a phase needs it raised).
    """

    max_offset: tuple[float, ...] = (0.05, 0.05, 0.05) + (math.radians(30.0),) * 3
    max_step: tuple[float, ...] = (1e-9,) * 6

    def __post_init__(self):
        for name in ('max_offset', 'max_step'):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 6 or not all(math.isfinite(v) and v >= 0.0 for v in value):
                raise ValueError(f'ProtocolLimits.{name} must be 6 finite values >= 0')
            object.__setattr__(self, name, value)

    @classmethod
    def uniform(cls, translation: float, rotation: float, step: float = 1e-9):
        """Same offset limit on x, y, z (m) and on rx, ry, rz (rad)."""
        return cls((translation,) * 3 + (rotation,) * 3, (step,) * 6)


DEFAULT_LIMITS = ProtocolLimits()


class Haversine(StrictModel):
    """A (1 - cos 2 pi f t) / 2: from 0 up to A at half a period and back to 0."""

    waveform: Literal['haversine']
    amplitude: Finite  # m or rad
    frequency: Positive  # Hz

    @property
    def period(self) -> float:
        return 1.0 / self.frequency

    def extremes(self) -> tuple[float, float]:
        return min(0.0, self.amplitude), max(0.0, self.amplitude)


class Sine(StrictModel):
    """A sin(2 pi f t + phase)."""

    waveform: Literal['sine']
    amplitude: Finite  # m or rad
    frequency: Positive  # Hz
    phase: Finite = 0.0  # rad

    @property
    def period(self) -> float:
        return 1.0 / self.frequency

    def extremes(self) -> tuple[float, float]:
        return -abs(self.amplitude), abs(self.amplitude)


class Triangle(StrictModel):
    """0 -> A -> 0 -> -A -> 0 per cycle, linear in between."""

    waveform: Literal['triangle']
    amplitude: Finite  # m or rad
    frequency: Positive  # Hz

    @property
    def period(self) -> float:
        return 1.0 / self.frequency

    def extremes(self) -> tuple[float, float]:
        return -abs(self.amplitude), abs(self.amplitude)

    def knots(self) -> tuple[list[float], list[float]]:
        P, A = self.period, self.amplitude
        return [0.0, P / 4, 3 * P / 4, P], [0.0, A, -A, 0.0]


class RampHold(StrictModel):
    """Per cycle: linear ramp to A in ramp_time, hold hold_time, ramp back, rest at 0."""

    waveform: Literal['ramp_hold']
    amplitude: Finite  # m or rad
    ramp_time: Positive  # s
    hold_time: NonNegative  # s
    rest_time: NonNegative = 0.0  # s at 0 after the ramp back

    @property
    def period(self) -> float:
        return 2 * self.ramp_time + self.hold_time + self.rest_time

    def extremes(self) -> tuple[float, float]:
        return min(0.0, self.amplitude), max(0.0, self.amplitude)

    def knots(self) -> tuple[list[float], list[float]]:
        r, h, A = self.ramp_time, self.hold_time, self.amplitude
        return [0.0, r, r + h, 2 * r + h, self.period], [0.0, A, A, 0.0, 0.0]


class Hold(StrictModel):
    """Constant A for ``duration`` s (one cycle). A nonzero A steps the axis: see max_step."""

    waveform: Literal['hold']
    amplitude: Finite = 0.0  # m or rad
    duration: Positive  # s

    @property
    def period(self) -> float:
        return self.duration

    def extremes(self) -> tuple[float, float]:
        return self.amplitude, self.amplitude

    def knots(self) -> tuple[list[float], list[float]]:
        return [0.0, self.duration], [self.amplitude, self.amplitude]


class Table(StrictModel):
    """A sampled trajectory (e.g. a recorded joint motion): values[k] at k * dt s of the
    cycle, linear in between; one cycle lasts (len(values) - 1) * dt."""

    waveform: Literal['table']
    dt: Positive  # s between samples
    values: Annotated[list[Finite], Field(min_length=2)]  # m or rad from the start pose

    @property
    def period(self) -> float:
        return (len(self.values) - 1) * self.dt

    def extremes(self) -> tuple[float, float]:
        return min(self.values), max(self.values)

    def knots(self) -> tuple[list[float], list[float]]:
        return [k * self.dt for k in range(len(self.values))], list(self.values)


WAVEFORMS = ('haversine', 'sine', 'triangle', 'ramp_hold', 'hold', 'table')
Waveform = Annotated[Union[Haversine, Sine, Triangle, RampHold, Hold, Table],
                     Field(discriminator='waveform')]


class Axes(StrictModel):
    """Waveforms of the moving axes of a phase; an axis left out holds its start pose."""

    x: Waveform | None = None
    y: Waveform | None = None
    z: Waveform | None = None
    rx: Waveform | None = None
    ry: Waveform | None = None
    rz: Waveform | None = None

    @model_validator(mode='after')
    def _not_empty(self):
        if not self.items():
            raise ValueError(f'a phase needs at least one axis (of {", ".join(AXES)})')
        return self

    def items(self) -> list[tuple[int, str, Any]]:
        return [(i, a, getattr(self, a)) for i, a in enumerate(AXES)
                if getattr(self, a) is not None]


class PhaseSpec(StrictModel):
    name: Annotated[str, Field(min_length=1)]
    pause_before: NonNegative = 0.0  # s
    pause_after: NonNegative = 0.0  # s
    cycles: Annotated[int, Field(strict=True, ge=1)]  # analysed cycles
    preconditioning_cycles: Count | None = None  # overrides the protocol's
    axes: Axes


class ProtocolSpec(StrictModel):
    schema_version: Literal[1] = 1
    name: Annotated[str, Field(min_length=1)]
    description: str = ''
    start_pose: Vec6 = [0.0] * 6  # m, rad, offset of the COR from its home pose
    move_time: NonNegative  # s
    preconditioning_cycles: Count = 0  # per phase, before its analysed cycles
    phases: Annotated[list[PhaseSpec], Field(min_length=1)]

    @model_validator(mode='after')
    def _unique_names(self):
        names = [p.name for p in self.phases]
        if len(set(names)) != len(names):
            raise ValueError(f'phase names must be unique, got {names}')
        return self


class PhaseTiming(NamedTuple):
    """Times of a phase, s from the trial start; period is P of the module docstring."""

    name: str
    start: float
    motion_start: float
    motion_end: float
    end: float
    period: float
    preconditioning_cycles: int
    cycles: int


class Samples(NamedTuple):
    offset: np.ndarray  # (N, 6) m, rad
    velocity: np.ndarray  # (N, 6) m/s, rad/s
    phase_index: np.ndarray  # (N,) int, -1 during the move and after the end
    cycle_index: np.ndarray  # (N,) int, 0-based within the phase, -1 outside cycles
    analysed: np.ndarray  # (N,) bool


class Event(NamedTuple):
    t: float  # s from the trial start
    event: int  # one of EVENT_*
    phase: str  # '' for trial events
    cycle: int  # 0-based cycle of the phase (CYCLE_START), else 0
    message: str


# Compiled tables. Segment: (kind, phase_index, payload); kinds:
_HOLD, _MOVE, _MOTION = 0, 1, 2
# Motion terms: harmonic (value c0 + c1 cos(w t + ph)) or piecewise linear over one period.
_HARMONIC, _PWL = 0, 1


def _term(axis: int, wf: Any) -> tuple:
    if isinstance(wf, Haversine):
        return (_HARMONIC, axis, wf.amplitude / 2, -wf.amplitude / 2,
                2 * math.pi * wf.frequency, 0.0)
    if isinstance(wf, Sine):
        return (_HARMONIC, axis, 0.0, wf.amplitude, 2 * math.pi * wf.frequency,
                wf.phase - math.pi / 2)
    kt, kv = wf.knots()
    slopes = tuple((kv[j + 1] - kv[j]) / (kt[j + 1] - kt[j]) if kt[j + 1] > kt[j] else 0.0
                   for j in range(len(kt) - 1))
    return (_PWL, axis, wf.period, tuple(kt), tuple(kv), slopes)


def _term_scalar(term: tuple, tm: float) -> tuple[float, float]:
    """(value, rate) of a motion term at motion time tm, s."""
    if term[0] == _HARMONIC:
        _, _, c0, c1, w, ph = term
        a = w * tm + ph
        return c0 + c1 * math.cos(a), -c1 * w * math.sin(a)
    _, _, P, kt, kv, sl = term
    tl = tm - P * math.floor(tm / P)
    j = min(max(bisect_right(kt, tl) - 1, 0), len(sl) - 1)
    return kv[j] + sl[j] * (tl - kt[j]), sl[j]


def _term_vector(term: tuple, tm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if term[0] == _HARMONIC:
        _, _, c0, c1, w, ph = term
        a = w * tm + ph
        return c0 + c1 * np.cos(a), -c1 * w * np.sin(a)
    _, _, P, kt, kv, sl = term
    tl = tm - P * np.floor(tm / P)
    j = np.clip(np.searchsorted(kt, tl, side='right') - 1, 0, len(sl) - 1)
    sl_j = np.asarray(sl)[j]
    return np.asarray(kv)[j] + sl_j * (tl - np.asarray(kt)[j]), sl_j


def _quintic(tau):
    """Smooth step s(tau) and ds/dtau, tau in [0, 1]: 10 tau^3 - 15 tau^4 + 6 tau^5."""
    return tau ** 3 * (10 + tau * (-15 + 6 * tau)), 30 * tau ** 2 * (1 + tau * (-2 + tau))


class Protocol:
    """A loaded, validated protocol: timeline, setpoints and events (see the module docstring).

    Attributes: name, description, spec (the validated ProtocolSpec), start_pose (6,) m/rad,
    initial_offset (6,) m/rad, move_time s, phases (tuple of PhaseTiming), duration s.
    """

    def __init__(self, spec: ProtocolSpec, initial_offset: npt.ArrayLike | None = None,
                 source: str = '<dict>'):
        self.spec = spec
        self.source = source
        self.name = spec.name
        self.description = spec.description
        self.move_time = spec.move_time
        self.start_pose = _readonly(spec.start_pose)
        q0 = np.zeros(6) if initial_offset is None else np.asarray(initial_offset, float)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise ValueError(f'initial_offset must be 6 finite values, got {initial_offset!r}')
        self.initial_offset = _readonly(q0)
        self._compile()

    def with_initial_offset(self, offset: npt.ArrayLike) -> 'Protocol':
        """A copy whose move starts at ``offset`` (6,) m/rad, e.g. the rig's current pose."""
        return Protocol(self.spec, offset, self.source)

    def _compile(self) -> None:
        start = tuple(self.start_pose)
        starts, segs, phases = [0.0], [], []
        t = 0.0
        if self.move_time > 0.0:
            dq = _readonly(self.start_pose - self.initial_offset)
            segs.append((_MOVE, -1, (self.initial_offset, dq, self.move_time)))
            t = self.move_time
            starts.append(t)
        for k, ph in enumerate(self.spec.phases):
            n_pre = (ph.preconditioning_cycles if ph.preconditioning_cycles is not None
                     else self.spec.preconditioning_cycles)
            items = ph.axes.items()
            period = max(wf.period for _, _, wf in items)
            motion = (n_pre + ph.cycles) * period
            t_start, t_motion = t, t + ph.pause_before
            terms = tuple(_term(i, wf) for i, _, wf in items)
            for kind, length, payload in ((_HOLD, ph.pause_before, start),
                                          (_MOTION, motion, (t_motion, period, n_pre, terms)),
                                          (_HOLD, ph.pause_after, start)):
                if length > 0.0:
                    segs.append((kind, k, payload))
                    t += length
                    starts.append(t)
            phases.append(PhaseTiming(ph.name, t_start, t_motion, t_motion + motion, t,
                                      period, n_pre, ph.cycles))
        segs.append((_HOLD, -1, start))  # from the trial end on
        self._starts, self._segs = starts, segs
        self._initial = tuple(self.initial_offset)
        self.phases = tuple(phases)
        self.duration = t

    # -- the 1 kHz path ----------------------------------------------------------------------
    def setpoint(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Offset (6,) m/rad and its rate (6,) m/s, rad/s at trial time t, s."""
        if t != t:
            raise ValueError('setpoint time is NaN')
        k = bisect_right(self._starts, t) - 1
        if k < 0:
            return np.array(self._initial), np.zeros(6)
        kind, _, payload = self._segs[k]
        if kind == _HOLD:
            return np.array(payload), np.zeros(6)
        if kind == _MOVE:
            q0, dq, T = payload
            s, ds = _quintic((t - self._starts[k]) / T)
            return q0 + dq * s, dq * (ds / T)
        t_motion, _, _, terms = payload
        q, v = np.array(self.start_pose), np.zeros(6)
        tm = t - t_motion
        for term in terms:
            value, rate = _term_scalar(term, tm)
            q[term[1]] += value
            v[term[1]] = rate
        return q, v

    # -- batch evaluation --------------------------------------------------------------------
    def sample(self, t: npt.ArrayLike) -> Samples:
        """Evaluate the protocol at trial times t (N,), s; see Samples for the fields."""
        t = np.asarray(t, dtype=float).reshape(-1)
        n = t.size
        q = np.broadcast_to(self.initial_offset, (n, 6)).copy()
        v = np.zeros((n, 6))
        phase = np.full(n, -1, dtype=int)
        cycle = np.full(n, -1, dtype=int)
        analysed = np.zeros(n, dtype=bool)
        k = np.searchsorted(self._starts, t, side='right') - 1
        for s, (kind, p, payload) in enumerate(self._segs):
            m = k == s
            if not m.any():
                continue
            phase[m] = p
            if kind == _HOLD:
                q[m] = payload
            elif kind == _MOVE:
                q0, dq, T = payload
                sv, ds = _quintic((t[m] - self._starts[s]) / T)
                q[m] = q0 + sv[:, None] * dq
                v[m] = dq * (ds / T)[:, None]
            else:
                t_motion, period, n_pre, terms = payload
                tm = t[m] - t_motion
                qm = np.broadcast_to(self.start_pose, (tm.size, 6)).copy()
                vm = np.zeros((tm.size, 6))
                for term in terms:
                    value, rate = _term_vector(term, tm)
                    qm[:, term[1]] += value
                    vm[:, term[1]] = rate
                q[m], v[m] = qm, vm
                c = np.floor(tm / period).astype(int)
                c = np.minimum(c, n_pre + self.phases[p].cycles - 1)
                cycle[m] = c
                analysed[m] = c >= n_pre
        return Samples(q, v, phase, cycle, analysed)

    def analysed_intervals(self) -> list[tuple[float, float]]:
        """[t0, t1) intervals of analysed cycles, s from the trial start, one per phase."""
        return [(p.motion_start + p.preconditioning_cycles * p.period, p.motion_end)
                for p in self.phases]

    def events(self) -> list[Event]:
        """Trial, phase and cycle events in time order (ids of hexabio_msgs/TrialEvent)."""
        out = [Event(0.0, EVENT_TRIAL_START, '', 0, self.name)]
        for p in self.phases:
            out.append(Event(p.start, EVENT_PHASE_START, p.name, 0, ''))
            for c in range(p.preconditioning_cycles + p.cycles):
                what = 'preconditioning' if c < p.preconditioning_cycles else 'analysed'
                out.append(Event(p.motion_start + c * p.period, EVENT_CYCLE_START, p.name, c,
                                 what))
            out.append(Event(p.end, EVENT_PHASE_END, p.name, 0, ''))
        out.append(Event(self.duration, EVENT_TRIAL_END, '', 0, self.name))
        return out

    def summary(self) -> dict:
        """JSON-ready description: name, duration, start pose and phase timings (SI)."""
        return {'name': self.name, 'source': self.source, 'duration': self.duration,
                'move_time': self.move_time, 'start_pose': self.start_pose.tolist(),
                'phases': [p._asdict() for p in self.phases]}

    def __repr__(self) -> str:
        return (f'Protocol({self.name!r}, duration={self.duration:g} s, '
                f'phases={[p.name for p in self.phases]})')


def _readonly(a: npt.ArrayLike) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


# -- validation ------------------------------------------------------------------------------
def _field_path(loc: tuple) -> str:
    """Dotted path of a pydantic error location, without discriminator tags."""
    parts: list[str] = []
    for p in loc:
        if str(p) in WAVEFORMS and parts and parts[-1] in AXES:
            continue
        parts.append(str(p))
    return field_path(parts)


def _pydantic_fields(err: ValidationError) -> list[tuple[str, str]]:
    out = []
    for e in err.errors():
        path, msg = _field_path(e['loc']), e['msg']
        if e['type'] in ('union_tag_invalid', 'union_tag_not_found'):
            path += '.waveform'
            got = e.get('input', {}).get('waveform') if isinstance(e.get('input'), dict) else None
            msg = (f'unknown waveform {got!r}; expected one of {", ".join(WAVEFORMS)}'
                   if e['type'] == 'union_tag_invalid' else 'Field required')
        elif e['type'] == 'extra_forbidden' and len(e['loc']) >= 2 and e['loc'][-2] == 'axes':
            msg = f'unknown axis; axes are {", ".join(AXES)}'
        out.append((path or '<top level>', msg.removeprefix('Value error, ')))
    return out


def _check_limits(spec: ProtocolSpec, limits: ProtocolLimits,
                  units: tuple[str, ...] = UNITS) -> list[tuple[str, str]]:
    errors = []
    for i, (a, u) in enumerate(zip(AXES, units)):
        lim, s0 = limits.max_offset[i], spec.start_pose[i]
        if abs(s0) > lim:
            errors.append((f'start_pose.{i}', f'{a} = {s0:g} {u} is beyond the limit '
                           f'+-{lim:g} {u}'))
    for k, ph in enumerate(spec.phases):
        periods = [wf.period for _, _, wf in ph.axes.items()]
        n_pre = (ph.preconditioning_cycles if ph.preconditioning_cycles is not None
                 else spec.preconditioning_cycles)
        motion = (n_pre + ph.cycles) * max(periods)
        for i, a, wf in ph.axes.items():
            path, u = f'phases.{k}.axes.{a}', units[i]
            lim, step = limits.max_offset[i], limits.max_step[i]
            lo, hi = (spec.start_pose[i] + e for e in wf.extremes())
            if max(-lo, hi) > lim:
                errors.append((f'{path}.{_amplitude_field(wf)}', f'{a} reaches {lo:g} .. '
                               f'{hi:g} {u} (start_pose + waveform), beyond the limit '
                               f'+-{lim:g} {u}'))
            term = _term(i, wf)
            first = _term_scalar(term, 0.0)[0]
            last = _end_value(term, wf, motion)
            if abs(first) > step:
                field = 'phase' if isinstance(wf, Sine) else _amplitude_field(wf)
                errors.append((f'{path}.{field}', f'the {wf.waveform} starts at {first:g} {u} '
                               f'from the start pose: a step beyond max_step {step:g} {u}'))
            if abs(last) > step and abs(last - first) > step:  # else reported just above
                errors.append((f'{path}.{_rate_field(wf)}', f'the phase motion lasts '
                               f'{motion:g} s (cycles x longest period) and leaves {a} at '
                               f'{last:g} {u}: a step beyond max_step {step:g} {u}'))
    return errors


def _end_value(term: tuple, wf: Any, motion: float) -> float:
    """Value of a term as the motion ends (the limit from the left at ``motion``, s)."""
    if term[0] == _HARMONIC:
        return _term_scalar(term, motion)[0]
    # the last instant, inside (0, P] of the axis's own period
    t_local = motion - wf.period * (math.ceil(motion / wf.period - 1e-9) - 1)
    kt, kv = wf.knots()
    return float(np.interp(t_local, kt, kv))


def _rate_field(wf: Any) -> str:
    return {'ramp_hold': 'ramp_time', 'hold': 'amplitude', 'table': 'values'}.get(
        wf.waveform, 'frequency')


def _amplitude_field(wf: Any) -> str:
    return 'values' if isinstance(wf, Table) else 'amplitude'


def protocol_from_dict(data: Any, source: str = '<dict>',
                       limits: ProtocolLimits = DEFAULT_LIMITS,
                       units: tuple[str, ...] = UNITS) -> Protocol:
    """Validate a parsed protocol document; raises ProtocolError naming the field. units:
    per axis, for the messages (a load protocol's targets are N and N*m)."""
    if not isinstance(data, dict):
        raise ProtocolError(source, [('<top level>', 'must be a mapping')])
    try:
        spec = ProtocolSpec.model_validate(data)
    except ValidationError as err:
        raise ProtocolError(source, _pydantic_fields(err)) from None
    errors = _check_limits(spec, limits, units)
    if errors:
        raise ProtocolError(source, errors)
    return Protocol(spec, source=source)


def read_protocol_file(path: str | Path) -> Any:
    """The parsed YAML of a protocol file; ProtocolError ('<file>') when it cannot be read
    or parsed."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ProtocolError(str(path), [('<file>', f'cannot read: {err.strerror}')]) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ProtocolError(str(path), [('<file>', f'not valid YAML: {err}')]) from None


def load_protocol(path: str | Path, limits: ProtocolLimits = DEFAULT_LIMITS) -> Protocol:
    """Load and validate a YAML protocol file; raises ProtocolError naming the field."""
    return protocol_from_dict(read_protocol_file(path), str(path), limits)


def _protocol_dir() -> Path:
    return Path(str(resources.files('hexabio_control') / 'protocols'))


def available_protocols() -> list[str]:
    """Names of the protocols shipped in hexabio_control/protocols."""
    return sorted(p.stem for p in _protocol_dir().glob('*.yaml'))


def protocol_path(name: str) -> Path:
    """Path of a shipped protocol by name ('demo' or 'demo.yaml'); ProtocolError if none."""
    stem = name[:-5] if name.endswith('.yaml') else name
    path = _protocol_dir() / f'{stem}.yaml'
    if '/' in stem or not path.is_file():
        raise ProtocolError(name, [('<name>', 'no shipped protocol of that name; available: '
                                    + ', '.join(available_protocols()))])
    return path


def T_base_platform_setpoint(rig: Any, offset: npt.ArrayLike) -> np.ndarray:
    """Platform pose (4, 4) in base that puts the COR at ``offset`` (6,) m/rad.

    T_base_platform = T_home @ T_platform_cor @ pose_from_xyzrpy(offset) @ inv(T_platform_cor).
    """
    q = np.asarray(offset, dtype=float)
    ctx = _setpoint_context(rig) if q.shape == (6,) else None
    if ctx is None:
        return _T_base_platform_setpoint_pin(rig, offset)
    kernel, T_home_cor, T_platform_cor = ctx
    T = np.empty((4, 4))
    kernel(q, np.zeros(6), T_home_cor, T_platform_cor, T, np.empty(6))
    return T


def platform_setpoint(rig: Any, offset: npt.ArrayLike,
                      rate: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Platform pose (4, 4) and twist (6,) in base for a COR offset (6,) and its rate (6,).

    Same pose as T_base_platform_setpoint. The twist is [v; w]: v of the platform origin
    and w, both in base axes, as the leg servo takes it. With R(q) = Rz Ry Rx of the
    offset's angles, the COR's angular velocity in the home COR axes is
    w = drx Rz Ry e_x + dry Rz e_y + drz e_z.

    The 1 kHz path: one compiled kernel (hexabio_kinematics._kernels.cor_setpoint) on the
    rig's frames; _platform_setpoint_pin is the pinocchio reference it is tested against.
    """
    q, dq = as_f64(offset), as_f64(rate)
    ctx = _setpoint_context(rig) if q.shape == dq.shape == (6,) else None
    if ctx is None:
        return _platform_setpoint_pin(rig, offset, rate)
    kernel, T_home_cor, T_platform_cor = ctx
    T = np.empty((4, 4))
    twist = np.empty(6)
    kernel(q, dq, T_home_cor, T_platform_cor, T, twist)
    return T, twist


_last_context: tuple = (None, None)  # (rig, its setpoint context): one rig per process


def _setpoint_context(rig: Any) -> tuple | None:
    """(kernel, T_home @ T_platform_cor, T_platform_cor) of a rig, or None when its frames
    are not (4, 4). Cached for the last hexabio_kinematics Rig (immutable); any other object
    is read at every call."""
    global _last_context
    last, ctx = _last_context
    if last is rig:
        return ctx
    from hexabio_kinematics._kernels import cor_setpoint  # numba: import on use
    from hexabio_kinematics.rig import Rig

    T_pc = np.ascontiguousarray(rig.T_platform_cor, dtype=float)
    T_home = np.asarray(rig.T_home, dtype=float)
    if T_pc.shape != (4, 4) or T_home.shape != (4, 4):
        return None
    ctx = (cor_setpoint, T_home @ T_pc, T_pc)
    if isinstance(rig, Rig):
        _last_context = (rig, ctx)
    return ctx


def _T_base_platform_setpoint_pin(rig: Any, offset: npt.ArrayLike) -> np.ndarray:
    """T_base_platform_setpoint with pinocchio (the reference; also any odd-shaped input)."""
    from hexabio_kinematics.transforms import pose_from_xyzrpy  # pinocchio: import on use

    T_pc = np.asarray(rig.T_platform_cor)
    return np.asarray(rig.T_home) @ T_pc @ pose_from_xyzrpy(offset) @ np.linalg.inv(T_pc)


def _platform_setpoint_pin(rig: Any, offset: npt.ArrayLike,
                           rate: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """platform_setpoint with pinocchio (the reference; also any odd-shaped input)."""
    import pinocchio as pin  # heavy import, on use

    q = np.asarray(offset, dtype=float)
    dq = np.asarray(rate, dtype=float)
    T_home_cor = np.asarray(rig.T_home) @ np.asarray(rig.T_platform_cor)
    Rz = pin.rpy.rpyToMatrix(0.0, 0.0, q[5])
    Ry = pin.rpy.rpyToMatrix(0.0, q[4], 0.0)
    Rzy = Rz @ Ry
    R_q = Rzy @ pin.rpy.rpyToMatrix(q[3], 0.0, 0.0)
    R_cor = T_home_cor[:3, :3] @ R_q                      # COR axes in base
    p_cor = T_home_cor[:3, :3] @ q[:3] + T_home_cor[:3, 3]
    R_pc = np.asarray(rig.T_platform_cor)[:3, :3]
    R = R_cor @ R_pc.T                                    # platform axes in base
    r = R @ np.asarray(rig.T_platform_cor)[:3, 3]         # platform origin -> COR, base axes
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p_cor - r
    w_local = dq[3] * Rzy[:, 0] + dq[4] * Rz[:, 1]
    w_local[2] += dq[5]
    w = T_home_cor[:3, :3] @ w_local
    v_cor = T_home_cor[:3, :3] @ dq[:3]
    return T, np.concatenate((v_cor - pin.skew(w) @ r, w))


class SetpointStream:
    """The platform setpoint of each step of a trial: the protocol at step k's time less
    ``settle`` (s of home hold first), evaluated in blocks of BLOCK steps aligned on
    multiples of BLOCK. The trial runner node and the offline runner both read it, so they
    compute each setpoint with the same arithmetic (a vectorised evaluation of a different
    set of times may round differently in the last bit)."""

    BLOCK = 4096

    def __init__(self, rig: Any, protocol: Protocol, clock, settle: float):
        self.rig, self.protocol, self.clock, self.settle = rig, protocol, clock, settle
        self._block = -1
        self._samples = None

    def offset_and_rate(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """COR offset and its rate (6,) at step k."""
        b, j = divmod(k, self.BLOCK)
        if b != self._block:
            self._samples = self.protocol.sample(
                self.clock.times(b * self.BLOCK, self.BLOCK) - self.settle)
            self._block = b
        return self._samples.offset[j], self._samples.velocity[j]

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose (4, 4) and twist (6,) in base at step k."""
        return platform_setpoint(self.rig, *self.offset_and_rate(k))


def trial_events(protocol: Protocol, settle: float,
                 abort: tuple[float, str] | None = None) -> list[tuple[int, int, str, int, str]]:
    """The trial's events as (stamp_ns, event, phase, cycle, message), stamps from the start
    of the settling hold (protocol time 0 is ``settle`` s in); with an abort (protocol time,
    reason) the events after it are dropped and EVENT_ABORT ends the list. The trial runner
    publishes these and the offline runner records them."""
    events = list(protocol.events())
    if not any(ev[1] == EVENT_TRIAL_START for ev in events):
        events.insert(0, (0.0, EVENT_TRIAL_START, '', 0, ''))
    if not any(ev[1] == EVENT_TRIAL_END for ev in events):
        events.append((protocol.duration, EVENT_TRIAL_END, '', 0, ''))
    if abort is not None:
        events = [ev for ev in events if ev[0] <= abort[0]]
        events.append((abort[0], EVENT_ABORT, '', 0, abort[1]))
    return [(int(round((t + settle) * 1e9)), int(event), str(phase), max(int(cycle), 0),
             str(message)) for t, event, phase, cycle, message in events]
