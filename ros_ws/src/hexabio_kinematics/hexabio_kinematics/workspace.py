"""The reachable workspace of a rig at its specimen COR, and which limit bounds it.

Motions are offsets of the COR from its home pose, as protocols state them: [x, y, z, rx,
ry, rz], m and rad, X-Y-Z fixed angles in the home COR frame (``T_base_platform = T_home @
T_platform_cor @ pose(offset) @ inv(T_platform_cor)``, hexabio_control.protocol). A pose is
reachable when every limit of both leg sets holds (kinematics.workspace_check_batch: stroke,
base and platform joint angles, distance to singularity) and, on a rig with one, the
redundant leg's stroke and joint angles (from its direction at home) hold too.

``limit_margins`` names every limit and its margin (>= 0 inside); ``dof_ranges`` walks each
DOF out from a base offset until the first limit fails (a fine scan, then bisection, so a
limit that fails and recovers further out is never skipped) and names the binding one;
``slice_grid`` evaluates a 2-D slice for a plot.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from hexabio_kinematics.kinematics import workspace_check_batch
from hexabio_kinematics.rig import Rig
from hexabio_kinematics.transforms import poses_from_xyzrpy, xyzrpy_from_poses

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
LEG_SETS = ('actuator', 'sensing')
# how far a DOF is searched from the base offset (m, rad): beyond any rig of this class
DEFAULT_MAX_TRAVEL = (0.25, 0.25, 0.25) + (math.radians(60.0),) * 3


def platform_poses(rig: Rig, offsets: npt.ArrayLike) -> np.ndarray:
    """Platform poses (N, 4, 4) in base that put the COR at offsets (N, 6), m and rad.

    Parameters
    ----------
    rig : Rig
        The rig.
    offsets : (N, 6) or (6,) array_like
        COR offsets from home [x, y, z, rx, ry, rz], m and rad, in the home COR frame.

    Returns
    -------
    (N, 4, 4) ndarray
        T_base_platform = T_home @ T_platform_cor @ pose(offset) @ inv(T_platform_cor).
    """
    q = np.asarray(offsets, dtype=float).reshape(-1, 6)
    T_home_cor = rig.T_home @ rig.T_platform_cor
    return T_home_cor @ poses_from_xyzrpy(q) @ np.linalg.inv(rig.T_platform_cor)


def cor_offsets(rig: Rig, T_base_platform: npt.ArrayLike) -> np.ndarray:
    """COR offsets (N, 6), m and rad, of platform poses in base: the inverse of platform_poses.

    Parameters
    ----------
    rig : Rig
        The rig.
    T_base_platform : (4, 4) or (N, 4, 4) array_like
        Poses of platform in base.

    Returns
    -------
    (N, 6) ndarray
        COR offsets from home [x, y, z, rx, ry, rz], m and rad, in the home COR frame.
    """
    T = np.asarray(T_base_platform, dtype=float).reshape(-1, 4, 4)
    T_home_cor_inv = np.linalg.inv(rig.T_home @ rig.T_platform_cor)
    return xyzrpy_from_poses(T_home_cor_inv @ T @ rig.T_platform_cor)


def limit_margins(rig: Rig, offsets: npt.ArrayLike) -> dict[str, np.ndarray]:
    """Every limit of the rig with its margin (N,) at COR offsets (N, 6): >= 0 holds.

    Parameters
    ----------
    rig : Rig
        The rig.
    offsets : (N, 6) or (6,) array_like
        COR offsets from home, m and rad (as platform_poses).

    Returns
    -------
    dict of str to (N,) ndarray
        Margins by name: '<set> leg <i> stroke' (m), '<set> leg <i> base joint' /
        'platform joint' (rad below the limit), '<set> singularity' (max condition number
        less the condition number) for set actuator and sensing; 'redundant leg stroke' /
        'base joint' / 'platform joint' on a rig with a redundant leg.
    """
    T = platform_poses(rig, offsets)
    out: dict[str, np.ndarray] = {}
    for legs in LEG_SETS:
        r = workspace_check_batch(rig, T, legs)
        max_b, max_p = rig.max_joint_angle(legs)
        for i in range(6):
            out[f'{legs} leg {i} stroke'] = r['stroke_margin'][:, i]
            out[f'{legs} leg {i} base joint'] = max_b - r['base_joint_angle'][:, i]
            out[f'{legs} leg {i} platform joint'] = max_p - r['platform_joint_angle'][:, i]
        cond = np.where(np.isfinite(r['condition_number']), r['condition_number'], 1e300)
        out[f'{legs} singularity'] = rig.max_condition_number - cond
    leg = rig.redundant_leg
    if leg is not None:
        d = np.einsum('nij,j->ni', T[:, :3, :3], leg.platform_point) + T[:, :3, 3] \
            - leg.base_point
        L = np.linalg.norm(d, axis=1)
        u = d / L[:, None]
        d0 = rig.T_home[:3, :3] @ leg.platform_point + rig.T_home[:3, 3] - leg.base_point
        u0 = d0 / np.linalg.norm(d0)
        u_plat0 = rig.T_home[:3, :3].T @ u0
        base_angle = np.arccos(np.clip(u @ u0, -1.0, 1.0))
        plat_angle = np.arccos(np.clip(np.einsum('nji,nj->ni', T[:, :3, :3], u) @ u_plat0,
                                       -1.0, 1.0))
        out['redundant leg stroke'] = np.minimum(L - leg.stroke[0], leg.stroke[1] - L)
        out['redundant leg base joint'] = leg.max_joint_angle[0] - base_angle
        out['redundant leg platform joint'] = leg.max_joint_angle[1] - plat_angle
    return out


def _scale(rig: Rig, name: str) -> float:
    """A limit's natural size, to rank violations of mixed units.

    The stroke's length, the joint's limit angle, the condition number limit.
    """
    if name.endswith('singularity'):
        return rig.max_condition_number
    if name.startswith('redundant'):
        leg = rig.redundant_leg
        lo, hi = leg.stroke
        return {'stroke': hi - lo, 'base joint': leg.max_joint_angle[0],
                'platform joint': leg.max_joint_angle[1]}[name.split('leg ')[1]]
    legs = name.split()[0]
    if name.endswith('stroke'):
        lo, hi = rig.stroke(legs)
        return hi - lo
    b, p = rig.max_joint_angle(legs)
    return b if name.endswith('base joint') else p


def reachable(rig: Rig, offsets: npt.ArrayLike) -> np.ndarray:
    """(N,) bool: every limit of limit_margins holds at the COR offsets (N, 6).

    Parameters
    ----------
    rig : Rig
        The rig.
    offsets : (N, 6) or (6,) array_like
        COR offsets from home, m and rad (as platform_poses).

    Returns
    -------
    (N,) ndarray of bool
        True where every margin is >= 0.
    """
    return np.all(np.stack(list(limit_margins(rig, offsets).values())) >= 0.0, axis=0)


def violated(rig: Rig, offset: npt.ArrayLike) -> list[str]:
    """Names of the limits that fail at one COR offset (6,), most violated first.

    Parameters
    ----------
    rig : Rig
        The rig.
    offset : (6,) array_like
        COR offset from home, m and rad (as platform_poses).

    Returns
    -------
    list of str
        limit_margins' names with a margin < 0, ordered by margin relative to each limit's
        size (its stroke length, limit angle or condition number limit).
    """
    m = {k: float(v[0]) / _scale(rig, k)
         for k, v in limit_margins(rig, np.reshape(offset, (1, 6))).items()}
    return sorted((k for k, v in m.items() if v < 0.0), key=lambda k: m[k])


@dataclass(frozen=True)
class Extent:
    """How far one DOF reaches in one direction from a base offset.

    Attributes
    ----------
    travel : float
        Distance to the boundary, m or rad (>= 0).
    binding : tuple of str
        The limits that fail just beyond it (limit_margins' names, most violated first);
        empty when the search reached max_travel without a limit. When the base offset
        itself is out of reach, the limits that fail there.
    base_reachable : bool
        False when the base offset itself is out of reach: then travel is 0.
    """

    travel: float
    binding: tuple[str, ...]
    base_reachable: bool = True


def extent(rig: Rig, axis: int, sign: int, base: npt.ArrayLike | None = None,
           max_travel: float | None = None, scan: int = 400, tol: float = 1e-7) -> Extent:
    """Reach of DOF ``axis`` (0-5) in direction sign (+1/-1) from the base offset (6,).

    The scan samples ``scan`` steps out to max_travel (default DEFAULT_MAX_TRAVEL), then
    bisects between the last reachable and the first unreachable sample to tol (m | rad).

    Parameters
    ----------
    rig : Rig
        The rig.
    axis : int
        The DOF, 0-5 for x, y, z, rx, ry, rz.
    sign : {1, -1}
        The direction.
    base : (6,) array_like, optional
        The base COR offset, m and rad; default home (zeros).
    max_travel : float, optional
        How far to search, m or rad; default DEFAULT_MAX_TRAVEL[axis].
    scan : int
        Scan steps.
    tol : float
        Bisection tolerance, m or rad.

    Returns
    -------
    Extent
        The travel (the last reachable value) and the limits that fail just beyond it.

    Raises
    ------
    ValueError
        When the base offset is not 6 finite values, ``axis`` not 0-5 or ``sign`` not +-1.
    """
    q0 = np.zeros(6) if base is None else np.asarray(base, dtype=float)
    if q0.shape != (6,) or not np.isfinite(q0).all():
        raise ValueError(f'base offset must be 6 finite values, got {base!r}')
    if axis not in range(6) or sign not in (1, -1):
        raise ValueError(f'axis must be 0-5 and sign +1 or -1, got {axis!r}, {sign!r}')
    top = DEFAULT_MAX_TRAVEL[axis] if max_travel is None else float(max_travel)
    if not reachable(rig, q0[None])[0]:
        return Extent(0.0, tuple(violated(rig, q0)), base_reachable=False)
    s = np.linspace(0.0, top, scan + 1)
    Q = np.repeat(q0[None], len(s), axis=0)
    Q[:, axis] += sign * s
    ok = reachable(rig, Q)
    bad = np.flatnonzero(~ok)
    if not len(bad):
        return Extent(top, ())
    lo, hi = s[bad[0] - 1], s[bad[0]]
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        q = q0.copy()
        q[axis] += sign * mid
        if reachable(rig, q[None])[0]:
            lo = mid
        else:
            hi = mid
    q = q0.copy()
    q[axis] += sign * hi
    return Extent(float(lo), tuple(violated(rig, q)))


def dof_ranges(rig: Rig, base: npt.ArrayLike | None = None,
               max_travel: npt.ArrayLike | None = None) -> dict[str, dict]:
    """Reach of every DOF in both directions from a base offset, the other five held there.

    Parameters
    ----------
    rig : Rig
        The rig.
    base : (6,) array_like, optional
        The base COR offset, m and rad; default home.
    max_travel : (6,) array_like, optional
        How far to search per DOF, m and rad; default DEFAULT_MAX_TRAVEL.

    Returns
    -------
    dict of str to dict
        Per DOF name in AXES: {'negative': Extent, 'positive': Extent}.
    """
    top = DEFAULT_MAX_TRAVEL if max_travel is None else tuple(max_travel)
    return {a: {'negative': extent(rig, i, -1, base, top[i]),
                'positive': extent(rig, i, 1, base, top[i])} for i, a in enumerate(AXES)}


def combined_ranges(rig: Rig, moved: tuple[int, ...], held: tuple[int, ...],
                    hold_value: float, max_travel: npt.ArrayLike | None = None
                    ) -> dict[str, dict]:
    """Range of each DOF in ``moved`` while each DOF in ``held`` sits at +-hold_value in turn.

    Per moved DOF and direction, the smallest extent over those base offsets, with the base
    offset where it occurs. E.g. the translation range at +-5 deg tilt: moved (0, 1, 2),
    held (3, 4), hold_value radians(5).

    Parameters
    ----------
    rig : Rig
        The rig.
    moved : tuple of int
        The DOFs whose range is searched, 0-5.
    held : tuple of int
        The DOFs held off home, one at a time, at -hold_value and +hold_value.
    hold_value : float
        m or rad.
    max_travel : (6,) array_like, optional
        How far to search per DOF, m and rad; default DEFAULT_MAX_TRAVEL.

    Returns
    -------
    dict of str to dict
        Per moved DOF name in AXES: 'negative' and 'positive' (the smallest Extent) and
        'negative_at' and 'positive_at' (the base offset where it occurs, list of 6 float).
    """
    top = DEFAULT_MAX_TRAVEL if max_travel is None else tuple(max_travel)
    bases = []
    for j in held:
        for sgn in (-1.0, 1.0):
            q = np.zeros(6)
            q[j] = sgn * hold_value
            bases.append(q)
    out = {}
    for i in moved:
        row = {}
        for name, sign in (('negative', -1), ('positive', 1)):
            worst = None
            for q in bases:
                e = extent(rig, i, sign, q, top[i])
                if worst is None or e.travel < worst[0].travel:
                    worst = (e, q)
            row[name] = worst[0]
            row[f'{name}_at'] = worst[1].tolist()
        out[AXES[i]] = row
    return out


def slice_grid(rig: Rig, axes: tuple[int, int], extent_: tuple[float, float],
               n: int = 121) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """A 2-D slice through home: DOFs axes[0], axes[1] over +-extent_ (m | rad), n x n.

    Parameters
    ----------
    rig : Rig
        The rig.
    axes : (int, int)
        The two DOFs, 0-5.
    extent_ : (float, float)
        Half-widths of the slice along them, m or rad.
    n : int
        Samples along each.

    Returns
    -------
    u, v : (n,) ndarray
        The offsets along axes[0] and axes[1].
    code : (n, n) ndarray of int
        -1 where reachable, else the index in ``names`` of the most violated limit family
        (relative to each limit's size); row j is v[j], column i is u[i].
    names : list of str
        The limit families: actuator legs, sensing legs, redundant leg, singularity.
    """
    u = np.linspace(-extent_[0], extent_[0], n)
    v = np.linspace(-extent_[1], extent_[1], n)
    U, V = np.meshgrid(u, v)
    Q = np.zeros((n * n, 6))
    Q[:, axes[0]], Q[:, axes[1]] = U.ravel(), V.ravel()
    m = limit_margins(rig, Q)
    families = ['actuator legs', 'sensing legs', 'redundant leg', 'singularity']

    def family(name: str) -> int:
        if name.endswith('singularity'):
            return 3
        return 2 if name.startswith('redundant') else (0 if name.startswith('actuator') else 1)
    names = list(m)
    M = np.stack([m[k] / _scale(rig, k) for k in names])  # (limits, n*n), relative
    worst = np.argmin(M, axis=0)
    fam = np.array([family(k) for k in names])[worst]
    code = np.where(M.min(axis=0) >= 0.0, -1, fam).reshape(n, n)
    return u, v, code, families
