"""Raw CDR for the 1 kHz streams: messages as flat tuples, packed and unpacked in one call.

rclpy converts a message object to and from C field by field with type checks: building
and publishing a PoseStamped costs ~40 us, and each received message is built as Python
objects before the callback runs. The hexabio streams carry only fixed-size numbers and a
header frame_id, so one precompiled ``struct.Struct`` (little-endian XCDR1, each primitive
aligned to its size from the end of the 4-byte encapsulation header, as rmw_fastrtps
writes it) packs a whole message; rclpy publishes the bytes as they are (~8 us) and a
``raw=True`` subscription hands them over unparsed. Tests check the bytes against
rclpy.serialization both ways.

The layout comes from the message class itself (``get_fields_and_field_types``), leaf by
leaf in declaration order: ``codec(PoseStamped).fields`` is ('header.stamp.sec',
'header.stamp.nanosec', 'pose.position.x', ..., 'pose.orientation.w'); arrays are one
field holding several values. Only numbers and strings (the frame_id) are supported;
strings other than the frame_id are refused.
"""
from __future__ import annotations

from functools import lru_cache
import importlib
import struct

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import LegCommands, LegStates
import numpy as np

from hexabio_core.arrays import pose_from_wire, pose_to_wire

_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR little-endian
_PRIMITIVES = {  # rosidl type -> (struct code, size)
    'boolean': ('?', 1), 'octet': ('B', 1), 'uint8': ('B', 1), 'int8': ('b', 1),
    'char': ('B', 1), 'byte': ('B', 1),
    'uint16': ('H', 2), 'int16': ('h', 2), 'uint32': ('I', 4), 'int32': ('i', 4),
    'uint64': ('Q', 8), 'int64': ('q', 8), 'float': ('f', 4), 'double': ('d', 8),
}


class WireError(ValueError):
    """A message type or a payload this codec cannot handle; the message names why."""


def _message_class(type_name: str):
    pkg, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def _leaves(cls, prefix: str = ''):
    """(path, rosidl type, count) of each leaf, in wire order."""
    for name, typ in cls.get_fields_and_field_types().items():
        path = f'{prefix}{name}'
        count = 1
        if typ.startswith('sequence<') or '<=' in typ:
            raise WireError(f'{path}: {typ} is not a fixed-size array')
        if typ.endswith(']'):
            typ, _, n = typ[:-1].partition('[')
            if not n.isdigit():
                raise WireError(f'{path}: {typ}[{n}] is not a fixed-size array')
            count = int(n)
        if '/' in typ:
            if count != 1:
                raise WireError(f'{path}: arrays of messages are not supported')
            yield from _leaves(_message_class(typ), f'{path}.')
        elif typ == 'string' or typ in _PRIMITIVES:
            yield path, typ, count
        else:
            raise WireError(f'{path}: type {typ} is not supported')


class Codec:
    """Pack and unpack one message type (see the module docstring)."""

    def __init__(self, msg_class, frame_id: str = ''):
        self.msg_class = msg_class
        self.frame_id = frame_id
        leaves = list(_leaves(msg_class))
        strings = [p for p, t, _ in leaves if t == 'string']
        if strings not in ([], ['header.frame_id']):
            raise WireError(f'{msg_class.__name__}: strings other than header.frame_id '
                            f'({", ".join(strings)})')
        self._leaves = tuple(leaves)
        self.fields = tuple(p for p, t, _ in leaves if t != 'string')
        self.counts = tuple(n for _, t, n in leaves if t != 'string')
        self.size = sum(self.counts)  # values in a flat tuple
        # the frame_id's byte offset in the payload (after the 4-byte encapsulation)
        self._frame_offset = None
        pos = 0
        for path, typ, count in leaves:
            if typ == 'string':
                self._frame_offset = pos + 4  # its uint32 length, 4-aligned
                break
            pos = _aligned(pos, _PRIMITIVES[typ][1]) + _PRIMITIVES[typ][1] * count
        self._out = _layout(self._leaves, frame_id)

    def pack(self, values) -> bytes:
        """Values, flat (arrays spread out), in ``fields`` order -> CDR bytes."""
        return self._out.pack(values)

    def unpack(self, data: bytes) -> tuple:
        """CDR bytes -> the flat values (the frame_id is not among them)."""
        try:
            return _layout(self._leaves, self.frame_of(data)).unpack(data)
        except WireError as err:
            raise WireError(f'{self.msg_class.__name__}: {err}') from None

    def frame_of(self, data: bytes) -> str:
        """The header.frame_id a payload carries ('' for a type without one)."""
        if self._frame_offset is None:
            return ''
        o = self._frame_offset
        if len(data) < o + 4:
            raise WireError(f'{self.msg_class.__name__}: payload of {len(data)} bytes is '
                            'too short')
        n = int.from_bytes(data[o:o + 4], 'little')
        raw = data[o + 4:o + 4 + n]
        if n == 0 or len(raw) != n or raw[-1] != 0:
            raise WireError(f'{self.msg_class.__name__}: malformed header.frame_id')
        return raw[:-1].decode('utf-8', 'replace')


