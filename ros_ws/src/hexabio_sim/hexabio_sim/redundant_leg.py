"""The redundant (7th) leg's mass-spring-damper model (thesis Fig 3.10), compiled.

Along the leg axis, from the base: the drive sets the ballscrew nut's position x_m through
a velocity loop (first order at the drive's velocity-loop bandwidth, tracking
v_ff + kp (x_cmd - x_m)); the nut moves the drive-side mass m1 (piston, spring seat) at
x1 through the screw's backlash (a dead zone of +-hb with the screw-and-bearing contact
stiffness beyond it); the shock absorber between m1 and the platform joint carries
    F_shock = k (s0 - s) - c ds/dt - F_h tanh((ds/dt) / v_h),   s = L7 - x1,
a spring (free length s0), a viscous damper and a hysteresis band of +-F_h (seal and
bushing friction, smoothed over v_h), + when it pushes the platform away. The platform
side (shock body, load cell) moves with the platform joint: L7 and its rate come from the
platform's motion, and the leg's force on the platform is F_shock (its mass is lumped
into the platform, as the inverse dynamics does). The load cell measures F_shock.

State x: [x_m, v_m, x1, v1, F_shock, F_contact] (m, m/s, N); see X_*.
Integration: semi-implicit Euler in substeps (the contact stiffness sets the step: with
2e7 N/m on 1.5 kg, h * omega = 0.37 at 10 kHz), linearly implicit in the piston's velocity
for the velocity-dependent forces.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model='numpy')

X_M, X_VM, X_1, X_V1, X_F, X_FC = range(6)
X_SIZE = 6
(R_M1, R_K, R_C, R_FH, R_VH, R_S0, R_HB, R_KC, R_TAU, R_KP, R_VMAX, R_GAX,
 R_CC) = range(13)
R_SIZE = 13


@nb.njit(**_JIT)
def _shock(x1, v1, L, Ld, prm):
    s, sd = L - x1, Ld - v1
    return (prm[R_K] * (prm[R_S0] - s) - prm[R_C] * sd
            - prm[R_FH] * math.tanh(sd / prm[R_VH]))


@nb.njit(**_JIT)
def _contact(xm, x1, vm, v1, prm):
    """Screw on piston, + pushes the piston away from the base; 0 inside the backlash."""
    gap = xm - x1
    hb = prm[R_HB]
    if gap > hb:
        return prm[R_KC] * (gap - hb) + prm[R_CC] * (vm - v1)
    if gap < -hb:
        return prm[R_KC] * (gap + hb) + prm[R_CC] * (vm - v1)
    return 0.0


@nb.njit(**_JIT)
def step(n, h, x, prm, L, Ld, x_cmd, v_ff):
    """Advance the leg's state n substeps of h s (compiled).

    The platform joint at length L (m), rate Ld (m/s) (held over the step) and the drive
    command x_cmd (m), v_ff (m/s).

    Parameters
    ----------
    n : int
        Number of substeps.
    h : float
        Substep, s.
    x : (X_SIZE,) ndarray
        The state [x_m, v_m, x1, v1, F_shock, F_contact] (m, m/s, N; X_*), advanced in
        place.
    prm : (R_SIZE,) ndarray
        The model's parameters (R_*).
    L : float
        The platform joint's length along the leg, m, at the step's start.
    Ld : float
        Its rate, m/s.
    x_cmd : float
        The drive's commanded nut position, m.
    v_ff : float
        The drive's velocity feed-forward, m/s.
    """
    for _ in range(n):
        v_ref = v_ff + prm[R_KP] * (x_cmd - x[X_M])
        v_ref = min(prm[R_VMAX], max(-prm[R_VMAX], v_ref))
        x[X_VM] += h * (v_ref - x[X_VM]) / prm[R_TAU]  # the drive's velocity loop
        x[X_M] += h * x[X_VM]
        fc = _contact(x[X_M], x[X_1], x[X_VM], x[X_V1], prm)
        fs = _shock(x[X_1], x[X_V1], L, Ld, prm)
        # linearly implicit in v1: the velocity-dependent forces (contact damping, the
        # damper, the hysteresis band's steep tanh) act like a damping D far too stiff for
        # an explicit step on the light piston
        th = math.tanh((Ld - x[X_V1]) / prm[R_VH])
        D = prm[R_C] + prm[R_FH] * (1.0 - th * th) / prm[R_VH]
        if fc != 0.0:
            D += prm[R_CC]
        x[X_V1] += h * (fc - fs + prm[R_M1] * prm[R_GAX]) / (prm[R_M1] + h * D)
        x[X_1] += h * x[X_V1]
        x[X_F], x[X_FC] = fs, fc
        L += h * Ld


class RedundantLegModel:
    """One redundant leg from the rig file (``rig.redundant_leg``).

    Its drive is like the actuator legs' (velocity-loop bandwidth, position gain, speed
    limit, half backlash from the sim parameters).

    Parameters
    ----------
    leg : RedundantLeg
        The rig file's leg (hexabio_kinematics.rig.RedundantLeg): masses, spring, damper,
        hysteresis band.
    velocity_bandwidth : float, optional
        The drive's velocity-loop bandwidth, Hz.
    position_gain : float, optional
        The drive's position gain kp, 1/s.
    max_velocity : float, optional
        The drive's speed limit, m/s.
    half_backlash : float, optional
        Half the screw's backlash hb, m.
    contact_stiffness : float, optional
        The screw-and-bearing contact stiffness beyond the backlash, N/m.
    hysteresis_velocity : float, optional
        v_h, the rate the hysteresis band is smoothed over, m/s.
    gravity_axial : float, optional
        Gravity along the leg axis, m/s^2.
    rate : float, optional
        Substeps per second, Hz (the contact stiffness sets the step).

    Attributes
    ----------
    leg
        As given.
    prm : (R_SIZE,) ndarray
        The model's parameters (R_*).
    rate : float
        Substeps per second, Hz.
    x : (X_SIZE,) ndarray
        The state [x_m, v_m, x1, v1, F_shock, F_contact] (m, m/s, N; X_*).
    """

    def __init__(self, leg, velocity_bandwidth: float = 150.0, position_gain: float = 200.0,
                 max_velocity: float = 0.05, half_backlash: float = 1e-5,
                 contact_stiffness: float = 2e7, hysteresis_velocity: float = 1e-3,
                 gravity_axial: float = -9.81, rate: float = 10000.0):
        self.leg = leg
        prm = np.zeros(R_SIZE)
        prm[R_M1] = leg.drive_side_mass
        prm[R_K], prm[R_C], prm[R_FH] = leg.spring_stiffness, leg.damping, leg.hysteresis_force
        prm[R_VH] = hysteresis_velocity
        prm[R_S0] = leg.shock_free_length
        prm[R_HB], prm[R_KC] = half_backlash, contact_stiffness
        prm[R_CC] = 2 * 0.2 * math.sqrt(contact_stiffness * leg.drive_side_mass)  # 20 %
        prm[R_TAU] = 1.0 / (2 * math.pi * velocity_bandwidth)
        prm[R_KP], prm[R_VMAX], prm[R_GAX] = position_gain, max_velocity, gravity_axial
        self.prm = prm
        self.rate = rate
        self.x = np.zeros(X_SIZE)

    def configure(self, L7: float, force: float = 0.0) -> None:
        """Put the leg at rest at joint length L7 with the shock carrying ``force``.

        The piston where the spring needs it, the nut in contact on the loaded side.

        Parameters
        ----------
        L7 : float
            The joint-to-joint length, m.
        force : float, optional
            The shock's force, N (+ pushes).
        """
        p = self.prm
        x1 = L7 - (p[R_S0] - force / p[R_K])
        fc = force - p[R_M1] * p[R_GAX]  # the screw carries the shock force and m1's weight
        xm = x1 + (np.sign(fc) * p[R_HB] + fc / p[R_KC])
        self.x[:] = (xm, 0.0, x1, 0.0, force, fc)

    def step(self, dt: float, L7: float, L7_rate: float, x_cmd: float, v_ff: float) -> None:
        """Advance the leg by dt in substeps of about 1 / rate.

        Parameters
        ----------
        dt : float
            The step, s.
        L7 : float
            The joint-to-joint length at the step's start, m.
        L7_rate : float
            Its rate, m/s (held over the step).
        x_cmd : float
            The drive's commanded nut position, m.
        v_ff : float
            The drive's velocity feed-forward, m/s.
        """
        n = max(1, round(dt * self.rate))
        step(n, dt / n, self.x, self.prm, L7, L7_rate, x_cmd, v_ff)

    @property
    def force(self) -> float:
        """The leg's force on the platform (what its load cell reads), N."""
        return float(self.x[X_F])

    @property
    def drive_position(self) -> float:
        """The ballscrew nut's position x_m along the leg axis, m."""
        return float(self.x[X_M])

    @property
    def contact_force(self) -> float:
        """The screw's force on the piston, N.

        + pushes the piston away from the base; 0 inside the backlash.
        """
        return float(self.x[X_FC])
