"""Proximal tibia specimens, intact and with an impaction-bone-grafted defect (thesis 6.3.1).

``model: tibia_construct`` (``config/specimen_proximal_tibia_ibg.yaml``) describes a proximal
tibia segment as a straight composite beam: segments of circular section (a cortical shell
around a cancellous core, or a hollow diaphysis), from the specimen COR at the centre of the
tibial plateau down to the distal pot, which is fixed. Its linear 6x6 stiffness at the COR
is derived from beam theory, nothing else:

- each section has an axial-bending stiffness about the COR's z axis, ``A3 = int E g g^T dA``
  with ``g = [1, y, -x]`` (so [N, Mx, My] = A3 [strain, curvature_x, curvature_y]; integrated
  exactly over annular sectors, so an off-centre defect shifts the neutral axis and couples
  axial load with bending), a shear stiffness ``k G A`` on each shear axis (k from Cowper
  1966 for a hollow circle, the cortical shell's radius ratio) and a torsional stiffness
  ``sum over rings of J_ring * harmonic mean of G around the ring`` (exact for rings of one
  material; for a ring that is part graft it is Bredt-Batho's closed thin-walled tube, in
  which the soft arc is in series with the rest: an uncontained rim defect opens the shell;
  torsion is taken about the COR's axis: the shift of an asymmetric section's shear centre,
  a second-order coupling of shear with torsion, is neglected);
- the COR's compliance is ``C = int_0^L B(s)^T S(s) B(s) ds`` (the unit-load method): S(s) is
  the section's compliance and B(s) carries the COR wrench to the section at s below the COR
  (Vx = fx, Vy = fy, N = fz, Mx = mx - s fy, My = my + s fx, T = mz); each segment is
  integrated exactly (its integrand is quadratic in s) and K = C^-1.

The treated construct (``graft:``) replaces, over ``depth`` below the plateau and within an
angular ``sector`` of the section, the cancellous core outside ``inner_radius_fraction`` of
its radius by impacted morselised graft; ``uncontained: true`` (a peripheral defect whose
cortical rim is missing, contained by a mesh that carries no load) replaces the shell in
that sector too. Damping is stiffness-proportional (``damping_time``).

Axes are the specimen COR's: x anterior, y left, z proximal (cranial), so rx is
varus-valgus (about the antero-posterior axis), ry flexion-extension and rz internal-external
rotation; a compression of the plateau is a negative z load (as in the shipped compression
test). Units SI (m, Pa, rad); the YAML gives sector angles in degrees (``sector_deg``).

``random_tibia_dict`` draws one specimen of a group: lognormal factors with mean 1 on the bone
moduli (specimen-to-specimen bone quality) and on the graft moduli (impaction quality).
"""
from __future__ import annotations

from importlib import resources
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator

from hexabio_core.schema import StrictModel, Vec6
from hexabio_sim.specimens.base import LinearSpecimen, validate_spec

Positive = Annotated[float, Field(allow_inf_nan=False, gt=0.0)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0.0)]
Fraction = Annotated[float, Field(allow_inf_nan=False, ge=0.0, lt=1.0)]
AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')
STIFFNESS_UNITS = ('N/m', 'N/m', 'N/m', 'N*m/rad', 'N*m/rad', 'N*m/rad')


class MaterialSpec(StrictModel):
    """One bone material's moduli.

    Attributes
    ----------
    modulus : float
        Pa, Young's modulus along the bone (z).
    shear_modulus : float
        Pa, in planes containing z (torsion, transverse shear).
    """

    modulus: Positive        # Pa, Young's modulus along the bone (z)
    shear_modulus: Positive  # Pa, in planes containing z (torsion, transverse shear)


class MaterialsSpec(StrictModel):
    """The bone's two materials.

    Attributes
    ----------
    cortical, cancellous : MaterialSpec
    """

    cortical: MaterialSpec
    cancellous: MaterialSpec


class SegmentSpec(StrictModel):
    """One segment of the beam, of uniform circular section.

    Attributes
    ----------
    name : str
        The segment's name.
    length : float
        m along z.
    outer_diameter : float
        m, of the equivalent circular section.
    cortical_thickness : float
        m, less than half the outer_diameter.
    core : 'cancellous' or 'hollow'
        hollow: the medullary canal (marrow: no stiffness).
    """

    name: str
    length: Positive               # m along z
    outer_diameter: Positive       # m, of the equivalent circular section
    cortical_thickness: Positive   # m
    core: Literal['cancellous', 'hollow']  # hollow: the medullary canal (marrow: no stiffness)

    @model_validator(mode='after')
    def _wall_fits(self):
        if not self.cortical_thickness < 0.5 * self.outer_diameter:
            raise ValueError(f'cortical_thickness: {self.cortical_thickness:g} m must be less '
                             f'than half the outer_diameter ({0.5 * self.outer_diameter:g} m)')
        return self


