"""Protocol documents and files: validation into a Protocol, the YAML files, the shipped ones.

The shipped protocols are package data, ``hexabio_control/protocols/*.yaml``
(``resources.files('hexabio_control') / 'protocols'``); a protocol is named by its file's
stem ('demo' for protocols/demo.yaml).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from hexabio_control.protocol.spec import (
    DEFAULT_LIMITS,
    ProtocolError,
    ProtocolLimits,
    UNITS,
    validate_spec,
)
from hexabio_control.protocol.timeline import Protocol
from hexabio_core.schema import load_yaml, YamlFileError


def protocol_from_dict(data: Any, source: str = '<dict>',
                       limits: ProtocolLimits = DEFAULT_LIMITS,
                       units: tuple[str, ...] = UNITS) -> Protocol:
    """Validate a parsed protocol document into a Protocol.

    Parameters
    ----------
    data : Any
        The parsed document (a mapping).
    source : str, optional
        Where it came from, for the messages (a file's path).
    limits : ProtocolLimits, optional
        Offsets (m, rad) and steps the protocol may not exceed.
    units : tuple of 6 str, optional
        Per axis, for the messages (a load protocol's targets are N and N*m).

    Returns
    -------
    Protocol
        The loaded protocol.

    Raises
    ------
    ProtocolError
        The document is malformed or beyond the limits; it names the field.
    """
    return Protocol(validate_spec(data, source, limits, units), source=source)


def read_protocol_file(path: str | Path) -> Any:
    """The parsed YAML of a protocol file.

    Parameters
    ----------
    path : str or Path
        The protocol file.

    Returns
    -------
    Any
        The parsed document, not yet validated.

    Raises
    ------
    ProtocolError
        Field ``'<file>'``: the file cannot be read or parsed.
    """
    try:
        return load_yaml(path)
    except YamlFileError as err:
        raise ProtocolError(str(path), [('<file>', err.reason)]) from None


def load_protocol(path: str | Path, limits: ProtocolLimits = DEFAULT_LIMITS) -> Protocol:
    """Load and validate a YAML protocol file.

    Parameters
    ----------
    path : str or Path
        The protocol file.
    limits : ProtocolLimits, optional
        Offsets (m, rad) and steps the protocol may not exceed.

    Returns
    -------
    Protocol
        The loaded protocol, its source the file's path.

    Raises
    ------
    ProtocolError
        The file cannot be read, or its document is malformed or beyond the limits; it
        names the field.
    """
    return protocol_from_dict(read_protocol_file(path), str(path), limits)


def _protocol_dir() -> Path:
    return Path(str(resources.files('hexabio_control') / 'protocols'))


def available_protocols() -> list[str]:
    """Names of the protocols shipped in hexabio_control/protocols.

    Returns
    -------
    list of str
        The files' stems, sorted ('demo' for protocols/demo.yaml).
    """
    return sorted(p.stem for p in _protocol_dir().glob('*.yaml'))


def protocol_path(name: str) -> Path:
    """Path of a shipped protocol by name.

    Parameters
    ----------
    name : str
        The protocol's name, 'demo' or 'demo.yaml'.

    Returns
    -------
    Path
        Its file, hexabio_control/protocols/<name>.yaml.

    Raises
    ------
    ProtocolError
        Field ``'<name>'``: no shipped protocol has that name (the message lists the
        available ones).
    """
    stem = name[:-5] if name.endswith('.yaml') else name
    path = _protocol_dir() / f'{stem}.yaml'
    if '/' in stem or not path.is_file():
        raise ProtocolError(name, [('<name>', 'no shipped protocol of that name; available: '
                                    + ', '.join(available_protocols()))])
    return path


def protocol_file(arg: str | Path) -> Path:
    """Return the file a protocol argument names: a file's path or a shipped protocol's name.

    Parameters
    ----------
    arg : str or Path
        A path (one ending in .yaml or .yml, or any that exists) or the name of a shipped
        protocol ('demo').

    Returns
    -------
    Path
        ``arg`` itself when it is a path, else the shipped protocol's file.

    Raises
    ------
    ProtocolError
        ``arg`` is a name and no shipped protocol has it.
    """
    path = Path(arg)
    return path if path.suffix in ('.yaml', '.yml') or path.exists() else protocol_path(str(arg))
