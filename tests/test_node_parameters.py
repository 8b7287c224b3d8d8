"""Parameter tables (issue 14): each node's parameters are one table beside its core
(hexabio_core.params), declared with ranged, read-only-or-not descriptors
(hexabio_core.nodes.parameters.declare_table); the parameter objects check their fields.

The tables against their objects and the objects' checks are pure; the node tests run a real
leg_servo process (the installed one) and a client over its parameter services, and the
joint load controller's typed parameters in a process of the source's node."""
import json
import math
import subprocess
import sys
import time

import pytest

from hexabio_bringup.console.server import CONSOLE_PARAMS
from hexabio_bringup.foxglove_bridge import FOXGLOVE_BRIDGE_PARAMS
from hexabio_bringup.record.recording import RECORDER_PARAMS, RecorderConfig
from hexabio_control.joint_load import JOINT_LOAD_NODE_PARAMS, JOINT_LOAD_PARAMS, JointLoadParams
from hexabio_control.servo import SERVO_PARAMS, ServoParams
from hexabio_control.servo_step import LEG_SERVO_PARAMS
from hexabio_core.lockstep import PRELOAD_SOLUTION, rate_of, rate_params
from hexabio_core.params import build, check, check_fields, defaults, Param, values_of
from hexabio_kinematics.estimator import ESTIMATOR_PARAMS, EstimatorParams
from hexabio_kinematics.rig_view import RIG_VIEW_PARAMS, VIEW_PARAMS, ViewParams
from hexabio_preload.optimizer import PRELOAD_NODE_PARAMS, PRELOAD_PARAMS, PreloadParams
from hexabio_sim.faults import FAULT_INJECTION_PARAMS, FaultInjection
from hexabio_sim.sim_rig_config import SIM_RIG_PARAMS, SimRigConfig

from helpers.processes import REPO

TABLES = {'servo': (SERVO_PARAMS, ServoParams), 'estimator': (ESTIMATOR_PARAMS, EstimatorParams),
          'joint_load': (JOINT_LOAD_PARAMS, JointLoadParams),
          'preload': (PRELOAD_PARAMS, PreloadParams), 'view': (VIEW_PARAMS, ViewParams),
          'sim_rig': (SIM_RIG_PARAMS, SimRigConfig),
          'fault_injection': (FAULT_INJECTION_PARAMS, FaultInjection),
          'recorder': (RECORDER_PARAMS, RecorderConfig)}
# the tables of nodes whose values go to their cores as they are (no parameter object)
PLAIN_TABLES = {'rig_view': RIG_VIEW_PARAMS, 'console': CONSOLE_PARAMS,
                'foxglove_bridge': FOXGLOVE_BRIDGE_PARAMS, 'leg_servo': LEG_SERVO_PARAMS,
                'joint_load_controller': JOINT_LOAD_NODE_PARAMS,
                'preload_optimiser': PRELOAD_NODE_PARAMS}


# ---- the tables against their parameter objects --------------------------------------------
@pytest.mark.parametrize('name', TABLES)
def test_a_tables_defaults_are_its_objects_defaults_and_valid(name):
    table, cls = TABLES[name]
    assert len({p.name for p in table}) == len(table)
    assert values_of(cls(), table) == defaults(table)
    assert build(cls, table, defaults(table)) == cls()
    check_fields(cls(), table)
    for p in table:
        assert p.description and check(p, p.default) == p.default
        if p.range is not None:
            assert p.range[0] <= (min(p.default) if isinstance(p.default, list)
                                  else p.default) <= p.range[1], p.name


@pytest.mark.parametrize('name', PLAIN_TABLES)
def test_a_plain_tables_defaults_are_valid_and_described(name):
    table = PLAIN_TABLES[name]
    assert len({p.name for p in table}) == len(table)
    assert all(p.description and check(p, p.default) == p.default for p in table)


def test_a_loop_inputs_rate_is_two_parameters_and_every_0_waits_for_none():
    table = rate_params('preload', PRELOAD_SOLUTION, 'the preload solution')
    assert [p.name for p in table] == ['preload_every', 'preload_delay']
    assert rate_of(defaults(table), 'preload') == PRELOAD_SOLUTION
    assert rate_of({'preload_every': 0, 'preload_delay': 3}, 'preload') is None
    assert {'setpoint_every', 'preload_delay'} <= {p.name for p in LEG_SERVO_PARAMS}