class GraftSpec(StrictModel):
    """The impaction-bone-grafted defect (module docstring).

    Attributes
    ----------
    modulus, shear_modulus : float
        The graft's moduli, Pa.
    depth : float
        m below the plateau (the COR).
    sector_deg : [a, b]
        deg from +x toward +y, increasing and spanning at most 360 deg.
    inner_radius_fraction : float
        Of the core's radius, in [0, 1): graft outside it.
    uncontained : bool
        The shell's arc in the sector is graft too.
    """

    modulus: Positive
    shear_modulus: Positive
    depth: Positive                          # m below the plateau (the COR)
    sector_deg: Annotated[list[Annotated[float, Field(allow_inf_nan=False)]],
                          Field(min_length=2, max_length=2)]  # deg from +x toward +y
    inner_radius_fraction: Fraction          # of the core's radius: graft outside it
    uncontained: bool                        # the shell's arc in the sector is graft too

    @model_validator(mode='after')
    def _sector(self):
        a, b = self.sector_deg
        if not (a < b <= a + 360.0):
            raise ValueError(f'sector_deg: [{a:g}, {b:g}] deg must be increasing and span at '
                             'most 360 deg')
        return self


class TibiaConstructSpec(StrictModel):
    """A ``tibia_construct`` specimen file (module docstring).

    Attributes
    ----------
    schema_version : 1
        The file's schema version.
    name : str
        The specimen's name.
    model : 'tibia_construct'
        The model.
    description : str
        Free text (default '').
    materials : MaterialsSpec
    segments : list of SegmentSpec
        From the COR down (at least one).
    graft : GraftSpec or None
        The treatment (None: intact); no deeper than the segments, and within cancellous
        cores only.
    damping_time : float
        s: damping = damping_time * stiffness.
    preload_wrench : [fx, fy, fz, mx, my, mz]
        A constant wrench on the platform at the COR, N and N*m.
    """

    schema_version: Literal[1]
    name: str
    model: Literal['tibia_construct']
    description: str = ''
    materials: MaterialsSpec
    segments: Annotated[list[SegmentSpec], Field(min_length=1)]  # from the COR down
    graft: GraftSpec | None = None
    damping_time: NonNegative                # s: damping = damping_time * stiffness
    preload_wrench: Vec6

    @model_validator(mode='after')
    def _graft_fits(self):
        length = sum(s.length for s in self.segments)
        if self.graft is not None:
            if not self.graft.depth <= length:
                raise ValueError(f'graft.depth: {self.graft.depth:g} m is deeper than the '
                                 f'specimen ({length:g} m of segments)')
            hollow = [s.name for s in self._segments_within(self.graft.depth)
                      if s.core == 'hollow']
            if hollow:
                raise ValueError(f'graft.depth: reaches the hollow segment {hollow[0]!r} (a '
                                 'graft fills a cancellous core)')
        return self

    def _segments_within(self, depth: float) -> list[SegmentSpec]:
        out, top = [], 0.0
        for s in self.segments:
            if top < depth:
                out.append(s)
            top += s.length
        return out


# --- the beam derivation ------------------------------------------------------------------

def _cowper_shear_coefficient(m: float, nu: float = 0.3) -> float:
    """Timoshenko shear coefficient of a hollow circle, radius ratio m = r_in / r_out.

    Cowper 1966, J Appl Mech 33:335; nu 0.3 (bone; the coefficient varies 2 % over 0.2-0.4).
    """
    m2 = (1.0 + m * m) ** 2
    return 6.0 * (1.0 + nu) * m2 / ((7.0 + 6.0 * nu) * m2 + (20.0 + 12.0 * nu) * m * m)


