"""Knee specimen: tibiofemoral contact, ligament bundles, screw-home, an optional tibial tray.

``model: knee`` (``config/specimen_knee_default.yaml``, a right cadaver knee). The femur is
potted on the fixed reaction mount, the tibia on the moving mount (the platform, above the
load cell); the rig's COR frame is the tibial frame of the knee's joint coordinate system
(hexabio_biomech.jcs): x anterior, y left (medial on a right knee), z proximal along the
tibial shaft, origin at the centre of the plateau at the articular surface. The femoral
frame has the same axes at full extension, its origin on the flexion axis (the line through
the centres of the posterior condyles, Eckhoff et al. 2007 J Bone Joint Surg Am 89 Suppl 3:
the condyles are circular about it in the sagittal plane). SI units; wrenches [f; m] on the
tibia (= on the platform) at the COR in COR axes; twists the COR's body twist.

Model (``_knee_kernel.knee_eval``), all geometry of a right knee (a left knee is its mirror
image, y -> -y, with the anatomical signs of varus and internal rotation flipped):

- **Contact.** Each femoral condyle is a sphere (radius ``condyle_radius``) centred on the
  flexion axis; each tibial compartment a sphere too: the medial one concave (a cup), the
  lateral one convex in the sagittal plane, as the plateaus are (Kapandji). Contact force
  F = kc delta^1.5 along the line of centres (Hertz; kc from the cartilage's ~1 mm
  compression at a compartment's share of 2.6 kN), Hunt-Crossley damping, and regularised
  Coulomb friction mu (cartilage 0.005-0.02, metal on polyethylene 0.05-0.1). The condyles
  roll and slide: nothing ties the contact point to the femur.
- **Ligaments.** Bundles (ACL, PCL, MCL, LCL, posterior capsule) between femoral and tibial
  insertions, each a nonlinear spring (Blankevoort & Huiskes 1991, J Biomech Eng 113:263):
  f = 0 slack, k eps^2 / (4 eps_l) in the toe region (eps <= 2 eps_l), k (eps - eps_l)
  beyond, eps = L / L0 - 1, with stiffness-proportional damping. Stiffnesses of the order
  of Blankevoort & Huiskes'; insertions are representative (a few mm of the published
  knee models'), and each bundle's slack length comes from its ``reference_strain`` at full
  extension: what sets a knee's laxity. The shipped knee is checked against published
  laxities (tests/test_knee_specimen.py).
- **Passive rotations** on the JCS angles (generalised forces, m = E^-T q, exact for the
  angle rates): the screw-home, an internal rotation of the tibia that grows with flexion,
  gamma0 = screw_home (1 - exp(-flexion / screw_home_angle)) (Wilson et al. 2000 J Biomech
  33:465: passive internal rotation coupled to flexion, ~10 deg over the first 30-40 deg),
  held by a torsional spring ``ie_stiffness`` about gamma0; and a small passive flexion
  stiffness about full extension.
- **Tibial tray** (optional ``tray``): a rigid baseplate carrying the insert (the
  articulation, the same geometry, with its own contact stiffness and friction) seated on
  cancellous bone over its footprint: a grid of unilateral springs (``interface_stiffness``
  per area, tension up to ``interface_tension``) with friction. The tray's seat is orders of
  magnitude stiffer than the joint, so the knee's wrench does not depend on it; its lift-off
  is solved from the contact forces the insert carries (``tray_state``): a posterior force
  on the insert, ``insert_height`` above the interface, tilts the tray and lifts its
  anterior edge once the compression no longer holds it (Fig 6.7 of the thesis).

The rig's home pose is the knee at ``mount_flexion`` (potted flexed, as knee rigs are, so
that the rig's tilt range spans the stance phase), in equilibrium under ``home_compression``
with its other five coordinates free (solved at construction). Stateless: advance and reset
do nothing.

``random_knee_dict`` draws a specimen: lognormal factors on size, ligament stiffness and
contact stiffness, and a normal offset of each bundle's reference strain (laxity).
"""
from __future__ import annotations

from importlib import resources
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator
from scipy.optimize import least_squares

