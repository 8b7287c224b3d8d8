"""Parameter tables: a node's parameters as data, beside the core they configure.

A table is a tuple of ``Param`` (name, default, description, unit, range, read_only, and
for strings the choices). hexabio_core.nodes.parameters declares one on a node: each
becomes a ROS parameter whose ParameterDescriptor carries the description with its unit,
the range (FloatingPointRange / IntegerRange) and read_only, and every change is checked
against the table and the parameter object before it is applied. The parameter objects
(ServoParams, EstimatorParams, ...) check their fields against the same table
(``check_fields``), so a value is refused with the same words offline and over ROS.

A list-valued field is one double (or string) array parameter of a fixed length; a tuple
field may instead be split into one parameter per element (``field`` and ``index``: the
estimator's ``measurement_std`` is ``measurement_std_translation`` and ``_rotation``).

Pure: no rclpy (the nodes' side is hexabio_core.nodes.parameters).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
from numbers import Integral, Real
from typing import Any, Iterable, Mapping, Sequence

BOOL, INT, FLOAT, STR, FLOATS, STRS = 'bool', 'int', 'float', 'str', 'float[]', 'str[]'
Table = tuple['Param', ...]


@dataclass(frozen=True)
class Param:
    """One parameter of a table.

    Parameters
    ----------
    name : str
        The ROS parameter's name.
    default : bool, int, float, str or list of float or of str
        Its default, which also fixes its type (a list of numbers is a double array).
    description : str
        What it is, without its unit.
    unit : str
        Its SI unit ('' for a dimensionless number, a name or a flag).
    range : (float, float) or None
        Inclusive bounds of a number, or of each element of a list of numbers.
    read_only : bool
        True: read once at start-up; False: a change is applied at run time.
    choices : tuple of str
        The values a string, or each element of a list of strings, may take (empty: any).
    length : int or None
        A list's length (None: any).
    list_of : str
        A list's elements, STR or FLOAT, when its default is empty ('': from the default).
    field : str
        The parameter object's field it sets ('': its name).
    index : int or None
        The element of a tuple field it is (None: the whole field).

    Raises
    ------
    ValueError
        Naming the parameter, when its default is not a value of its own type and range.
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    range: tuple[float, float] | None = None
    read_only: bool = True
    choices: tuple[str, ...] = ()
    length: int | None = None
    list_of: str = ''
    field: str = ''
    index: int | None = None

    def __post_init__(self):
        if self.range is not None and not self.range[0] <= self.range[1]:
            raise ValueError(f'{self.name}: range {self.range} is empty')
        object.__setattr__(self, 'default', check(self, self.default))

    @property
    def kind(self) -> str:
        """BOOL, INT, FLOAT, STR, FLOATS or STRS, from the default."""
        d = self.default
        if isinstance(d, bool):
            return BOOL
        if isinstance(d, Integral):
            return INT
        if isinstance(d, Real):
            return FLOAT
        if isinstance(d, str):
            return STR
        if isinstance(d, Sequence) and not d and self.list_of in (STR, FLOAT):
            return STRS if self.list_of == STR else FLOATS
        if isinstance(d, Sequence) and d and all(isinstance(v, str) for v in d):
            return STRS
        if isinstance(d, Sequence) and d:
            return FLOATS
        raise ValueError(f'{self.name}: default {d!r} is not a bool, int, float, str or a '
                         'list of numbers or strings (an empty one needs list_of)')

    @property
    def attribute(self) -> str:
        """The parameter object's field this parameter sets."""
        return self.field or self.name

    @property
    def where(self) -> str:
        """How an error names it.

        Its name, and the field (element) it sets when that is another name.
        """
        if not self.field and self.index is None:
            return self.name
        element = '' if self.index is None else f'[{self.index}]'
        return f'{self.attribute}{element} ({self.name})'

    def text(self) -> str:
        """Its description with its unit, as a ParameterDescriptor's description."""
        return f'{self.description}, {self.unit}' if self.unit else self.description

    def constraints(self) -> str:
        """Its range, length and choices in words ('' when none)."""
        parts = []
        if self.length is not None:
            parts.append(f'{self.length} values')
        if self.range is not None:
            lo, hi = self.range
            bound = f'>= {lo:g}' if math.isinf(hi) else f'in [{lo:g}, {hi:g}]'
            if self.kind == FLOATS:  # its units (one a DOF) are in the description
                parts.append(f'each {bound}')
            else:
                parts.append(bound + (f' {self.unit}' if self.unit else ''))
        if self.choices:
            each = 'each ' if self.kind == STRS else ''
            parts.append(f'{each}one of {", ".join(self.choices)}')
        return ', '.join(parts)