def _cell_moments(r1: float, r2: float, t1: float, t2: float) -> np.ndarray:
    """Area moments [A, Sx, Sy, Ixx, Iyy, Ixy] = int [1, x, y, x^2, y^2, xy] dA, exact.

    Of the annular sector r1..r2 (m), t1..t2 (rad from +x toward +y).
    """
    dr2, dr3, dr4 = (r2 ** 2 - r1 ** 2) / 2, (r2 ** 3 - r1 ** 3) / 3, (r2 ** 4 - r1 ** 4) / 4
    dt = t2 - t1
    s2 = math.sin(2 * t2) - math.sin(2 * t1)
    return np.array([dt * dr2, (math.sin(t2) - math.sin(t1)) * dr3,
                     -(math.cos(t2) - math.cos(t1)) * dr3,
                     (dt / 2 + s2 / 4) * dr4, (dt / 2 - s2 / 4) * dr4,
                     -(math.cos(2 * t2) - math.cos(2 * t1)) / 4 * dr4])


def section_stiffness(segment: SegmentSpec, materials: MaterialsSpec,
                      graft: GraftSpec | None = None) -> dict[str, Any]:
    """Stiffness of one cross-section (module docstring).

    Parameters
    ----------
    segment : SegmentSpec
        The segment.
    materials : MaterialsSpec
        The bone's materials.
    graft : GraftSpec or None, optional
        The graft; None for the intact section.

    Returns
    -------
    dict
        ``A3`` (3, 3) [N, Mx, My] per [strain, curvature_x, curvature_y] about the COR's z
        axis (N, N*m, N*m^2), ``GA_shear`` (k G A, N), ``GJ`` (N*m^2/rad) and the shear
        coefficient k (``shear_coefficient``).
    """
    R = 0.5 * segment.outer_diameter
    r_core = R - segment.cortical_thickness
    cort, canc = materials.cortical, materials.cancellous
    core = None if segment.core == 'hollow' else canc
    radii = [0.0, r_core, R]
    angles = [0.0, 2 * math.pi]
    if graft is not None:
        radii.insert(1, graft.inner_radius_fraction * r_core)
        a, b = (math.radians(v) for v in graft.sector_deg)
        a0 = a % (2 * math.pi)  # the sector from a0, wrapping past 2 pi
        angles = sorted({0.0, 2 * math.pi, a0, (a0 + b - a) % (2 * math.pi) or 2 * math.pi})

    def in_graft(rm: float, tm: float) -> bool:
        if graft is None or (rm > r_core and not graft.uncontained):
            return False
        if rm < graft.inner_radius_fraction * r_core:
            return False
        a, b = (math.radians(v) for v in graft.sector_deg)
        return (tm - a) % (2 * math.pi) < (b - a) or b - a >= 2 * math.pi

    A3 = np.zeros((3, 3))
    GA = GJ = 0.0
    for r1, r2 in zip(radii[:-1], radii[1:]):
        if r2 <= r1:
            continue
        inv_g_dtheta = 0.0  # int dtheta / G around this ring
        for t1, t2 in zip(angles[:-1], angles[1:]):
            rm, tm = 0.5 * (r1 + r2), 0.5 * (t1 + t2)
            mat = graft if in_graft(rm, tm) else (cort if rm > r_core else core)
            if mat is None:  # the medullary canal
                inv_g_dtheta = math.inf
                continue
            A, Sx, Sy, Ixx, Iyy, Ixy = _cell_moments(r1, r2, t1, t2)
            E = mat.modulus
            # g = [1, y, -x]: int E g g^T dA
            A3 += E * np.array([[A, Sy, -Sx], [Sy, Iyy, -Ixy], [-Sx, -Ixy, Ixx]])
            GA += mat.shear_modulus * A
            inv_g_dtheta += (t2 - t1) / mat.shear_modulus
        if math.isfinite(inv_g_dtheta):
            GJ += 0.5 * math.pi * (r2 ** 4 - r1 ** 4) * 2 * math.pi / inv_g_dtheta
    k = _cowper_shear_coefficient(r_core / R)
    return {'A3': A3, 'GA_shear': k * GA, 'GJ': GJ, 'shear_coefficient': k}


def _section_compliance(sec: dict[str, Any]) -> np.ndarray:
    """S (6, 6) on the section resultants [Vx, Vy, N, Mx, My, T]."""
    S = np.zeros((6, 6))
    S[0, 0] = S[1, 1] = 1.0 / sec['GA_shear']
    S[2:5, 2:5] = np.linalg.inv(sec['A3'])
    S[5, 5] = 1.0 / sec['GJ']
    return S


def _transfer(s: float) -> np.ndarray:
    """B (6, 6): the wrench [f; m] on the specimen at the COR -> the section's resultants.

    The resultants [Vx, Vy, N, Mx, My, T] at the section s (m) below the COR (COR axes).
    """
    B = np.eye(6)
    B[3, 1] = -s
    B[4, 0] = s
    return B


