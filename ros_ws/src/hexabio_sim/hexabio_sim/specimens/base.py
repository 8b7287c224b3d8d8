"""Specimen models: the wrench a specimen applies to the platform at its centre of rotation.

A specimen acts between the moving specimen mount (on the load cell) and a fixed reaction
mount whose neutral pose is the COR at the rig's home pose, T_base_neutral = T_home @
T_platform_cor. Its deformation is the displacement of the COR from neutral,
delta = [R_n^T (p - p_n); rotvec(R_n^T R)] (m, rad; neutral axes, the same as the COR axes
to first order). Wrenches are [f; m], N and N*m, at the COR in COR axes; twists are the
COR's body twist [v; w], m/s and rad/s, in COR axes.

The simulated rig evaluates a specimen inside its compiled step through the local linear
model of ``Specimen.linearization`` (refreshed once per 1 ms cycle), so any model behind this
interface (issue #5: a nonlinear spine) runs at the physics rate without Python calls.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, model_validator, ValidationError
from scipy.spatial.transform import Rotation

from hexabio_core.schema import format_validation, StrictModel, Vec6
from hexabio_kinematics.rig import Matrix6


class SpecimenError(ValueError):
    """A specimen file is malformed; the message names the field."""


def displacement(T_base_neutral: npt.ArrayLike, T_base_cor: npt.ArrayLike) -> np.ndarray:
    """Deformation coordinates (6,) of the COR pose from neutral: [m; rad], neutral axes.

    T_base_cor may be a stack (N, 4, 4): then (N, 6), one row per pose.

    Parameters
    ----------
    T_base_neutral : (4, 4) array_like
        The neutral COR pose in base (m).
    T_base_cor : (4, 4) or (N, 4, 4) array_like
        The COR pose(s) in base (m).

    Returns
    -------
    (6,) or (N, 6) ndarray
        delta = [R_n^T (p - p_n); rotvec(R_n^T R)], m and rad.
    """
    Tn = np.asarray(T_base_neutral, dtype=float)
    T = np.asarray(T_base_cor, dtype=float)
    Rn = Tn[:3, :3]
    return np.concatenate([(T[..., :3, 3] - Tn[:3, 3]) @ Rn,
                           Rotation.from_matrix(Rn.T @ T[..., :3, :3]).as_rotvec()], axis=-1)


def pose_from_displacement(T_base_neutral: npt.ArrayLike, delta: npt.ArrayLike) -> np.ndarray:
    """Inverse of displacement(): the COR pose (4, 4) at deformation delta (6,).

    Parameters
    ----------
    T_base_neutral : (4, 4) array_like
        The neutral COR pose in base (m).
    delta : (6,) array_like
        The deformation [m; rad], neutral axes.

    Returns
    -------
    (4, 4) ndarray
        T_base_cor, m.
    """
    Tn = np.asarray(T_base_neutral, dtype=float)
    d = np.asarray(delta, dtype=float)
    T = np.eye(4)
    T[:3, :3] = Tn[:3, :3] @ Rotation.from_rotvec(d[3:]).as_matrix()
    T[:3, 3] = Tn[:3, 3] + Tn[:3, :3] @ d[:3]
    return T


class Specimen(ABC):
    """A specimen between the moving mount and the fixed reaction mount.

    Attributes
    ----------
    name : str
        The specimen's name.
    T_base_neutral : (4, 4) ndarray
        The COR pose at which it is undeformed, in base (m).
    """

    name: str
    T_base_neutral: np.ndarray

    @abstractmethod
    def wrench(self, T_base_cor: npt.ArrayLike, twist_cor: npt.ArrayLike) -> np.ndarray:
        """Wrench (6,) the specimen applies to the platform, N and N*m, at the COR, COR axes.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m).
        twist_cor : (6,) array_like
            Its body twist [v; w], m/s and rad/s, COR axes.

        Returns
        -------
        (6,) ndarray
            The wrench [f; m], N and N*m.
        """

    def linearization(self, T_base_cor: npt.ArrayLike,
                      twist_cor: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c (6,), K (6, 6), D (6, 6)) with wrench ~= c - K delta - D twist near this state.

        delta = displacement(T_base_neutral, T). This default takes central differences (24
        wrench evaluations); models with a closed form override it.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m).
        twist_cor : (6,) array_like
            Its body twist [v; w], m/s and rad/s, COR axes.

        Returns
        -------
        c : (6,) ndarray
            N and N*m.
        K : (6, 6) ndarray
            N/m | N/rad | N*m/m | N*m/rad.
        D : (6, 6) ndarray
            Likewise per m/s and rad/s.
        """
        T = np.asarray(T_base_cor, dtype=float)
        V = np.asarray(twist_cor, dtype=float)
        d0 = displacement(self.T_base_neutral, T)
        w0 = self.wrench(T, V)
        K = np.empty((6, 6))
        D = np.empty((6, 6))
        hd, hv = 1e-7, 1e-6  # m | rad, m/s | rad/s
        for j in range(6):
            e = np.zeros(6)
            e[j] = hd
            wp = self.wrench(pose_from_displacement(self.T_base_neutral, d0 + e), V)
            wm = self.wrench(pose_from_displacement(self.T_base_neutral, d0 - e), V)
            K[:, j] = -(wp - wm) / (2 * hd)
            e[j] = hv
            D[:, j] = -(self.wrench(T, V + e) - self.wrench(T, V - e)) / (2 * hv)
        return w0 + K @ d0 + D @ V, K, D

    def advance(self, T_base_cor: npt.ArrayLike, twist_cor: npt.ArrayLike, dt: float) -> None:
        """Move internal states (viscoelastic, hysteresis, damage) on by dt at this state.

        The rig calls it once per cycle. Stateless models: nothing to do.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m).
        twist_cor : (6,) array_like
            Its body twist [v; w], m/s and rad/s, COR axes.
        dt : float
            The step, s.
        """

    def reset(self) -> None:
        """Back to the undeformed, relaxed state (the rig calls it in configure())."""


