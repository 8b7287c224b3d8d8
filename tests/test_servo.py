"""Leg servo core: the three controllers' laws, limits and refusals (no plant)."""
import numpy as np
import pytest

from hexabio_control.servo import CONTROLLERS, LegServo, pose_error, ServoParams
from hexabio_core.hardware import MODE_FORCE, MODE_HOLD, MODE_VELOCITY
import hexabio_kinematics as hk


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _servo(rig, controller, **kw):
    return LegServo(rig, ServoParams(controller=controller, ki=0.0, **kw))


def test_siso_acts_on_the_actuator_encoder_error(rig):
    s = _servo(rig, 'siso')
    T_sp = rig.T_home @ hk.pose_from_xyzrpy([2e-4, 0, 0, 0, 0, 0])
    assert s.set_setpoint(T_sp) == ''
    L = hk.inverse_kinematics(rig, rig.T_home)
    cmd = s.update(L, np.zeros(6))  # siso needs no sensing frame
    assert cmd.mode == MODE_VELOCITY
    np.testing.assert_allclose(cmd.velocity, s.params.kp * (hk.inverse_kinematics(rig, T_sp) - L))
    np.testing.assert_allclose(cmd.length, hk.inverse_kinematics(rig, T_sp))


def test_decoupled_maps_the_sensed_pose_error_with_the_jacobian(rig):
    s = _servo(rig, 'decoupled')
    T_sp = rig.T_home @ hk.pose_from_xyzrpy([1e-4, -2e-4, 5e-5, 1e-3, 0, -2e-3])
    s.set_setpoint(T_sp)
    L = hk.inverse_kinematics(rig, T_sp)  # encoders say "on target": decoupled ignores them
    cmd = s.update(L, np.zeros(6), rig.T_home, np.zeros(6))
    e = pose_error(T_sp, rig.T_home)
    np.testing.assert_allclose(cmd.velocity, s.params.kp * hk.jacobian(rig, rig.T_home) @ e)
    # at the setpoint with the setpoint's twist, only the feed-forward remains
    twist = np.array([1e-3, 0, 0, 0, 0, 2e-3])
    s = _servo(rig, 'decoupled')
    s.set_setpoint(rig.T_home, twist)
    L = hk.inverse_kinematics(rig, rig.T_home)
    cmd = s.update(L, np.zeros(6), rig.T_home, twist)
    np.testing.assert_allclose(cmd.velocity, hk.jacobian(rig, rig.T_home) @ twist, atol=1e-15)


def test_decoupled_blends_sensing_error_low_and_encoder_error_high(rig):
    """A constant gap between encoders and sensing frame (leg compression, backlash) is
    taken over by the sensing error at the blend filter's rate."""
    s = _servo(rig, 'decoupled', blend_frequency=10.0)
    s.set_setpoint(rig.T_home)
    L = hk.inverse_kinematics(rig, rig.T_home)
    T_sag = rig.T_home @ hk.pose_from_xyzrpy([0, 0, -1e-5, 0, 0, 0])  # sensed 10 um low
    e_L = hk.jacobian(rig, T_sag) @ pose_error(rig.T_home, T_sag)
    s.update(L, np.zeros(6), rig.T_home, np.zeros(6))  # start: no gap
    for k in range(1, 200):
        cmd = s.update(L, np.zeros(6), T_sag, np.zeros(6))
        if k == 1:  # one cycle in: mostly the encoder error (zero), a little of the gap
            assert np.all(np.abs(cmd.velocity) < 0.1 * s.params.kp * np.abs(e_L))
    np.testing.assert_allclose(cmd.velocity, s.params.kp * e_L, rtol=1e-3)


def test_integral_action_is_clamped(rig):
    s = LegServo(rig, ServoParams(controller='siso'))
    s.set_setpoint(rig.T_home @ hk.pose_from_xyzrpy([0, 0, 1e-3, 0, 0, 0]))
    L = hk.inverse_kinematics(rig, rig.T_home)
    for _ in range(5000):
        s.update(L, np.zeros(6))
    assert np.abs(s._integral).max() == pytest.approx(s.params.integral_limit)


