"""Rig description: an immutable, validated model of the hexapod loaded from a YAML file.

Like pinocchio's Model, a Rig never changes after loading; functions take it as their first
argument and keep scratch state elsewhere. All values are SI (m, rad, N/m, m/N).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator, ValidationError

from hexabio_core.schema import (
    Finite,
    format_validation,
    Positive,
    read_yaml,
    StrictModel,
    Vec3,
    Vec6,
)
from hexabio_kinematics import _kernels as K
from hexabio_kinematics.kinematics import workspace_check
from hexabio_kinematics.transforms import cross, pose_from_xyzrpy

LegSet = Literal['actuator', 'sensing']

Angle = Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=np.pi / 2)]
Points6 = Annotated[list[Vec3], Field(min_length=6, max_length=6)]


class RigError(ValueError):
    """A rig file is malformed or describes an unusable rig; the message names the field."""


class LegSetSpec(StrictModel):
    """A leg set in a rig file: ``actuator_legs`` or ``sensing_legs``.

    Attributes
    ----------
    base_points : list of 6 [x, y, z]
        Base joint centres, m, in base.
    platform_points : list of 6 [x, y, z]
        Platform joint centres, m, in platform.
    min_length, max_length : float
        Stroke (joint-centre distance), m; max_length must exceed min_length.
    max_base_joint_angle, max_platform_joint_angle : float
        Joint angle limits from the joints' neutral axes, rad, in (0, pi/2].
    axial_stiffness : float or list of 6 float, optional
        Axial stiffness of every leg or of each, N/m (required for the actuator legs).
    """

    base_points: Points6
    platform_points: Points6
    min_length: Positive
    max_length: Positive
    max_base_joint_angle: Angle
    max_platform_joint_angle: Angle
    axial_stiffness: Positive | Annotated[list[Positive], Field(min_length=6, max_length=6)] \
        | None = None

    @model_validator(mode='after')
    def _stroke(self):
        if self.max_length <= self.min_length:
            raise ValueError('max_length must exceed min_length')
        return self


class Matrix6(StrictModel):
    """A 6x6 matrix in a file: its diagonal or all 36 entries (rows), exactly one of them."""

    diagonal: Vec6 | None = None
    matrix: Annotated[list[Vec6], Field(min_length=6, max_length=6)] | None = None

    @model_validator(mode='after')
    def _one_form(self):
        if (self.diagonal is None) == (self.matrix is None):
            raise ValueError('give exactly one of "diagonal" or "matrix"')
        return self

    def array(self) -> np.ndarray:
        """The matrix, (6, 6) ndarray."""
        return np.diag(self.diagonal) if self.diagonal is not None else np.array(self.matrix)


class PathCompliance(StrictModel):
    """A structural part's compliance on the actuator and on the sensing load path.

    Attributes
    ----------
    actuator_path, sensing_path : Matrix6
        Compliances, m/N and rad/(N*m), order [x, y, z, rx, ry, rz].
    """

    actuator_path: Matrix6
    sensing_path: Matrix6


class StructureSpec(StrictModel):
    """The structural compliances of a rig file (see default_rig.yaml for their sources).

    Attributes
    ----------
    platform_assembly : PathCompliance
        Between the platform's leg joints and the specimen mount, referred to the platform
        origin, platform axes.
    supporting_frame : PathCompliance
        Between the specimen reaction mount and the base joints, referred to the home
        platform origin, base axes.
    """

    platform_assembly: PathCompliance
    supporting_frame: PathCompliance


class FramesSpec(StrictModel):
    """The static frames on the platform, each [x, y, z, rx, ry, rz] (m, rad) in platform.

    Attributes
    ----------
    T_platform_load_cell : Vec6
        Pose of load_cell (the load cell's measuring frame) in platform.
    T_platform_cor : Vec6
        Pose of specimen_cor (the specimen centre of rotation) in platform.
    """

    T_platform_load_cell: Vec6
    T_platform_cor: Vec6


class ShockAbsorberSpec(StrictModel):
    """The redundant leg's shock absorber, in series with its ballscrew (thesis Fig 3.6).

    A spring, a viscous damper and a hysteresis band (seal and bushing friction).

    Attributes
    ----------
    stiffness : float
        Spring stiffness, N/m.
    free_length : float
        Eye to eye with the spring unloaded, m.
    damping : float
        Viscous damping, N*s/m (>= 0).
    hysteresis_force : float
        Half the hysteresis band, N (>= 0).
    max_deflection : float
        Deflection from the spring's free length either way, m.
    """

    stiffness: Positive            # N/m
    free_length: Positive          # m, eye to eye with the spring unloaded
    damping: Annotated[float, Field(allow_inf_nan=False, ge=0.0)]  # N*s/m
    hysteresis_force: Annotated[float, Field(allow_inf_nan=False, ge=0.0)]  # N, half band
    max_deflection: Positive       # m, from the spring's free length either way


class LoadCellSpec(StrictModel):
    """The redundant leg's load cell.

    Attributes
    ----------
    full_scale : float
        Full-scale force, N.
    noise_std : float
        Standard deviation of its noise, N (>= 0).
    """

    full_scale: Positive           # N
    noise_std: Annotated[float, Field(allow_inf_nan=False, ge=0.0)]  # N


class TwoMassSpec(StrictModel):
    """The two masses of the redundant leg's mass-spring-damper model.

    Attributes
    ----------
    drive_side : float
        The ballscrew nut and piston side (driven by the screw), kg.
    platform_side : float
        The shock body and load-cell side (on the platform), kg.
    """

    drive_side: Positive           # kg
    platform_side: Positive        # kg


class RedundantLegSpec(StrictModel):
    """The redundant (7th) leg in a rig file.

    Attributes
    ----------
    base_point : [x, y, z]
        Base joint centre A7, m, in base.
    platform_point : [x, y, z]
        Platform joint centre P7, m, in platform.
    min_length, max_length : float
        Stroke (joint-centre distance), m; max_length must exceed min_length.
    max_base_joint_angle, max_platform_joint_angle : float
        Joint angle limits, rad, in (0, pi/2].
    force_limits : [min, max]
        Leg force limits, N, min < max, both within ``load_cell.full_scale``.
    shock_absorber : ShockAbsorberSpec
    load_cell : LoadCellSpec
    masses : TwoMassSpec
    """

    base_point: Vec3               # m, in base
    platform_point: Vec3           # m, in platform
    min_length: Positive
    max_length: Positive
    max_base_joint_angle: Angle
    max_platform_joint_angle: Angle
    force_limits: Annotated[list[Finite], Field(min_length=2, max_length=2)]  # N (min, max)
    shock_absorber: ShockAbsorberSpec
    load_cell: LoadCellSpec
    masses: TwoMassSpec

    @model_validator(mode='after')
    def _ranges(self):
        if self.max_length <= self.min_length:
            raise ValueError('max_length must exceed min_length')
        lo, hi = self.force_limits
        if not lo < hi:
            raise ValueError('force_limits must be (min, max) with min < max')
        if max(abs(lo), abs(hi)) > self.load_cell.full_scale:
            raise ValueError('force_limits exceed load_cell.full_scale')
        return self


@dataclass(frozen=True, eq=False)
class RedundantLeg:
    """The 7th leg, SI: its joints, stroke, force limits, shock absorber, load cell and masses.

    Attributes
    ----------
    base_point : (3,) ndarray
        Base joint centre A7, m, in base.
    platform_point : (3,) ndarray
        Platform joint centre P7, m, in platform.
    stroke : (float, float)
        (min, max) joint-to-joint length, m.
    max_joint_angle : (float, float)
        (base, platform) joint angle limits, rad.
    force_limits : (float, float)
        (min, max) leg force, N; + pushes the platform away from the base, as the other legs.
    spring_stiffness : float
        Shock-absorber spring stiffness, N/m.
    shock_free_length : float
        Shock absorber eye to eye with the spring unloaded, m.
    damping : float
        Shock-absorber viscous damping, N*s/m.
    hysteresis_force : float
        Half the shock absorber's hysteresis band, N.
    max_deflection : float
        Spring deflection from its free length either way, m.
    load_cell_full_scale, load_cell_noise_std : float
        The load cell's full scale and noise standard deviation, N.
    drive_side_mass : float
        Ballscrew nut and piston side (driven by the screw), kg.
    platform_side_mass : float
        Shock body and load-cell side (on the platform), kg.
    """

    base_point: np.ndarray
    platform_point: np.ndarray
    stroke: tuple[float, float]
    max_joint_angle: tuple[float, float]
    force_limits: tuple[float, float]
    spring_stiffness: float
    shock_free_length: float
    damping: float
    hysteresis_force: float
    max_deflection: float
    load_cell_full_scale: float
    load_cell_noise_std: float
    drive_side_mass: float
    platform_side_mass: float

    def joint_geometry(self, R: np.ndarray, p: np.ndarray, v: np.ndarray,
                       w: np.ndarray) -> tuple[float, float, np.ndarray]:
        """The leg's joint-to-joint length, its rate and its direction at a platform state.

        Parameters
        ----------
        R : (3, 3) ndarray
            Platform rotation in base.
        p : (3,) ndarray
            Platform origin in base, m.
        v : (3,) ndarray
            Velocity of the platform origin, m/s, base axes.
        w : (3,) ndarray
            Platform angular velocity, rad/s, base axes.

        Returns
        -------
        L : float
            Length from A7 to P7, m.
        L_dot : float
            dL/dt, m/s.
        u : (3,) ndarray
            Unit direction from A7 to P7, in base.
        """
        r = R @ self.platform_point
        d = p + r - self.base_point
        L = float(np.sqrt(d @ d))
        u = d / L
        return L, float(u @ (v + cross(w, r))), u  # np.cross costs ~45 us a call


def _redundant_leg(spec: RedundantLegSpec | None) -> RedundantLeg | None:
    if spec is None:
        return None
    sa, m = spec.shock_absorber, spec.masses
    return RedundantLeg(
        base_point=_frozen(spec.base_point), platform_point=_frozen(spec.platform_point),
        stroke=(spec.min_length, spec.max_length),
        max_joint_angle=(spec.max_base_joint_angle, spec.max_platform_joint_angle),
        force_limits=(spec.force_limits[0], spec.force_limits[1]),
        spring_stiffness=sa.stiffness, shock_free_length=sa.free_length, damping=sa.damping,
        hysteresis_force=sa.hysteresis_force, max_deflection=sa.max_deflection,
        load_cell_full_scale=spec.load_cell.full_scale,
        load_cell_noise_std=spec.load_cell.noise_std,
        drive_side_mass=m.drive_side, platform_side_mass=m.platform_side)


class RigSpec(StrictModel):
    """A rig file (schema_version 1) as validated; rig_from_dict builds the Rig from it.

    Attributes
    ----------
    name : str
        The rig's name.
    schema_version : 1
        The file format's version.
    actuator_legs, sensing_legs : LegSetSpec
        The two leg sets; the actuator legs' axial_stiffness is required.
    home_pose : Vec6
        Home pose of platform in base, [x, y, z, rx, ry, rz], m and rad (X-Y-Z fixed angles).
    max_condition_number : float
        Limit (> 1) on the scaled Jacobian's condition number (distance to singularity).
    frames : FramesSpec
        load_cell and specimen_cor in platform.
    structure : StructureSpec
        Structural compliances.
    redundant_leg : RedundantLegSpec, optional
        The 7th leg, on a rig with one.
    """

    name: str
    schema_version: Literal[1]
    actuator_legs: LegSetSpec
    sensing_legs: LegSetSpec
    home_pose: Vec6
    max_condition_number: Annotated[float, Field(allow_inf_nan=False, gt=1.0)]
    frames: FramesSpec
    structure: StructureSpec
    redundant_leg: RedundantLegSpec | None = None

    @model_validator(mode='after')
    def _stiffness(self):
        if self.actuator_legs.axial_stiffness is None:
            raise ValueError('actuator_legs.axial_stiffness is required')
        return self


def _frozen(a: npt.ArrayLike) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Rig:
    """Immutable rig description, SI. Arrays are read-only.

    Attributes
    ----------
    name : str
        The rig's name.
    base_points, platform_points : (6, 3) ndarray
        Actuator joint centres, m: A_i in base and P_i in platform.
    sensing_base_points, sensing_platform_points : (6, 3) ndarray
        Sensing joint centres, m: B_i in base and E_i in platform.
    actuator_stroke, sensing_stroke : (float, float)
        (min, max) leg lengths, m.
    actuator_max_joint_angle, sensing_max_joint_angle : (float, float)
        (base, platform) joint angle limits, rad.
    leg_axial_stiffness : (6,) ndarray
        Axial stiffness of each actuator leg, N/m.
    T_home : (4, 4) ndarray
        Home pose of platform in base.
    T_platform_load_cell : (4, 4) ndarray
        Pose of load_cell in platform.
    T_platform_cor : (4, 4) ndarray
        Pose of specimen_cor in platform.
    platform_compliance_actuator, platform_compliance_sensing : (6, 6) ndarray
        The platform assembly's compliance on the actuator and sensing paths, m/N and
        rad/(N*m) (see default_rig.yaml for their reference points).
    frame_compliance_actuator, frame_compliance_sensing : (6, 6) ndarray
        The supporting frame's, likewise.
    max_condition_number : float
        Limit on the scaled Jacobian's condition number (distance to singularity).
    redundant_leg : RedundantLeg or None
        The 7th leg, None on a rig without one.
    actuator_neutral_axes, sensing_neutral_axes : ((6, 3) ndarray, (6, 3) ndarray)
        Unit leg directions at home (base in base, platform in platform), for joint angles.
    actuator_det_sign, sensing_det_sign : float
        Sign of det(J) at home (the assembly mode).
    source : str
        Where the rig came from: its file, or ``rig_from_dict``'s source.
    """

    name: str
    base_points: np.ndarray
    platform_points: np.ndarray
    sensing_base_points: np.ndarray
    sensing_platform_points: np.ndarray
    actuator_stroke: tuple[float, float]
    sensing_stroke: tuple[float, float]
    actuator_max_joint_angle: tuple[float, float]
    sensing_max_joint_angle: tuple[float, float]
    leg_axial_stiffness: np.ndarray
    T_home: np.ndarray
    T_platform_load_cell: np.ndarray
    T_platform_cor: np.ndarray
    platform_compliance_actuator: np.ndarray
    platform_compliance_sensing: np.ndarray
    frame_compliance_actuator: np.ndarray
    frame_compliance_sensing: np.ndarray
    max_condition_number: float
    redundant_leg: RedundantLeg | None
    actuator_neutral_axes: tuple[np.ndarray, np.ndarray]
    sensing_neutral_axes: tuple[np.ndarray, np.ndarray]
    actuator_det_sign: float
    sensing_det_sign: float
    source: str

    def leg_points(self, legs: LegSet = 'actuator') -> tuple[np.ndarray, np.ndarray]:
        """Joint centres of a leg set: base points in base, platform points in platform.

        Parameters
        ----------
        legs : {'actuator', 'sensing'}
            The leg set.

        Returns
        -------
        base_points, platform_points : (6, 3) ndarray
            Joint centres, m.

        Raises
        ------
        ValueError
            When ``legs`` names no leg set.
        """
        if legs == 'actuator':
            return self.base_points, self.platform_points
        if legs == 'sensing':
            return self.sensing_base_points, self.sensing_platform_points
        raise ValueError(f"legs must be 'actuator' or 'sensing', got {legs!r}")

    def stroke(self, legs: LegSet = 'actuator') -> tuple[float, float]:
        """(min, max) leg length of a leg set ('actuator' or 'sensing'), m.

        Raises
        ------
        ValueError
            When ``legs`` names no leg set.
        """
        self.leg_points(legs)
        return self.actuator_stroke if legs == 'actuator' else self.sensing_stroke

    def max_joint_angle(self, legs: LegSet = 'actuator') -> tuple[float, float]:
        """(base, platform) joint angle limits of a leg set ('actuator' or 'sensing'), rad.

        Raises
        ------
        ValueError
            When ``legs`` names no leg set.
        """
        self.leg_points(legs)
        return (self.actuator_max_joint_angle if legs == 'actuator'
                else self.sensing_max_joint_angle)

    @property
    def characteristic_length(self) -> float:
        """Mean platform joint radius of the actuator legs, m (scales angular columns)."""
        return float(np.mean(np.linalg.norm(self.platform_points[:, :2], axis=1)))

    def neutral_axes(self, legs: LegSet = 'actuator') -> tuple[np.ndarray, np.ndarray]:
        """Joint neutral axes (unit leg directions at home): base in base, platform in platform.

        Parameters
        ----------
        legs : {'actuator', 'sensing'}
            The leg set.

        Returns
        -------
        base_axes, platform_axes : (6, 3) ndarray
            The base joints' axes in base and the platform joints' in platform.

        Raises
        ------
        ValueError
            When ``legs`` names no leg set.
        """
        self.leg_points(legs)
        return self.actuator_neutral_axes if legs == 'actuator' else self.sensing_neutral_axes

    def det_sign(self, legs: LegSet = 'actuator') -> float:
        """Sign of det(J) at home: identifies the rig's assembly mode for FK.

        Parameters
        ----------
        legs : {'actuator', 'sensing'}
            The leg set.

        Returns
        -------
        float
            +1.0 or -1.0.

        Raises
        ------
        ValueError
            When ``legs`` names no leg set.
        """
        self.leg_points(legs)
        return self.actuator_det_sign if legs == 'actuator' else self.sensing_det_sign

    def with_cor(self, T_platform_cor: npt.ArrayLike) -> 'Rig':
        """A copy with another specimen centre of rotation.

        Parameters
        ----------
        T_platform_cor : (4, 4) array_like
            Pose of specimen_cor in platform.

        Returns
        -------
        Rig
            This rig with ``T_platform_cor`` replaced.
        """
        return replace(self, T_platform_cor=_frozen(T_platform_cor))


def rig_from_dict(data: Any, source: str = '<dict>') -> Rig:
    """Validate a parsed rig document and build the Rig.

    Parameters
    ----------
    data : Any
        The parsed document (a mapping, as yaml.safe_load returns).
    source : str
        Where it came from, for the error messages and ``Rig.source``.

    Returns
    -------
    Rig
        The validated rig.

    Raises
    ------
    RigError
        Naming the field: not a mapping, a schema error, a compliance that is not
        symmetric positive definite, a home pose unreachable or (near) singular for either
        leg set, or the redundant leg's home length outside its stroke.
    """
    if not isinstance(data, dict):
        raise RigError(f'invalid rig file {source}: top level must be a mapping')
    try:
        spec = RigSpec.model_validate(data)
    except ValidationError as err:
        raise RigError(format_validation(err, f'rig file {source}')) from None
    a, s = spec.actuator_legs, spec.sensing_legs
    k = np.broadcast_to(np.asarray(a.axial_stiffness, dtype=float), (6,))
    compliances = {}
    for name, pc in (('platform_assembly', spec.structure.platform_assembly),
                     ('supporting_frame', spec.structure.supporting_frame)):
        for path in ('actuator_path', 'sensing_path'):
            C = getattr(pc, path).array()
            fname = f'structure.{name}.{path}'
            if not np.allclose(C, C.T, rtol=1e-9, atol=0.0):
                raise RigError(f'invalid rig file {source}:\n  {fname}: must be symmetric')
            if np.linalg.eigvalsh(C).min() <= 0.0:
                raise RigError(f'invalid rig file {source}:\n  {fname}: must be positive '
                               'definite (a compliance has positive eigenvalues)')
            compliances[(name, path)] = _frozen(C)
    T_home = pose_from_xyzrpy(spec.home_pose)
    rig = Rig(
        name=spec.name,
        base_points=_frozen(a.base_points),
        platform_points=_frozen(a.platform_points),
        sensing_base_points=_frozen(s.base_points),
        sensing_platform_points=_frozen(s.platform_points),
        actuator_stroke=(a.min_length, a.max_length),
        sensing_stroke=(s.min_length, s.max_length),
        actuator_max_joint_angle=(a.max_base_joint_angle, a.max_platform_joint_angle),
        sensing_max_joint_angle=(s.max_base_joint_angle, s.max_platform_joint_angle),
        leg_axial_stiffness=_frozen(k),
        T_home=_frozen(T_home),
        T_platform_load_cell=_frozen(pose_from_xyzrpy(spec.frames.T_platform_load_cell)),
        T_platform_cor=_frozen(pose_from_xyzrpy(spec.frames.T_platform_cor)),
        platform_compliance_actuator=compliances[('platform_assembly', 'actuator_path')],
        platform_compliance_sensing=compliances[('platform_assembly', 'sensing_path')],
        frame_compliance_actuator=compliances[('supporting_frame', 'actuator_path')],
        frame_compliance_sensing=compliances[('supporting_frame', 'sensing_path')],
        max_condition_number=spec.max_condition_number,
        redundant_leg=_redundant_leg(spec.redundant_leg),
        actuator_neutral_axes=_neutral_axes(T_home, a.base_points, a.platform_points),
        sensing_neutral_axes=_neutral_axes(T_home, s.base_points, s.platform_points),
        actuator_det_sign=_det_sign(T_home, a.base_points, a.platform_points),
        sensing_det_sign=_det_sign(T_home, s.base_points, s.platform_points),
        source=source,
    )
    _check_home(rig, source)
    r = rig.redundant_leg
    if r is not None:
        L7 = float(np.linalg.norm(T_home[:3, :3] @ r.platform_point + T_home[:3, 3]
                                  - r.base_point))
        if not r.stroke[0] <= L7 <= r.stroke[1]:
            raise RigError(f'invalid rig file {source}:\n  redundant_leg: home length '
                           f'{L7:.4f} m outside [{r.stroke[0]}, {r.stroke[1]}] m')
    return rig


def _neutral_axes(T_home: np.ndarray, base: Any, plat: Any) -> tuple[np.ndarray, np.ndarray]:
    """Unit leg directions at home: in base (base joints) and in platform (platform joints)."""
    R = T_home[:3, :3]
    vec = (R @ np.asarray(plat).T).T + T_home[:3, 3] - np.asarray(base)
    u = vec / np.linalg.norm(vec, axis=1)[:, None]
    return _frozen(u), _frozen((R.T @ u.T).T)


def _det_sign(T_home: np.ndarray, base: Any, plat: Any) -> float:
    return float(np.sign(K.det6(K.jacobian(T_home, np.asarray(base, dtype=float),
                                           np.asarray(plat, dtype=float)))))


def _check_home(rig: Rig, source: str) -> None:
    """Refuse a rig whose home pose is unreachable or (near) singular for either leg set."""
    for legs in ('actuator', 'sensing'):
        report = workspace_check(rig, rig.T_home, legs=legs)
        if not report.ok:
            raise RigError(f'invalid rig file {source}:\n  home_pose: '
                           f'{"; ".join(report.violations)} ({legs} legs)')


def load_rig(path: str | Path) -> Rig:
    """Load and validate a YAML rig file.

    Parameters
    ----------
    path : str or Path
        The rig file.

    Returns
    -------
    Rig
        The validated rig.

    Raises
    ------
    RigError
        When the file cannot be read or is not YAML, or naming the offending field (as
        rig_from_dict).
    """
    path = Path(path)
    return rig_from_dict(read_yaml(path, RigError, 'rig file'), str(path))


def default_rig_path() -> Path:
    """Path of the default rig file shipped with the package (rigs/default_rig.yaml)."""
    return Path(str(resources.files('hexabio_kinematics') / 'rigs' / 'default_rig.yaml'))


def default_rig() -> Rig:
    """The default 20 kN-class rig shipped with the package."""
    return load_rig(default_rig_path())
