"""Force control of the redundant leg: RedundantForceController and leg_length_and_rate.

Position-based force control of the redundant leg through its shock absorber (thesis
ch. 3.4.4, Figs 3.10 and 3.11).

The shock absorber turns position into force: with the platform joint at leg length L7,
a piston at x1 leaves the shock at length s = L7 - x1 and it carries
F = k (s0 - s) - c ds/dt (spring and damper). The shock length that gives the demanded
force F_d while the demand changes at dF_d/dt (so ds/dt = -dF_d/dt / k) is
s_d = s0 - (F_d - c dF_d/dt / k) / k, and the drive is commanded to the piston there,
    x_cmd = L7 - s_d + e_p + e_i,   v_ff = dL7/dt + (dF_d/dt) / k,
moving with the platform (L7 and its rate from the platform's pose and twist). The demand
first passes a critically damped second-order low-pass, whose state also gives dF_d/dt
(the optimiser's demand comes in 250 Hz steps and jitters with the load cell's noise; see
RedundantForceParams for what that did unfiltered), and the damper's term is weighted by
``damper_feedforward``. A PI term on the measured force error (the leg's load cell)
removes what this model does not cover: the screw's backlash and compliance, the piston's
weight and inertia: e_p = kp dz(F_d - F_m) / k, de_i/dt = ki dz(F_d - F_m) / k, where dz
is a deadband of the hysteresis band's width (an error inside the band is the band, and
chasing it reverses the piston and flips the band), the integral clamped to
+-max_deflection. Demands outside the leg's force limits are clipped to them.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class RedundantForceParams:
    """Gains, demand filter and deadbands of RedundantForceController (SI).

    The gains are tuned on the default leg (tests/test_redundant_leg.py); the comments on
    the fields give the measurements behind the defaults.

    Attributes
    ----------
    kp : float
        Proportional force gain, - (a fraction of the spring's compliance).
    ki : float
        Integral gain, 1/s (~ the force loop's bandwidth, rad/s).
    rate : float
        Control rate, Hz (> 0).
    demand_filter : float
        Corner of the demand's low-pass, Hz (0: unfiltered).
    damper_feedforward : float
        Weight of the damper's feed-forward c dF_d/dt, -.
    demand_band : float
        The demand is held until it moves more than this from the held value, N.
    error_deadband : float or None
        Force errors inside +-error_deadband drive neither the P nor the I term, N (None:
        the leg's hysteresis_force: errors inside the band are the band, not a wrong
        piston).

    Raises
    ------
    ValueError
        A field is not finite and >= 0, or rate is not > 0.
    """

    # Gains tuned on the default leg (tests/test_redundant_leg.py: -800 +- 300 N at 0.5 Hz
    # with the platform moving 1 mm): kp >= 0.2 or ki >= 80 set off a stick-slip limit
    # cycle with the hysteresis band. RMS error 7 N with the demand unfiltered, 39 N with
    # the filter and deadband below (lag: the -800 +- 300 N demand is followed ~32 ms late).
    kp: float = 0.05    # -: proportional force gain (fraction of the spring's compliance)
    ki: float = 30.0    # 1/s: integral gain (~ the force loop's bandwidth, rad/s)
    rate: float = 1000.0  # Hz
    # Measured at hold and on the spec test (offline, default rig): the optimiser's demand
    # jitters by ~1 N with the load cell's noise, and the soft spring (0.1 N/um) turns each
    # newton into 10 um of piston travel; every reversal of the piston flips the shock's
    # +-60 N hysteresis band. With a 40 Hz demand filter, the damper feed-forward and no
    # deadband the leg's force rippled 60-80 N RMS at 60-140 Hz and shook the platform
    # (z error 0.25 um RMS at hold, 0.04 um without the leg); with the values below 2 N
    # and 0.04 um. The price is lag: the demand is followed ~32 ms late, which the
    # optimiser's backlash margin (600 N) covers.
    demand_filter: float = 10.0        # Hz: corner of the demand's low-pass
    damper_feedforward: float = 0.0    # -: weight of the damper's feed-forward c dF_d/dt
    # N: the demand is held until it moves more than this from the held value (at hold:
    # the leg's force ripple 7 -> 2 N RMS, z error 0.046 -> 0.037 um); the optimiser's
    # 600 N margin covers a demand up to 20 N short
    demand_band: float = 20.0
    # N: force errors inside +-error_deadband drive neither the P nor the I term (None:
    # the leg's hysteresis_force: errors inside the band are the band, not a wrong piston)
    error_deadband: float | None = None

    def __post_init__(self):
        for name in ('kp', 'ki', 'rate', 'demand_filter', 'damper_feedforward',
                     'demand_band', 'error_deadband'):
            v = getattr(self, name)
            if v is None and name == 'error_deadband':
                continue
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {v!r}')
        if self.rate <= 0:
            raise ValueError('rate must be > 0')


class RedundantForceController:
    """One controller per redundant leg (``rig.redundant_leg``).

    Parameters
    ----------
    leg : hexabio_kinematics.rig.RedundantLeg
        The leg: its force limits, shock absorber and stroke.
    params : RedundantForceParams, optional
        Gains and filters (default: the defaults).

    Attributes
    ----------
    leg : hexabio_kinematics.rig.RedundantLeg
        As given.
    params : RedundantForceParams
        As given.
    dt : float
        Control period, s (1 / params.rate).
    deadband : float
        Force-error deadband, N (params.error_deadband, or the leg's hysteresis_force).
    """

    def __init__(self, leg, params: RedundantForceParams = RedundantForceParams()):
        self.leg, self.params = leg, params
        self.dt = 1.0 / params.rate
        self.deadband = (leg.hysteresis_force if params.error_deadband is None
                         else params.error_deadband)
        self.reset()

    def reset(self) -> None:
        """Clear the integral term and the held and filtered demand."""
        self._integral = 0.0
        self._held = None  # the demand inside its band, N
        self._demand = None  # the filtered demand, N, and its rate, N/s
        self._demand_rate = 0.0

    def update(self, force_demand: float, force_measured: float, L7: float,
               L7_rate: float) -> tuple[float, float]:
        """Return the redundant drive's command for a force demand.

        Parameters
        ----------
        force_demand : float
            The demanded leg force, N (clipped to the leg's force limits).
        force_measured : float
            The leg's load cell, N.
        L7 : float
            The leg's joint-to-joint length, m.
        L7_rate : float
            Its rate, m/s.

        Returns
        -------
        x_cmd : float
            Piston position command for the redundant drive, m.
        v_ff : float
            Its velocity feed-forward, m/s.

        Raises
        ------
        ValueError
            An input is not finite.
        """
        for name, v in (('force_demand', force_demand), ('force_measured', force_measured),
                        ('L7', L7), ('L7_rate', L7_rate)):
            if not math.isfinite(v):
                raise ValueError(f'{name} = {v!r} is not finite')
        leg, p = self.leg, self.params
        lo, hi = leg.force_limits
        F_d = min(max(force_demand, lo), hi)
        if self._held is None or abs(F_d - self._held) > p.demand_band:
            self._held = F_d
        F_d = self._held
        if self._demand is None or p.demand_filter == 0.0:  # 0: unfiltered
            self._demand = F_d
        else:  # semi-implicit Euler of y'' = w^2 (u - y) - 2 w y'
            w = 2 * math.pi * p.demand_filter
            self._demand_rate += self.dt * w * (w * (F_d - self._demand)
                                                - 2.0 * self._demand_rate)
            self._demand += self.dt * self._demand_rate
        F_d, dF = self._demand, self._demand_rate
        k = leg.spring_stiffness
        e = F_d - force_measured
        e = (e - math.copysign(min(abs(e), self.deadband), e)) / k
        lim = leg.max_deflection
        self._integral = min(max(self._integral + p.ki * self.dt * e, -lim), lim)
        s_d = leg.shock_free_length - (F_d - p.damper_feedforward * leg.damping * dF / k) / k
        x_cmd = L7 - s_d + p.kp * e + self._integral
        return x_cmd, L7_rate + dF / k


def leg_length_and_rate(leg, T_base_platform: np.ndarray, twist: np.ndarray) -> tuple[float,
                                                                                    float]:
    """The redundant leg's joint-to-joint length and its rate from the platform pose and twist.

    Parameters
    ----------
    leg : hexabio_kinematics.rig.RedundantLeg
        The leg.
    T_base_platform : (4, 4) ndarray
        Platform pose in base, m.
    twist : (6,) ndarray
        Platform twist [v of the platform origin; w], base axes, m/s and rad/s.

    Returns
    -------
    L : float
        Joint-to-joint length, m.
    rate : float
        Its rate, m/s.
    """
    L, rate, _ = leg.joint_geometry(T_base_platform[:3, :3], T_base_platform[:3, 3],
                                    twist[:3], twist[3:])
    return L, rate

