"""hexabio_msgs: every message crosses a real process boundary intact, its constants hold the
documented values, and rosbags (which reads the recorded bags) hashes it as rclpy does."""

import sys
import time

import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.typesys import get_types_from_msg, get_typestore, Stores

from helpers.msg_samples import message_class, sample, to_plain
from helpers.processes import HELPERS, REPO

MSG_DIR = REPO / 'ros_ws/install/hexabio_msgs/share/hexabio_msgs/msg'
NAMES = sorted(path.stem for path in MSG_DIR.glob('*.msg'))
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
DELIVERY_TIMEOUT = 20.0  # s, discovery included

CONSTANTS = {
    'LegStates': dict(STATUS_OK=0, STATUS_HOLDING=1, STATUS_FAULT=2),
    'LegCommands': dict(MODE_HOLD=0, MODE_POSITION=1, MODE_VELOCITY=2, MODE_FORCE=3),
    'PreloadSolution': dict(STATUS_OK=0, STATUS_INFEASIBLE=1, STATUS_INVALID_INPUT=2,
                            SOLVER_QP=0, SOLVER_CLOSED_FORM=1),
    'LoadControlStatus': dict(MODE_POSITION=0, MODE_LOAD=1, MODE_UNCONSTRAINED=2),
    'TrialEvent': dict(EVENT_TRIAL_START=0, EVENT_PHASE_START=1, EVENT_CYCLE_START=2,
                       EVENT_PHASE_END=3, EVENT_TRIAL_END=4, EVENT_ABORT=5, EVENT_INFO=6),
    'Fault': dict(SEVERITY_WARN=1, SEVERITY_FAULT=2, FAULT_STALE_COMMAND=1,
                  FAULT_STALE_SENSOR=2, FAULT_LIMIT=3, FAULT_INVALID_INPUT=4,
                  FAULT_NODE_LOST=5, FAULT_SOLVER=6, FAULT_SPECIMEN_FAILURE=7),
}


def type_of(name):
    return f'hexabio_msgs/msg/{name}'


@pytest.fixture(scope='module')
def node(install_dir):
    rclpy.init()
    node = rclpy.create_node('test_msgs')
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope='module')
def typestore(install_dir):
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in NAMES:
        store.register(get_types_from_msg((MSG_DIR / f'{name}.msg').read_text(), type_of(name)))
    return store


def unchanged_fields(a, b, path=''):
    """Paths of the leaves where the plain messages a and b are equal."""
    if isinstance(a, dict):
        return [p for key in a for p in unchanged_fields(a[key], b[key], f'{path}.{key}')]
    if isinstance(a, list):
        return [p for i, (x, y) in enumerate(zip(a, b))
                for p in unchanged_fields(x, y, f'{path}[{i}]')]
    return [path] if a == b else []


def test_every_message_is_built():
    assert NAMES == sorted(CONSTANTS)


@pytest.mark.parametrize('name', sorted(CONSTANTS))
def test_constants(install_dir, name):
    cls = message_class(type_of(name))
    assert {key: getattr(cls, key, None) for key in CONSTANTS[name]} == CONSTANTS[name]


@pytest.mark.parametrize('name', NAMES)
def test_sample_sets_every_field(install_dir, name):
    cls = message_class(type_of(name))
    assert unchanged_fields(to_plain(sample(cls)), to_plain(cls())) == []


@pytest.mark.parametrize('name', NAMES)
def test_message_crosses_processes_intact(node, spawn, name):
    cls = message_class(type_of(name))
    topic = f'/hexabio_test/{name}'
    received = []
    subscription = node.create_subscription(cls, topic, received.append, RELIABLE)
    try:
        publisher = spawn('publisher', sys.executable, HELPERS / 'publish_sample.py',
                          type_of(name), topic)
        end = time.monotonic() + DELIVERY_TIMEOUT
        while not received and time.monotonic() < end and publisher.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
        assert received, (
            f'no {name} arrived on {topic} within {DELIVERY_TIMEOUT} s '
            f'(publishers discovered: {node.count_publishers(topic)}, publisher exit code: '
            f'{publisher.poll()}); publisher output:\n{publisher.log.read_text()}')
        assert to_plain(received[0]) == to_plain(sample(cls))
    finally:
        node.destroy_subscription(subscription)


@pytest.mark.parametrize('name', NAMES)
def test_rosbags_type_hash_matches_rclpy(node, typestore, name):
    topic = f'/hexabio_test/hash/{name}'
    publisher = node.create_publisher(message_class(type_of(name)), topic, RELIABLE)
    try:
        [info] = node.get_publishers_info_by_topic(topic)  # the hash rclpy announces
        assert str(info.topic_type_hash) == typestore.hash_rihs01(type_of(name))
    finally:
        node.destroy_publisher(publisher)


def test_the_cores_constants_are_the_messages():
    """Each message constant the cores use has one mirror, named after its message
    (hexabio_core.hardware for LegCommands, LegStates and Fault; joint_load's DOF_* for
    LoadControlStatus; the optimiser's statuses for PreloadSolution), equal to it."""
    from hexabio_msgs.msg import Fault, LegCommands, LegStates, LoadControlStatus, PreloadSolution

    from hexabio_control import joint_load, servo
    from hexabio_core import hardware
    from hexabio_preload import optimizer

    def constants(obj, prefix):
        return {n: getattr(obj, n) for n in dir(obj) if n.startswith(prefix)}

    assert constants(hardware, 'MODE_') == constants(LegCommands, 'MODE_')
    assert constants(hardware, 'STATUS_') == constants(LegStates, 'STATUS_')
    assert {**constants(Fault, 'FAULT_'), 'FAULT_NONE': 0} == constants(hardware, 'FAULT_')
    assert {n[len('DOF_'):]: v for n, v in constants(joint_load, 'DOF_').items()} == {
        n[len('MODE_'):]: v for n, v in constants(LoadControlStatus, 'MODE_').items()}
    # servo uses the hardware's constants, not copies
    assert all(getattr(servo, n) is getattr(hardware, n) for n in constants(hardware, 'MODE_')
               if hasattr(servo, n))
    assert (optimizer.OK, optimizer.INFEASIBLE, optimizer.INVALID) == (
        PreloadSolution.STATUS_OK, PreloadSolution.STATUS_INFEASIBLE,
        PreloadSolution.STATUS_INVALID_INPUT)
