"""Load capacity at the specimen COR: the largest load per DOF the legs can carry at a pose.

A load is a wrench the platform applies to the specimen at the COR, COR axes (N, N*m), as
the joint load protocols state them: along one DOF, s e_i with s > 0 for the positive
direction (the specimen's wrench on the platform is then w_ext = -s e_i). The six actuator
legs carry it with the moving masses' weight (InverseDynamics.required_wrench: the legs'
wrench on the platform, base axes at the platform origin, is required - w_ext); with the
redundant leg its tension t adds t n (n: the legs' forces per unit redundant force). Four
capacities per DOF and direction, each with the limit that binds it:

- ``legs``: every actuator leg within +-max_leg_force (the drive's force limit), no preload;
- ``backlash_free``: every leg pushing (f >= 0) and at most max_leg_force, no preload
  (beyond it a leg crosses its backlash);
- ``backlash_free_preloaded``: every leg pushing with at least ``margin`` (the preload
  optimiser's) and at most max_leg_force, the redundant leg at the best tension within its
  force limits (a linear programme in (s, t), scipy's HiGHS);
- ``load_cell``: the load the load cell reads within its full scale (its channels at the
  load-cell origin, load-cell axes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import linprog

from hexabio_kinematics.kinematics import jacobian
from hexabio_kinematics.transforms import force_transform
from hexabio_preload.dynamics import InverseDynamics, PayloadParams

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
LOAD_CELL_CHANNELS = ('Fx', 'Fy', 'Fz', 'Tx', 'Ty', 'Tz')
KINDS = ('legs', 'backlash_free', 'backlash_free_preloaded', 'load_cell')


@dataclass(frozen=True)
class Capacity:
    """Largest load in one direction, and what binds it.

    Attributes
    ----------
    load : float
        The largest load s >= 0, N (force DOFs) or N*m (moment DOFs).
    binding : str
        The limit that binds it: '' when none within ``s_max``, or 'infeasible at zero
        load' when even no load breaks the limit.
    """

    load: float
    binding: str


def _ratio_limit(f0: np.ndarray, a: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 names: list[str], s_max: float) -> Capacity:
    """Largest s in [0, s_max] with lo <= f0 + s a <= hi (elementwise)."""
    if np.any(f0 < lo - 1e-9) or np.any(f0 > hi + 1e-9):
        return Capacity(0.0, 'infeasible at zero load')
    best, which = s_max, ''
    for j in range(len(a)):
        if a[j] > 0:
            s = (hi[j] - f0[j]) / a[j]
        elif a[j] < 0:
            s = (lo[j] - f0[j]) / a[j]
        else:
            continue
        if s < best:
            best, which = s, names[j]
    return Capacity(float(max(best, 0.0)), which)


class LoadCapacity:
    """Capacities of one rig (the four kinds of the module docstring).

    Parameters
    ----------
    rig : Rig
        The rig (hexabio_kinematics.rig.Rig); without a redundant leg the
        ``backlash_free_preloaded`` capacity is NaN ('no redundant leg').
    max_leg_force : float
        The drive's force limit of an actuator leg, N (e.g. sim params
        limits.max_leg_force).
    margin : float
        The least push of a preloaded leg, N (the preload optimiser's, PreloadParams).
    load_cell_full_scale : (6,) array_like or None, optional
        The load cell's full scale [Fx, Fy, Fz, Tx, Ty, Tz], N and N*m; None (default): no
        ``load_cell`` capacity.
    payload : PayloadParams, optional
        The moving masses.
    s_max : float, optional
        The largest load searched, N or N*m (default 1e6).

    Attributes
    ----------
    rig, max_leg_force, margin, s_max, payload
        As given.
    full_scale : (6,) ndarray or None
        ``load_cell_full_scale``, N and N*m.
    model : InverseDynamics or None
        The leg-space model, when the rig has a redundant leg.

    Raises
    ------
    ValueError
        Unless max_leg_force is finite and max_leg_force > margin >= 0 N.
    """

    def __init__(self, rig, max_leg_force: float, margin: float,
                 load_cell_full_scale: npt.ArrayLike | None = None,
                 payload: PayloadParams = PayloadParams(), s_max: float = 1e6):
        if not (np.isfinite(max_leg_force) and max_leg_force > margin >= 0.0):
            raise ValueError(f'need max_leg_force > margin >= 0 N, got {max_leg_force!r}, '
                             f'{margin!r}')
        self.rig, self.max_leg_force, self.margin, self.s_max = rig, max_leg_force, margin, s_max
        self.full_scale = (None if load_cell_full_scale is None
                           else np.asarray(load_cell_full_scale, dtype=float))
        self.model = InverseDynamics(rig, payload) if rig.redundant_leg is not None else None
        self.payload = payload

    def _structure(self, T: np.ndarray) -> np.ndarray:
        """(6, 6 or 7): leg forces -> wrench on the platform, base axes, platform origin."""
        if self.model is not None:
            return self.model.structure_matrix(T)
        return jacobian(self.rig, T, 'actuator').T

    def _weight(self, T: np.ndarray) -> np.ndarray:
        """The wrench the legs must apply to hold the moving masses still (base axes)."""
        if self.model is not None:
            return self.model.required_wrench(T)
        p = self.payload
        r = T[:3, :3] @ np.asarray(p.com)
        f = -p.mass * np.asarray(p.gravity)
        return np.concatenate([f, np.cross(r, f)])

    def capacities(self, T_base_platform: npt.ArrayLike) -> dict[str, dict[str, dict]]:
        """Every capacity at one platform pose.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).

        Returns
        -------
        dict
            {axis: {'negative'|'positive': {kind: Capacity}}}, axis in AXES, kind in KINDS
            (``load_cell`` only with a full scale).

        Raises
        ------
        RuntimeError
            When the ``backlash_free_preloaded`` linear programme fails.
        """
        T = np.asarray(T_base_platform, dtype=float)
        S = self._structure(T)
        S6 = S[:, :6]
        T_base_cor = T @ self.rig.T_platform_cor
        # a COR wrench (COR axes) as a wrench at the platform origin, base axes
        T_origin = np.eye(4)
        T_origin[:3, 3] = T[:3, 3]
        X = force_transform(np.linalg.inv(T_origin) @ T_base_cor)
        X_lc = force_transform(np.linalg.inv(self.rig.T_platform_load_cell)
                               @ self.rig.T_platform_cor)
        f0 = np.linalg.solve(S6, self._weight(T))            # legs' forces with no load
        F = self.max_leg_force
        names = [f'actuator leg {i}' for i in range(6)]
        out: dict[str, dict[str, dict]] = {}
        for i, axis in enumerate(AXES):
            out[axis] = {}
            for direction, sign in (('negative', -1.0), ('positive', 1.0)):
                e = np.zeros(6)
                e[i] = sign
                a = np.linalg.solve(S6, X @ e)               # legs' forces per unit load
                row = {
                    'legs': _ratio_limit(f0, a, np.full(6, -F), np.full(6, F), names,
                                         self.s_max),
                    'backlash_free': _ratio_limit(f0, a, np.zeros(6),
                                                  np.full(6, F), names, self.s_max)}
                row['backlash_free_preloaded'] = self._preloaded(S, f0, a)
                if self.full_scale is not None:
                    c = -X_lc @ e                            # the cell reads w_ext
                    row['load_cell'] = _ratio_limit(
                        np.zeros(6), c, -self.full_scale, self.full_scale,
                        [f'load cell {ch}' for ch in LOAD_CELL_CHANNELS], self.s_max)
                out[axis][direction] = row
        return out

    def leg_forces(self, T_base_platform: npt.ArrayLike, loads_cor: npt.ArrayLike) -> np.ndarray:
        """Actuator leg forces that hold the moving masses still under loads at the COR.

        At one platform pose, while the platform applies loads to the specimen at the COR
        (several DOFs at once), no preload.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).
        loads_cor : (N, 6) array_like
            Loads [f; m] the platform applies to the specimen at the COR, COR axes, N and
            N*m (one (6,) load too).

        Returns
        -------
        (N, 6) ndarray
            The six actuator leg forces per load, N (+ = push).
        """
        T = np.asarray(T_base_platform, dtype=float)
        loads = np.atleast_2d(np.asarray(loads_cor, dtype=float))
        T_origin = np.eye(4)
        T_origin[:3, 3] = T[:3, 3]
        X = force_transform(np.linalg.inv(T_origin) @ T @ self.rig.T_platform_cor)
        S6 = self._structure(T)[:, :6]
        f0 = np.linalg.solve(S6, self._weight(T))
        return f0 + np.linalg.solve(S6, X @ loads.T).T

    def load_cell_reading(self, loads_cor: npt.ArrayLike) -> np.ndarray:
        """What the load cell reads while the platform applies loads to the specimen at the COR.

        Parameters
        ----------
        loads_cor : (N, 6) array_like
            Loads [f; m] the platform applies to the specimen at the COR, COR axes, N and
            N*m (one (6,) load too).

        Returns
        -------
        (N, 6) ndarray
            The readings [Fx, Fy, Fz, Tx, Ty, Tz], N and N*m: the specimen's wrench on the
            platform, at the load-cell origin in load-cell axes.
        """
        X_lc = force_transform(np.linalg.inv(self.rig.T_platform_load_cell)
                               @ self.rig.T_platform_cor)
        return -(X_lc @ np.atleast_2d(np.asarray(loads_cor, dtype=float)).T).T

    def _preloaded(self, S: np.ndarray, f0: np.ndarray, a: np.ndarray) -> Capacity:
        """Largest load with the redundant leg at its best tension (a linear programme).

        max s over (s, t): margin <= f0 + s a + t n <= F, t in the redundant leg's force
        limits.
        """
        if self.model is None:
            return Capacity(float('nan'), 'no redundant leg')
        n = np.linalg.solve(S[:, :6], -S[:, 6])             # legs' forces per unit t
        t_lo, t_hi = self.rig.redundant_leg.force_limits
        F, m = self.max_leg_force, self.margin
        A = np.vstack([np.c_[a, n], -np.c_[a, n]])
        b = np.r_[F - f0, f0 - m]
        res = linprog([-1.0, 0.0], A_ub=A, b_ub=b, bounds=[(0.0, self.s_max), (t_lo, t_hi)],
                      method='highs')
        if res.status == 2:
            return Capacity(0.0, 'infeasible at zero load')
        if res.status != 0:
            raise RuntimeError(f'load capacity LP failed: {res.message}')
        s, t = res.x
        if s >= self.s_max * (1 - 1e-9):
            return Capacity(float(s), '')
        # the binding constraints: the legs at a limit, the redundant leg at its limit
        f = f0 + s * a + t * n
        tight = [f'actuator leg {j} {"max" if f[j] > 0.5 * (F + m) else "margin"}'
                 for j in range(6) if min(F - f[j], f[j] - m) < 1e-6 * F]
        if min(t - t_lo, t_hi - t) < 1e-6 * max(abs(t_lo), abs(t_hi)):
            tight.append('redundant leg force limit')
        return Capacity(float(s), ', '.join(tight))
