"""Vectorised CDR encoding of fixed-layout messages, for the offline runner's bags.

rosbags' ``serialize_cdr`` builds one message in ~20-30 us; the offline runner records
about eight 1 kHz streams and must run far faster than real time. Messages whose only
variable part is a string fixed for the whole stream (``header.frame_id``, an event text is
not) have a constant byte layout, so a numpy structured dtype with explicit offsets
(computed here from the typestore's field definitions and the CDR alignment rules:
little-endian XCDR1, each primitive aligned to its size from the end of the 4-byte
encapsulation header) encodes a whole column of messages at once. The bytes are identical
to rosbags' (a test checks each recorded type).
"""
from __future__ import annotations

import numpy as np
from rosbags.interfaces import Nodetype

_PRIMITIVES = {
    'bool': 'u1', 'byte': 'u1', 'char': 'u1', 'uint8': 'u1', 'int8': 'i1',
    'uint16': '<u2', 'int16': '<i2', 'uint32': '<u4', 'int32': '<i4',
    'uint64': '<u8', 'int64': '<i8', 'float32': '<f4', 'float64': '<f8',
}
_HEADER = b'\x00\x01\x00\x00'  # CDR little-endian encapsulation


class LayoutError(ValueError):
    """The message type has a variable-length part other than a fixed string."""


class FixedLayout:
    """Byte layout of one message type with given string values.

    ``encode(columns)`` takes {path: array (N,) or (N, n)} and returns N bytes objects.

    Parameters
    ----------
    store : rosbags typestore
        The typestore that defines the message type (its fielddefs).
    msgtype : str
        The message type, e.g. 'geometry_msgs/msg/PoseStamped'.
    strings : dict of str to str, optional
        Dotted field paths (e.g. 'header.frame_id') to the value every message of the stream
        carries; a string field not named is ''.

    Attributes
    ----------
    msgtype : str
        The message type.
    size : int
        Bytes of a message after the 4-byte encapsulation header.
    dtype : numpy.dtype
        The structured dtype of the numeric fields at their offsets, itemsize ``size``.
    fields : tuple of str
        The numeric leaf paths (an array as one field of shape (n,)).

    Raises
    ------
    LayoutError
        A field that is not a primitive, a fixed array of primitives, a string or a message
        of those (e.g. a sequence, an array of messages), or a path in ``strings`` that is
        not a string field of the type.
    """

    def __init__(self, store, msgtype: str, strings: dict[str, str] | None = None):
        self.msgtype = msgtype
        self._strings = dict(strings or {})
        self._names, self._formats, self._offsets = [], [], []
        self._fixed: list[tuple[int, bytes]] = []  # (offset, bytes) of string parts
        self._string_paths: list[str] = []
        self._pos = 0
        self._walk(store, msgtype, '')
        unused = set(self._strings) - set(self._string_paths)
        if unused:
            raise LayoutError(f'{msgtype}: no string field {sorted(unused)}')
        self.size = self._pos
        self.dtype = np.dtype({'names': self._names, 'formats': self._formats,
                               'offsets': self._offsets, 'itemsize': self.size})
        self.fields = tuple(self._names)

    def _align(self, n: int) -> None:
        self._pos += (-self._pos) % n

    def _walk(self, store, msgtype: str, prefix: str) -> None:
        for name, (node, detail) in store.fielddefs[msgtype][1]:
            path = f'{prefix}{name}'
            if node == Nodetype.NAME:
                self._walk(store, detail, f'{path}.')
            elif node == Nodetype.BASE and detail[0] == 'string':
                value = self._strings.get(path, '').encode() + b'\x00'
                self._string_paths.append(path)
                self._align(4)
                self._fixed.append((self._pos, len(value).to_bytes(4, 'little') + value))
                self._pos += 4 + len(value)
            elif node == Nodetype.BASE:
                fmt = _PRIMITIVES[detail[0]]
                size = np.dtype(fmt).itemsize
                self._align(size)
                self._add(path, fmt, size)
            elif node == Nodetype.ARRAY and detail[0][0] == Nodetype.BASE \
                    and detail[0][1][0] in _PRIMITIVES:
                fmt = _PRIMITIVES[detail[0][1][0]]
                size = np.dtype(fmt).itemsize
                self._align(size)
                self._add(path, (fmt, (detail[1],)), size * detail[1])
            else:
                raise LayoutError(f'{msgtype}.{path}: not a fixed-layout field')

    def _add(self, path: str, fmt, size: int) -> None:
        self._names.append(path)
        self._formats.append(fmt)
        self._offsets.append(self._pos)
        self._pos += size

    def encode_rows(self, columns: dict[str, np.ndarray],
                    out: np.ndarray | None = None) -> np.ndarray:
        """The CDR payloads (with the encapsulation header) of the rows of the columns.

        Parameters
        ----------
        columns : dict of str to ndarray
            Every numeric field path (``fields``) to its values, (N,) or (N, n); further
            keys are ignored.
        out : (N, 4 + size) ndarray of uint8, optional
            Zeros to encode into instead (its rows may be strided, e.g. the payload field of
            a block of bag records: the messages are then encoded where the file needs
            them, with no copy; each row's bytes must be contiguous).

        Returns
        -------
        (N, 4 + size) ndarray of uint8
            One message per row: ``out`` when given.

        Raises
        ------
        KeyError
            A field has no column.
        ValueError
            ``out`` is not (N, 4 + size) uint8 with contiguous rows.
        """
        missing = set(self._names) - set(columns)
        if missing:
            raise KeyError(f'{self.msgtype}: missing columns {sorted(missing)}')
        n = len(next(iter(columns.values())))
        if out is None:
            out = np.zeros((n, 4 + self.size), dtype=np.uint8)
        elif out.shape != (n, 4 + self.size) or out.dtype != np.uint8 or out.strides[1] != 1:
            raise ValueError(f'{self.msgtype}: out must be ({n}, {4 + self.size}) uint8 with '
                             f'contiguous rows, not {out.shape} {out.dtype} {out.strides}')
        out[:, :4] = np.frombuffer(_HEADER, dtype=np.uint8)
        rows = out[:, 4:].view(self.dtype)[:, 0]  # the message fields, in place
        for name in self._names:
            rows[name] = columns[name]
        for offset, part in self._fixed:
            out[:, 4 + offset:4 + offset + len(part)] = np.frombuffer(part, dtype=np.uint8)
        return out

    def encode(self, columns: dict[str, np.ndarray]) -> list[bytes]:
        """One CDR payload (bytes, with the encapsulation header) per row of the columns.

        Parameters
        ----------
        columns : dict of str to ndarray
            As encode_rows.

        Returns
        -------
        list of bytes
            N payloads, 4 + size bytes each.

        Raises
        ------
        KeyError
            A field has no column.
        """
        return [row.tobytes() for row in self.encode_rows(columns)]
