"""Raw CDR of the 1 kHz streams (hexabio_core.nodes.wire) against rclpy's own
serialization, both ways, for every stream type and frame_id lengths that exercise every
alignment."""
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from hexabio_msgs.msg import LegCommands, LegStates
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from hexabio_core.nodes import wire
import hexabio_kinematics as hk

FRAMES = ['', 'b', 'ba', 'bas', 'base', 'load_cell', 'specimen_cor', 'abcdefgh']
TYPES = [PoseStamped, TwistStamped, WrenchStamped, LegStates, LegCommands]


def _values(codec, rng):
    """Random values of the right kinds, in the codec's field order."""
    out = []
    for name, n in zip(codec.fields, codec.counts):
        if name.endswith('.sec'):
            out.append(int(rng.integers(0, 2**31 - 1)))
        elif name.endswith('nanosec'):
            out.append(int(rng.integers(0, 10**9)))
        elif name in ('status', 'mode', 'redundant_mode'):
            out.append(int(rng.integers(0, 4)))
        elif name == 'sequence':
            out.append(int(rng.integers(0, 2**32)))
        else:
            out.extend(rng.normal(size=n).tolist())
    return tuple(out)


def _flat(msg, codec):
    values = []
    for name in codec.fields:
        v = msg
        for part in name.split('.'):
            v = getattr(v, part)
        values.extend(v.tolist() if hasattr(v, 'tolist') else [v])
    return tuple(values)


@pytest.mark.parametrize('cls', TYPES, ids=lambda c: c.__name__)
@pytest.mark.parametrize('frame', FRAMES)
def test_pack_and_unpack_match_rclpy(cls, frame):
    rng = np.random.default_rng(len(frame))
    codec = wire.codec(cls, frame)
    values = _values(codec, rng)
    msg = deserialize_message(codec.pack(values), cls)  # our bytes, rclpy's parser
    assert _flat(msg, codec) == values
    if hasattr(msg, 'header'):
        assert msg.header.frame_id == frame
    data = serialize_message(msg)  # rclpy's bytes, our parser (any codec of the type)
    assert wire.codec(cls).unpack(data) == values
    assert wire.codec(cls).frame_of(data) == frame


@pytest.mark.parametrize('cls', TYPES, ids=lambda c: c.__name__)
def test_malformed_payloads_are_refused_naming_the_type(cls):
    data = serialize_message(cls())
    for bad in (data[:-1], data + b'\0' * 8, data[:6], b''):
        with pytest.raises(wire.WireError, match=cls.__name__):
            wire.codec(cls).unpack(bad)


def test_unsupported_types_are_refused():
    from diagnostic_msgs.msg import DiagnosticStatus
    from std_msgs.msg import Float64MultiArray
    with pytest.raises(wire.WireError, match='not a fixed-size array'):
        wire.Codec(Float64MultiArray)
    with pytest.raises(wire.WireError):
        wire.Codec(DiagnosticStatus)


def test_stream_helpers_round_trip():
    rig = hk.default_rig()
    T = rig.T_home @ hk.pose_from_xyzrpy([1e-3, -2e-3, 3e-3, 0.01, -0.02, 0.03])
    stamp = wire.stamp_pair(1234.5678)
    assert stamp == (1234, 567800000)
    t, T2 = wire.read_pose(wire.pose_bytes(T, stamp, 'base'))
    assert t == pytest.approx(1234.5678) and np.allclose(T2, T, atol=1e-12)
    v = np.arange(6.0)
    assert np.array_equal(wire.read_spatial(wire.twist_bytes(v, stamp, 'base'),
                                            TwistStamped)[1], v)
    zero_q = wire.codec(PoseStamped, 'base').pack((0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert np.isnan(wire.read_pose(zero_q)[1]).any()  # refused downstream
    L = np.linspace(0.5, 0.55, 6)
    cmd = wire.LegCommandsView(wire.leg_commands_bytes(stamp, 1, L, -L, 2 * L, 0, 77))
    assert cmd.mode == 1 and cmd.sequence == 77 and cmd.stamp == pytest.approx(1234.5678)
    assert np.array_equal(cmd.length, L) and np.array_equal(cmd.force, 2 * L)
