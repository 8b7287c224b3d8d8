"""Position-based force control of the redundant leg through its shock absorber (thesis
ch. 3.4.4, Figs 3.10 and 3.11).

The shock absorber turns position into force: with the platform joint at leg length L7,
a piston at x1 leaves the shock at length s = L7 - x1 and it carries
F = k (s0 - s) - c ds/dt (spring and damper). The shock length that gives the demanded
force F_d while the demand changes at dF_d/dt (so ds/dt = -dF_d/dt / k) is
s_d = s0 - (F_d - c dF_d/dt / k) / k, and the drive is commanded to the piston there,
    x_cmd = L7 - s_d + e_p + e_i,   v_ff = dL7/dt + (dF_d/dt) / k,
moving with the platform (L7 and its rate from the platform's pose and twist); dF_d/dt is
low-passed (the optimiser's demand comes in steps). A PI term on the measured force error
(the leg's load cell) removes what this model does not cover: the hysteresis band, the
screw's backlash and compliance, the piston's weight and inertia:
e_p = kp (F_d - F_m) / k, de_i/dt = ki (F_d - F_m) / k, the integral clamped to
+-max_deflection. Demands outside the leg's force limits are clipped to them.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


@dataclass(frozen=True)
class RedundantForceParams:
    # Gains tuned on the default leg (tests/test_redundant_leg.py: -800 +- 300 N at 0.5 Hz
    # with the platform moving 1 mm): RMS error 7 N; kp >= 0.2 or ki >= 80 set off a
    # stick-slip limit cycle with the hysteresis band.
    kp: float = 0.05    # -: proportional force gain (fraction of the spring's compliance)
    ki: float = 30.0    # 1/s: integral gain (~ the force loop's bandwidth, rad/s)
    rate: float = 1000.0  # Hz
    demand_rate_filter: float = 20.0  # Hz: low-pass of dF_d/dt

    def __post_init__(self):
        for name in ('kp', 'ki', 'rate', 'demand_rate_filter'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0, got {v!r}')
        if self.rate <= 0:
            raise ValueError('rate must be > 0')


class RedundantForceController:
    """One controller per redundant leg (``rig.redundant_leg``)."""

    def __init__(self, leg, params: RedundantForceParams = RedundantForceParams()):
        self.leg, self.params = leg, params
        self.dt = 1.0 / params.rate
        self.reset()

    def reset(self) -> None:
        self._integral = 0.0
        self._last_demand = None
        self._demand_rate = 0.0

    def update(self, force_demand: float, force_measured: float, L7: float,
               L7_rate: float) -> tuple[float, float]:
        """(x_cmd m, v_ff m/s) for the redundant drive; non-finite inputs raise."""
        for name, v in (('force_demand', force_demand), ('force_measured', force_measured),
                        ('L7', L7), ('L7_rate', L7_rate)):
            if not math.isfinite(v):
                raise ValueError(f'{name} = {v!r} is not finite')
        leg, p = self.leg, self.params
        lo, hi = leg.force_limits
        F_d = min(max(force_demand, lo), hi)
        k = leg.spring_stiffness
        e = (F_d - force_measured) / k
        lim = leg.max_deflection
        self._integral = min(max(self._integral + p.ki * self.dt * e, -lim), lim)
        if self._last_demand is not None:
            a = 1.0 - math.exp(-2 * math.pi * p.demand_rate_filter * self.dt)
            self._demand_rate += a * ((F_d - self._last_demand) / self.dt - self._demand_rate)
        self._last_demand = F_d
        dF = self._demand_rate
        s_d = leg.shock_free_length - (F_d - leg.damping * dF / k) / k
        x_cmd = L7 - s_d + p.kp * e + self._integral
        return x_cmd, L7_rate + dF / k


def leg_length_and_rate(leg, T_base_platform: np.ndarray, twist: np.ndarray) -> tuple[float,
                                                                                    float]:
    """The redundant leg's joint-to-joint length (m) and its rate (m/s) from the platform
    pose and twist ([v of the platform origin; w], base axes)."""
    R, p = T_base_platform[:3, :3], T_base_platform[:3, 3]
    r = R @ leg.platform_point
    d = p + r - leg.base_point
    L = float(np.sqrt(d @ d))
    v = twist[:3] + np.cross(twist[3:], r)
    return L, float(d @ v) / L
