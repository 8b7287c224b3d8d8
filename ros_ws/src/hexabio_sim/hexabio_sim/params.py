"""Simulation parameters: a validated, immutable description loaded from a YAML file.

The shipped defaults are ``config/sim_default.yaml``; every value there says where it comes
from. All values are SI (m, kg, s, N, N*m, Hz for rates and bandwidths).
"""
from __future__ import annotations

from importlib import resources
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin
from pydantic import Field, model_validator, ValidationError

from hexabio_core.hardware import LegLimits
from hexabio_core.schema import (
    format_validation,
    NonNegative,
    Positive,
    PositiveVec3,
    PositiveVec6,
    read_yaml,
    StrictModel,
    Vec3,
)

MIN_PHYSICS_RATE = 5000.0  # Hz: the drive loops and the ~400 Hz leg modes need >= 5 kHz


class SimParamsError(ValueError):
    """A simulation parameter file is malformed; the message names the field."""


class PhysicsParams(StrictModel):
    """The ``physics`` section: the compiled step's integration.

    Attributes
    ----------
    rate : float
        Integration rate, Hz (>= MIN_PHYSICS_RATE).
    gravity : [x, y, z]
        Gravity, m/s^2, in base.
    """

    rate: Annotated[float, Field(allow_inf_nan=False, ge=MIN_PHYSICS_RATE)]  # Hz
    gravity: Vec3  # m/s^2 in base


class PlatformParams(StrictModel):
    """The ``platform`` section: the moving mass.

    Attributes
    ----------
    mass : float
        Platform, load cell and fixture, kg (> 0).
    com : [x, y, z]
        Centre of mass, m, in platform.
    inertia_diagonal : [Ixx, Iyy, Izz]
        Rotational inertia about the COM, platform axes, kg*m^2 (> 0, satisfying the
        triangle inequality).
    """

    mass: Positive                 # kg: platform, load cell and fixture
    com: Vec3                      # m, centre of mass in platform
    inertia_diagonal: PositiveVec3  # kg m^2 about the COM, platform axes

    @model_validator(mode='after')
    def _triangle(self):
        a, b, c = self.inertia_diagonal
        if a + b < c or b + c < a or a + c < b:
            raise ValueError('inertia_diagonal violates the triangle inequality')
        return self


class DriveParams(StrictModel):
    """The ``drive`` section: one actuator leg's ballscrew, motor and servo loops.

    Attributes
    ----------
    ballscrew_lead : float
        m/rev.
    ballscrew_efficiency : float
        Forward efficiency eta, in (0, 1].
    motor_inertia, screw_inertia : float
        kg*m^2.
    motor_peak_torque : float
        N*m.
    coulomb_friction : float
        N at the nut (>= 0).
    viscous_friction : float
        N*s/m at the nut (>= 0).
    backlash : float
        Total, m, in [0, 1e-3].
    leg_damping : float
        N*s/m, axial, while the leg is engaged (>= 0).
    velocity_loop_bandwidth : float
        Hz.
    velocity_integral_time : float
        s.
    position_loop_gain : float
        1/s.
    current_loop_bandwidth : float
        Hz.
    encoder_counts_per_rev : int
        Motor encoder counts per revolution (> 0).
    """

    ballscrew_lead: Positive           # m/rev
    ballscrew_efficiency: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=1.0)]
    motor_inertia: Positive            # kg m^2
    screw_inertia: Positive            # kg m^2
    motor_peak_torque: Positive        # N m
    coulomb_friction: NonNegative      # N at the nut
    viscous_friction: NonNegative      # N s/m at the nut
    backlash: Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=1e-3)]  # m, total
    leg_damping: NonNegative           # N s/m, axial, while the leg is engaged
    velocity_loop_bandwidth: Positive  # Hz
    velocity_integral_time: Positive   # s
    position_loop_gain: Positive       # 1/s
    current_loop_bandwidth: Positive   # Hz
    encoder_counts_per_rev: Annotated[int, Field(gt=0)]

    @property
    def reflected_mass(self) -> float:
        """Motor + screw inertia seen at the nut, kg: J (2 pi / lead)^2."""
        return (self.motor_inertia + self.screw_inertia) * (2 * math.pi / self.ballscrew_lead) ** 2

    @property
    def force_per_torque(self) -> float:
        """Axial nut force per motor torque, N/(N m): 2 pi eta / lead."""
        return 2 * math.pi * self.ballscrew_efficiency / self.ballscrew_lead

    @property
    def peak_force(self) -> float:
        """Axial force at the motor's peak torque, N."""
        return self.motor_peak_torque * self.force_per_torque

    @property
    def encoder_resolution(self) -> float:
        """Nut travel per motor encoder count, m."""
        return self.ballscrew_lead / self.encoder_counts_per_rev