def _aligned(pos: int, size: int) -> int:
    return pos + (-pos) % size


class _Layout:
    """One type's bytes for one frame_id.

    A Struct whose string item (length prefix and characters) and encapsulation header are
    constants.
    """

    def __init__(self, leaves: tuple, frame_id: str):
        fmt, pos, self._index, values = ['<'], 0, -1, 0
        self._string = b''
        for _path, typ, count in leaves:
            if typ == 'string':
                raw = frame_id.encode() + b'\x00'
                self._string = len(raw).to_bytes(4, 'little') + raw
                code, size, count = f'{len(self._string)}s', 4, 1
                self._index = values
            else:
                code, size = _PRIMITIVES[typ]
                code = f'{count}{code}' if count > 1 else code
            pad = _aligned(pos, size) - pos
            fmt.append(f'{pad}x{code}' if pad else code)
            pos += pad + (len(self._string) if typ == 'string' else size * count)
            values += count
        self._struct = struct.Struct(''.join(fmt))

    def pack(self, values) -> bytes:
        i = self._index
        if i < 0:
            return _ENCAPSULATION + self._struct.pack(*values)
        return _ENCAPSULATION + self._struct.pack(*values[:i], self._string, *values[i:])

    def unpack(self, data: bytes) -> tuple:
        if len(data) != 4 + self._struct.size:
            raise WireError(f'payload of {len(data)} bytes, expected {4 + self._struct.size}')
        out = self._struct.unpack_from(data, 4)
        i = self._index
        return out if i < 0 else out[:i] + out[i + 1:]


@lru_cache(maxsize=256)
def _layout(leaves: tuple, frame_id: str) -> _Layout:
    return _Layout(leaves, frame_id)


@lru_cache(maxsize=None)
def codec(msg_class, frame_id: str = '') -> Codec:
    """The (shared) codec of a type for messages sent with ``frame_id``."""
    return Codec(msg_class, frame_id)


# ---- the hexabio streams ------------------------------------------------------------------
def stamp_pair(t: float) -> tuple[int, int]:
    """Seconds -> (sec, nanosec) of a builtin_interfaces/Time."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def stamp_ns(data: bytes) -> int:
    """The header stamp of any stamped message's CDR payload, int ns (the header leads)."""
    sec, nsec = _STAMP.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


_STAMP = struct.Struct('<iI')


def _spatial(cls, frame_id: str, stamp: tuple[int, int], v) -> bytes:
    return codec(cls, frame_id).pack((*stamp, *v.tolist()))


def pose_bytes(T: np.ndarray, stamp: tuple[int, int], frame_id: str) -> bytes:
    """4x4 -> geometry_msgs/PoseStamped CDR."""
    return codec(PoseStamped, frame_id).pack((*stamp, *pose_to_wire(T)))