from hexabio_biomech.anatomy import invert
from hexabio_core.schema import NonNegative, Positive, read_yaml, StrictModel, Vec3
from hexabio_sim.specimens import _knee_kernel as kern
from hexabio_sim.specimens.base import Specimen, SpecimenError, validate_spec
from hexabio_sim.specimens.tibia import lognormal_factor

LIGAMENTS = ('aACL', 'pACL', 'aPCL', 'pPCL', 'aMCL', 'iMCL', 'pMCL', 'LCL',
             'capsule_medial', 'capsule_lateral')
Strain = Annotated[float, Field(allow_inf_nan=False, gt=-0.5, lt=0.5)]


class LigamentSpec(StrictModel):
    """One ligament bundle, a Blankevoort & Huiskes spring (module docstring).

    Attributes
    ----------
    femur : [x, y, z]
        m, femoral insertion, femur frame.
    tibia : [x, y, z]
        m, tibial insertion, tibia frame.
    stiffness : float
        N per unit strain (linear region).
    reference_strain : float
        Strain at full extension, neutral (slack: < 0), in (-0.5, 0.5).
    toe_strain : float
        eps_l: the toe region ends at 2 eps_l (default 0.03).
    """

    femur: Vec3              # m, femoral insertion, femur frame
    tibia: Vec3              # m, tibial insertion, tibia frame
    stiffness: Positive      # N per unit strain (linear region)
    reference_strain: Strain  # strain at full extension, neutral (slack: < 0)
    toe_strain: Positive = 0.03  # eps_l: the toe region ends at 2 eps_l


class CompartmentSpec(StrictModel):
    """One tibiofemoral compartment: a spherical condyle on a spherical plateau.

    Attributes
    ----------
    condyle_centre : [x, y, z]
        m, femur frame (on the flexion axis).
    condyle_radius : float
        m.
    plateau_point : [x, y, z]
        m, tibia frame: the surface point under the condyle centre.
    plateau_radius : float
        m, sagittal radius of the compartment's surface.
    shape : 'concave' or 'convex'
        A cup (medial) or convex (lateral) in the sagittal plane.
    """

    condyle_centre: Vec3     # m, femur frame (on the flexion axis)
    condyle_radius: Positive  # m
    plateau_point: Vec3      # m, tibia frame: the surface point under the condyle centre
    plateau_radius: Positive  # m, sagittal radius of the compartment's surface
    shape: Literal['concave', 'convex']


class ArticulationSpec(StrictModel):
    """The two compartments and their contact law.

    Attributes
    ----------
    medial, lateral : CompartmentSpec
    contact_stiffness : float
        N/m^1.5: F = k delta^1.5 per compartment.
    friction : float
        Coulomb coefficient.
    friction_speed : float
        m/s: friction is regularised below this sliding speed (default 1e-3).
    """

    medial: CompartmentSpec
    lateral: CompartmentSpec
    contact_stiffness: Positive   # N/m^1.5: F = k delta^1.5 per compartment
    friction: NonNegative         # Coulomb coefficient
    friction_speed: Positive = 1e-3  # m/s: friction is regularised below this sliding speed


class TraySpec(StrictModel):
    """A cementless tibial tray: its footprint on the resected bone and the seat's interface.

    The footprint is a rectangle centred under the tibial origin.

    Attributes
    ----------
    half_length : float
        m, antero-posterior (the anterior edge at +x).
    half_width : float
        m, medio-lateral.
    insert_height : float
        m, articular surface above the bone interface.
    interface_stiffness : float
        N/m^3, normal stiffness per area of the seat.
    interface_tension : float
        Pa, tensile strength (no ingrowth yet: 0, the default).
    interface_friction : float
        Friction coefficient, porous coating on cancellous bone (default 0.6).
    grid : [nx, ny]
        AP x ML points of the seat, each in [3, 201] (default [11, 15]).
    """

    half_length: Positive          # m, antero-posterior (the anterior edge at +x)
    half_width: Positive           # m, medio-lateral
    insert_height: Positive        # m, articular surface above the bone interface
    interface_stiffness: Positive  # N/m^3, normal stiffness per area of the seat
    interface_tension: NonNegative = 0.0  # Pa, tensile strength (no ingrowth yet: 0)
    interface_friction: Positive = 0.6    # porous coating on cancellous bone
    grid: Annotated[list[Annotated[int, Field(ge=3, le=201)]],
                    Field(min_length=2, max_length=2)] = [11, 15]  # AP x ML points


