"""Inverse dynamics of the platform, its payload and the seven legs (thesis ch. 3.4.2).

Given the platform pose, twist and acceleration and the external wrench on it (what the
load cell measures from the specimen), ``required_wrench`` gives the wrench the legs must
apply to the platform (Newton-Euler on pinocchio's spatial algebra); ``structure_matrix``
maps the seven leg forces to that wrench, so the leg forces f solve S f = w.

Leg inertia: each leg's moving part (ballscrew nut and piston of an actuator leg, the
platform side of the redundant leg) is lumped at its platform joint and moves with the
platform; the base-side parts (motor, screw, cylinder) only pivot about their base joints
and load the base, not the platform. Their small rotational inertia is neglected (with
~1 kg at 0.4 m and the slow test motions, < 0.1 N at the joints).

Conventions (SI, as elsewhere): twists [v; w] with v of the platform origin platform and w,
both in base axes; accelerations likewise (the classical acceleration of the origin);
wrenches [f; m] in base axes with moments about the platform origin; a leg force is + when
the leg pushes the platform away from the base.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from hexabio_kinematics.rig import Rig
from hexabio_kinematics.transforms import transform_wrench


class PreloadModelError(ValueError):
    """A rig without a redundant leg, or a pose the model cannot use."""


@dataclass(frozen=True)
class PayloadParams:
    """Moving masses: the platform with its payload, and the actuator legs' moving parts.

    Defaults: the simulated rig's platform (sim_default.yaml) and the leg masses below.

    Attributes
    ----------
    mass : float
        Mass of the platform and its payload, kg.
    com : (3,) tuple of float
        Their centre of mass, m, in platform.
    inertia_diagonal : (3,) tuple of float
        Their rotational inertia at the COM (diagonal, platform axes), kg*m^2.
    actuator_leg_moving_mass : float
        Nut, piston and rod end of one actuator leg, lumped at its platform joint, kg:
        1.2 kg (a 32 mm ballscrew nut ~0.6 kg, a 40 mm steel piston tube and rod end
        ~0.6 kg; project choice). The redundant leg's platform-side mass comes from the
        rig file.
    gravity : (3,) tuple of float
        Gravity, m/s^2, in base.

    Raises
    ------
    ValueError
        When a mass is not finite and >= 0 kg, com, inertia_diagonal or gravity is not 3
        finite numbers, or an inertia_diagonal entry is < 0.
    """

    mass: float = 50.0                                        # kg
    com: tuple[float, float, float] = (0.0, 0.0, 0.02)        # m, in platform
    inertia_diagonal: tuple[float, float, float] = (1.14, 1.14, 2.25)  # kg m^2 at the COM
    actuator_leg_moving_mass: float = 1.2                     # kg
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)   # m/s^2, in base

    def __post_init__(self):
        for name in ('mass', 'actuator_leg_moving_mass'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f'{name} must be a finite mass >= 0 kg, got {v!r}')
        for name in ('com', 'inertia_diagonal', 'gravity'):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise ValueError(f'{name} must be 3 finite numbers, got {getattr(self, name)!r}')
        if min(self.inertia_diagonal) < 0.0:
            raise ValueError('inertia_diagonal must be >= 0')


class InverseDynamics:
    """Leg-space model of one rig (with its redundant leg) and payload.

    Parameters
    ----------
    rig : Rig
        The rig, with a redundant leg.
    payload : PayloadParams, optional
        The moving masses.

    Attributes
    ----------
    rig, payload
        As given.
    base_points : (7, 3) ndarray
        The legs' base joints (six actuator legs, then the redundant leg), m, in base.
    platform_points : (7, 3) ndarray
        Their platform joints, m, in platform.
    inertia : pinocchio.Inertia
        The body, in platform: platform + payload + the legs' moving parts at their joints
        (the redundant leg's platform-side mass from the rig file).
    gravity : (3,) ndarray
        Gravity, m/s^2, in base.

    Raises
    ------
    PreloadModelError
        When the rig has no redundant_leg.
    """

    def __init__(self, rig: Rig, payload: PayloadParams = PayloadParams()):
        if rig.redundant_leg is None:
            raise PreloadModelError(f'rig {rig.name!r} has no redundant_leg')
        self.rig, self.payload = rig, payload
        r = rig.redundant_leg
        self.base_points = np.vstack([rig.base_points, r.base_point])        # (7, 3) base
        self.platform_points = np.vstack([rig.platform_points, r.platform_point])  # platform
        # the body: platform + payload + the legs' moving parts at their joints
        inertia = pin.Inertia(payload.mass, np.array(payload.com),
                              np.diag(payload.inertia_diagonal))
        for k, p in enumerate(self.platform_points):
            m = r.platform_side_mass if k == 6 else payload.actuator_leg_moving_mass
            inertia = inertia + pin.Inertia(m, p.copy(), np.zeros((3, 3)))
        self.inertia = inertia
        self.gravity = np.array(payload.gravity, dtype=float)

    @property
    def moving_mass(self) -> float:
        """The body's mass, kg: platform, payload and the legs' moving parts."""
        return float(self.inertia.mass)

    def structure_matrix(self, T_base_platform: npt.ArrayLike) -> np.ndarray:
        """The structure matrix S that maps the seven leg forces to their wrench on the platform.

        Column i = [u_i; (R P_i) x u_i], u_i the unit leg direction from its base joint to
        its platform joint, so that S f is the legs' wrench on the platform (base axes,
        about the platform origin).

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).

        Returns
        -------
        (6, 7) ndarray
            S: a leg force, N, to a wrench [f; m], N and N*m.

        Raises
        ------
        PreloadModelError
            When a leg has zero length.
        """
        T = np.asarray(T_base_platform, dtype=float)
        R, p = T[:3, :3], T[:3, 3]
        r = self.platform_points @ R.T                  # (7, 3) P_i - origin, base axes
        d = r + p - self.base_points
        L = np.linalg.norm(d, axis=1)
        if not np.all(L > 0.0):
            raise PreloadModelError('a leg has zero length')
        u = d / L[:, None]
        S = np.empty((6, 7))
        S[:3] = u.T
        S[3:] = np.cross(r, u).T
        return S

    def leg_lengths(self, T_base_platform: npt.ArrayLike) -> np.ndarray:
        """The seven legs' lengths, base joint to platform joint.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).

        Returns
        -------
        (7,) ndarray
            The lengths, m (six actuator legs, then the redundant leg).
        """
        T = np.asarray(T_base_platform, dtype=float)
        return np.linalg.norm(self.platform_points @ T[:3, :3].T + T[:3, 3]
                              - self.base_points, axis=1)

    def required_wrench(self, T_base_platform: npt.ArrayLike,
                        twist: npt.ArrayLike = (0, 0, 0, 0, 0, 0),
                        accel: npt.ArrayLike = (0, 0, 0, 0, 0, 0),
                        wrench_external: npt.ArrayLike = (0, 0, 0, 0, 0, 0)) -> np.ndarray:
        """The wrench the legs must apply for the motion, under gravity and the external wrench.

        Newton-Euler on pinocchio's spatial algebra.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).
        twist : (6,) array_like, optional
            [v; w]: v of the platform origin, m/s, and w, rad/s, both in base axes
            (default 0).
        accel : (6,) array_like, optional
            The classical acceleration of the platform origin, m/s^2, and the angular
            acceleration, rad/s^2, both in base axes (default 0).
        wrench_external : (6,) array_like, optional
            The external wrench [f; m] on the platform (what the load cell measures from
            the specimen), N and N*m, base axes, about the platform origin (default 0).

        Returns
        -------
        (6,) ndarray
            The wrench [f; m] the legs must apply, N and N*m, base axes, about the platform
            origin.
        """
        T = np.asarray(T_base_platform, dtype=float)
        R = T[:3, :3]
        tw, ac = np.asarray(twist, dtype=float), np.asarray(accel, dtype=float)
        v_b, w_b = R.T @ tw[:3], R.T @ tw[3:]
        # body spatial acceleration from the classical one, gravity as an upward
        # acceleration of the frame (pinocchio's convention: a_classical = a + w x v)
        a_lin = R.T @ (ac[:3] - self.gravity) - np.cross(w_b, v_b)
        V = pin.Motion(v_b, w_b)
        A = pin.Motion(a_lin, R.T @ ac[3:])
        f_b = self.inertia * A + V.cross(self.inertia * V)   # Newton-Euler, body frame
        f_base = np.concatenate((R @ f_b.linear, R @ f_b.angular))
        return f_base - np.asarray(wrench_external, dtype=float)


def platform_wrench_from_load_cell(rig: Rig, T_base_platform: npt.ArrayLike,
                                   wrench_load_cell: npt.ArrayLike) -> np.ndarray:
    """The specimen's wrench on the platform, measured by the load cell, in base axes.

    In base axes about the platform origin: the external wrench of required_wrench.

    Parameters
    ----------
    rig : Rig
        The rig (its T_platform_load_cell).
    T_base_platform : (4, 4) array_like
        T_base_platform, the platform's pose in base (m).
    wrench_load_cell : (6,) array_like
        The load cell's reading [f; m], N and N*m, in its frame (load_cell).

    Returns
    -------
    (6,) ndarray
        The wrench [f; m], N and N*m, base axes, about the platform origin.
    """
    T = np.asarray(T_base_platform, dtype=float)
    T_a_lc = T @ np.asarray(rig.T_platform_load_cell)
    T_a_lc[:3, 3] -= T[:3, 3]
    return transform_wrench(T_a_lc, wrench_load_cell)
