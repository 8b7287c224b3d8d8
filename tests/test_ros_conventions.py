"""ROS conventions a lab's own tools rely on (issue #18): /diagnostics with real levels and a
hardware_id, read-only and ranged parameters over the parameter services, params files
checked (unknown keys, wrong types: one line, non-zero exit), relative names (two rigs in
two namespaces on one domain), the shipped config/ files and the launch description.

The graph test runs real nodes in real processes; the rest needs no DDS or only a node's
constructor."""

import importlib.util
import os
import signal
import subprocess
import sys
import time
import types

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
from rcl_interfaces.msg import ParameterType

from hexabio_bringup.graph import (
    executable_path,
    Graph,
    graph_arguments,
    graph_specs,
    NodeSpec,
    ros_arg_value,
)
from hexabio_core.health import ALIVE, ERROR, Health, late_rule, OK, Rule, STALE, VALUE, WARN
from hexabio_core.nodes.common import diagnostics_values, QOS_EVENTS, QOS_STREAM
from hexabio_core.streams import NAMES, TOPICS

from helpers.processes import REPO, run

EVERY_NODES = {'/rosout', '/parameter_events'}
ABSOLUTE = {'/clock', '/diagnostics'}  # by ROS convention (rclpy's time source, diagnostics)
LAUNCH_FILE = REPO / 'ros_ws' / 'src' / 'hexabio_bringup' / 'launch' / 'rig.launch.py'


# ---- diagnostics levels: the pure core ----------------------------------------------------
def test_health_levels_follow_each_period_of_counters():
    health = Health((Rule('cycles', 'cycle run', ALIVE), late_rule('late', 'cycles'),
                     Rule('holds', 'cycles held', level=ERROR),
                     Rule('status', 'rig status', VALUE, above=0.5, error_above=1.5)))
    assert health.assess({'cycles': 1000, 'late': 0, 'holds': 0, 'status': 0}) == (OK, '')
    level, why = health.assess({'cycles': 2000, 'late': 30, 'holds': 0, 'status': 0})
    assert level == WARN and why == 'late cycles 3.0 %'  # 30 of this period's 1000
    level, why = health.assess({'cycles': 3000, 'late': 130, 'holds': 0, 'status': 0})
    assert level == ERROR and 'late cycles 10.0 %' in why
    assert health.assess({'cycles': 4000, 'late': 130, 'holds': 0, 'status': 0}) == (OK, '')
    assert health.assess({'cycles': 5000, 'late': 130, 'holds': 4, 'status': 1})[0] == ERROR
    assert health.assess({'cycles': 6000, 'late': 130, 'holds': 4, 'status': 1}) == (
        WARN, 'rig status 1')  # a state, not an increase: it stays until it changes
    assert health.assess({'cycles': 6000, 'late': 130, 'holds': 4, 'status': 0}) == (
        STALE, 'no cycle run in the last period')


# ---- params files and the command line: one line, non-zero exit ---------------------------
def _estimator(install_dir, *ros_args):
    exe = install_dir / 'hexabio_kinematics' / 'lib' / 'hexabio_kinematics' / \
        'sensing_frame_estimator'
    return run(exe, '--help', '--ros-args', *ros_args, timeout=120)


def test_a_params_file_with_an_unknown_key_or_a_wrong_type_is_one_line_and_exit_2(
        install_dir, tmp_path):
    misspelt = tmp_path / 'misspelt.yaml'
    misspelt.write_text('sensing_frame_estimator:\n  ros__parameters:\n'
                        '    acel_std_rotation: 0.4\n')
    r = _estimator(install_dir, '--params-file', misspelt)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "unknown parameter 'acel_std_rotation' (did you mean 'accel_std_rotation'?)" \
        in r.stderr
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text('/**/sensing_frame_estimator:\n  ros__parameters:\n'
                     '    accel_std_rotation: fast\n')
    r = _estimator(install_dir, '--params-file', wrong)
    assert r.returncode == 2 and 'Traceback' not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and 'accel_std_rotation' in lines[0] and 'DOUBLE' in lines[0]
    broken = tmp_path / 'broken.yaml'
    broken.write_text('sensing_frame_estimator: [\n')
    r = _estimator(install_dir, '--params-file', broken)
    assert r.returncode == 2 and r.stderr.count('\n') == 1 and 'broken.yaml' in r.stderr
    r = _estimator(install_dir, '-p', 'measurement_std_rotation:=-1.0')  # below its range
    assert r.returncode == 2 and 'out of range' in r.stderr and 'Traceback' not in r.stderr
    # a wildcard section is meant for whichever nodes declare its names: not refused
    shared = tmp_path / 'shared.yaml'
    shared.write_text('/**:\n  ros__parameters:\n    controller: siso\n'
                      '    accel_std_rotation: 0.4\n')
    r = _estimator(install_dir, '--params-file', shared)
    assert r.returncode == 0, r.stderr
    assert 'accel_std_rotation (default 0.4)' in r.stdout


