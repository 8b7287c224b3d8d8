"""Inputs that mean something else are refused, not reinterpreted (issue #18): a setpoint in
another frame than base, a twist or an acceleration beyond the legs' limits (leg_servo and
its core: a Fault naming the field, the last valid setpoint kept), and a protocol beyond the
rig (its workspace, leg velocity, load capacity) before anything moves, naming the phase,
the time and the limit."""
import json
import math
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from hexabio_bringup import feasibility
from hexabio_bringup.report import validity
from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.files import protocol_from_dict
from hexabio_control.protocol.spec import ProtocolError
from hexabio_control.servo import LegServo, ServoParams, TWIST
import hexabio_kinematics as hk

from helpers.processes import run


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _bend(amplitude_deg: float, frequency: float = 0.5) -> dict:
    return {'name': f'bend_rx_{amplitude_deg:g}deg', 'move_time': 0.5, 'phases': [
        {'name': 'bend_rx', 'pause_before': 0.2, 'pause_after': 0.2, 'cycles': 1,
         'axes': {'rx': {'waveform': 'haversine', 'amplitude': math.radians(amplitude_deg),
                         'frequency': frequency}}}]}


# -- the servo core ----------------------------------------------------------------------------
def test_a_twist_beyond_the_legs_velocity_is_refused_and_the_last_setpoint_kept(rig):
    s = LegServo(rig, ServoParams(controller='siso'))
    assert s.set_setpoint(rig.T_home) == ''
    T_bad = rig.T_home @ hk.pose_from_xyzrpy([0, 0, 1e-3, 0, 0, 0])
    twist = np.array([100.0, 0, 0, 0, 0, 0])  # m/s: mm/s taken for m/s
    why = s.set_setpoint(T_bad, twist)
    Ld = hk.jacobian(rig, T_bad) @ twist  # the reference: the leg velocities it implies
    i = int(np.abs(Ld).argmax())
    assert f'leg {i} velocity {Ld[i]:.4g} m/s' in why and '0.2 m/s' in why, why
    assert s.refused_field == TWIST and s.counters.rejected_setpoints == 1
    np.testing.assert_array_equal(s.setpoint_pose, rig.T_home)
    L = hk.inverse_kinematics(rig, rig.T_home)
    np.testing.assert_allclose(s.update(L, np.zeros(6)).length, L)  # not toward T_bad
    # the same pose with a twist within the legs' limit is followed
    assert s.set_setpoint(T_bad, np.array([0.05, 0, 0, 0, 0, 0])) == ''
    assert s.refused_field == TWIST  # the last refusal's, unchanged


def test_a_setpoint_stream_accelerating_beyond_the_drives_is_refused(rig):
    s = LegServo(rig, ServoParams(controller='siso'))
    assert s.set_setpoint(rig.T_home) == ''
    # a step of the velocity within the limit (a sine's start) is taken up by the drive
    assert s.set_setpoint(rig.T_home, np.array([0.0, 0, 0.15, 0, 0, 0])) == ''
    # a reversal at 0.15 m/s from one setpoint to the next: twice what the drive can change
    # in the time it takes to reach its velocity limit
    why = s.set_setpoint(rig.T_home, np.array([0.0, 0, -0.15, 0, 0, 0]))
    assert 'acceleration' in why and '10.18 m/s^2' in why and 'in 1 ms' in why, why
    assert s.refused_field == TWIST
    np.testing.assert_allclose(s._twist_sp, [0, 0, 0.15, 0, 0, 0])  # the last valid one
    # the same reversal spread over 25 ms (the drive's 19.6 ms from rest to its 0.2 m/s,
    # and more) is followed
    s = LegServo(rig, ServoParams(controller='siso'))
    for v in np.linspace(0.15, -0.15, 26):
        assert s.set_setpoint(rig.T_home, np.array([0.0, 0, v, 0, 0, 0])) == '', v