class LinearSpecimen(Specimen):
    """Linear viscoelastic specimen: wrench = preload_wrench - K delta - D twist.

    Parameters
    ----------
    stiffness : (6, 6) array_like
        K at the COR in specimen_cor axes (SI: N/m, N*m/rad), symmetric positive
        semi-definite.
    damping : (6, 6) array_like
        D at the COR in specimen_cor axes (SI: N*s/m, N*m*s/rad), symmetric positive
        semi-definite.
    preload_wrench : (6,) array_like
        A constant wrench on the platform at the COR, N and N*m (e.g.
        [0, 0, -20000, 0, 0, 0] is a 20 kN axial compression).
    T_base_neutral : (4, 4) array_like
        The COR pose at which it is undeformed, in base (m).
    name : str, optional
        The specimen's name.

    Attributes
    ----------
    name, stiffness, damping, preload_wrench, T_base_neutral
        As given (read-only arrays).

    Raises
    ------
    ValueError
        When an array has the wrong shape or is not finite.
    """

    def __init__(self, stiffness: npt.ArrayLike, damping: npt.ArrayLike,
                 preload_wrench: npt.ArrayLike, T_base_neutral: npt.ArrayLike,
                 name: str = 'linear'):
        self.name = name
        self.stiffness = _frozen(stiffness, (6, 6), 'stiffness')
        self.damping = _frozen(damping, (6, 6), 'damping')
        self.preload_wrench = _frozen(preload_wrench, (6,), 'preload_wrench')
        self.T_base_neutral = _frozen(T_base_neutral, (4, 4), 'T_base_neutral')

    def wrench(self, T_base_cor: npt.ArrayLike, twist_cor: npt.ArrayLike) -> np.ndarray:
        """Wrench (6,) on the platform, N and N*m, at the COR: preload - K delta - D twist.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m).
        twist_cor : (6,) array_like
            Its body twist [v; w], m/s and rad/s, COR axes.

        Returns
        -------
        (6,) ndarray
            The wrench [f; m], N and N*m.
        """
        d = displacement(self.T_base_neutral, T_base_cor)
        return (self.preload_wrench - self.stiffness @ d
                - self.damping @ np.asarray(twist_cor, dtype=float))

    def linearization(self, T_base_cor: npt.ArrayLike,
                      twist_cor: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The model itself, at any state: (preload_wrench, stiffness, damping).

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m); unused.
        twist_cor : (6,) array_like
            Its body twist; unused.

        Returns
        -------
        c : (6,) ndarray
            preload_wrench, N and N*m.
        K : (6, 6) ndarray
            stiffness.
        D : (6, 6) ndarray
            damping.
        """
        return self.preload_wrench, self.stiffness, self.damping


def _frozen(a: npt.ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.array(a, dtype=float)
    if a.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {a.shape}')
    if not np.isfinite(a).all():
        raise ValueError(f'{name} must be finite')
    a.setflags(write=False)
    return a


def no_specimen(rig) -> LinearSpecimen:
    """Nothing mounted: zero wrench.

    Parameters
    ----------
    rig : Rig
        The rig (its home pose and COR give the neutral pose).

    Returns
    -------
    LinearSpecimen
        Named 'none', with zero stiffness, damping and preload.
    """
    return LinearSpecimen(np.zeros((6, 6)), np.zeros((6, 6)), np.zeros(6),
                          rig.T_home @ rig.T_platform_cor, name='none')


# --- specimen files -----------------------------------------------------------------------

class SymmetricPsd6(Matrix6):
    """A specimen's 6x6 stiffness or damping: symmetric and positive semi-definite."""

    @model_validator(mode='after')
    def _symmetric_psd(self):
        if (self.diagonal is None) == (self.matrix is None):
            return self  # Matrix6 reports it
        A = self.array()
        if not np.allclose(A, A.T, rtol=1e-9, atol=0.0):
            raise ValueError('must be symmetric')
        if np.linalg.eigvalsh(A).min() < -1e-12 * max(1.0, np.abs(A).max()):
            raise ValueError('must be positive semi-definite')
        return self


class LinearSpecimenSpec(StrictModel):
    """A ``linear`` specimen file (LinearSpecimen).

    Attributes
    ----------
    schema_version : 1
        The file's schema version.
    name : str
        The specimen's name.
    model : 'linear'
        The model.
    stiffness : SymmetricPsd6
        K at the COR, specimen_cor axes, N/m and N*m/rad.
    damping : SymmetricPsd6
        D at the COR, specimen_cor axes, N*s/m and N*m*s/rad.
    preload_wrench : [fx, fy, fz, mx, my, mz]
        The constant wrench on the platform at the COR, N and N*m.
    """

    schema_version: Literal[1]
    name: str
    model: Literal['linear']
    stiffness: SymmetricPsd6
    damping: SymmetricPsd6
    preload_wrench: Vec6


def validate_spec(model: type[BaseModel], data: Any, source: str) -> Any:
    """Data validated as a pydantic model; SpecimenError naming the file and the field.

    Parameters
    ----------
    model : type of pydantic.BaseModel
        The schema.
    data : Any
        The parsed document.
    source : str
        Where it came from, for the error message.

    Returns
    -------
    Any
        The validated model.

    Raises
    ------
    SpecimenError
        Naming the file and the field.
    """
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise SpecimenError(format_validation(err, f'specimen file {source}')) from None