class KneeSpecimenSpec(StrictModel):
    """A ``knee`` specimen file (KneeSpecimen, module docstring).

    Attributes
    ----------
    schema_version : 1
        The file's schema version.
    name : str
        The specimen's name.
    model : 'knee'
        The model.
    description : str
        Free text (default '').
    side : 'right' or 'left'
        Default 'right'; a left knee is the right one's mirror image.
    mount_flexion : float
        rad, in [0, 1.6]: the knee's flexion at the rig's home pose.
    home_compression : float
        N, the axial load the home pose settles under (default 5).
    articulation : ArticulationSpec
    ligaments : dict of str to LigamentSpec
        The bundles (at least one: a knee without any is unstable).
    ie_stiffness : float
        N*m/rad about the screw-home neutral.
    screw_home : float
        rad: gamma0's limit at large flexion.
    screw_home_angle : float
        rad: gamma0's flexion scale.
    flexion_stiffness : float
        N*m/rad, passive flexion about full extension.
    damping_time : float
        s, stiffness-proportional damping (default 1e-3).
    tray : TraySpec or None
        The optional tibial tray.
    """

    schema_version: Literal[1]
    name: str
    model: Literal['knee']
    description: str = ''
    side: Literal['right', 'left'] = 'right'
    mount_flexion: Annotated[float, Field(allow_inf_nan=False, ge=0.0, le=1.6)]  # rad
    home_compression: NonNegative = 5.0   # N, the axial load the home pose settles under
    articulation: ArticulationSpec
    ligaments: dict[str, LigamentSpec]
    ie_stiffness: NonNegative      # N*m/rad about the screw-home neutral
    screw_home: NonNegative        # rad: gamma0's limit at large flexion
    screw_home_angle: Positive     # rad: gamma0's flexion scale
    flexion_stiffness: NonNegative  # N*m/rad, passive flexion about full extension
    damping_time: NonNegative = 1e-3  # s, stiffness-proportional damping
    tray: TraySpec | None = None

    @model_validator(mode='after')
    def _bundles(self):
        if not self.ligaments:
            raise ValueError('ligaments: at least one bundle (a knee without any is unstable)')
        return self