def test_the_acceleration_check_uses_the_time_between_setpoints(rig):
    """The same seven setpoints, reversing z at 0.12 m/s: 4 ms apart (the joint load
    controller's 250 Hz) the reversal takes 24 ms and is followed; 1 ms apart it takes 6 ms
    and is refused."""
    verdicts = {}
    for interval in (4e-3, 1e-3):
        s = LegServo(rig, ServoParams(controller='siso'))
        verdicts[interval] = [s.set_setpoint(rig.T_home, np.array([0, 0, v, 0, 0, 0]),
                                             interval) for v in np.linspace(0.12, -0.12, 7)]
    assert verdicts[4e-3] == [''] * 7
    assert 'acceleration' in verdicts[1e-3][-1], verdicts[1e-3]


def test_leg_velocities_of_offset_rates_match_the_jacobian(rig):
    rng = np.random.default_rng(3)
    q = rng.normal(scale=[0.01] * 3 + [0.1] * 3, size=(40, 6))
    dq = rng.normal(scale=[0.01] * 3 + [0.1] * 3, size=(40, 6))
    Ld = feasibility.leg_velocities(rig, q, dq)
    cor_setpoint = CorSetpoint(rig)
    ref = [hk.jacobian(rig, T) @ tw for T, tw in (cor_setpoint(a, b) for a, b in zip(q, dq))]
    np.testing.assert_allclose(Ld, ref, rtol=1e-10, atol=1e-14)


# -- protocols before anything moves -----------------------------------------------------------
def test_a_protocol_beyond_the_workspace_exits_2_naming_phase_time_axis_and_limit(tmp_path):
    path = tmp_path / 'bend25.yaml'
    path.write_text(yaml.safe_dump(_bend(25.0, 0.1)))  # within the generic +-30 deg box
    out = tmp_path / 'trial'
    r = run('hexabio', 'trial', '--protocol', path, '--offline', '--out', out, '--quiet',
            timeout=300)
    assert r.returncode == 2, r.stderr[-2000:]
    line = r.stderr.strip().splitlines()[-1]
    assert 'phases.0: phase bend_rx at t = ' in line and ' s: rx ' in line, r.stderr
    assert 'deg: actuator leg' in line and 'stroke' in line and 'exceeded' in line, line
    assert not (out / 'bag').exists()


def test_the_redundant_leg_refuses_only_a_trial_that_drives_it(rig):
    from hexabio_sim.params import load_sim_params
    p = protocol_from_dict(_bend(16.0))  # past its 14.5 deg, within the six legs' 22.5
    params = load_sim_params()
    with pytest.raises(ProtocolError, match='bend_rx at t = .*redundant leg platform joint'):
        feasibility.check_trial(rig, p, params, ServoParams(), redundant_leg=True)
    notes = feasibility.check_trial(rig, p, params, ServoParams(), redundant_leg=False)
    assert len(notes) == 1 and 'redundant leg platform joint' in notes[0], notes