def _in_range(p: Param, v: float, where: str) -> None:
    if p.range is not None and not p.range[0] <= v <= p.range[1]:
        unit = f' {p.unit}' if p.unit else ''
        raise ValueError(f'{where}: must be in [{p.range[0]:g}, {p.range[1]:g}]{unit}, '
                         f'not {v!r}')


def _number(p: Param, v: Any, where: str, integer: bool = False):
    if isinstance(v, bool) or not isinstance(v, Integral if integer else Real):
        raise ValueError(f'{where}: must be {"an integer" if integer else "a number"}, '
                         f'not {v!r}')
    v = int(v) if integer else float(v)
    if not integer and not math.isfinite(v):
        raise ValueError(f'{where}: must be finite, not {v!r}')
    _in_range(p, v, where)
    return v


def _string(p: Param, v: Any, where: str) -> str:
    if not isinstance(v, str):
        raise ValueError(f'{where}: must be a string, not {v!r}')
    if p.choices and v not in p.choices:
        raise ValueError(f'{where}: must be one of {", ".join(p.choices)}, not {v!r}')
    return v


def check(p: Param, value: Any, where: str | None = None) -> Any:
    """``value`` as a value of ``p`` (a float for a number, a list for an array).

    Parameters
    ----------
    p : Param
        The parameter.
    value : Any
        A value for it (a ROS parameter's, a field's).
    where : str, optional
        How the error names it (default: the parameter's name).

    Returns
    -------
    bool, int, float, str or list
        The value, of the parameter's type.

    Raises
    ------
    ValueError
        Naming the parameter: a value of another type, not finite, out of the range, of
        another length or not one of the choices.
    """
    where = where or p.name
    kind = p.kind
    if kind == BOOL:
        if type(value).__name__ not in ('bool', 'bool_'):  # numpy's bool too
            raise ValueError(f'{where}: must be true or false, not {value!r}')
        return bool(value)
    if kind in (INT, FLOAT):
        return _number(p, value, where, integer=kind == INT)
    if kind == STR:
        return _string(p, value, where)
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        raise ValueError(f'{where}: must be a list, not {value!r}')
    items = list(value)
    if p.length is not None and len(items) != p.length:
        raise ValueError(f'{where}: must be {p.length} values, not {len(items)}')
    if kind == STRS:
        return [_string(p, v, f'{where}[{i}]') for i, v in enumerate(items)]
    return [_number(p, v, f'{where}[{i}]') for i, v in enumerate(items)]


def value_of(obj: Any, p: Param) -> Any:
    """What the parameter object ``obj`` holds for ``p`` (its field, or its element)."""
    v = getattr(obj, p.attribute)
    return v if p.index is None else v[p.index]


def check_fields(obj: Any, table: Table) -> None:
    """Check what ``obj`` holds for each parameter of ``table``.

    A parameter object's ``__post_init__`` calls it.

    Parameters
    ----------
    obj : Any
        The parameter object (a dataclass, a pydantic model).
    table : tuple of Param
        Its parameters.

    Raises
    ------
    ValueError
        Naming the first field (and its parameter) that is not a value of its parameter.
    """
    for p in table:
        check(p, value_of(obj, p), p.where)


