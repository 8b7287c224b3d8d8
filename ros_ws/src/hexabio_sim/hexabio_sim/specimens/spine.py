"""Nonlinear 6-DOF functional spinal unit (FSU) specimen, and random specimens.

Coordinates: delta = displacement(T_base_neutral, T_base_cor) (specimen.py), [m; rad] at the
COR in COR axes, order [x, y, z, rx, ry, rz] (REP 103 on the specimen: x anterior, y left,
z cranial; rx lateral bending, ry flexion(+)/extension(-), rz axial rotation). The load
*applied to the specimen* is the negative of the wrench it applies to the platform.

Model. Coupling first: the elastic coordinates are y = C delta, C = I plus the coupling
terms (y_a += coefficient * delta_b: a moment about a then also moves b, the coupled motion
of lateral bending and axial rotation). Per elastic coordinate y_i, the restoring load

    G_i = m * f_i(y_i)                    elastic, neutral + elastic zone (Fig 4.1)
        + km_i (y_i - q_i)                viscoelastic branch: dq/dt = (y - q) / tau
        + h_i,  h = kh (y - z) clipped to +-fh   hysteresis (spring and slider)
        + d_i dy_i/dt                     viscous

with f(u) = knz u + kez (s + s^2 / (2 xs)), s ~ max(0, |u| - nz) smoothed over the
transition width (per direction: nz, kez and xs differ for negative and positive u), and
m = 1 + gain (1 - exp(-Fc / scale)) the stiffening by the axial compression Fc = max(0,
-f_z) (for the axes that have it; Gardner-Morse & Stokes 2004). The wrench on the platform
is -C^T G (plus the file's constant preload_wrench). An axis whose elastic load, m * f_i
with the compression stiffening (f_i on z and on axes without it), exceeds its failure_load
fails: its elastic stiffness drops to failure_residual for good.

Optional poro-viscoelastic axial branch (``poroelastic``; absent: none, the model above
unchanged). The disc's slow creep is fluid flowing out of it under load and back in at rest
(O'Connell et al. 2011 J Mech Behav Biomed Mater 4:933: a "fast" nucleus/endplate and a
"slow" annulus response, recovery 3-4x slower than creep; van der Veen et al. 2013 J
Biomech 46(12): time constants of hours). It is a chain of Kelvin elements in series with
the axial elastic element: that element sees y_z - W, W = sum_j w_j, and each branch

    dw_j/dt = (c_j F - w_j) / tau_j,   tau_j = tau_out_j while w_j falls, tau_in_j else

with F = f_z(y_z - W) the element's load (N, - in compression) and c_j its compliance
(m/N). Under a constant load the segment creeps by c_j F per branch, with tau_out_j; at
rest it recovers with the longer tau_in_j, so a rest as long as the loading leaves part of
the creep (imbibition is slower than exudation). Cyclic loading ratchets: the creep grows
fast at the peaks and recovers slowly at the troughs.

The rig calls ``linearization`` once per 1 ms cycle (the local c, K, D of the compiled
kernels) and ``advance`` to move the internal states on; ``ideal_response`` runs the
specimen under ideal load control (the ground truth of a trial's range of motion).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator

from hexabio_core.schema import Finite, NonNegative, Positive, StrictModel, Vec6
from hexabio_sim.specimens import _spine_kernel as kern
from hexabio_sim.specimens.base import Specimen, validate_spec

AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
Pair = Annotated[list[Positive], Field(min_length=2, max_length=2)]


class Viscoelastic(StrictModel):
    """An axis's viscoelastic (Maxwell) branch: km (y - q), dq/dt = (y - q) / tau.

    Attributes
    ----------
    stiffness : float
        km, N/m | N*m/rad (>= 0).
    time_constant : float
        tau, s.
    """

    stiffness: NonNegative  # N/m | N*m/rad
    time_constant: Positive  # s


class Hysteresis(StrictModel):
    """An axis's hysteresis (spring and slider): h = kh (y - z) clipped to +-fh.

    Attributes
    ----------
    stiffness : float
        kh, N/m | N*m/rad while the slider sticks (>= 0).
    slip_load : float
        fh, N | N*m (>= 0).
    """

    stiffness: NonNegative  # N/m | N*m/rad while the slider sticks
    slip_load: NonNegative  # N | N*m


class PoroBranch(StrictModel):
    """One fluid-flow creep element of the axial poro-viscoelastic branch.

    Attributes
    ----------
    compliance : float
        c_j, m/N: creep at equilibrium per N of axial load.
    time_constant : float
        tau_out_j, s: while it creeps further (fluid exudation).
    recovery_time_constant : float
        tau_in_j, s: while it recovers (imbibition).
    """

    compliance: Positive              # m/N: creep at equilibrium per N of axial load
    time_constant: Positive           # s: while it creeps further (fluid exudation)
    recovery_time_constant: Positive  # s: while it recovers (imbibition)


class Poroelastic(StrictModel):
    """The axial poro-viscoelastic branch (module docstring).

    Kelvin elements in series with z's elastic element.

    Attributes
    ----------
    branches : list of PoroBranch
        1 to MAX_PORO (the kernel's) elements.
    """

    branches: Annotated[list[PoroBranch], Field(min_length=1, max_length=kern.MAX_PORO)]


class AxisSpec(StrictModel):
    """One elastic coordinate; m and N for x, y, z, rad and N*m for rx, ry, rz.

    Pairs are [negative direction, positive direction].

    Attributes
    ----------
    neutral_zone : [neg, pos]
        NZ extent from neutral (m | rad).
    neutral_stiffness : float
        knz, in the NZ (N/m | N*m/rad).
    elastic_stiffness : [neg, pos]
        kez, at the NZ boundary (N/m | N*m/rad).
    stiffening : [neg, pos]
        xs: the EZ stiffness grows by elastic_stiffness per this (m | rad).
    transition : float
        Width of the NZ/EZ boundary (m | rad).
    damping : float
        d, N*s/m | N*m*s/rad.
    viscoelastic : Viscoelastic
    hysteresis : Hysteresis
    compression_stiffening : bool
        Whether the axial compression stiffens it (default True); ignored on z.
    failure_load : float or None
        N | N*m on the elastic element; None (default): never.
    """

    neutral_zone: Pair             # NZ extent from neutral (m | rad)
    neutral_stiffness: NonNegative  # in the NZ
    elastic_stiffness: Pair        # at the NZ boundary
    stiffening: Pair               # the EZ stiffness grows by elastic_stiffness per this
    transition: Positive           # width of the NZ/EZ boundary
    damping: NonNegative           # N*s/m | N*m*s/rad
    viscoelastic: Viscoelastic
    hysteresis: Hysteresis
    compression_stiffening: bool = True  # ignored on z
    failure_load: Positive | None = None  # N | N*m on the elastic element; None: never


class Axes6(StrictModel):
    """The six elastic coordinates, [x, y, z, rx, ry, rz].

    Attributes
    ----------
    x, y, z, rx, ry, rz : AxisSpec
    """

    x: AxisSpec
    y: AxisSpec
    z: AxisSpec
    rx: AxisSpec
    ry: AxisSpec
    rz: AxisSpec


class Coupling(StrictModel):
    """One coupling term of C: y_axis += coefficient * delta_to (axis and to differ).

    Attributes
    ----------
    axis : str
        One of AXES.
    to : str
        One of AXES, not axis.
    coefficient : float
        unit(axis) / unit(to).
    """

    axis: Literal[AXES]
    to: Literal[AXES]
    coefficient: Finite  # unit(axis) / unit(to): y_axis += coefficient * delta_to

    @model_validator(mode='after')
    def _distinct(self):
        if self.axis == self.to:
            raise ValueError(f'axis and to must differ, both are {self.axis!r}')
        return self


class CompressionStiffening(StrictModel):
    """The stiffening by axial compression: m = 1 + gain (1 - exp(-Fc / scale)).

    Attributes
    ----------
    gain : float
        m - 1 at full effect (>= 0).
    force_scale : float
        scale, N.
    """

    gain: NonNegative     # m - 1 at full effect
    force_scale: Positive  # N


class SpineSpecimenSpec(StrictModel):
    """A ``spine_fsu`` specimen file (SpineSpecimen, module docstring).

    Attributes
    ----------
    schema_version : 1
        The file's schema version.
    name : str
        The specimen's name.
    model : 'spine_fsu'
        The model.
    description : str
        Free text (default '').
    axes : Axes6
        The six elastic coordinates.
    coupling : list of Coupling
        The coupling terms (default none); each (axis, to) pair at most once, and the
        coupling matrix's condition number at most 10.
    compression_stiffening : CompressionStiffening
    failure_residual : float
        Elastic stiffness fraction left on a failed axis, in (0, 1] (default 0.05).
    preload_wrench : [fx, fy, fz, mx, my, mz]
        A constant wrench on the platform at the COR, N and N*m (default 0).
    poroelastic : Poroelastic or None
        None (default): no axial fluid-flow creep.
    """

    schema_version: Literal[1]
    name: str
    model: Literal['spine_fsu']
    description: str = ''
    axes: Axes6
    coupling: list[Coupling] = []
    compression_stiffening: CompressionStiffening
    failure_residual: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    preload_wrench: Vec6 = [0.0] * 6
    poroelastic: Poroelastic | None = None  # None: no axial fluid-flow creep

    @model_validator(mode='after')
    def _coupling(self):
        pairs = [(c.axis, c.to) for c in self.coupling]
        if len(set(pairs)) != len(pairs):
            raise ValueError(f'coupling: an (axis, to) pair appears twice: {pairs}')
        C = coupling_matrix(self.coupling)
        if np.linalg.cond(C) > 10.0:
            raise ValueError(f'coupling: the coupling matrix is nearly singular (condition '
                             f'number {np.linalg.cond(C):.3g} > 10): coefficients too large')
        return self


def coupling_matrix(coupling: list[Coupling]) -> np.ndarray:
    """The coupling matrix C (y = C delta): the identity plus the coupling terms.

    Parameters
    ----------
    coupling : list of Coupling
        The terms.

    Returns
    -------
    (6, 6) ndarray
        C, C[axis, to] = coefficient.
    """
    C = np.eye(6)
    for c in coupling:
        C[AXES.index(c.axis), AXES.index(c.to)] = c.coefficient
    return C


class SpineSpecimen(Specimen):
    """The nonlinear FSU of the module docstring; stateful (call reset() before a trial).

    Parameters
    ----------
    spec : SpineSpecimenSpec
        The validated specimen file.
    T_base_neutral : (4, 4) array_like
        The COR pose at which it is undeformed, in base (m).

    Attributes
    ----------
    spec, name
        The file and its name.
    T_base_neutral : (4, 4) ndarray
        As given, read-only.
    C : (6, 6) ndarray
        The coupling matrix.
    preload_wrench : (6,) ndarray
        The file's constant wrench on the platform at the COR, N and N*m.
    failed_axes : list of str
        The axes (AXES) that failed.
    """

    def __init__(self, spec: SpineSpecimenSpec, T_base_neutral: npt.ArrayLike):
        self.spec = spec
        self.name = spec.name
        self.T_base_neutral = np.array(T_base_neutral, dtype=float)
        self.T_base_neutral.setflags(write=False)
        prm = np.zeros((kern.N_PRM, 6))
        for i, a in enumerate(AXES):
            s: AxisSpec = getattr(spec.axes, a)
            prm[kern.P_KNZ, i] = s.neutral_stiffness
            prm[kern.P_NZ_NEG, i], prm[kern.P_NZ_POS, i] = s.neutral_zone
            prm[kern.P_KEZ_NEG, i], prm[kern.P_KEZ_POS, i] = s.elastic_stiffness
            prm[kern.P_XS_NEG, i], prm[kern.P_XS_POS, i] = s.stiffening
            prm[kern.P_W, i] = s.transition
            prm[kern.P_D, i] = s.damping
            prm[kern.P_KM, i] = s.viscoelastic.stiffness
            prm[kern.P_TAU, i] = s.viscoelastic.time_constant
            prm[kern.P_KH, i] = s.hysteresis.stiffness
            prm[kern.P_FH, i] = s.hysteresis.slip_load
            prm[kern.P_FAIL, i] = np.inf if s.failure_load is None else s.failure_load
            prm[kern.P_STIFFEN, i] = float(s.compression_stiffening and i != kern.AXIAL)
        self._prm = prm
        glob = np.zeros(kern.N_GLOB)
        glob[kern.G_GAIN] = spec.compression_stiffening.gain
        glob[kern.G_SCALE] = spec.compression_stiffening.force_scale
        glob[kern.G_RESIDUAL] = spec.failure_residual
        branches = spec.poroelastic.branches if spec.poroelastic is not None else []
        glob[kern.G_N_PORO] = len(branches)
        for j, b in enumerate(branches):
            at = kern.G_PORO + kern.PORO_WIDTH * j
            glob[at + kern.PORO_COMPLIANCE] = b.compliance
            glob[at + kern.PORO_TAU_OUT] = b.time_constant
            glob[at + kern.PORO_TAU_IN] = b.recovery_time_constant
        self._glob = glob
        self.C = coupling_matrix(spec.coupling)
        self.preload_wrench = np.array(spec.preload_wrench, dtype=float)
        self._delta = np.zeros(6)
        self._c = np.zeros(6)
        self._K = np.zeros((6, 6))
        self._D = np.zeros((6, 6))
        self.reset()

    def reset(self) -> None:
        """Undeformed, relaxed, intact."""
        self._state = np.zeros((kern.N_STATE, 6))
        self.failed_axes: list[str] = []

    @property
    def axial_creep(self) -> float:
        """Creep of the axial poro branch now, m (- = shortened; 0 without the branch)."""
        return float(kern.axial_creep(self._glob, self._state))

    def _deformation(self, T_base_cor) -> np.ndarray:
        kern.deformation(self.T_base_neutral, np.asarray(T_base_cor, dtype=float), self._delta)
        return self._delta

    def linearization(self, T_base_cor: npt.ArrayLike,
                      twist_cor: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The compiled local model: wrench ~= c - K delta - D twist, internal states frozen.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m).
        twist_cor : (6,) array_like
            Its body twist [v; w], m/s and rad/s, COR axes (unused: the model is linear
            in it).

        Returns
        -------
        c : (6,) ndarray
            N and N*m, preload_wrench included.
        K : (6, 6) ndarray
            N/m | N/rad | N*m/m | N*m/rad.
        D : (6, 6) ndarray
            Likewise per m/s and rad/s.
        """
        d = self._deformation(T_base_cor)
        kern.spine_linearize(d, self._prm, self._glob, self.C, self._state,
                             self._c, self._K, self._D)
        return self._c + self.preload_wrench, self._K.copy(), self._D.copy()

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
            The wrench [f; m], N and N*m (the internal states as they are).
        """
        c, K, D = self.linearization(T_base_cor, twist_cor)
        return c - K @ self._delta - D @ np.asarray(twist_cor, dtype=float)

    def advance(self, T_base_cor: npt.ArrayLike, twist_cor: npt.ArrayLike, dt: float) -> None:
        """Move the dashpots, sliders, axial creep and failures on by dt at this state.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The pose of the moving COR in base (m).
        twist_cor : (6,) array_like
            Its body twist; unused.
        dt : float
            The step, s.
        """
        d = self._deformation(T_base_cor)
        if kern.spine_advance(d, float(dt), self._prm, self._glob, self.C, self._state):
            self.failed_axes = [AXES[i] for i in range(6) if self._state[kern.S_FAILED, i]]

    def ideal_response(self, load: npt.ArrayLike, dt: float,
                       fixed: npt.ArrayLike | None = None,
                       fixed_value: npt.ArrayLike | None = None,
                       iterations: int = 3) -> np.ndarray:
        """Deformation of a fresh copy of this specimen under ideal control.

        Load (N, 6) applied to it every dt (N, N*m; the constant preload_wrench counts as
        applied by the platform too), the axes with fixed[i] held at fixed_value (N, 6)
        instead.

        Parameters
        ----------
        load : (N, 6) array_like
            Loads applied to the specimen (the negative of its wrench on the platform), N
            and N*m, one row per step.
        dt : float
            The step, s.
        fixed : (6,) array_like of bool or None, optional
            The axes held in deformation (default none).
        fixed_value : (N, 6) array_like or None, optional
            Their deformation, m and rad (default 0).
        iterations : int, optional
            Linearise-and-solve iterations per step.

        Returns
        -------
        (N, 6) ndarray
            The deformation delta per step, m and rad.
        """
        load = np.ascontiguousarray(load, dtype=float) + self.preload_wrench
        fixed = np.zeros(6, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
        fv = np.zeros_like(load) if fixed_value is None else \
            np.ascontiguousarray(fixed_value, dtype=float)
        state = np.zeros((kern.N_STATE, 6))
        return kern.ideal_load_response(load, fixed, fv, float(dt), self._prm, self._glob,
                                        self.C, state, iterations)

    def elastic_curve(self, axis: int, y: npt.ArrayLike) -> np.ndarray:
        """Elastic load f(y) of one axis, uncoupled and unstiffened (documentation, tests).

        Parameters
        ----------
        axis : int
            The axis, 0-5 (AXES).
        y : array_like
            Elastic coordinates, m or rad.

        Returns
        -------
        ndarray
            f(y), N or N*m, one per y.
        """
        out = np.empty(2)
        vals = []
        for v in np.atleast_1d(np.asarray(y, dtype=float)):
            kern.elastic_axis(self._prm, axis, float(v), out)
            vals.append(out[0])
        return np.array(vals)


def spine_from_spec_dict(rig, data: Any, source: str) -> SpineSpecimen:
    """Build a SpineSpecimen from a parsed ``spine_fsu`` document, at the rig's neutral pose.

    Parameters
    ----------
    rig : Rig
        The rig (its home pose and COR give T_base_neutral).
    data : Any
        The parsed document.
    source : str
        Where it came from, for the error message.

    Returns
    -------
    SpineSpecimen
        The specimen.

    Raises
    ------
    SpecimenError
        The document is malformed; the message names the file and the field.
    """
    return SpineSpecimen(validate_spec(SpineSpecimenSpec, data, source),
                         rig.T_home @ rig.T_platform_cor)


def default_spine_path() -> Path:
    """The shipped spine_fsu specimen file: an ovine lumbar FSU."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'specimen_ovine_lumbar_fsu.yaml'))


def disc_creep_spine_path() -> Path:
    """The default FSU with the axial poro-viscoelastic branch (repetitive loading)."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'spine_fsu_disc_creep.yaml'))


# --- random specimens ---------------------------------------------------------------------

def scale_axis_stiffness(ax: dict, k: float) -> None:
    """Scale every stiffness and damping of one axis document (AxisSpec's dict) by k.

    In place; the relaxation times and the zones' extents stay.

    Parameters
    ----------
    ax : dict
        The axis document.
    k : float
        The factor.
    """
    ax['neutral_stiffness'] *= k
    ax['elastic_stiffness'] = [v * k for v in ax['elastic_stiffness']]
    ax['damping'] *= k
    ax['viscoelastic'] = dict(ax['viscoelastic'], stiffness=ax['viscoelastic']['stiffness'] * k)
    ax['hysteresis'] = dict(ax['hysteresis'], stiffness=ax['hysteresis']['stiffness'] * k)


def random_spine_dict(base: dict, rng: np.random.Generator,
                      stiffness_range: tuple[float, float] = (0.3, 3.0),
                      neutral_zone_range: tuple[float, float] = (0.5, 2.0),
                      coupling: bool | None = None, name: str | None = None) -> dict:
    """A random specimen document from base (a spine_fsu document).

    Per axis one stiffness factor, log-uniform in stiffness_range, scales every stiffness
    and damping of the axis (so relaxation times stay); one NZ factor, log-uniform in
    neutral_zone_range, scales the NZ extents and the transition; coupling kept (True),
    dropped (False) or either at random (None). Failure loads are dropped (robustness runs
    must not break their specimen). The axial poro branches' compliances scale with the
    axial compliance.

    Parameters
    ----------
    base : dict
        A spine_fsu document.
    rng : numpy.random.Generator
        The factors' generator.
    stiffness_range, neutral_zone_range : (float, float), optional
        (lo, hi), 0 < lo <= hi: the factors' ranges.
    coupling : bool or None, optional
        Keep the coupling (True), drop it (False) or either at random (None).
    name : str or None, optional
        The document's name (default: base's name + '-random').

    Returns
    -------
    dict
        The document, its description naming the factors.

    Raises
    ------
    ValueError
        When the ranges are not positive and ordered.
    pydantic.ValidationError
        When base is not a valid spine_fsu document.
    """
    lo, hi = stiffness_range
    nlo, nhi = neutral_zone_range
    if not (0 < lo <= hi and 0 < nlo <= nhi):
        raise ValueError(f'ranges must be positive and ordered, got {stiffness_range}, '
                         f'{neutral_zone_range}')
    # validated and normalised first (YAML 1.1 reads 2.0e4 as a string; pydantic converts)
    doc = SpineSpecimenSpec.model_validate(base).model_dump(mode='json')
    factors = {}
    for a in AXES:
        ax = doc['axes'][a]
        kf = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
        nf = float(np.exp(rng.uniform(np.log(nlo), np.log(nhi))))
        factors[a] = {'stiffness': kf, 'neutral_zone': nf}
        scale_axis_stiffness(ax, kf)
        ax['neutral_zone'] = [v * nf for v in ax['neutral_zone']]
        ax['transition'] = ax['transition'] * nf
        ax.pop('failure_load', None)
    poro = doc.pop('poroelastic', None)
    if poro is not None:  # the creep per N scales with the axial compliance
        kz = factors['z']['stiffness']
        doc['poroelastic'] = {'branches': [dict(b, compliance=b['compliance'] / kz)
                                           for b in poro['branches']]}
    keep = bool(rng.integers(2)) if coupling is None else coupling
    if not keep:
        doc['coupling'] = []
    doc['name'] = name or f'{base["name"]}-random'
    doc['description'] = (f'random specimen from {base["name"]}: factors {factors}, '
                          f'coupling {"on" if keep else "off"}')
    return doc
