"""Stiffness of the rig at the specimen centre of rotation, collocated vs non-collocated.

Model (thesis ch. 2, kinematic error model + structural compliances): under a wrench at the
specimen, each part of the load path deflects, and the specimen pose error is the sum of
the compliances of the parts the position loop does not see.

- collocated: the loop closes on the actuator encoders, so the actuator legs' axial
  compliance (J^-1 K_leg^-1 J^-T), the platform assembly between the actuator joints and
  the specimen mount, and the supporting frame between the reaction mount and the actuator
  base joints all deflect into the specimen pose;
- non_collocated: the loop closes on the unloaded sensing frame, so only the structure
  between the specimen mounts and the sensing-leg joints counts (the rig's
  ``sensing_path`` compliances).

Compliances add in series; each is moved to the COR with the adjoint, C_cor = X C X^T,
where X maps a small displacement twist of its reference frame to the COR frame. Results
are in the specimen_cor frame: m/N and rad/(N*m), stiffness N/m and N*m/rad.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from hexabio_kinematics.kinematics import jacobian
from hexabio_kinematics.rig import Rig
from hexabio_kinematics.transforms import motion_transform

Design = Literal['collocated', 'non_collocated']
DESIGNS: tuple[Design, ...] = ('collocated', 'non_collocated')


def _to_cor(C: np.ndarray, T_base_ref: np.ndarray, T_base_cor: np.ndarray) -> np.ndarray:
    X = motion_transform(np.linalg.inv(T_base_cor) @ T_base_ref)
    return X @ C @ X.T


def compliance_breakdown(rig: Rig, T_base_platform: npt.ArrayLike) -> dict[str, np.ndarray]:
    """Each part's 6x6 compliance at the specimen COR (specimen_cor axes) at a pose.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.

    Returns
    -------
    dict of str to (6, 6) ndarray
        Compliances in specimen_cor, m/N and rad/(N*m), keyed actuator_legs,
        platform_actuator_path, frame_actuator_path, platform_sensing_path,
        frame_sensing_path.
    """
    T = np.asarray(T_base_platform, dtype=float)
    T_base_cor = T @ rig.T_platform_cor
    # base-aligned frame at the platform origin: the Jacobian's twist reference
    T_origin = np.eye(4)
    T_origin[:3, 3] = T[:3, 3]
    T_home_origin = np.eye(4)
    T_home_origin[:3, 3] = rig.T_home[:3, 3]
    J = jacobian(rig, T, 'actuator')
    Jinv = np.linalg.inv(J)
    C_legs = Jinv @ np.diag(1.0 / rig.leg_axial_stiffness) @ Jinv.T
    return {
        'actuator_legs': _to_cor(C_legs, T_origin, T_base_cor),
        'platform_actuator_path': _to_cor(rig.platform_compliance_actuator, T, T_base_cor),
        'frame_actuator_path': _to_cor(rig.frame_compliance_actuator, T_home_origin,
                                       T_base_cor),
        'platform_sensing_path': _to_cor(rig.platform_compliance_sensing, T, T_base_cor),
        'frame_sensing_path': _to_cor(rig.frame_compliance_sensing, T_home_origin, T_base_cor),
    }


_PARTS = {
    'collocated': ('actuator_legs', 'platform_actuator_path', 'frame_actuator_path'),
    'non_collocated': ('platform_sensing_path', 'frame_sensing_path'),
}


def system_compliance(rig: Rig, T_base_platform: npt.ArrayLike,
                      design: Design = 'non_collocated') -> np.ndarray:
    """6x6 compliance at the specimen COR: pose error twist = C @ wrench (COR frame).

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    design : {'collocated', 'non_collocated'}
        Which parts the position loop does not see (see the module docstring).

    Returns
    -------
    (6, 6) ndarray
        C in specimen_cor, m/N and rad/(N*m): the sum of the design's parts of
        compliance_breakdown.

    Raises
    ------
    ValueError
        When ``design`` is not one of DESIGNS.
    """
    if design not in _PARTS:
        raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")
    parts = compliance_breakdown(rig, T_base_platform)
    return sum(parts[p] for p in _PARTS[design])


def system_stiffness(rig: Rig, T_base_platform: npt.ArrayLike,
                     design: Design = 'non_collocated') -> np.ndarray:
    """6x6 stiffness at the specimen COR (N/m, N*m/rad), specimen_cor axes.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) array_like
        Pose of platform in base.
    design : {'collocated', 'non_collocated'}
        As system_compliance.

    Returns
    -------
    (6, 6) ndarray
        The inverse of system_compliance.

    Raises
    ------
    ValueError
        When ``design`` is not one of DESIGNS.
    """
    return np.linalg.inv(system_compliance(rig, T_base_platform, design))


def axis_stiffness(C: np.ndarray) -> np.ndarray:
    """Directional stiffness per axis, 1 / C_ii: load along one axis, the other five free.

    Parameters
    ----------
    C : (6, 6) ndarray
        A compliance, m/N and rad/(N*m).

    Returns
    -------
    (6,) ndarray
        Stiffness along [x, y, z] (N/m) and about [rx, ry, rz] (N*m/rad).
    """
    return 1.0 / np.diag(C)