def defaults(table: Table) -> dict[str, Any]:
    """{name: default} of a table."""
    return {p.name: p.default for p in table}


def values_of(obj: Any, table: Table, changed_only: bool = False) -> dict[str, Any]:
    """The ROS parameter values of a parameter object.

    Parameters
    ----------
    obj : Any
        The parameter object.
    table : tuple of Param
        Its parameters.
    changed_only : bool
        Only those that differ from the table's defaults (what a launcher passes).

    Returns
    -------
    dict
        {name: value} (floats, lists) of what ``obj`` holds for each parameter.
    """
    out = {p.name: check(p, value_of(obj, p), p.where) for p in table}
    if changed_only:
        return {p.name: out[p.name] for p in table if out[p.name] != p.default}
    return out


def build(cls, table: Table, values: Mapping[str, Any], base: Any = None):
    """The parameter object of ``values`` ({name: value}, any subset of ``table``).

    Parameters
    ----------
    cls : type
        A dataclass or a pydantic model whose fields the table's parameters set.
    table : tuple of Param
        The parameters.
    values : mapping
        {name: value}; a parameter not given keeps ``base``'s value (its default without
        ``base``).
    base : cls, optional
        The object the values change (fields outside the table keep its values).

    Returns
    -------
    cls
        The new object (validated by its own class).

    Raises
    ------
    ValueError
        Naming the parameter (an unknown name, a value of another type or out of range),
        or the field the class refuses.
    """
    known = {p.name: p for p in table}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f'{unknown[0]}: not a parameter of {cls.__name__} (one of '
                         f'{", ".join(known)})')
    given = values_of(base, table) if base is not None else defaults(table)
    given.update({k: check(known[k], v) for k, v in values.items()})
    kwargs: dict[str, Any] = {}
    parts: dict[str, dict[int, Any]] = {}
    for p in table:
        if p.index is None:
            kwargs[p.attribute] = given[p.name]
        else:
            parts.setdefault(p.attribute, {})[p.index] = given[p.name]
    for name, elements in parts.items():
        kwargs[name] = tuple(elements[i] for i in range(len(elements)))
    if base is None:
        return cls(**kwargs)
    if dataclasses.is_dataclass(base):
        return dataclasses.replace(base, **kwargs)
    return cls(**{**base.model_dump(), **kwargs})


# what every node that loads the rig declares
RIG_FILE = Param('rig_file', '', 'rig YAML file; empty = the default rig')


# ---- the rules of a parameter object's fields outside a table ---------------------------
def _finite_number(v: Any) -> bool:
    return isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v)


def check_positive(obj: Any, *names: str) -> None:
    """Check that each field of ``names`` is a positive finite number (a rate, a divisor).

    Raises
    ------
    ValueError
        Naming the first field that is not.
    """
    for name in names:
        v = getattr(obj, name)
        if not (_finite_number(v) and v > 0):
            raise ValueError(f'{name} must be a positive finite number, got {v!r}')


def check_non_negative(obj: Any, *names: str) -> None:
    """Check that each field of ``names`` is a finite number >= 0.

    Raises
    ------
    ValueError
        Naming the first field that is not.
    """
    for name in names:
        v = getattr(obj, name)
        if not (_finite_number(v) and v >= 0):
            raise ValueError(f'{name} must be a non-negative finite number, got {v!r}')


def check_vector(obj: Any, name: str, length: int, positive: bool = False) -> None:
    """Check that the field ``name`` is ``length`` finite numbers (each > 0 if ``positive``).

    Raises
    ------
    ValueError
        Naming the field, when it is not.
    """
    v = getattr(obj, name)
    try:
        items = list(v)
    except TypeError:
        items = None
    if items is None or len(items) != length or not all(
            _finite_number(x) and (x > 0 or not positive) for x in items):
        what = 'positive finite' if positive else 'finite'
        raise ValueError(f'{name} must be {length} {what} numbers, got {v!r}')
