"""leg_servo's cycle core (hexabio_control.servo_step): the stale-state bound from the loop's
delay margin and the oscillation guard, which must trip on a loop ringing up and never on
one that only lags its command."""
import math

import numpy as np
import pytest

from hexabio_control.servo import ServoParams
from hexabio_control.servo_step import OscillationGuard, stale_state_limit
import hexabio_kinematics as hk


def test_stale_state_limit_is_half_the_delay_margin():
    p = ServoParams()
    w = p.kp
    margin = math.pi / 2 - math.atan(p.ki / p.kp / w) - 1.5 * w / p.rate
    assert stale_state_limit(p) == pytest.approx(margin / w / 2)
    assert 3e-3 < stale_state_limit(p) < 5e-3
    # a stiffer loop has less margin: it must refuse younger states
    assert stale_state_limit(ServoParams(kp=2 * p.kp)) < stale_state_limit(p)
    with pytest.raises(ValueError, match='phase margin'):
        stale_state_limit(ServoParams(kp=2000.0))


def _run(guard, error_m) -> tuple[str, int]:
    """Feed x errors (m) of a platform at home; the reason and the step it tripped at."""
    T_home = hk.default_rig().T_home
    for k, e in enumerate(error_m):
        T = T_home.copy()
        T[0, 3] += e
        why = guard.update(T_home, T)
        if why:
            return why, k
    return '', -1


def test_oscillation_guard_trips_on_a_growing_ring_before_the_hold_limit():
    p = ServoParams()
    t = np.arange(0.0, 1.0, 1e-3)
    limit = p.max_pose_error[0]
    ring = 20e-6 * np.exp(t / 0.05) * np.sin(2 * np.pi * 40.0 * t)  # 40 Hz, e-fold in 50 ms
    why, k = _run(OscillationGuard(p), ring)
    assert why.startswith('oscillation') and k > 0
    assert abs(ring[k]) < 0.5 * limit  # well before the servo's own hold
    assert abs(ring[:k + 1]).max() < 0.5 * limit


@pytest.mark.parametrize('error', [
    # a loop that lags a 1 Hz, 1 mm sine by 10 ms: 60 um of smooth error
    lambda t: 1e-3 * (np.sin(2 * np.pi * t) - np.sin(2 * np.pi * (t - 0.01))),
    # a steady 40 Hz limit cycle of 0.1 mm: bounded, not growing
    lambda t: 1e-4 * np.sin(2 * np.pi * 40.0 * t),
    # a step of the error (a new setpoint far away): one window of growth, then none
    lambda t: np.where(t > 0.5, 2e-3, 0.0),
])
def test_oscillation_guard_leaves_a_lagging_or_steady_loop_alone(error):
    t = np.arange(0.0, 3.0, 1e-3)
    assert _run(OscillationGuard(ServoParams()), error(t)) == ('', -1)


def test_an_operator_abort_holds_every_later_cycle_whatever_the_setpoint():
    """ServoStep.abort (leg_servo on a Fault FAULT_OPERATOR_ABORT): from the next cycle on the
    legs hold at their measured lengths, and no new setpoint lifts it."""
    from hexabio_control.servo import LegServo
    from hexabio_control.servo_step import ServoStep
    from hexabio_core.hardware import MODE_HOLD
    from hexabio_kinematics.estimator import EstimatorParams, SensingFrameEstimator
    from hexabio_kinematics.kinematics import inverse_kinematics

    rig = hk.default_rig()
    step = ServoStep(rig, LegServo(rig, ServoParams()),
                     SensingFrameEstimator(rig, EstimatorParams()))
    T_sp = rig.T_home.copy()
    T_sp[2, 3] += 1e-3  # 1 mm up: the servo drives the legs toward it
    L = inverse_kinematics(rig, rig.T_home)
    S = inverse_kinematics(rig, rig.T_home, 'sensing')

    def cycle(k):
        return step.step(k * 1e-3, L, np.zeros(6), S, float('nan'), np.zeros(6))

    assert step.set_setpoint(0.0, T_sp, np.zeros(6)) == ''
    moving = [cycle(k) for k in range(3)]
    assert moving[-1].command.mode != MODE_HOLD
    assert np.abs(moving[-1].command.velocity).max() > 1e-3  # driving toward the setpoint
    step.abort('operator abort from console: stop')
    for k in range(3, 6):
        step.set_setpoint(k * 1e-3, T_sp, np.zeros(6))
        out = cycle(k)
        assert out.command.mode == MODE_HOLD
        assert out.redundant[0] == MODE_HOLD
        np.testing.assert_array_equal(out.command.length, L)
    assert step.aborted == 'operator abort from console: stop'
    step.abort('a second reason')  # the first reason stays
    assert step.aborted == 'operator abort from console: stop'