class LimitParams(StrictModel):
    """The ``limits`` section: command limits, the watchdog and the specimen interlock.

    Attributes
    ----------
    max_leg_velocity : float
        m/s.
    max_leg_force : float
        N.
    watchdog_timeout : float
        s.
    specimen_load : [fx, fy, fz, mx, my, mz]
        |wrench| at the specimen COR, specimen_cor axes, N and N*m, beyond which the
        interlock brakes the legs (SimRig).
    """

    max_leg_velocity: Positive  # m/s
    max_leg_force: Positive     # N
    watchdog_timeout: Positive  # s
    # |wrench| at the specimen COR, specimen_cor axes, [fx, fy, fz, mx, my, mz] (N, N*m),
    # beyond which the interlock brakes the legs (SimRig)
    specimen_load: PositiveVec6


class SensingEncoderParams(StrictModel):
    """The ``sensing_encoder`` section: the leg length encoders.

    Attributes
    ----------
    resolution : float
        m per count; 0 = ideal (unquantised), for tests.
    """

    resolution: NonNegative  # m per count; 0 = ideal (unquantised), for tests


class LoadCellParams(StrictModel):
    """The ``load_cell`` section: the 6-axis load cell.

    Attributes
    ----------
    sample_rate : float
        Hz.
    bandwidth : float
        Hz, -3 dB of the Butterworth low-pass (below half the sample_rate).
    filter_order : int
        Order of the low-pass, in [1, 8].
    force_noise_std : float
        N, of the filtered output.
    torque_noise_std : float
        N*m, of the filtered output.
    full_scale : [Fx, Fy, Fz, Tx, Ty, Tz]
        N and N*m: |reading| is clipped here.
    """

    sample_rate: Positive                      # Hz
    bandwidth: Positive                        # Hz, -3 dB of the Butterworth low-pass
    filter_order: Annotated[int, Field(ge=1, le=8)]
    force_noise_std: NonNegative               # N, of the filtered output
    torque_noise_std: NonNegative              # N m, of the filtered output
    full_scale: PositiveVec6                   # N, N m: |reading| is clipped here

    @model_validator(mode='after')
    def _nyquist(self):
        if self.bandwidth >= 0.5 * self.sample_rate:
            raise ValueError('bandwidth must be below half the sample_rate')
        return self


class SimParams(StrictModel):
    """A simulation parameter file (``config/sim_default.yaml``), validated.

    Attributes
    ----------
    schema_version : 1
        The file's schema version.
    physics : PhysicsParams
    platform : PlatformParams
    drive : DriveParams
    limits : LimitParams
    sensing_encoder : SensingEncoderParams
    load_cell : LoadCellParams
    seed : int
        Seed of the simulated noise (>= 0).

    Notes
    -----
    Across sections: drive.current_loop_bandwidth at most physics.rate / 5,
    drive.velocity_loop_bandwidth at most physics.rate / 20, limits.max_leg_force within
    the drive's peak force, load_cell.sample_rate at most physics.rate.
    """

    schema_version: Literal[1]
    physics: PhysicsParams
    platform: PlatformParams
    drive: DriveParams
    limits: LimitParams
    sensing_encoder: SensingEncoderParams
    load_cell: LoadCellParams
    seed: Annotated[int, Field(ge=0)]

    @model_validator(mode='after')
    def _consistent(self):
        rate, d = self.physics.rate, self.drive
        if d.current_loop_bandwidth > 0.2 * rate:
            raise ValueError('drive.current_loop_bandwidth must be at most physics.rate / 5')
        if d.velocity_loop_bandwidth > 0.05 * rate:
            raise ValueError('drive.velocity_loop_bandwidth must be at most physics.rate / 20')
        if self.limits.max_leg_force > d.peak_force:
            raise ValueError(f'limits.max_leg_force exceeds the drive peak force '
                             f'{d.peak_force:.0f} N (motor_peak_torque * 2 pi eta / lead)')
        if self.load_cell.sample_rate > rate:
            raise ValueError('load_cell.sample_rate must not exceed physics.rate')
        return self

    def leg_limits(self) -> LegLimits:
        """The command limits: limits.max_leg_velocity, m/s, and limits.max_leg_force, N."""
        return LegLimits(max_velocity=self.limits.max_leg_velocity,
                         max_force=self.limits.max_leg_force)


def sim_params_from_dict(data: Any, source: str = '<dict>') -> SimParams:
    """Validate a parsed parameter document.

    Parameters
    ----------
    data : Any
        The parsed document (a mapping).
    source : str, optional
        Where it came from, for the messages.

    Returns
    -------
    SimParams
        The parameters.

    Raises
    ------
    SimParamsError
        Naming the field.
    """
    if not isinstance(data, dict):
        raise SimParamsError(f'invalid sim parameter file {source}: top level must be a mapping')
    try:
        return SimParams.model_validate(data)
    except ValidationError as err:
        raise SimParamsError(format_validation(err, f'sim parameter file {source}')) from None