def test_an_empty_list_default_needs_its_element_type():
    assert RECORDER_PARAMS[1].kind == 'str[]' and RECORDER_PARAMS[1].default == []
    with pytest.raises(ValueError, match='an empty one needs list_of'):
        Param('metadata', [], 'm')


def test_the_joint_load_table_is_every_field_of_joint_load_params():
    assert {p.attribute for p in JOINT_LOAD_PARAMS} == set(JointLoadParams.model_fields)
    lists = {p.name: p.length for p in JOINT_LOAD_PARAMS if p.kind == 'float[]'}
    assert lists['fixed_gain'] == 6 and lists['coupling_max'] == 2


def test_build_changes_only_the_given_values_and_names_a_bad_one():
    p = build(ServoParams, SERVO_PARAMS, {'kp': 120.0}, base=ServoParams(ki=10.0))
    assert (p.kp, p.ki, p.kd) == (120.0, 10.0, 0.0)
    with pytest.raises(ValueError, match='kq: not a parameter of ServoParams'):
        build(ServoParams, SERVO_PARAMS, {'kq': 1.0})
    with pytest.raises(ValueError, match=r'kp: must be in \[0, 10000\] 1/s'):
        build(ServoParams, SERVO_PARAMS, {'kp': 2e4})
    e = build(EstimatorParams, ESTIMATOR_PARAMS, {'accel_std_rotation': 0.4})
    assert e.accel_std == (0.05, 0.4) and e.measurement_std == EstimatorParams().measurement_std
    jl = build(JointLoadParams, JOINT_LOAD_PARAMS, {'coupling_dofs': [], 'adaptive': False})
    assert jl.coupling_dofs == [] and not jl.adaptive
    assert values_of(jl, JOINT_LOAD_PARAMS, changed_only=True) == {
        'adaptive': False, 'coupling_dofs': []}


@pytest.mark.parametrize('param, value, why', [
    (Param('rate', 1.0, 'r', 'Hz', (0.5, 2.0)), 3.0, r'rate: must be in \[0.5, 2\] Hz'),
    (Param('rate', 1.0, 'r', 'Hz'), math.nan, 'rate: must be finite'),
    (Param('rate', 1.0, 'r'), 'fast', 'rate: must be a number'),
    (Param('flag', False, 'f'), 1, 'flag: must be true or false'),
    (Param('n', 3, 'n', range=(1, 9)), 2.5, 'n: must be an integer'),
    (Param('law', 'a', 'l', choices=('a', 'b')), 'c', 'law: must be one of a, b'),
    (Param('gains', [1.0, 2.0], 'g', length=2), [1.0], 'gains: must be 2 values, not 1'),
    (Param('gains', [1.0, 2.0], 'g', range=(0.0, 5.0)), [1.0, 9.0],
     r'gains\[1\]: must be in \[0, 5\]'),
    (Param('axes', ['x'], 'a', choices=('x', 'y')), ['z'], r'axes\[0\]: must be one of x, y'),
])
def test_a_value_outside_its_parameter_is_refused_naming_it(param, value, why):
    with pytest.raises(ValueError, match=why):
        check(param, value)


def test_a_table_default_outside_its_own_range_is_refused():
    with pytest.raises(ValueError, match=r'kp: must be in \[0, 1\]'):
        Param('kp', 2.0, 'gain', range=(0.0, 1.0))