def beam_pieces(spec: TibiaConstructSpec) -> list[tuple[float, float, str, bool]]:
    """(s_top, s_bottom, segment name, grafted) of each uniform piece, from the COR down (m).

    Parameters
    ----------
    spec : TibiaConstructSpec
        The specimen.

    Returns
    -------
    list of (float, float, str, bool)
        The pieces: a segment is cut at the graft's depth.
    """
    depth = spec.graft.depth if spec.graft is not None else 0.0
    pieces, top = [], 0.0
    for seg in spec.segments:
        bottom = top + seg.length
        cuts = sorted({top, bottom} | ({depth} if top < depth < bottom else set()))
        for a, b in zip(cuts[:-1], cuts[1:]):
            pieces.append((a, b, seg.name, spec.graft is not None and b <= depth + 1e-12))
        top = bottom
    return pieces


def construct_compliance(spec: TibiaConstructSpec) -> np.ndarray:
    """The compliance C (6, 6) at the COR, COR axes: the unit-load integral.

    The unit-load integral of the module docstring, each uniform piece by 2-point
    Gauss-Legendre (exact: quadratic in s).

    Parameters
    ----------
    spec : TibiaConstructSpec
        The specimen.

    Returns
    -------
    (6, 6) ndarray
        C, symmetric (m/N, rad/(N*m) ...).
    """
    by_name = {s.name: s for s in spec.segments}
    C = np.zeros((6, 6))
    g = 0.5 / math.sqrt(3.0)
    for a, b, name, grafted in beam_pieces(spec):
        S = _section_compliance(section_stiffness(by_name[name], spec.materials,
                                                  spec.graft if grafted else None))
        for s in (0.5 * (a + b) - g * (b - a), 0.5 * (a + b) + g * (b - a)):
            B = _transfer(s)
            C += 0.5 * (b - a) * B.T @ S @ B
    return 0.5 * (C + C.T)


def construct_stiffness(spec: TibiaConstructSpec) -> np.ndarray:
    """K (6, 6) at the COR (N/m, N/rad, N*m/m, N*m/rad): the inverse of construct_compliance.

    Parameters
    ----------
    spec : TibiaConstructSpec
        The specimen.

    Returns
    -------
    (6, 6) ndarray
        K, symmetric, COR axes.
    """
    K = np.linalg.inv(construct_compliance(spec))
    return 0.5 * (K + K.T)


def held_stiffness(K: npt.ArrayLike) -> np.ndarray:
    """Per-direction stiffness (6,) with the other five DOFs held: the diagonal of K.

    Parameters
    ----------
    K : (6, 6) array_like
        The stiffness at the COR.

    Returns
    -------
    (6,) ndarray
        N/m and N*m/rad (STIFFNESS_UNITS).
    """
    return np.diag(np.asarray(K, dtype=float)).copy()


