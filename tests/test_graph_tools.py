"""The graph launcher (processes and composed) and the topic tool, on real nodes in real
processes: the graph comes up, ``hexabio topic`` in other processes lists, echoes and
measures it, a killed node is reported, stop() ends everything."""

import importlib
import re
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest

from hexabio_bringup.graph import (
    default_specs,
    Graph,
    GraphError,
    NodeSpec,
    parameter_args,
    ros_arg_value,
)
from hexabio_bringup.topic_tool import message_lines, rate_stats, RateMeter

RATE = 100.0  # Hz, of the test publisher
TEST_TOPIC = '/hexabio/test/pose'

# A tiny publisher: PoseStamped on TEST_TOPIC at RATE until killed (at most 60 s).
PUBLISHER = r'''
import sys, time
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node('pose_publisher')
pub = node.create_publisher(PoseStamped, sys.argv[1],
                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
msg = PoseStamped()
msg.header.frame_id = 'base'
msg.pose.position.z = 0.75
msg.pose.orientation.w = 1.0
period, t0 = 1.0 / float(sys.argv[2]), time.monotonic()
for k in range(int(60 / period)):
    msg.header.stamp.sec = k
    pub.publish(msg)
    time.sleep(max(0.0, t0 + (k + 1) * period - time.monotonic()))
'''


def _sim_rig_importable():
    try:
        importlib.import_module('hexabio_sim.nodes.sim_rig_node')
        return True
    except ImportError:
        return False


def rig_specs():
    """The rig graph without the recorder; without sim_rig while it cannot be imported."""
    return [s for s in default_specs(controller='siso')
            if s.executable != 'sim_rig' or _sim_rig_importable()]