def twist_bytes(v: np.ndarray, stamp: tuple[int, int], frame_id: str) -> bytes:
    """[v; w] -> geometry_msgs/TwistStamped CDR."""
    return _spatial(TwistStamped, frame_id, stamp, v)


def wrench_bytes(w: np.ndarray, stamp: tuple[int, int], frame_id: str) -> bytes:
    """[f; m] -> geometry_msgs/WrenchStamped CDR."""
    return _spatial(WrenchStamped, frame_id, stamp, w)


def read_pose(data: bytes) -> tuple[float, np.ndarray]:
    """PoseStamped CDR -> (stamp s, 4x4).

    The quaternion is normalised; a zero or non-finite one gives a NaN pose (the caller
    refuses it).
    """
    v = codec(PoseStamped).unpack(data)
    return v[0] + 1e-9 * v[1], pose_from_wire(v[2:9])


def read_spatial(data: bytes, cls) -> tuple[float, np.ndarray]:
    """TwistStamped or WrenchStamped CDR -> (stamp s, (6,) array)."""
    v = codec(cls).unpack(data)
    return v[0] + 1e-9 * v[1], np.array(v[2:8])


class LegStatesView:
    """A LegStates payload's fields as numpy arrays (SI, as in the message)."""

    __slots__ = ('stamp', 'stamp_pair', 'stamp_ns', 'actuator_length', 'actuator_velocity',
                 'actuator_force', 'sensing_length', 'sensing_velocity', 'redundant_length',
                 'redundant_velocity', 'redundant_force', 'status', 'sequence')

    def __init__(self, data: bytes):
        v = codec(LegStates).unpack(data)
        self.stamp_pair = (v[0], v[1])
        self.stamp = v[0] + 1e-9 * v[1]
        self.stamp_ns = v[0] * 1_000_000_000 + v[1]
        a = np.array(v[2:32])
        self.actuator_length, self.actuator_velocity, self.actuator_force = a[0:6], a[6:12], \
            a[12:18]
        self.sensing_length, self.sensing_velocity = a[18:24], a[24:30]
        self.redundant_length, self.redundant_velocity, self.redundant_force = v[32:35]
        self.status, self.sequence = v[35], v[36]


def legs_state_bytes(stamp: tuple[int, int], s, sequence: int) -> bytes:
    """A HardwareState-like sample (the fields of LegStates) -> LegStates CDR."""
    return codec(LegStates).pack((
        *stamp, *s.actuator_length.tolist(), *s.actuator_velocity.tolist(),
        *s.actuator_force.tolist(), *s.sensing_length.tolist(), *s.sensing_velocity.tolist(),
        float(s.redundant_length), float(s.redundant_velocity), float(s.redundant_force),
        int(s.status), int(sequence)))


class LegCommandsView:
    """A LegCommands payload's fields (arrays as numpy)."""

    __slots__ = ('stamp', 'mode', 'length', 'velocity', 'force', 'redundant_mode',
                 'redundant_length', 'redundant_velocity', 'redundant_force', 'sequence')

    def __init__(self, data: bytes):
        v = codec(LegCommands).unpack(data)
        self.stamp = v[0] + 1e-9 * v[1]
        self.mode = v[2]
        a = np.array(v[3:21])
        self.length, self.velocity, self.force = a[0:6], a[6:12], a[12:18]
        (self.redundant_mode, self.redundant_length, self.redundant_velocity,
         self.redundant_force, self.sequence) = v[21:26]


def leg_commands_bytes(stamp: tuple[int, int], mode: int, length, velocity, force,
                       redundant_mode: int, sequence: int, redundant_length: float = 0.0,
                       redundant_velocity: float = 0.0, redundant_force: float = 0.0) -> bytes:
    """LegCommands CDR (frame_id empty)."""
    return codec(LegCommands).pack((
        *stamp, int(mode), *np.asarray(length, dtype=float).tolist(),
        *np.asarray(velocity, dtype=float).tolist(), *np.asarray(force, dtype=float).tolist(),
        int(redundant_mode), float(redundant_length), float(redundant_velocity),
        float(redundant_force), int(sequence)))