# ---- every parameter object checks its fields ----------------------------------------------
@pytest.mark.parametrize('make, field', [
    (lambda: EstimatorParams(rate=0.0), 'rate'),
    (lambda: EstimatorParams(rate=math.inf), 'rate'),
    (lambda: EstimatorParams(max_gap=-1.0), 'max_gap'),
    (lambda: EstimatorParams(measurement_std=(0.0, 1e-6)), 'measurement_std'),
    (lambda: EstimatorParams(accel_std=(0.05,)), 'accel_std'),
    (lambda: EstimatorParams(accel_std=(0.05, 1e4)), r'accel_std\[1\] \(accel_std_rotation\)'),
    (lambda: ServoParams(rate=0.0), 'rate'),
    (lambda: ServoParams(kp=-1.0), 'kp'),
    (lambda: ServoParams(kp=2e4), 'kp'),
    (lambda: ServoParams(pd_damping=math.nan), 'pd_damping'),
    (lambda: ServoParams(model_com=(0.0, 0.0)), 'model_com'),
    (lambda: ServoParams(max_pose_error=(5e-3, 0.0)), 'max_pose_error'),
    (lambda: ServoParams(model_leg_viscous=-1.0), 'model_leg_viscous'),
    (lambda: PreloadParams(smoothing=1e13), 'smoothing'),
    (lambda: JointLoadParams(rate=0.0), 'rate'),
    (lambda: JointLoadParams(fixed_gain=[1e-4] * 5), 'fixed_gain'),
    (lambda: ViewParams(force_scale=2.0), 'force_scale'),
    (lambda: ViewParams(stroke_warning=math.nan), 'stroke_warning'),
    (lambda: SimRigConfig(rate=0.0), 'rate'),
    (lambda: SimRigConfig(clock='fast'), 'clock: must be one of lockstep, realtime'),
    (lambda: SimRigConfig(lockstep_window=0), 'lockstep_window'),
    (lambda: SimRigConfig(external_wrench=[0.0, math.nan, 0, 0, 0, 0]),
     r'external_wrench\[1\]: must be finite'),
    (lambda: SimRigConfig(specimen_load_limits=[1.0] * 5), 'specimen_load_limits'),
    (lambda: SimRigConfig(dead_mass=-1.0), 'dead_mass'),
])
def test_a_bad_field_is_refused_naming_it(make, field):
    with pytest.raises(ValueError, match=field):
        make()


# ---- a real leg_servo over its parameter services ------------------------------------------
def _wait(predicate, what, timeout=60.0):
    t_end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < t_end, f'timed out waiting for {what}'


def test_leg_servo_descriptors_carry_ranges_and_sets_are_checked_then_applied(install_dir,
                                                                              spawn):
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import ParameterType
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from hexabio_core.nodes.common import diagnostics_values, QOS_EVENTS
    from hexabio_core.streams import NAMES

    exe = install_dir / 'hexabio_control' / 'lib' / 'hexabio_control' / 'leg_servo'
    servo = spawn('leg_servo', exe)
    rclpy.init()
    node = rclpy.create_node('parameter_test_client')
    try:
        status = {}
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: status.update(
            diagnostics_values(m)), QOS_EVENTS)
        client = AsyncParameterClient(node, '/leg_servo')
        assert client.wait_for_services(timeout_sec=60), servo.log.read_text()

        def call(future):
            rclpy.spin_until_future_complete(node, future, timeout_sec=30)
            assert future.done(), 'no answer from leg_servo'
            return future.result()

        described = call(client.describe_parameters(
            ['kp', 'controller', 'rig_file', 'accel_std_rotation'])).descriptors
        kp, controller, rig_file, accel = described
        assert kp.type == ParameterType.PARAMETER_DOUBLE and not kp.read_only
        assert (kp.floating_point_range[0].from_value,
                kp.floating_point_range[0].to_value) == (0.0, 1e4)
        assert kp.description.endswith(', 1/s') and '[0, 10000] 1/s' in kp.additional_constraints
        assert not controller.read_only and 'dynamics_pd' in controller.additional_constraints
        assert rig_file.read_only and accel.read_only
        assert accel.floating_point_range[0].from_value == 1e-12

        def set_(name, value):
            return call(client.set_parameters([Parameter(name, value=value)])).results[0]

        def value(name):
            return call(client.get_parameters([name])).values[0]

        # refused by its descriptor's range (rclpy), by the table, by ServoParams' own rule
        for name, bad, why in (('kp', 2e4, 'out of range'),
                               ('controller', 'pid', 'must be one of'),
                               ('oscillation_growth', 0.5, 'must be 0 (off) or > 1'),
                               ('rig_file', 'other.yaml', 'read-only')):
            result = set_(name, bad)
            assert not result.successful and name in result.reason and why in result.reason, \
                (name, result.reason)
        assert value('kp').double_value == ServoParams().kp
        # accepted, then applied: the servo runs the new law (its diagnostics say which)
        assert set_('kp', 120.0).successful and value('kp').double_value == 120.0
        assert set_('controller', 'siso').successful
        _wait(lambda: rclpy.spin_once(node, timeout_sec=0.1) or
              status.get('leg_servo', {}).get('controller') == 'siso',
              'leg_servo running siso')
        # the load-cell wrench is read by dynamics_pd only: subscribed while it runs
        def wrench_readers():
            return node.count_subscribers(NAMES['load_cell_wrench'])

        assert wrench_readers() == 0
        assert set_('controller', 'dynamics_pd').successful
        _wait(lambda: rclpy.spin_once(node, timeout_sec=0.1) or wrench_readers() == 1,
              'leg_servo reading the wrench under dynamics_pd')
        assert set_('controller', 'decoupled').successful
        _wait(lambda: rclpy.spin_once(node, timeout_sec=0.1) or wrench_readers() == 0,
              'leg_servo no longer reading the wrench')
        assert servo.poll() is None, servo.log.read_text()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


