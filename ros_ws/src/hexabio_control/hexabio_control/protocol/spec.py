"""A protocol document: its pydantic models, its validation and the limits it must keep.

``validate_spec`` checks a parsed document in two passes: its form (the models: fields,
types, ranges, unknown keys and waveforms) and its safety against ``ProtocolLimits`` (the
offset each axis reaches, and any step in the command at a segment boundary). Either raises
``ProtocolError``, whose ``fields`` name each offending field by its dotted path.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator, ValidationError

from hexabio_control.protocol.waveforms import (
    compile_term,
    HARMONIC,
    Sine,
    Table,
    term_value,
    Waveform,
    WAVEFORMS,
)
from hexabio_core.schema import field_path, NonNegative, StrictModel, Vec6

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
UNITS = ('m', 'm', 'm', 'rad', 'rad', 'rad')

Count = Annotated[int, Field(strict=True, ge=0)]


class ProtocolError(ValueError):
    """A protocol file is malformed or unsafe; the message names the field.

    The message is ``invalid protocol <source>:`` and a line per field.

    Parameters
    ----------
    source : str
        The document's source (a file's path, a name, ``'<dict>'``).
    fields : list of (str, str)
        The (dotted field path, message) pairs.

    Attributes
    ----------
    source : str
        As given.
    fields : list of (str, str)
        The (dotted field path, message) pairs, e.g.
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

    Attributes
    ----------
    max_offset : tuple of 6 float
        Largest |start_pose + waveform| per axis, m and rad (default 50 mm, 30 deg; pass the
        rig's workspace when it is smaller or larger).
    max_step : tuple of 6 float
        Largest jump allowed in the command at a segment boundary, m and rad (default:
        continuous; a nonzero ``hold`` or a sine with a phase needs it raised).

    Raises
    ------
    ValueError
        Either is not 6 finite values >= 0.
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
        """Same offset limit on x, y, z (m) and on rx, ry, rz (rad).

        Parameters
        ----------
        translation : float
            max_offset of x, y, z, m.
        rotation : float
            max_offset of rx, ry, rz, rad.
        step : float, optional
            max_step of every axis, m and rad (default 1e-9: continuous).

        Returns
        -------
        ProtocolLimits
            The limits.
        """
        return cls((translation,) * 3 + (rotation,) * 3, (step,) * 6)


DEFAULT_LIMITS = ProtocolLimits()


class Axes(StrictModel):
    """Waveforms of the moving axes of a phase; an axis left out holds its start pose.

    A phase needs at least one axis.

    Attributes
    ----------
    x, y, z, rx, ry, rz : Waveform or None
        Each axis's waveform, m (x, y, z) or rad (rx, ry, rz); None: not moving.
    """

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
        """The moving axes as (index in AXES, name, waveform), in [x, y, z, rx, ry, rz] order."""
        return [(i, a, getattr(self, a)) for i, a in enumerate(AXES)
                if getattr(self, a) is not None]


class PhaseSpec(StrictModel):
    """A phase of a protocol document: its pauses, its cycles and its axes' waveforms.

    Attributes
    ----------
    name : str
        Non-empty, unique among the protocol's phases.
    pause_before, pause_after : float
        Holds at start_pose before and after the motion, s (>= 0, default 0).
    cycles : int
        Analysed cycles (>= 1).
    preconditioning_cycles : int or None
        Overrides the protocol's (None: the protocol's).
    axes : Axes
        The moving axes' waveforms.
    """

    name: Annotated[str, Field(min_length=1)]
    pause_before: NonNegative = 0.0  # s
    pause_after: NonNegative = 0.0  # s
    cycles: Annotated[int, Field(strict=True, ge=1)]  # analysed cycles
    preconditioning_cycles: Count | None = None  # overrides the protocol's
    axes: Axes


class ProtocolSpec(StrictModel):
    """A protocol document's form (the package docstring); validate_spec checks its safety.

    Attributes
    ----------
    schema_version : 1
        The document's schema.
    name : str
        Non-empty.
    description : str
        Free text (default '').
    start_pose : list of 6 float
        Offset of the COR from its home pose, m and rad (default home).
    move_time : float
        The move from the initial offset to start_pose, s (>= 0).
    preconditioning_cycles : int
        Per phase, before its analysed cycles (>= 0, default 0).
    phases : list of PhaseSpec
        At least one, their names unique.
    """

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


def validate_spec(data: Any, source: str = '<dict>', limits: ProtocolLimits = DEFAULT_LIMITS,
                  units: tuple[str, ...] = UNITS) -> ProtocolSpec:
    """Return the validated spec of a parsed protocol document.

    Parameters
    ----------
    data : Any
        The parsed document (a mapping).
    source : str
        Where it came from, for the messages (a file's path).
    limits : ProtocolLimits
        Offsets (m, rad) and steps the protocol may not exceed.
    units : tuple of 6 str
        Per axis, for the messages (a load protocol's targets are N and N*m).

    Returns
    -------
    ProtocolSpec
        The validated document.

    Raises
    ------
    ProtocolError
        The document is malformed or beyond the limits; its fields name each field.
    """
    if not isinstance(data, dict):
        raise ProtocolError(source, [('<top level>', 'must be a mapping')])
    try:
        spec = ProtocolSpec.model_validate(data)
    except ValidationError as err:
        raise ProtocolError(source, validation_fields(err)) from None
    errors = _check_limits(spec, limits, units)
    if errors:
        raise ProtocolError(source, errors)
    return spec


def _field_path(loc: tuple) -> str:
    """Dotted path of a pydantic error location, without discriminator tags."""
    parts: list[str] = []
    for p in loc:
        if str(p) in WAVEFORMS and parts and parts[-1] in AXES:
            continue
        parts.append(str(p))
    return field_path(parts)


def validation_fields(err: ValidationError) -> list[tuple[str, str]]:
    """Return the (dotted field path, message) pairs of a pydantic validation error.

    Parameters
    ----------
    err : pydantic.ValidationError
        Raised by a model of a protocol-like document (protocols, load protocols, joint
        frames, learning parameters).

    Returns
    -------
    list of (str, str)
        One pair per error, as ``ProtocolError.fields``: the path without pydantic's
        validator and waveform tags (``'<top level>'`` for the document itself), and the
        message (an unknown waveform or axis lists the known ones).
    """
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
            term = compile_term(i, wf)
            first = term_value(term, 0.0)[0]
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
    if term[0] == HARMONIC:
        return term_value(term, motion)[0]
    # the last instant, inside (0, P] of the axis's own period
    t_local = motion - wf.period * (math.ceil(motion / wf.period - 1e-9) - 1)
    kt, kv = wf.knots()
    return float(np.interp(t_local, kt, kv))


def _rate_field(wf: Any) -> str:
    return {'ramp_hold': 'ramp_time', 'hold': 'amplitude', 'table': 'values'}.get(
        wf.waveform, 'frequency')


def _amplitude_field(wf: Any) -> str:
    return 'values' if isinstance(wf, Table) else 'amplitude'