def with_dead_mass(params: SimParams, mass: float,
                   at: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> SimParams:
    """A copy with a dead mass added to the platform.

    The passive preload the thesis compared active preload against.

    Parameters
    ----------
    params : SimParams
        The parameters to copy.
    mass : float
        The dead mass, kg (>= 0), a point.
    at : (3,) tuple of float, optional
        Where, m, in platform.

    Returns
    -------
    SimParams
        The copy, platform.mass, com and inertia_diagonal updated, validated.

    Raises
    ------
    SimParamsError
        When mass is not finite and >= 0 kg, or the copy does not validate.
    """
    if not (math.isfinite(mass) and mass >= 0.0):
        raise SimParamsError(f'dead mass must be >= 0 kg, got {mass!r}')
    p = params.platform
    total = (pin.Inertia(p.mass, np.array(p.com), np.diag(p.inertia_diagonal))
             + pin.Inertia(float(mass), np.array(at, dtype=float), np.zeros((3, 3))))
    data = params.model_dump()
    data['platform'].update(mass=float(total.mass), com=total.lever.tolist(),
                            inertia_diagonal=np.diag(total.inertia).tolist())
    return sim_params_from_dict(data, f'dead mass {mass} kg')


def with_watchdog(params: SimParams, timeout: float) -> SimParams:
    """A copy with limits.watchdog_timeout = timeout (s), validated.

    Parameters
    ----------
    params : SimParams
        The parameters to copy.
    timeout : float
        The watchdog timeout, s.

    Returns
    -------
    SimParams
        The copy.

    Raises
    ------
    SimParamsError
        When the timeout does not validate.
    """
    data = params.model_dump()
    data['limits']['watchdog_timeout'] = timeout
    return sim_params_from_dict(data, 'watchdog_timeout override')


def with_specimen_load_limits(params: SimParams, limits: npt.ArrayLike) -> SimParams:
    """A copy with limits.specimen_load = limits, validated.

    Parameters
    ----------
    params : SimParams
        The parameters to copy.
    limits : array_like
        Six |wrench| limits at the specimen COR, specimen_cor axes, [fx, fy, fz, mx, my, mz],
        N and N*m, each finite and > 0.

    Returns
    -------
    SimParams
        The copy.

    Raises
    ------
    SimParamsError
        Naming limits.specimen_load (and the item) when limits is not six such numbers.
    """
    values = _numbers('limits.specimen_load', limits)
    data = params.model_dump()
    data['limits']['specimen_load'] = values
    return sim_params_from_dict(data, 'specimen_load override')


def specimen_load_limits(specimen: Any) -> np.ndarray | None:
    """The load limits a specimen carries, validated; None when it carries none.

    Its ``load_limits``: six |wrench| limits at the COR, N and N*m, as limits.specimen_load.
    The hook for specimen files with their own limits: no shipped specimen has any yet.
    SimRig's interlock takes the smaller of these and limits.specimen_load, per axis.

    Parameters
    ----------
    specimen : Any
        The specimen.

    Returns
    -------
    (6,) ndarray or None
        The limits [fx, fy, fz, mx, my, mz], N and N*m, read-only.

    Raises
    ------
    SimParamsError
        When they are not six finite numbers > 0.
    """
    limits = getattr(specimen, 'load_limits', None)
    if limits is None:
        return None
    name = f'specimen {getattr(specimen, "name", "?")!r} load_limits'
    values = np.array(_numbers(name, limits))
    if values.shape != (6,) or not (np.isfinite(values).all() and (values > 0.0).all()):
        raise SimParamsError(f'{name} must be six finite numbers > 0 (N, N*m), got '
                             f'{values.tolist()}')
    values.setflags(write=False)
    return values


def _numbers(name: str, values: Any) -> list[float]:
    """Values as a list of floats; SimParamsError naming the field when it is not numbers."""
    try:
        return [float(v) for v in values]
    except (TypeError, ValueError):
        raise SimParamsError(f'{name} must be six numbers (N, N*m), got {values!r}') from None


def default_sim_params_path() -> Path:
    """The shipped parameter file, the package's config/sim_default.yaml."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'sim_default.yaml'))


def load_sim_params(path: str | Path | None = None) -> SimParams:
    """Load and validate a YAML parameter file (default: the shipped sim_default.yaml).

    Parameters
    ----------
    path : str or Path or None, optional
        The file; None: default_sim_params_path().

    Returns
    -------
    SimParams
        The parameters.

    Raises
    ------
    SimParamsError
        When the file cannot be read or is malformed (the message names the field).
    """
    path = default_sim_params_path() if path is None else Path(path)
    data = read_yaml(path, SimParamsError, 'sim parameter file')
    return sim_params_from_dict(data, str(path))