def test_dynamics_pd_holds_the_platform_against_gravity_and_the_specimen(rig):
    s = _servo(rig, 'dynamics_pd')
    s.set_setpoint(rig.T_home)
    L = hk.inverse_kinematics(rig, rig.T_home)
    w_spec = np.array([0, 0, -300.0, 0, 5.0, 0])  # specimen pushes the platform down
    # the estimator gives it at the COR, in COR axes: move it to the platform origin
    w_cor = hk.transform_wrench(np.linalg.inv(rig.T_platform_cor), w_spec)
    cmd = s.update(L, np.zeros(6), rig.T_home, np.zeros(6), w_cor)
    assert cmd.mode == MODE_FORCE
    p = s.params
    mg = p.model_mass * np.array(p.gravity)
    c = rig.T_home[:3, :3] @ np.array(p.model_com)
    w_grav = np.r_[mg, np.cross(c, mg)]
    f = hk.leg_forces_from_wrench(rig, rig.T_home, -(w_grav + w_spec))
    np.testing.assert_allclose(cmd.force, f, rtol=1e-9)
    assert np.all(cmd.force > 0)  # legs push up


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_commands_are_limited_before_they_leave(rig, controller):
    s = LegServo(rig, ServoParams(controller=controller, max_velocity=0.01, max_force=50.0))
    T_sp = rig.T_home @ hk.pose_from_xyzrpy([3e-3, 0, 0, 0, 0, 0.02])
    s.set_setpoint(T_sp)
    cmd = s.update(hk.inverse_kinematics(rig, rig.T_home), np.zeros(6), rig.T_home, np.zeros(6))
    assert np.abs(cmd.velocity).max() <= 0.01 and np.abs(cmd.force).max() <= 50.0
    assert s.counters.saturated == 1


def test_bad_setpoints_are_refused_and_the_last_good_one_stays(rig):
    s = _servo(rig, 'siso')
    assert s.set_setpoint(rig.T_home) == ''
    far = rig.T_home @ hk.pose_from_xyzrpy([0, 0, 0.2, 0, 0, 0])
    assert 'outside the stroke' in s.set_setpoint(far)
    nan = rig.T_home.copy()
    nan[0, 3] = np.nan
    assert 'finite' in s.set_setpoint(nan)
    skew = rig.T_home.copy()
    skew[0, 0] = 2.0
    assert 'orthonormal' in s.set_setpoint(skew)
    assert 'twist' in s.set_setpoint(rig.T_home, [0, 0, np.inf, 0, 0, 0])
    assert s.counters.rejected_setpoints == 4
    np.testing.assert_allclose(s._T_sp, rig.T_home)


def test_hold_when_inputs_are_missing_or_unsafe(rig):
    L = hk.inverse_kinematics(rig, rig.T_home)
    s = _servo(rig, 'decoupled')
    assert s.update(L, np.zeros(6)).reason == 'no setpoint yet'
    s.set_setpoint(rig.T_home)
    cmd = s.update(L, np.zeros(6))
    assert cmd.mode == MODE_HOLD and 'measured pose' in cmd.reason
    far = rig.T_home @ hk.pose_from_xyzrpy([0.02, 0, 0, 0, 0, 0])
    cmd = s.update(L, np.zeros(6), far, np.zeros(6))
    assert cmd.mode == MODE_HOLD and 'pose error' in cmd.reason
    bad = L.copy()
    bad[2] = np.nan
    cmd = s.update(bad, np.zeros(6), rig.T_home, np.zeros(6))
    assert cmd.mode == MODE_HOLD and np.isfinite(cmd.length).all()


def test_invalid_params_are_refused():
    with pytest.raises(ValueError, match='controller'):
        ServoParams(controller='pid9000')
    with pytest.raises(ValueError, match='kp'):
        ServoParams(kp=float('nan'))


def test_advance_setpoint_moves_the_setpoint_on_along_its_twist(rig):
    from hexabio_control.protocol.cor import CorSetpoint
    servo = _servo(rig, 'decoupled')
    assert not servo.advance_setpoint(1e-3)  # no setpoint yet
    rate = np.array([2e-3, -1e-3, 5e-4, 0.02, -0.01, 0.03])  # m/s, rad/s
    cor_setpoint = CorSetpoint(rig)
    T0, tw = cor_setpoint(np.zeros(6), rate)
    T1, _ = cor_setpoint(rate * 5e-3, rate)
    assert servo.set_setpoint(T0, tw) == ''
    accel = servo._accel_sp.copy()
    for lag in (2e-3, 5e-3):  # from the given pose each time: no accumulation
        assert servo.advance_setpoint(lag)
    # 5 ms on at the same rate: the pose the protocol gives 5 ms later, to second order
    assert np.abs(servo._T_sp[:3, 3] - T1[:3, 3]).max() < 1e-8
    assert np.abs(servo._T_sp[:3, :3] - T1[:3, :3]).max() < 1e-6
    np.testing.assert_allclose(servo._L_sp, hk.inverse_kinematics(rig, servo._T_sp))
    np.testing.assert_allclose(servo._accel_sp, accel, atol=1e-12)
    far = T0.copy()
    assert servo.set_setpoint(far, np.r_[0.15, 0, 0, 0, 0, 0]) == ''  # within the legs' 0.2 m/s
    assert not servo.advance_setpoint(2.0)  # 0.3 m on: out of stroke, refused
    np.testing.assert_array_equal(servo._T_sp, far)
