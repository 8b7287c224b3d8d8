"""The base of every config file's schema: strict models, checked numbers, clear errors.

Every file the rig reads (rig, sim parameters, specimens, protocols, load protocols, joint
frames) is a pydantic model on ``StrictModel``: unknown keys are refused and values are
frozen. A validation error becomes one line per field, each starting with its dotted path
(``format_validation``), so the message names the field.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Iterable

from pydantic import BaseModel, ConfigDict, Field, ValidationError
import yaml

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0.0)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0.0)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Vec6 = Annotated[list[Finite], Field(min_length=6, max_length=6)]
PositiveVec3 = Annotated[list[Positive], Field(min_length=3, max_length=3)]
PositiveVec6 = Annotated[list[Positive], Field(min_length=6, max_length=6)]


class StrictModel(BaseModel):
    """A file's section: unknown keys refused, values frozen once validated."""

    model_config = ConfigDict(extra='forbid', frozen=True)


def field_path(loc: Iterable, skip: Iterable[str] = ()) -> str:
    """Return the dotted path of a pydantic error location.

    Parameters
    ----------
    loc : iterable
        ``ValidationError.errors()[i]['loc']``.
    skip : iterable of str
        Further location parts to leave out (a discriminated union's tags).

    Returns
    -------
    str
        ``'a.b.0.c'``, without pydantic's validator and union tags ('' at the top level).
    """
    skip = set(skip)
    return '.'.join(str(p) for p in loc
                    if not str(p).startswith(('function-', 'union[')) and str(p) not in skip)


def format_validation(err: ValidationError, what: str) -> str:
    """One line per error of ``err``, each starting with the dotted field path."""
    lines = [f'invalid {what}:']
    for e in err.errors():
        lines.append(f'  {field_path(e["loc"]) or "<top level>"}: {e["msg"]}')
    return '\n'.join(lines)


class YamlFileError(ValueError):
    """A YAML file that cannot be read or parsed.

    Attributes
    ----------
    path : Path
        The file.
    parsed : bool
        False: the file cannot be read (the OS refused it); True: it was read and is not
        YAML.
    detail : str
        The OS's or the parser's words.
    """

    def __init__(self, path: Path, parsed: bool, detail: str):
        self.path, self.parsed, self.detail = path, parsed, detail
        super().__init__(f'{path}: {self.reason}')

    @property
    def reason(self) -> str:
        """``'cannot read: <detail>'`` or ``'not valid YAML: <detail>'``."""
        return f'{"not valid YAML" if self.parsed else "cannot read"}: {self.detail}'


def load_yaml(path: str | Path) -> Any:
    """Return the parsed YAML of ``path``; the one reader of every configuration file.

    Raises
    ------
    YamlFileError
        The file cannot be read or is not YAML.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise YamlFileError(path, False, err.strerror) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise YamlFileError(path, True, str(err)) from None


def read_yaml(path: str | Path, error: type[ValueError], what: str) -> Any:
    """Return the parsed YAML of ``path`` (load_yaml), its errors in a module's own type.

    Raises
    ------
    error
        The file cannot be read or is not YAML; the message names ``what`` and the file:
        ``cannot read <what> <path>: ...`` or ``invalid <what> <path>: not valid YAML: ...``.
    """
    try:
        return load_yaml(path)
    except YamlFileError as err:
        head = f'invalid {what} {err.path}: not valid YAML' if err.parsed else \
            f'cannot read {what} {err.path}'
        raise error(f'{head}: {err.detail}') from None