def test_a_protocol_that_fits_still_runs(tmp_path):
    path = tmp_path / 'bend3.yaml'
    path.write_text(yaml.safe_dump(_bend(3.0, 1.0)))
    out = tmp_path / 'trial'
    r = run('hexabio', 'trial', '--protocol', path, '--offline', '--out', out, '--quiet',
            timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads((out / 'report.json').read_text())
    assert report['valid'] and report['run']['setpoints_rejected'] == 0
    assert report['warnings'] == []


def _compression(newtons: float) -> dict:
    return {'kind': 'joint_load', 'name': f'compression_{newtons:g}N', 'primary': 'z',
            'modes': {'z': 'load'}, 'move_time': 0.5, 'phases': [
                {'name': 'compress', 'pause_before': 0.2, 'cycles': 1,
                 'axes': {'z': {'waveform': 'haversine', 'amplitude': -newtons,
                                'frequency': 0.5}}}]}


def test_a_load_protocol_beyond_the_capacity_is_refused_before_anything_moves(rig, tmp_path):
    from hexabio_bringup.load_trials import load_trial_specimen, run_load_trial
    from hexabio_control.joint_load import JointLoadParams, load_protocol_from_dict
    limits = [400.0, 400.0, 20000.0, 15.0, 15.0, 15.0]  # the controller's own limit raised
    lp = load_protocol_from_dict(_compression(7000.0), 'compression_7kN', load_limit=limits)
    params = JointLoadParams(load_limit=limits)
    out = tmp_path / 'load'
    with pytest.raises(ProtocolError) as err:
        run_load_trial(lp, load_trial_specimen(rig, None), 'adaptive', out, rig=rig, params=params)
    text = str(err.value)
    assert 'phase compress at t = ' in text and 'load z -' in text, text
    assert 'load cell Fz reads' in text and 'full scale 6250' in text, text
    assert not (out / 'bag').exists()
    # within the cell (and the legs, and the interlock) it is not refused
    from hexabio_sim.params import load_sim_params, with_specimen_load_limits
    ok = load_protocol_from_dict(_compression(3000.0), 'compression_3kN', load_limit=limits)
    trial_params = with_specimen_load_limits(load_sim_params(), 2 * np.array(limits))
    assert feasibility.check_trial(rig, ok, trial_params, ServoParams()) == []
    # passed once without a capacity (its motion only), it is still refused with one
    big = load_protocol_from_dict(_compression(7000.0), 'compression_7kN', load_limit=limits)
    env = feasibility.envelope(trial_params, ServoParams(), redundant_leg=False)
    assert feasibility.check(rig, big, env) == []
    with pytest.raises(ProtocolError, match='full scale 6250'):
        feasibility.check_trial(rig, big, trial_params, ServoParams())


def test_refused_setpoints_make_a_trial_invalid():
    run_stats = {'clock': 'offline', 'servo_counters': {'rejected_setpoints': 1215,
                                                        'by_reason': {}}}
    report = {'run': run_stats, 'samples_analysed': 100, 'warnings': []}
    reasons = validity.trial_validity(report)
    assert any('leg_servo refused 1215 setpoints' in r for r in reasons), reasons
    graph = {'clock': 'lockstep', 'diagnostics': {'leg_servo': {'rejected_setpoints': '3'}}}
    assert validity.refused_setpoints(graph) == 3
    assert validity.refused_setpoints({'servo_counters': {'rejected_setpoints': 0}}) == 0


# -- the leg_servo node ------------------------------------------------------------------------
def _state(rig, T, sequence):
    L = hk.inverse_kinematics(rig, T)
    s = SimpleNamespace(actuator_length=L, actuator_velocity=np.zeros(6),
                        actuator_force=np.zeros(6),
                        sensing_length=hk.inverse_kinematics(rig, T, 'sensing'),
                        sensing_velocity=np.zeros(6), redundant_length=math.nan,
                        redundant_velocity=math.nan, redundant_force=math.nan, status=0)
    return s, sequence


def test_leg_servo_refuses_setpoints_in_other_frames_and_too_fast_twists(rig, spawn):
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from hexabio_msgs.msg import Fault, LegCommands, LegStates
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from hexabio_core.nodes.common import QOS_EVENTS, QOS_STREAM
    from hexabio_core.nodes.wire import legs_state_bytes, pose_bytes, stamp_pair, twist_bytes
    from hexabio_core.streams import TOPICS

    spawn('leg_servo', sys.executable, '-m', 'hexabio_control.nodes.leg_servo_node',
          '--ros-args', '-p', 'controller:=siso', '-p', 'max_state_age:=0.5')
    rclpy.init()
    node = rclpy.create_node('input_refusal_test')
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    faults, commands = [], {}
    node.create_subscription(Fault, TOPICS['faults'], faults.append, QOS_EVENTS)
    node.create_subscription(LegCommands, TOPICS['legs_command'],
                             lambda m: commands.__setitem__(m.sequence, m), QOS_STREAM)
    pub_pose = node.create_publisher(PoseStamped, TOPICS['setpoint_pose'], QOS_STREAM)
    pub_twist = node.create_publisher(TwistStamped, TOPICS['setpoint_twist'], QOS_STREAM)
    pub_state = node.create_publisher(LegStates, TOPICS['legs_state'], QOS_STREAM)

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.02)

    def wait(predicate, what, timeout=60.0):
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, f'timed out waiting for {what}'
            ex.spin_once(timeout_sec=0.05)

    sequence = [0]

    def command_after(T_pose, pose_frame, twist, twist_frame):
        """Send a setpoint, then a leg state at home; the command answering it."""
        stamp = stamp_pair(time.time())
        pub_twist.publish(twist_bytes(np.asarray(twist, float), stamp, twist_frame))
        spin(0.1)
        pub_pose.publish(pose_bytes(T_pose, stamp, pose_frame))
        spin(0.2)
        sequence[0] += 1
        k = sequence[0]
        pub_state.publish(legs_state_bytes(stamp_pair(time.time()),
                                           _state(rig, rig.T_home, k)[0], k))
        wait(lambda: k in commands, f'the command answering state {k}')
        return np.array(commands[k].length)

    try:
        wait(lambda: all(p.get_subscription_count() > 0 for p in (pub_pose, pub_twist,
                                                                  pub_state))
             and node.count_publishers(TOPICS['faults']) > 0, 'leg_servo', timeout=120)
        L_home = hk.inverse_kinematics(rig, rig.T_home)
        T_far = rig.T_home @ hk.pose_from_xyzrpy([0, 0, 5e-3, 0, 0, 0])
        L_far = hk.inverse_kinematics(rig, T_far)
        zero = np.zeros(6)
        np.testing.assert_allclose(command_after(rig.T_home, 'base', zero, 'base'), L_home,
                                   atol=1e-9)
        for frame in ('map', '', 'platform'):
            L = command_after(T_far, frame, zero, 'base')
            np.testing.assert_allclose(L, L_home, atol=1e-9, err_msg=f'frame {frame!r}')
            wait(lambda: any(f.field == 'setpoint/pose.header.frame_id'
                             and f"{frame!r}, expected 'base'" in f.message for f in faults),
                 f'the Fault naming frame {frame!r}')
        L = command_after(T_far, 'base', [100.0, 0, 0, 0, 0, 0], 'base')
        np.testing.assert_allclose(L, L_home, atol=1e-9, err_msg='100 m/s twist')
        wait(lambda: any(f.field == 'setpoint/twist.twist' and 'velocity' in f.message
                         for f in faults), 'the Fault naming the twist')
        L = command_after(T_far, 'base', zero, 'platform')
        np.testing.assert_allclose(L, L_home, atol=1e-9, err_msg='twist in platform')
        wait(lambda: any(f.field == 'setpoint/twist.header.frame_id' for f in faults),
             'the Fault naming the twist frame')
        # one Fault per episode, not one per sample
        assert sum(f.field == 'setpoint/pose.header.frame_id' for f in faults) == 3
        assert all(f.code == Fault.FAULT_INVALID_INPUT for f in faults)
        # a valid setpoint there is followed
        np.testing.assert_allclose(command_after(T_far, 'base', zero, 'base'), L_far,
                                   atol=1e-9)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_the_compiled_motion_check_is_its_numpy_formulation(rig):
    rng = np.random.default_rng(7)
    s = LegServo(rig, ServoParams(controller='siso'))
    s.set_setpoint(rig.T_home)
    verdicts = set()
    for k in range(300):
        s._ring_t[:] = rng.uniform(-0.03, 0.0, len(s._ring_t))
        s._ring_t[rng.random(len(s._ring_t)) < 0.2] = -np.inf
        s._ring_Ld[:] = rng.uniform(-0.2, 0.2, s._ring_Ld.shape)
        s._t_sp = 0.0
        Ld = rng.uniform(-0.22, 0.22, 6)
        fast = s._motion_why(Ld, 1e-3)
        assert fast == s._motion_why_numpy(Ld, 1e-3), k
        verdicts.add('acceleration' if 'acceleration' in fast else
                     'velocity' if fast else '')
    assert verdicts == {'', 'velocity', 'acceleration'}  # every branch ran
