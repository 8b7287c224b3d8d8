"""The leg servo's compiled 1 kHz path against its numpy/pinocchio formulation."""
import numpy as np
import numpy.typing as npt
import pinocchio as pin
import pytest

from hexabio_control.servo import (
    _Counters,
    CONTROLLERS,
    LegServo,
    pose_error,
    ServoCommand,
    ServoParams,
)
from hexabio_core.hardware import MODE_HOLD, MODE_VELOCITY
import hexabio_kinematics as hk
from hexabio_kinematics import inverse_kinematics, jacobian, Rig

_I3 = np.eye(3)


class ReferenceServo:
    """LegServo as numpy and pinocchio write it (the formulation the kernels replace)."""

    def __init__(self, rig: Rig, params: ServoParams = ServoParams()):
        self.rig = rig
        self.params = params
        self.dt = 1.0 / params.rate
        lo, hi = rig.actuator_stroke
        self._lo, self._hi = lo + params.stroke_margin, hi - params.stroke_margin
        self._com = np.array(params.model_com)
        self._M_body = pin.Inertia(params.model_mass, self._com,
                                   np.diag(params.model_inertia)).matrix()
        self._g = np.array(params.gravity)
        wn = 2 * np.pi * params.pd_frequency
        self._pd_kp, self._pd_kd = wn * wn, 2 * params.pd_damping * wn
        self._blend_alpha = 1.0 - np.exp(-2 * np.pi * params.blend_frequency * self.dt)
        self.counters = _Counters()
        self.reset()

    def reset(self) -> None:
        self._integral = np.zeros(6)
        self._blend = None  # low-passed (sensing - encoder) leg-space error
        self._T_sp = None
        self._twist_sp = np.zeros(6)
        self._accel_sp = np.zeros(6)
        self._L_sp = None

    # ---- setpoints -------------------------------------------------------------------
    def set_setpoint(self, T_base_platform: npt.ArrayLike,
                     twist: npt.ArrayLike | None = None) -> str:
        """Accept a platform pose setpoint (4x4) and its twist (6,); returns '' or why it
        was refused (then the previous setpoint stays active)."""
        T = np.asarray(T_base_platform, dtype=float)
        tw = np.zeros(6) if twist is None else np.asarray(twist, dtype=float)
        why = ''
        if T.shape != (4, 4) or not np.isfinite(T).all():
            why = 'setpoint pose: must be a finite 4x4 transform'
        elif tw.shape != (6,) or not np.isfinite(tw).all():
            why = 'setpoint twist: must be 6 finite numbers'
        elif np.abs(T[:3, :3] @ T[:3, :3].T - _I3).max() > 1e-6:
            why = 'setpoint pose: rotation is not orthonormal'
        else:
            L = inverse_kinematics(self.rig, T)
            bad = np.flatnonzero((L < self._lo) | (L > self._hi))
            if bad.size:
                why = ('setpoint pose: leg ' + ', '.join(str(i) for i in bad)
                       + f' outside the stroke [{self._lo:.4f}, {self._hi:.4f}] m')
        if why:
            self.counters.rejected_setpoints += 1
            self.counters.last_reason = why
            return why
        if self._T_sp is not None:  # setpoint acceleration by differencing the twists
            self._accel_sp = (tw - self._twist_sp) / self.dt
        self._T_sp, self._twist_sp, self._L_sp = T, tw, L
        return ''

    # ---- control ---------------------------------------------------------------------
    def _hold(self, L_now: np.ndarray, reason: str) -> ServoCommand:
        self.counters.holds += 1
        self.counters.last_reason = reason
        self.counters.by_reason[reason.split(':')[0]] = (
            self.counters.by_reason.get(reason.split(':')[0], 0) + 1)
        return ServoCommand(MODE_HOLD, L_now.copy(), np.zeros(6), np.zeros(6), reason)

    def update(self, actuator_length: npt.ArrayLike, actuator_velocity: npt.ArrayLike,
               T_measured: npt.ArrayLike | None = None,
               twist_measured: npt.ArrayLike | None = None,
               wrench_cor: npt.ArrayLike | None = None) -> ServoCommand:
        """One control cycle.

        actuator_length/velocity (6,): actuator encoders, m and m/s. T_measured (4x4) and
        twist_measured (6,): sensing-frame pose and twist of the platform in {O} (needed by
        decoupled and dynamics_pd). wrench_cor (6,): the specimen's wrench on the platform at
        the COR, specimen_cor axes, as the estimator gives it (dynamics_pd feed-forward;
        zero if None).
        """
        L = np.asarray(actuator_length, dtype=float)
        Ld = np.asarray(actuator_velocity, dtype=float)
        if not (np.isfinite(L).all() and np.isfinite(Ld).all()):
            return self._hold(np.nan_to_num(L), 'leg state: non-finite actuator length/velocity')
        if self._T_sp is None:
            return self._hold(L, 'no setpoint yet')
        ctrl = self.params.controller
        if ctrl != 'siso':
            if T_measured is None or twist_measured is None:
                return self._hold(L, 'measured pose: missing (sensing frame)')
            T = np.asarray(T_measured, dtype=float)
            tw = np.asarray(twist_measured, dtype=float)
            if not (np.isfinite(T).all() and np.isfinite(tw).all()):
                return self._hold(L, 'measured pose: non-finite')
            e = pose_error(self._T_sp, T)
            if (np.abs(e[:3]).max() > self.params.max_pose_error[0]
                    or np.abs(e[3:]).max() > self.params.max_pose_error[1]):
                return self._hold(L, f'pose error: {e.round(6).tolist()} beyond the limit')
        J_sp = jacobian(self.rig, self._T_sp)
        Ld_sp = J_sp @ self._twist_sp
        p = self.params
        if ctrl == 'dynamics_pd':
            return self._dynamics_pd(L, T, tw, e, wrench_cor)
        err, derr = self._L_sp - L, Ld_sp - Ld
        if ctrl == 'decoupled':
            gap = jacobian(self.rig, T) @ e - err  # what the encoders do not see
            if self._blend is None:
                self._blend = gap
            self._blend = self._blend + self._blend_alpha * (gap - self._blend)
            err = err + self._blend
        self._integral = np.clip(self._integral + err * self.dt, -p.integral_limit,
                                 p.integral_limit)
        v = Ld_sp + p.kp * err + p.ki * self._integral + p.kd * derr
        return self._limited(MODE_VELOCITY, self._L_sp, v, np.zeros(6))

    # dynamics_pd and the limits are not compiled: the reference runs LegServo's own
    _dynamics_pd = LegServo._dynamics_pd
    _limited = LegServo._limited


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _assert_same_command(a, b, what):
    assert (a.mode, a.reason) == (b.mode, b.reason), what
    for name in ('length', 'velocity', 'force'):
        x, y = getattr(a, name), getattr(b, name)
        # relative to the vector's size: J e - (L_sp - L) cancels, as in the reference
        atol = 1e-13 * np.abs(y).max(initial=0.0)
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=atol, err_msg=f'{what} {name}')