def hexabio(*args):
    return subprocess.Popen(['hexabio', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def output(process, timeout=60):
    out, err = process.communicate(timeout=timeout)
    assert process.returncode == 0, f'{process.args} failed:\n{out}\n{err}'
    return out


@pytest.mark.parametrize('mode', ['processes', 'composed'])
def test_graph_comes_up_and_the_topic_tool_sees_it(install_dir, spawn, tmp_path, mode):
    specs = rig_specs()
    with Graph(specs, tmp_path / 'logs', mode) as graph:
        graph.wait_ready(timeout=60)
        assert all(graph.alive().values())
        assert set(graph.names) <= graph.visible_nodes()
        spawn('publisher', sys.executable, '-c', PUBLISHER, TEST_TOPIC, RATE)
        # three separate processes at once: each needs a few seconds of discovery
        listing = hexabio('topic', 'list', '-t')
        echo = hexabio('topic', 'echo', TEST_TOPIC, '--once', '--timeout', '30')
        hz = hexabio('topic', 'hz', TEST_TOPIC, '--duration', '4', '--timeout', '30')
        expected = {'/hexabio/legs/command [hexabio_msgs/msg/LegCommands]',
                    '/hexabio/platform/pose [geometry_msgs/msg/PoseStamped]',
                    '/hexabio/specimen/wrench [geometry_msgs/msg/WrenchStamped]',
                    '/hexabio/faults [hexabio_msgs/msg/Fault]'}
        topics = output(listing).splitlines()
        for _ in range(3):  # a new process may discover a loaded graph's endpoints late
            if expected <= set(topics):
                break
            topics = output(hexabio('topic', 'list', '-t')).splitlines()
        assert expected <= set(topics), '\n'.join(topics)
        printed = output(echo)
        assert printed.endswith('---\n') and printed.count('---') == 1
        assert "  frame_id: 'base'" in printed and '    z: 0.75' in printed
        summary = output(hz).splitlines()[-1]
        rate = float(re.search(r'average rate: ([0-9.]+) Hz', summary).group(1))
        assert 0.7 * RATE < rate < 1.3 * RATE, summary

        graph.kill('leg_servo')
        alive = graph.alive()
        assert not alive['leg_servo'] and alive['sensing_frame_estimator']
        if mode == 'composed':  # the container destroyed it: it leaves the ROS graph
            deadline = time.monotonic() + 10
            while 'leg_servo' in graph.visible_nodes() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert 'leg_servo' not in graph.visible_nodes()
        codes = graph.stop()
    assert codes['sensing_frame_estimator'] == 0
    assert codes['leg_servo'] == (None if mode == 'composed' else -9)
    assert not any(graph.alive().values())
    log = 'container.log' if mode == 'composed' else 'sensing_frame_estimator.log'
    assert 'Traceback' not in (tmp_path / 'logs' / log).read_text()


def test_wait_ready_reports_a_node_that_cannot_start(install_dir, tmp_path):
    spec = NodeSpec('hexabio_control', 'leg_servo', {'controller': 'no_such_controller'})
    with Graph([spec], tmp_path, 'processes') as graph:
        with pytest.raises(GraphError, match='leg_servo exited'):
            graph.wait_ready(timeout=60)


def test_a_missing_executable_is_refused(install_dir, tmp_path):
    with pytest.raises(GraphError, match='no executable'):
        Graph([NodeSpec('hexabio_control', 'no_such_node')], tmp_path).start()


# ---- pure parts ---------------------------------------------------------------------------
def test_parameters_become_typed_ros_arguments():
    assert ros_arg_value(True) == 'true'
    assert ros_arg_value(3) == '3' and ros_arg_value(0.25) == '0.25'
    assert ros_arg_value('{"a": "it\'s"}') == "'{\"a\": \"it''s\"}'"  # stays a string
    assert ros_arg_value('') == "''" and ros_arg_value('007') == "'007'"
    assert ros_arg_value([1.0, 2.0]) == '[1.0, 2.0]'
    spec = NodeSpec('pkg', 'exe', {'kp': 2.0, 'controller': 'siso'})
    assert parameter_args(spec) == ['-p', 'kp:=2.0', '-p', "controller:='siso'"]
    assert parameter_args(spec, node_prefix=True)[1] == 'exe:kp:=2.0'


def test_default_specs_name_the_rig_graph():
    specs = default_specs(rig_file='rig.yaml', controller='decoupled', record_to='out/bag',
                          metadata={'protocol': 'sine'})
    assert [s.node_name for s in specs] == ['recorder', 'sim_rig', 'sensing_frame_estimator',
                                            'leg_servo']
    assert all(s.plugin.count(':') == 1 for s in specs)
    by_name = {s.node_name: s.parameters for s in specs}
    assert by_name['leg_servo'] == {'rig_file': 'rig.yaml', 'controller': 'decoupled',
                                    'use_sim_time': True}
    assert by_name['recorder'] == {'output': 'out/bag', 'metadata': ['protocol=sine'],
                                   'use_sim_time': True}
    assert by_name['sim_rig']['clock'] == 'lockstep'
    realtime = {s.node_name: s.parameters for s in default_specs(clock='realtime')}
    assert realtime['sim_rig']['clock'] == 'realtime'
    assert not any('use_sim_time' in p for p in realtime.values())
    assert 'recorder' not in [s.node_name for s in default_specs()]


def test_messages_print_as_yaml_with_nested_sequences():
    msg = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='leg_servo', message='holding',
        values=[KeyValue(key='cycles', value='12')])])
    msg.header.frame_id = 'base'
    assert list(message_lines(msg)) == [
        'header:', '  stamp:', '    sec: 0', '    nanosec: 0', "  frame_id: 'base'",
        'status:', '- level: 1', "  name: 'leg_servo'", "  message: 'holding'",
        "  hardware_id: ''", '  values:', "  - key: 'cycles'", "    value: '12'"]


def test_rate_statistics():
    stats = rate_stats(np.arange(11) * 0.001)
    assert stats['rate'] == pytest.approx(1000.0) and stats['window'] == 10
    assert stats['std'] == pytest.approx(0.0, abs=1e-12)
    assert rate_stats([1.0]) is None


def test_a_rate_summary_needs_a_span_of_time():
    meter = RateMeter(10)
    assert meter.summary() == 'summary: 0 messages'
    meter.tick(5.0)
    meter.tick(5.0)  # two at one time: no rate, not a division by zero
    assert meter.summary() == 'summary: 2 messages'
    meter.tick(6.0)
    assert meter.summary().startswith('summary: 3 messages in 1.000 s, 2.000 Hz overall')