class TibiaConstructSpecimen(LinearSpecimen):
    """A tibia_construct document as a LinearSpecimen.

    K from construct_stiffness, damping damping_time * K; ``spec`` keeps the validated
    document.

    Parameters
    ----------
    spec : TibiaConstructSpec
        The validated document.
    T_base_neutral : (4, 4) array_like
        The COR pose at which it is undeformed, in base (m).

    Attributes
    ----------
    spec : TibiaConstructSpec
        The validated document.
    """

    def __init__(self, spec: TibiaConstructSpec, T_base_neutral: npt.ArrayLike):
        K = construct_stiffness(spec)
        super().__init__(K, spec.damping_time * K, spec.preload_wrench, T_base_neutral,
                         name=spec.name)
        self.spec = spec

    def ideal_response(self, load: npt.ArrayLike, dt: float,
                       fixed: npt.ArrayLike | None = None,
                       fixed_value: npt.ArrayLike | None = None) -> np.ndarray:
        """Deformation under ideal control, quasi-static.

        The damping's phase lag, damping_time * 2 pi f, is ~2 % of a radian at 1 Hz.

        Parameters
        ----------
        load : (N, 6) array_like
            Loads applied (N, N*m; with the constant preload_wrench).
        dt : float
            Unused (the interface of spine.SpineSpecimen).
        fixed : (6,) array_like of bool or None, optional
            The axes held at fixed_value (default none).
        fixed_value : (N, 6) array_like or None, optional
            Their deformation, m and rad (default 0).

        Returns
        -------
        (N, 6) ndarray
            The deformation delta, m and rad.
        """
        load = np.atleast_2d(np.asarray(load, dtype=float)) + self.preload_wrench
        fixed = np.zeros(6, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
        d = np.zeros_like(load) if fixed_value is None else \
            np.array(np.broadcast_to(fixed_value, load.shape), dtype=float)
        free = ~fixed
        d[:, free] = 0.0
        K = self.stiffness
        if free.any():
            rhs = load[:, free] - d[:, fixed] @ K[np.ix_(free, fixed)].T
            d[:, free] = np.linalg.solve(K[np.ix_(free, free)], rhs.T).T
        return d


def tibia_from_spec_dict(rig, data: Any, source: str) -> TibiaConstructSpecimen:
    """Build a TibiaConstructSpecimen from a parsed document, at the rig's neutral pose.

    Parameters
    ----------
    rig : Rig
        The rig (its home pose and COR give T_base_neutral).
    data : Any
        The parsed ``tibia_construct`` document.
    source : str
        Where it came from, for the error message.

    Returns
    -------
    TibiaConstructSpecimen
        The specimen.

    Raises
    ------
    SpecimenError
        The document is malformed; the message names the file and the field.
    """
    return TibiaConstructSpecimen(validate_spec(TibiaConstructSpec, data, source),
                                  rig.T_home @ rig.T_platform_cor)


def default_tibia_path() -> Path:
    """The shipped tibia_construct file, config/specimen_proximal_tibia_ibg.yaml."""
    return Path(str(resources.files('hexabio_sim') / 'config'
                    / 'specimen_proximal_tibia_ibg.yaml'))


# --- groups of specimens ------------------------------------------------------------------

def lognormal_factor(rng: np.random.Generator, cv: float) -> float:
    """A lognormal factor with mean 1 and coefficient of variation cv (0: exactly 1).

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator.
    cv : float
        The coefficient of variation, >= 0.

    Returns
    -------
    float
        The factor.

    Raises
    ------
    ValueError
        When cv is not a non-negative finite number.
    """
    if not (cv >= 0 and math.isfinite(cv)):
        raise ValueError(f'cv must be a non-negative finite number, got {cv!r}')
    if cv == 0:
        return 1.0
    sigma2 = math.log1p(cv * cv)
    return float(math.exp(rng.normal(-0.5 * sigma2, math.sqrt(sigma2))))


def intact_dict(doc: dict) -> dict:
    """The document without its graft: the intact tibia of the same bone.

    Parameters
    ----------
    doc : dict
        A tibia_construct document.

    Returns
    -------
    dict
        The document, graft None, named '<name>-intact'.
    """
    spec = TibiaConstructSpec.model_validate(doc)
    out = spec.model_dump(mode='json')
    out['graft'] = None
    out['name'] = f'{spec.name}-intact'
    return out


def random_tibia_dict(base: dict, rng: np.random.Generator, treated: bool,
                      bone_cv: float, graft_cv: float, name: str) -> dict:
    """One specimen of a group from base (a tibia_construct document with a graft).

    treated False: the intact tibia (graft dropped); True: the grafted construct. A lognormal
    factor (mean 1, CV bone_cv) scales the cortical and cancellous moduli and shear moduli
    together (bone quality: modulus ~ density^2, one donor's bones alike); for a treated
    specimen a second factor (CV graft_cv) scales the graft's (impaction quality). The
    factors are recorded under ``description``.

    Parameters
    ----------
    base : dict
        A tibia_construct document with a graft.
    rng : numpy.random.Generator
        The factors' generator.
    treated : bool
        The grafted construct (True) or the intact tibia (False).
    bone_cv, graft_cv : float
        The factors' coefficients of variation.
    name : str
        The document's name.

    Returns
    -------
    dict
        The document.

    Raises
    ------
    ValueError
        When base has no graft.
    """
    spec = TibiaConstructSpec.model_validate(base)
    if spec.graft is None:
        raise ValueError(f'{spec.name}: the base document needs a graft (the treatment)')
    doc = spec.model_dump(mode='json') if treated else intact_dict(base)
    fb = lognormal_factor(rng, bone_cv)
    for m in ('cortical', 'cancellous'):
        for k in ('modulus', 'shear_modulus'):
            doc['materials'][m][k] *= fb
    factors = {'bone': fb}
    if treated:
        fg = lognormal_factor(rng, graft_cv)
        for k in ('modulus', 'shear_modulus'):
            doc['graft'][k] *= fg
        factors['graft'] = fg
    doc['name'] = name
    doc['description'] = (f'{"treated" if treated else "intact"} specimen drawn from '
                          f'{spec.name}: modulus factors {factors}')
    return doc