def test_each_node_ships_its_default_parameters_in_config(install_dir):
    r = run(sys.executable, '-m', 'hexabio_bringup.nodes.defaults', '--check', timeout=300)
    assert r.returncode == 0, r.stderr
    for package, node in (('hexabio_sim', 'sim_rig'), ('hexabio_control', 'leg_servo'),
                          ('hexabio_control', 'joint_load_controller'),
                          ('hexabio_kinematics', 'sensing_frame_estimator'),
                          ('hexabio_preload', 'preload_optimiser'),
                          ('hexabio_bringup', 'recorder')):
        installed = install_dir / package / 'share' / package / 'config' / f'{node}.yaml'
        assert installed.read_text() == (REPO / 'ros_ws' / 'src' / package / 'config'
                                         / f'{node}.yaml').read_text()
    # the file is a params file its node starts with (every key known, every type right)
    r = _estimator(install_dir, '--params-file', install_dir / 'hexabio_kinematics' / 'share'
                   / 'hexabio_kinematics' / 'config' / 'sensing_frame_estimator.yaml')
    assert r.returncode == 0, r.stderr


# ---- the launch description --------------------------------------------------------------
def _load_launch_file():
    """rig.launch.py with a stub of the launch API it uses (launch is not among the wheels):
    the stub records what the file builds."""
    stubs = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch_ros', 'launch_ros.actions')}

    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    stubs['launch'].LaunchDescription = Recorded
    stubs['launch.actions'].DeclareLaunchArgument = Recorded
    stubs['launch.actions'].OpaqueFunction = Recorded
    stubs['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    stubs['launch_ros.actions'].Node = Recorded
    saved = {k: sys.modules.get(k) for k in stubs}
    sys.modules.update(stubs)
    spec = importlib.util.spec_from_file_location('rig_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)

    def launch(**values):
        try:
            sys.modules.update(stubs)
            description = module.generate_launch_description()
            actions = description.args[0]
            context = {a.args[0]: a.kwargs['default_value'] for a in actions[:-1]}
            opaque = actions[-1]
            return [n.kwargs for n in opaque.kwargs['function']({**context, **values})]
        finally:
            for k, v in saved.items():
                if v is None:
                    sys.modules.pop(k, None)
                else:
                    sys.modules[k] = v
    return launch


def _as_launched(node: dict) -> tuple:
    """What launch_ros runs for a Node: executable, namespace, remappings, parameters."""
    exe = executable_path(NodeSpec(node['package'], node['executable']))
    params = {k: ros_arg_value(v) for p in node['parameters'] for k, v in p.items()}
    ns = None if node['namespace'] == '/' else node['namespace']
    return str(exe), ns, sorted(f'{a}:={b}' for a, b in node['remappings']), params


def _as_run(command: list) -> tuple:
    """The same from a hexabio graph process's command line."""
    ros = [str(c) for c in command[2:]]
    pairs = list(zip(ros[::2], ros[1::2]))
    ns = next((v.split(':=', 1)[1] for k, v in pairs if k == '-r' and v.startswith('__ns:=')),
              None)
    remaps = sorted(v for k, v in pairs if k == '-r' and not v.startswith('__ns:='))
    params = dict(v.split(':=', 1) for k, v in pairs if k == '-p')
    return str(command[0]), ns, remaps, params


@pytest.mark.parametrize('argv', [
    [], ['--namespace', 'rig2', '--clock', 'lockstep', '--controller', 'siso'],
    ['--record', 'out/bag', '--rig', 'my_rig.yaml', '--specimen', 's.yaml']])
def test_the_launch_file_starts_what_hexabio_graph_starts(install_dir, tmp_path, argv):
    assert (install_dir / 'hexabio_bringup' / 'share' / 'hexabio_bringup' / 'launch'
            / 'rig.launch.py').read_text() == LAUNCH_FILE.read_text()
    options = dict(zip([a.lstrip('-').replace('-', '_') for a in argv[::2]], argv[1::2]))
    launched = {n['name']: _as_launched(n) for n in _load_launch_file()(**options)}
    args = graph_arguments(argv)
    graph = Graph(graph_specs(args), tmp_path, namespace=args.namespace)
    ran = {name: _as_run(command) for name, command in graph.commands().items()}
    assert launched == ran
    assert ('recorder' in ran) == ('--record' in argv)
    if '--namespace' in argv:
        assert all(r[1] == '/rig2' and r[2] == ['/clock:=/rig2/clock'] for r in ran.values())


@pytest.mark.parametrize('flag, node', [('view', 'rig_view'), ('foxglove', 'foxglove_bridge')])
def test_the_launch_files_viewer_arguments_add_what_hexabio_graphs_flags_add(tmp_path, flag,
                                                                             node):
    launched = {n['name']: _as_launched(n) for n in _load_launch_file()(**{flag: 'true'})}
    graph = Graph(graph_specs(graph_arguments([f'--{flag}'])), tmp_path)
    assert launched == {name: _as_run(c) for name, c in graph.commands().items()}
    assert node in launched
    assert node not in {n['name'] for n in _load_launch_file()(**{flag: 'false'})}


# ---- two rigs, one domain -----------------------------------------------------------------
def _wait(predicate, what, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        time.sleep(0.1)


def _topics_of(node, name, ns):
    return {t for t, _ in node.get_publisher_names_and_types_by_node(name, ns)} | \
        {t for t, _ in node.get_subscriber_names_and_types_by_node(name, ns)}


def test_two_rigs_in_two_namespaces_share_a_domain_with_standard_diagnostics(
        install_dir, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    # rig 1 in the root namespace, failing: half its commands dropped (injected: late
    # cycles), and a leg_servo that takes every state for stale (1 us): it holds; rig 2 by
    # the command
    faults = {'sim_rig': {'fault_drop_probability': 0.5}, 'leg_servo': {'max_state_age': 1e-6}}
    faulty = [NodeSpec(s.package, s.executable, {**s.parameters, **faults.get(s.node_name, {})},
                       s.plugin) for s in graph_specs(graph_arguments([]))]
    rig2 = subprocess.Popen(['hexabio', 'graph', '--namespace', 'rig2', '--log-dir',
                             str(tmp_path / 'rig2'), '--ready-timeout', '120'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=REPO, env=os.environ.copy())
    rclpy.init()
    node = rclpy.create_node('ros_conventions_test')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    statuses = {}
    node.create_subscription(DiagnosticArray, TOPICS['diagnostics'],
                             lambda m: statuses.update({s.name: s for s in m.status}),
                             QOS_EVENTS)
    try:
        with Graph(faulty, tmp_path / 'rig1') as graph:
            graph.wait_ready(timeout=120)
            ready = rig2.stdout.readline()
            assert 'graph ready (processes) in /rig2: sim_rig, sensing_frame_estimator, ' \
                   'leg_servo' in ready, ready + rig2.stdout.read() if rig2.poll() else ready
            # relative names: each rig's topics under its namespace, none in the other's
            moved = {'/clock': '/rig2/clock', '/diagnostics': '/diagnostics'}

            def endpoints():
                out = {}
                for name in ('sim_rig', 'sensing_frame_estimator', 'leg_servo'):
                    try:
                        root = _topics_of(node, name, '/') - EVERY_NODES
                        ns2 = _topics_of(node, name, '/rig2') - EVERY_NODES
                    except Exception:  # noqa: BLE001 - not discovered by this node yet
                        return None
                    out[name] = root, ns2
                return out

            def discovered():  # by this test's own node (the graphs' probes saw them)
                e = endpoints()
                return e and all('/diagnostics' in root and {
                    moved.get(t) or t.replace('/hexabio/', '/rig2/hexabio/', 1)
                    for t in root} == ns2 for root, ns2 in e.values())
            _wait(discovered, 'both rigs in the ROS graph as seen from the test', 60)
            for root, ns2 in endpoints().values():
                assert all(t.startswith('/hexabio/') for t in root - ABSOLUTE), root
                assert all(t.startswith('/rig2/') for t in ns2 - {'/diagnostics'}), ns2
            assert {i.node_namespace for i in
                    node.get_subscriptions_info_by_topic('/rig2/hexabio/legs/state')} == \
                {'/rig2'}
            # a setpoint far out of the workspace for rig 2 only
            pub = node.create_publisher(PoseStamped, '/rig2/' + NAMES['setpoint_pose'],
                                        QOS_STREAM)
            sp = PoseStamped()
            sp.header.frame_id = 'base'
            sp.pose.position.z, sp.pose.orientation.w = 5.0, 1.0
            for _ in range(40):
                sp.header.stamp = node.get_clock().now().to_msg()
                pub.publish(sp)
                executor.spin_once(timeout_sec=0.05)

            def rejected(name):
                st = statuses.get(name)
                return st and int({kv.key: kv.value for kv in st.values}['rejected_setpoints'])

            wanted = ('sim_rig', 'leg_servo', 'sensing_frame_estimator', 'rig2/sim_rig',
                      'rig2/leg_servo', 'rig2/sensing_frame_estimator')

            def settled():
                executor.spin_once(timeout_sec=0.1)
                return all(n in statuses for n in wanted) and rejected('rig2/leg_servo')
            statuses.clear()
            _wait(settled, 'every status and the refused setpoint', 60)
            time.sleep(2.5)  # two more periods of the injected faults
            statuses.clear()
            _wait(lambda: executor.spin_once(timeout_sec=0.1) or
                  all(n in statuses for n in wanted), 'a fresh status from every node')
            rig = statuses['sim_rig']
            assert rig.level == ERROR.to_bytes(1, 'little') and 'late cycles' in rig.message
            servo = statuses['leg_servo']
            assert servo.level == ERROR.to_bytes(1, 'little') and 'cycles held' in servo.message
            estimator = statuses['rig2/sensing_frame_estimator']  # quiet: nothing refused
            assert estimator.level == OK.to_bytes(1, 'little'), estimator.message
            assert rejected('rig2/leg_servo') > 0 and rejected('leg_servo') == 0
            assert rig.hardware_id == 'hexabio-default-20kN'
            # what the trial runner and the benchmarks read: the root namespace's only
            both = DiagnosticArray(status=list(statuses.values()))
            assert set(diagnostics_values(both)) == {'sim_rig', 'leg_servo',
                                                     'sensing_frame_estimator'}
            assert set(diagnostics_values(both, '/rig2')) == set(diagnostics_values(both))
            assert statuses['rig2/sim_rig'].hardware_id == 'rig2/hexabio-default-20kN'

            # parameters over the parameter services
            client = AsyncParameterClient(node, '/rig2/sim_rig')
            assert client.wait_for_services(timeout_sec=30)

            def call(future):
                executor.spin_until_future_complete(future, timeout_sec=30)
                return future.result()
            result = call(client.set_parameters([Parameter('rate', value=500.0)])).results[0]
            assert not result.successful and 'read-only' in result.reason
            assert not call(client.set_parameters(
                [Parameter('watchdog_timeout', value=0.05)])).results[0].successful
            servo = AsyncParameterClient(node, '/leg_servo')
            assert servo.wait_for_services(timeout_sec=30)
            kp = call(servo.describe_parameters(['kp'])).descriptors[0]
            assert not kp.read_only and kp.type == ParameterType.PARAMETER_DOUBLE
            assert (kp.floating_point_range[0].from_value,
                    kp.floating_point_range[0].to_value) == (0.0, 1e4)
            result = call(servo.set_parameters([Parameter('kp', value=2e4)])).results[0]
            assert not result.successful and 'out of range' in result.reason
            assert call(servo.set_parameters([Parameter('kp', value=120.0)])).results[0] \
                .successful
            rig_file = call(servo.describe_parameters(['rig_file'])).descriptors[0]
            assert rig_file.read_only
            window = call(client.describe_parameters(['lockstep_window'])).descriptors[0]
            assert (window.integer_range[0].from_value, window.integer_range[0].to_value) == \
                (1, 999)
            codes = graph.stop()
        assert all(c == 0 for c in codes.values()), codes
        rig2.send_signal(signal.SIGINT)
        assert rig2.wait(timeout=60) == 0, rig2.stdout.read()
    finally:
        if rig2.poll() is None:  # a failed assert: stop rig 2's nodes too, not only its graph
            rig2.send_signal(signal.SIGINT)
            try:
                rig2.wait(timeout=30)
            except subprocess.TimeoutExpired:
                rig2.kill()
                rig2.wait()
        node.destroy_node()
        rclpy.try_shutdown()