def _mirror(v, side: str) -> list[float]:
    return [v[0], -v[1], v[2]] if side == 'left' else list(v)


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class KneeSpecimen(Specimen):
    """The knee of the module docstring. ``T_base_femur`` is the femur's fixed pose.

    Parameters
    ----------
    spec : KneeSpecimenSpec
        The validated specimen file.
    T_base_neutral : (4, 4) array_like
        The COR pose at which it is undeformed (the rig's home), in base (m).

    Attributes
    ----------
    spec, name, side
        The file, its name and side.
    ligament_names : tuple of str
        The bundles, in the file's order.
    T_base_neutral : (4, 4) ndarray
        As given, read-only.
    T_neutral_femur : (4, 4) ndarray
        The femur's pose in the home COR (tibia) frame: the knee at mount_flexion in
        equilibrium under home_compression.
    T_base_femur : (4, 4) ndarray
        The femur's fixed pose in base, read-only.

    Raises
    ------
    SpecimenError
        When the home pose has no equilibrium.
    """

    def __init__(self, spec: KneeSpecimenSpec, T_base_neutral: npt.ArrayLike):
        self.spec = spec
        self.name = spec.name
        self.side = spec.side
        s = 1.0 if spec.side == 'right' else -1.0
        art = spec.articulation
        cond = np.zeros((2, kern.N_COND))
        for j, c in enumerate((art.medial, art.lateral)):
            cond[j, kern.C_FEM:kern.C_FEM + 3] = _mirror(c.condyle_centre, spec.side)
            cond[j, kern.C_RF] = c.condyle_radius
            sign = 1.0 if c.shape == 'concave' else -1.0
            top = np.array(_mirror(c.plateau_point, spec.side))
            top[2] += sign * c.plateau_radius  # the sphere's centre above (cup) or below
            cond[j, kern.C_TIB:kern.C_TIB + 3] = top
            cond[j, kern.C_RT] = c.plateau_radius
            cond[j, kern.C_SHAPE] = sign
        self._cond = cond
        prm = np.zeros(kern.N_PRM)
        prm[kern.P_KC] = art.contact_stiffness
        prm[kern.P_MU] = art.friction
        prm[kern.P_VEPS] = art.friction_speed
        prm[kern.P_TAU] = spec.damping_time
        prm[kern.P_KIE] = spec.ie_stiffness
        prm[kern.P_SH] = spec.screw_home
        prm[kern.P_SH_ANGLE] = spec.screw_home_angle
        prm[kern.P_KFLEX] = spec.flexion_stiffness
        prm[kern.P_SIDE] = s
        self._prm = prm
        # the tibia in the femur frame at full extension: the condyles touching the plateau
        p_ft0 = -self._touching_offset()
        lig = np.zeros((len(spec.ligaments), kern.N_LIG))
        self.ligament_names = tuple(spec.ligaments)
        for b, (name, L) in enumerate(spec.ligaments.items()):
            f = np.array(_mirror(L.femur, spec.side))
            t = np.array(_mirror(L.tibia, spec.side))
            length = float(np.linalg.norm(f - (t + p_ft0)))  # full extension
            lig[b, kern.L_FEM:kern.L_FEM + 3] = f
            lig[b, kern.L_TIB:kern.L_TIB + 3] = t
            lig[b, kern.L_K] = L.stiffness
            lig[b, kern.L_L0] = length / (1.0 + L.reference_strain)
            lig[b, kern.L_EPS] = L.toe_strain
        self._lig = lig
        self.T_base_neutral = np.array(T_base_neutral, dtype=float)
        self.T_base_neutral.setflags(write=False)
        # home: the knee at mount_flexion in equilibrium under home_compression
        self.T_neutral_femur = self._settle(spec.mount_flexion, p_ft0)
        self.T_base_femur = self.T_base_neutral @ self.T_neutral_femur
        self.T_base_femur.setflags(write=False)
        self._scratch = np.empty(6)
        self._c, self._K, self._D = np.empty(6), np.empty((6, 6)), np.empty((6, 6))

    # --- geometry ---------------------------------------------------------------------

    def _touching_offset(self) -> np.ndarray:
        """The femur origin's position in the tibia frame at full extension, just touching.

        With the deeper compartment just touching: its condyle centre straight above the
        plateau point.
        """
        cond = self._cond
        heights = []
        for j in range(2):
            top = cond[j, kern.C_TIB:kern.C_TIB + 3]
            surf = top.copy()
            surf[2] -= cond[j, kern.C_SHAPE] * cond[j, kern.C_RT]
            heights.append(surf[2] + cond[j, kern.C_RF] - cond[j, kern.C_FEM + 2])
        j = int(np.argmax(heights))  # the compartment that touches first
        top = cond[j, kern.C_TIB:kern.C_TIB + 3]
        return np.array([top[0] - cond[j, 0], 0.0, max(heights)])

    def femur_in_tibia(self, T_base_cor: npt.ArrayLike) -> np.ndarray:
        """The femur's pose (4, 4) in the tibia (COR) frame at COR pose T_base_cor.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The COR pose in base (m).

        Returns
        -------
        (4, 4) ndarray
            T_cor_femur, m.
        """
        return invert(np.asarray(T_base_cor, dtype=float)) @ self.T_base_femur

    def _eval_rel(self, T_tf: np.ndarray, V: np.ndarray) -> tuple:
        out = np.empty(6)
        info = kern.knee_eval(np.ascontiguousarray(T_tf), np.ascontiguousarray(V, dtype=float),
                              self._cond, self._lig, self._prm, out)
        return out, info

    def _pose_in_femur(self, flexion: float, x: np.ndarray) -> np.ndarray:
        """The tibia's pose in the femur frame: x = [p (3,), varus', internal'] raw."""
        T = np.eye(4)
        T[:3, :3] = _ry(flexion) @ _rx(x[3]) @ _rz(x[4])
        T[:3, 3] = x[:3]
        return T

    def _settle(self, flexion: float, p_ft0: np.ndarray,
                load: npt.ArrayLike | None = None) -> np.ndarray:
        """The femur's pose (4, 4) in the tibia frame at equilibrium with flexion fixed.

        The knee's wrench plus load (on the tibia, tibia axes; default home_compression
        along +z) zero on the five free coordinates.
        """
        w_ext = np.array([0.0, 0.0, self.spec.home_compression, 0, 0, 0]) if load is None \
            else np.asarray(load, dtype=float)
        sol = self.equilibrium(flexion, w_ext, guess=np.r_[_ry(flexion) @ p_ft0, 0.0, 0.0])
        return invert(self._pose_in_femur(flexion, sol))

    def equilibrium(self, flexion: float, load: npt.ArrayLike,
                    guess: npt.ArrayLike | None = None) -> np.ndarray:
        """The tibia's pose in the femur frame at which the knee is in equilibrium under load.

        The knee's wrench plus load (6,) (on the tibia at its origin, tibia axes) vanishes on
        the five coordinates other than flexion (a quasi-static solve with flexion held, as
        a rig holds it).

        Parameters
        ----------
        flexion : float
            The flexion held, rad.
        load : (6,) array_like
            The load on the tibia at its origin, tibia axes, N and N*m.
        guess : (5,) array_like or None, optional
            The solve's start (default 0).

        Returns
        -------
        (5,) ndarray
            x = [p (3,) m, b, c rad] (Ry(flexion) Rx(b) Rz(c); raw angles, right-knee
            signs).

        Raises
        ------
        SpecimenError
            When there is no equilibrium (the residual stays above 1e-3).
        """
        load = np.asarray(load, dtype=float)
        x0 = np.zeros(5) if guess is None else np.asarray(guess, dtype=float)

        def residual(x):
            T_ft = self._pose_in_femur(flexion, x)
            w, _ = self._eval_rel(invert(T_ft), np.zeros(6))
            w = w + load
            c = x[4]
            e2 = np.array([math.cos(c), -math.sin(c), 0.0])  # floating axis, tibia axes
            e3 = np.array([0.0, 0.0, 1.0])
            return np.r_[w[:3] * 1e-2, w[3:] @ e2, w[3:] @ e3]  # N/100 and N*m

        sol = least_squares(residual, x0, x_scale=[1e-3, 1e-3, 1e-3, 1e-2, 1e-2],
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
        if np.abs(sol.fun).max() > 1e-3:
            raise SpecimenError(f'{self.name}: no equilibrium at flexion {flexion:.4f} rad '
                                f'under {load.tolist()} (residual {np.abs(sol.fun).max():.3g})')
        return sol.x

    # --- the Specimen interface -------------------------------------------------------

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
            The wrench [f; m] on the tibia, N and N*m.
        """
        return self._eval_rel(self.femur_in_tibia(T_base_cor), np.asarray(twist_cor))[0]

    def linearization(self, T_base_cor: npt.ArrayLike,
                      twist_cor: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The local model wrench ~= c - K delta - D twist, compiled (_knee_kernel).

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
        kern.knee_linearize(self.T_base_neutral, np.ascontiguousarray(T_base_cor, dtype=float),
                            np.ascontiguousarray(twist_cor, dtype=float), self.T_neutral_femur,
                            self._cond, self._lig, self._prm, self._c, self._K, self._D)
        return self._c.copy(), self._K.copy(), self._D.copy()

    # --- analysis -----------------------------------------------------------------------

    def angles(self, T_base_cor: npt.ArrayLike) -> np.ndarray:
        """[flexion, varus, internal rotation] (rad, anatomical signs) at a COR pose.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The COR pose in base (m).

        Returns
        -------
        (3,) ndarray
            The JCS angles, rad.
        """
        _, info = self._eval_rel(self.femur_in_tibia(T_base_cor), np.zeros(6))
        return np.array(info[:3])

    def ligament_forces(self, T_base_cor: npt.ArrayLike) -> dict[str, float]:
        """Each bundle's elastic tension (N) at a COR pose (no damping).

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The COR pose in base (m).

        Returns
        -------
        dict of str to float
            {bundle: tension, N}.
        """
        T_tf = self.femur_in_tibia(T_base_cor)
        out = {}
        for b, name in enumerate(self.ligament_names):
            row = self._lig[b]
            a = T_tf[:3, :3] @ row[kern.L_FEM:kern.L_FEM + 3] + T_tf[:3, 3]
            L = float(np.linalg.norm(a - row[kern.L_TIB:kern.L_TIB + 3]))
            out[name] = kern.blankevoort(L / row[kern.L_L0] - 1.0, row[kern.L_EPS],
                                         row[kern.L_K])[0]
        return out

    def contacts(self, T_base_cor: npt.ArrayLike,
                 twist_cor: npt.ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The medial and lateral contacts: their points and forces on the tibia.

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The COR pose in base (m).
        twist_cor : (6,) array_like or None, optional
            Its body twist, m/s and rad/s, COR axes (default 0).

        Returns
        -------
        points : (2, 3) ndarray
            m, tibia axes.
        forces : (2, 3) ndarray
            Forces on the tibia, N, tibia axes.
        """
        P, F = np.zeros((2, 3)), np.zeros((2, 3))
        V = np.zeros(6) if twist_cor is None else np.asarray(twist_cor, dtype=float)
        kern.knee_contacts(np.ascontiguousarray(self.femur_in_tibia(T_base_cor)), V,
                           self._cond, self._prm, P, F)
        return P, F

    def tray_state(self, T_base_cor: npt.ArrayLike,
                   twist_cor: npt.ArrayLike | None = None) -> dict[str, float]:
        """The tray's seat under the insert's contact forces at a COR pose (needs ``tray``).

        Parameters
        ----------
        T_base_cor : (4, 4) array_like
            The COR pose in base (m).
        twist_cor : (6,) array_like or None, optional
            Its body twist, m/s and rad/s, COR axes (default 0).

        Returns
        -------
        dict
            tray_seat's: anterior and posterior lift-off at the edges' midpoints (m, >= 0),
            the seat's compressed fraction of the footprint, and whether the in-plane load
            exceeds the seat's friction.

        Raises
        ------
        ValueError
            When the specimen file has no tray block.
        """
        if self.spec.tray is None:
            raise ValueError(f'{self.name}: no tray (the specimen file has no tray block)')
        P, F = self.contacts(T_base_cor, twist_cor)
        return tray_seat(self.spec.tray, P, F)

    def landmarks(self, rng: np.random.Generator | None = None,
                  noise: float = 0.0) -> tuple[dict, dict]:
        """(femur, tibia) landmarks (name -> (3,) m) in the home COR frame.

        As a lab digitises them with the knee mounted and the rig at home
        (hexabio_biomech.jcs's names). Their frames are the model's own: the femur's at its
        fixed pose, the tibia's the COR frame.

        Parameters
        ----------
        rng : numpy.random.Generator or None, optional
            The noise's generator (needed when noise > 0).
        noise : float, optional
            SD of each landmark's isotropic Gaussian digitising noise, m (default 0).

        Returns
        -------
        femur, tibia : dict of str to (3,) ndarray
            The landmarks, m, in the home COR frame.
        """
        s = 1.0 if self.side == 'right' else -1.0
        Tf = self.T_neutral_femur

        def at(T, p):
            p = T[:3, :3] @ np.asarray(p, dtype=float) + T[:3, 3]
            return p + (rng.normal(0.0, noise, 3) if noise else 0.0)
        femur = {'FHC': at(Tf, [0.0, 0.0, 0.42]), 'FLE': at(Tf, [0.0, -0.042 * s, 0.0]),
                 'FME': at(Tf, [0.0, 0.042 * s, 0.0])}
        I = np.eye(4)
        tibia = {'TLC': at(I, [0.0, -0.036 * s, 0.0]), 'TMC': at(I, [0.0, 0.036 * s, 0.0]),
                 'LM': at(I, [0.0, -0.030 * s, -0.38]), 'MM': at(I, [0.0, 0.030 * s, -0.38])}
        return femur, tibia

    def summary(self) -> dict:
        """The specimen's home: mount flexion, the five settled coordinates, its wrench.

        Returns
        -------
        dict
            name, model, side, angles_at_home_rad (rad), wrench_at_home (N, N*m) and
            whether it has a tray.
        """
        T_home = self.T_base_neutral
        return {'name': self.name, 'model': 'knee', 'side': self.side,
                'angles_at_home_rad': self.angles(T_home).tolist(),
                'wrench_at_home': self.wrench(T_home, np.zeros(6)).tolist(),
                'tray': self.spec.tray is not None}


def tray_seat(tray: TraySpec, P: np.ndarray, F: np.ndarray) -> dict[str, float]:
    """The rigid tray on its seat of unilateral springs.

    Normal only: the in-plane load is held by friction, flagged when it exceeds it.

    Unknowns: the tray's normal displacement w and tilts (tx about x, ty about y) at the
    footprint's centre; the gap at a seat point (x, y) is g = w + tx y - ty x (> 0: lifted
    off). The seat is a grid of cells (``grid``, their centres); each pushes the tray up
    with k dA max(0, -g) while compressed, and holds it down in tension with k dA g up to
    its tensile strength times dA (then with that strength). Active-set Newton: exact for a
    given set of points in their linear range, repeated until the set is stable.

    Parameters
    ----------
    tray : TraySpec
        The tray.
    P : (n, 3) ndarray
        The insert's contact points, m (tibia frame; the seat is insert_height below
        z = 0).
    F : (n, 3) ndarray
        The forces on the tray there, N.

    Returns
    -------
    dict
        anterior_liftoff, posterior_liftoff (m, >= 0, at the edges' midpoints),
        seated_fraction (the seat's compressed fraction of the footprint), normal_load (N)
        and slip (whether the in-plane load exceeds the seat's friction).
    """
    a, b, h = tray.half_length, tray.half_width, tray.insert_height
    nx, ny = tray.grid
    xs = (np.arange(nx) + 0.5) * (2 * a / nx) - a  # cell centres (the midpoint rule)
    ys = (np.arange(ny) + 0.5) * (2 * b / ny) - b
    X, Y = np.meshgrid(xs, ys, indexing='ij')
    x, y = X.ravel(), Y.ravel()
    dA = 4.0 * a * b / (nx * ny)
    k = tray.interface_stiffness * dA
    tmax = tray.interface_tension * dA
    Fs = F.sum(axis=0)
    r = P - np.array([0.0, 0.0, -h])
    M = np.cross(r, F).sum(axis=0)
    out = {'anterior_liftoff': 0.0, 'posterior_liftoff': 0.0, 'seated_fraction': 1.0,
           'normal_load': float(-Fs[2]), 'slip': False}
    if Fs[2] >= -1e-9:  # nothing presses the tray down: it is not held
        out['seated_fraction'] = 0.0
        out['slip'] = bool(np.hypot(Fs[0], Fs[1]) > 0.0)
        return out
    G = np.stack([np.ones_like(x), y, -x], axis=1)  # g = G @ [w, tx, ty]
    # seat force on the tray at point i (+z): N_i = -k g_i while g_i < gcap (compressed, or
    # in tension up to the strength), -tmax beyond; equilibrium sum N_i G_i + f_ext = 0
    f_ext = np.array([Fs[2], M[0], M[1]])
    gcap = tmax / k
    lin = np.ones(x.size, dtype=bool)
    u = np.zeros(3)
    for _ in range(100):
        A = k * (G[lin].T @ G[lin])
        rhs = f_ext - tmax * G[~lin].sum(axis=0)
        u = np.linalg.lstsq(A, rhs, rcond=None)[0]
        new = G @ u < gcap
        if (new == lin).all() or not new.any():
            break
        lin = new
    g = G @ u
    # the edges' gaps at their midpoints (where an LVDT on the tray's rim reads), from the
    # tray's plane
    out['anterior_liftoff'] = float(max(0.0, u[0] - u[2] * a))
    out['posterior_liftoff'] = float(max(0.0, u[0] + u[2] * a))
    out['seated_fraction'] = float(np.count_nonzero(g < 0.0) / g.size)
    out['slip'] = bool(np.hypot(Fs[0], Fs[1]) > tray.interface_friction * -Fs[2])
    return out


def knee_from_spec_dict(rig, data: Any, source: str) -> KneeSpecimen:
    """Build a KneeSpecimen from a parsed ``knee`` document, at the rig's home pose.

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
    KneeSpecimen
        The specimen.

    Raises
    ------
    SpecimenError
        The document is malformed (the message names the file and the field), or the home
        pose has no equilibrium.
    """
    return KneeSpecimen(validate_spec(KneeSpecimenSpec, data, source),
                        rig.T_home @ rig.T_platform_cor)


def default_knee_path() -> Path:
    """The shipped knee, config/specimen_knee_default.yaml (a right cadaver knee)."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'specimen_knee_default.yaml'))


def tray_knee_path() -> Path:
    """The shipped knee with a tibial tray, config/specimen_knee_tray.yaml."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'specimen_knee_tray.yaml'))


def read_knee_dict(path: str | Path | None = None) -> dict:
    """The parsed knee document of a file (default: the shipped knee).

    Parameters
    ----------
    path : str or Path or None, optional
        The file; None: default_knee_path().

    Returns
    -------
    dict
        The parsed document (not validated).

    Raises
    ------
    SpecimenError
        When the file cannot be read or is not YAML.
    """
    path = default_knee_path() if path is None else Path(path)
    return read_yaml(path, SpecimenError, 'specimen file')


def random_knee_dict(rng: np.random.Generator, base: dict | None = None, name: str = '',
                     size_cv: float = 0.06, ligament_cv: float = 0.25,
                     laxity_sd: float = 0.015, contact_cv: float = 0.2) -> dict:
    """One random knee drawn from base (default: the shipped knee).

    A size factor on every length (CV size_cv: Caucasian adult knees' ML widths, ~70-90 mm),
    lognormal factors per bundle on its stiffness (CV ligament_cv), a normal offset of each
    bundle's reference strain (SD laxity_sd: the laxity of cadaver knees varies by ~2x), a
    factor on the contact stiffness (CV contact_cv). The factors are recorded in
    ``description``.

    Parameters
    ----------
    rng : numpy.random.Generator
        The factors' generator.
    base : dict or None, optional
        A knee document (default: the shipped knee).
    name : str, optional
        The document's name (default: base's name + '-random').
    size_cv, ligament_cv, contact_cv : float, optional
        The lognormal factors' coefficients of variation.
    laxity_sd : float, optional
        SD of the reference strains' offsets (clipped to +-0.45).

    Returns
    -------
    dict
        The document.
    """
    spec = KneeSpecimenSpec.model_validate(read_knee_dict() if base is None else base)
    doc = spec.model_dump(mode='json')
    size = lognormal_factor(rng, size_cv)
    art = doc['articulation']
    for c in ('medial', 'lateral'):
        for k in ('condyle_centre', 'plateau_point'):
            art[c][k] = [size * v for v in art[c][k]]
        for k in ('condyle_radius', 'plateau_radius'):
            art[c][k] *= size
    kc = lognormal_factor(rng, contact_cv)
    art['contact_stiffness'] *= kc
    factors = {'size': round(size, 4), 'contact': round(kc, 4)}
    for lname, L in doc['ligaments'].items():
        L['femur'] = [size * v for v in L['femur']]
        L['tibia'] = [size * v for v in L['tibia']]
        fk = lognormal_factor(rng, ligament_cv)
        L['stiffness'] *= fk
        L['reference_strain'] = float(np.clip(L['reference_strain']
                                              + rng.normal(0.0, laxity_sd), -0.45, 0.45))
        factors[lname] = [round(fk, 3), round(L['reference_strain'], 4)]
    if doc.get('tray'):
        for k in ('half_length', 'half_width'):
            doc['tray'][k] *= size
    doc['name'] = name or f'{spec.name}-random'
    doc['description'] = f'drawn from {spec.name}: factors {factors}'
    return doc