# ---- the joint load controller's typed parameters ------------------------------------------
JOINT_LOAD = r'''
import json, sys
import rclpy
from hexabio_control.nodes.joint_load_controller_node import JointLoadControllerNode
rclpy.init(args=['jlc', '--ros-args', *sys.argv[1:]])
try:
    node = JointLoadControllerNode()
except ValueError as err:
    print(json.dumps({'error': str(err)}))
else:
    p = node.params
    d = node.describe_parameters(['fixed_gain', 'coupling_dofs'])
    print(json.dumps({'adaptive': p.adaptive, 'fixed_gain': p.fixed_gain,
                      'coupling_dofs': p.coupling_dofs,
                      'constraints': [x.additional_constraints for x in d],
                      'read_only': [x.read_only for x in d]}))
    node.destroy_node()
rclpy.shutdown()
'''


def _joint_load(*ros_args):
    r = subprocess.run([sys.executable, '-c', JOINT_LOAD, *ros_args], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.splitlines()[-1])


def test_joint_load_parameters_are_typed_arrays_with_their_lengths_checked():
    gain = [1e-4, 1e-4, 2e-5, 0.1, 0.05, 0.05]
    r = _joint_load('-p', 'adaptive:=false', '-p', f'fixed_gain:={gain}',
                    '-p', 'coupling_dofs:=[]')
    assert r['adaptive'] is False and r['fixed_gain'] == gain and r['coupling_dofs'] == []
    assert r['constraints'][0].startswith('6 values') and 'rz' in r['constraints'][1]
    assert r['read_only'] == [True, True]
    assert 'fixed_gain: must be 6 values, not 2' in _joint_load(
        '-p', 'fixed_gain:=[1.0, 2.0]')['error']
    assert "coupling_dofs[0]: must be one of" in _joint_load(
        '-p', "coupling_dofs:=['q']")['error']


def test_joint_load_controller_starts_with_its_shipped_params_file():
    shipped = REPO / 'ros_ws' / 'src' / 'hexabio_control' / 'config' / \
        'joint_load_controller.yaml'
    r = _joint_load('--params-file', shipped)  # every key known, every type right (a bare
    assert r['coupling_dofs'] == JointLoadParams().coupling_dofs  # y would be a bool to rcl)


def test_a_sim_rig_config_applies_its_overrides_to_the_parameter_file():
    base = SimRigConfig().sim_params()
    cfg = SimRigConfig(watchdog_timeout=0.05, specimen_load_limits=[500.0] * 3 + [20.0] * 3,
                       dead_mass=5.0, external_wrench=[0, 0, -10.0, 0, 0, 0])
    params = cfg.sim_params()
    assert params.limits.watchdog_timeout == 0.05 != base.limits.watchdog_timeout
    assert list(params.limits.specimen_load) == [500.0] * 3 + [20.0] * 3
    assert params != base and SimRigConfig().external() is None
    assert list(cfg.external()) == [0, 0, -10.0, 0, 0, 0]
    with pytest.raises(ValueError, match='specimen_load'):
        SimRigConfig(specimen_load_limits=[500.0, 0, 0, 0, 0, 0]).sim_params()


def test_every_node_declares_its_parameters_from_tables_beside_its_core():
    """No node file defines a table or declares a parameter one by one."""
    src = REPO / 'ros_ws' / 'src'
    for path in src.glob('hexabio_*/hexabio_*/nodes/*.py'):
        if path.parent.parent.name == 'hexabio_core':
            continue  # the plumbing: declare and declare_table themselves
        text = path.read_text()
        assert ': Table = (' not in text, path
        assert 'declare(self' not in text and '.declare_parameter(' not in text, path