def _assert_same_state(s, ref, what):
    assert vars(s.counters) == vars(ref.counters), what
    np.testing.assert_allclose(s._integral, ref._integral, rtol=1e-12,
                               atol=1e-13 * np.abs(ref._integral).max(), err_msg=what)


def _scenario(rig, seed):
    """(setpoint pose, twist, actuator L, Ld, measured T, twist, wrench) per cycle: a moving
    setpoint tracked with small errors, refused setpoints, missing / non-finite / far
    measurements and non-finite encoders sprinkled in."""
    rng = np.random.default_rng(seed)
    for k in range(400):
        t = k * 1e-3
        q = np.r_[2e-3 * np.sin(2 * t), 1e-3 * np.cos(3 * t), 5e-4, 0.02 * np.sin(t), 0.0,
                  -0.01 * t]
        dq = np.r_[4e-3 * np.cos(2 * t), -3e-3 * np.sin(3 * t), 0, 0.02 * np.cos(t), 0, -0.01]
        T_sp = rig.T_home @ hk.pose_from_xyzrpy(q)
        twist = dq * rng.uniform(0.5, 1.5)
        T = T_sp @ hk.pose_from_xyzrpy(rng.normal(scale=[2e-5] * 3 + [2e-4] * 3))
        L = hk.inverse_kinematics(rig, T) + rng.normal(scale=5e-6, size=6)
        Ld = rng.normal(scale=1e-3, size=6)
        tw = twist + rng.normal(scale=1e-4, size=6)
        w = rng.normal(scale=[100, 100, 400, 5, 5, 2])
        if k == 50:
            T_sp = rig.T_home @ hk.pose_from_xyzrpy([0, 0, 0.2, 0, 0, 0])  # out of stroke
        if k == 60:
            T_sp = T_sp.copy()
            T_sp[0, 0] = 2.0  # not orthonormal
        if k == 70:
            twist = np.r_[0, 0, np.inf, 0, 0, 0]
        if k == 80:
            T_sp = np.full((4, 4), np.nan)
        if k == 90:
            twist = None
        if k == 100:
            T_sp = T_sp[:3]  # wrong shape
        if k == 110:
            twist = list(twist)
        if k == 120:
            L = L.copy()
            L[2] = np.nan
        if k == 130:
            T = None
        if k == 140:
            T = T.copy()
            T[1, 3] = np.inf
        if k == 150:
            T = T @ hk.pose_from_xyzrpy([0.02, 0, 0, 0, 0, 0])  # beyond max_pose_error
        if k == 160:
            w = None
        if k == 170:
            L, Ld = list(L), tuple(Ld)
        if 200 <= k < 220:
            T = T @ hk.pose_from_xyzrpy([0, 0, -2e-3, 0, 0, 0])  # a sudden sag: saturation
        yield T_sp, twist, L, Ld, T, tw, w


@pytest.mark.parametrize('controller', CONTROLLERS)
@pytest.mark.parametrize('seed', [0, 1])
def test_compiled_servo_is_the_reference_formulation(rig, controller, seed):
    params = ServoParams(controller=controller, max_velocity=0.02, max_force=3000.0)
    s, ref = LegServo(rig, params), ReferenceServo(rig, params)
    L0 = hk.inverse_kinematics(rig, rig.T_home)
    _assert_same_command(s.update(L0, np.zeros(6)), ref.update(L0, np.zeros(6)), 'first')
    for k, (T_sp, twist, L, Ld, T, tw, w) in enumerate(_scenario(rig, seed)):
        what = f'{controller} cycle {k}'
        assert s.set_setpoint(T_sp, twist) == ref.set_setpoint(T_sp, twist), what
        _assert_same_command(s.update(L, Ld, T, tw, w), ref.update(L, Ld, T, tw, w), what)
        _assert_same_state(s, ref, what)
    assert s.counters.rejected_setpoints == ref.counters.rejected_setpoints >= 5
    assert s.counters.holds >= (2 if controller == 'siso' else 5)
    assert s.counters.saturated > 0


def test_setpoints_are_copied_when_accepted(rig):
    s = LegServo(rig, ServoParams(controller='siso', ki=0.0))
    T = rig.T_home.copy()
    twist = np.zeros(6)
    assert s.set_setpoint(T, twist) == ''
    T[2, 3] += 0.05  # the caller reuses its arrays: the accepted setpoint must not change
    twist[2] = 1.0
    cmd = s.update(hk.inverse_kinematics(rig, rig.T_home), np.zeros(6))
    np.testing.assert_allclose(cmd.length, hk.inverse_kinematics(rig, rig.T_home))
    np.testing.assert_allclose(cmd.velocity, 0.0, atol=1e-15)


def test_commands_own_their_arrays(rig):
    s = LegServo(rig, ServoParams(controller='decoupled'))
    s.set_setpoint(rig.T_home)
    L = hk.inverse_kinematics(rig, rig.T_home)
    a = s.update(L, np.zeros(6), rig.T_home, np.zeros(6))
    b = s.update(L, np.zeros(6), rig.T_home, np.zeros(6))
    assert not np.shares_memory(a.length, b.length)
    a.length[:] = 0.0  # scribbling on a command leaves the setpoint alone
    np.testing.assert_allclose(s.update(L, np.zeros(6), rig.T_home, np.zeros(6)).length, L)
