"""Cadaver wrist specimen: nonlinear passive JCS moments, an offset joint centre, carpal bones.

Coordinates. The rig COR frame of a wrist trial is the ISB forearm frame at the wrist centre:
X volar, Y proximal (towards the elbow), Z radial (right arm). The forearm is on the fixed
reaction mount, the hand on the moving mount. delta = displacement(T_base_neutral,
T_base_cor) = [u; phi] (specimen.py): u (m, neutral axes), R = exp(phi) = R_n^T R_cor.
The hand (MC3) relative to the forearm is R_w = R @ R_mount, R_mount =
Rotation.from_euler('ZXY', mount_angles) (the posture the hand was potted in), and the wrist
angles theta = [FE, RUD, PS] = Rotation.from_matrix(R_w).as_euler('ZXY'), rad: the ISB
Grood-Suntay JCS, e1 = forearm Z (flexion +), e2 floating = e3 x e1 / |.| (ulnar deviation
+), e3 = hand Y (+ about the hand's long axis: pronation of a right hand). SI units
throughout; wrenches [f; m] on the platform at the rig COR in the (moving) COR axes; twists
V = [v; w] the COR's body twist in COR axes.

Model. Angle rates theta_dot = A w, A = E_b(theta)^-1 R_mount^T, E_b = R_w^T [e1 e2 e3]
(the hand's body angular velocity is R_mount^T w). Per angle i the passive resistive moment
and its generalized force are

    M_i(t) = k0_i t + sign(t) A_i,d (exp(|t| / t_i,d) - 1),   d = sign(t) ([neg, pos] pair)
    q_i = -(M_i(theta_i) + d_i theta_dot_i)

A and t (theta_ref) are fitted per direction so that M(rom) = reference_moment and
M'(rom) = end_stiffness (the file gives rom and end stiffness, the literature figures):
x e^x / (e^x - 1) = (k_end - k0) rom / (M_ref - k0 rom), t = rom / x, A = (M_ref - k0 rom) /
(e^x - 1). The moment vector is the exact generalized-force map, m_rot = A^T q (so m_rot . w
= q . theta_dot; valid for |RUD| < 90 deg). The hand's own centre of rotation is the point
c = centre_offset (COR axes) of the moving mount; its displacement u_c = u + (R - I) c
(neutral axes) is resisted by the capsule and cartilage, f_n = -K_t u_c - D_t R (v + w x c)
(K_t, D_t diagonal in neutral axes), acting at c:

    wrench = [f_b; m_rot + c x f_b],   f_b = R^T f_n.

At neutral (delta = 0) the wrench is the elastic moment of the mounting posture (zero for
mount_angles = 0). Stateless: advance and reset do nothing. ``linearization`` is the exact
local (c, K, D) in closed form (one compiled call, ~15 us with the Python call; the rig
calls it once per 1 ms cycle): with a body perturbation eta of R (R -> R exp(eta)),
d theta / d eta = A, and d / d phi = d / d eta J_r(phi). The exponential is not capped: at
twice the FE range of motion the moment is ~600 N*m (a real specimen would have failed).

Carpal kinematics (ground truth of a bone-pin analysis; ``carpal_angles``): per bone b of
SCA, LUN, TRI, CAP the [FE, RUD, PS] rotation relative to the radius,

    FE_b  = r_fe,b(sign FE) FE + q_fe,b FE^2 + c_b RUD
    RUD_b = r_rud,b(sign RUD) RUD + q_rud,b RUD^2,    PS_b = r_ps,b PS

(c_b < 0: the proximal row flexes in radial and extends in ulnar deviation); MET (the third
metacarpal) is the wrist angle itself.
"""
from __future__ import annotations

import functools
from importlib import resources
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numba as nb
import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator
from scipy.optimize import brentq

from hexabio_biomech import anatomy
from hexabio_core.schema import (
    Finite,
    NonNegative,
    Positive,
    PositiveVec3,
    read_yaml,
    StrictModel,
    Vec3,
)
from hexabio_sim.physics import rotvec
from hexabio_sim.specimens.base import Specimen, SpecimenError, validate_spec

ANGLES = ('fe', 'rud', 'ps')
BONES = ('SCA', 'LUN', 'TRI', 'CAP', 'MET')
Pair = Annotated[list[Positive], Field(min_length=2, max_length=2)]
RatioPair = Annotated[list[NonNegative], Field(min_length=2, max_length=2)]
NonNegativeVec3 = Annotated[list[NonNegative], Field(min_length=3, max_length=3)]


class AngleSpec(StrictModel):
    """One JCS angle's passive moment and damping.

    Pairs are [negative direction, positive direction]: FE [extension, flexion], RUD
    [radial, ulnar], PS [supination, pronation] (right hand).

    Attributes
    ----------
    range_of_motion : [neg, pos]
        rad at reference_moment.
    end_stiffness : [neg, pos]
        N*m/rad, dM/dtheta there.
    neutral_stiffness : float
        N*m/rad, k0.
    damping : float
        N*m*s/rad.
    """

    range_of_motion: Pair          # rad at reference_moment
    end_stiffness: Pair            # N*m/rad, dM/dtheta there
    neutral_stiffness: NonNegative  # N*m/rad, k0
    damping: NonNegative           # N*m*s/rad


class Angles(StrictModel):
    """The three JCS angles, [FE, RUD, PS].

    Attributes
    ----------
    fe, rud, ps : AngleSpec
    """

    fe: AngleSpec
    rud: AngleSpec
    ps: AngleSpec


class BoneSpec(StrictModel):
    """A carpal bone's rotation relative to the radius per wrist angle (rad/rad).

    Attributes
    ----------
    fe_ratio : [extension, flexion]
        r_fe, rad/rad.
    rud_ratio : [radial, ulnar]
        r_rud, rad/rad.
    ps_ratio : float
        r_ps, rad/rad.
    fe_quadratic : float
        1/rad: FE_b += q FE^2 (default 0).
    rud_quadratic : float
        1/rad (default 0).
    fe_per_rud : float
        FE_b += c RUD (rad/rad; default 0).
    """

    fe_ratio: RatioPair            # [extension, flexion]
    rud_ratio: RatioPair           # [radial, ulnar]
    ps_ratio: NonNegative
    fe_quadratic: Finite = 0.0     # 1/rad: FE_b += q FE^2
    rud_quadratic: Finite = 0.0    # 1/rad
    fe_per_rud: Finite = 0.0       # FE_b += c RUD (rad/rad)


class Carpal(StrictModel):
    """The carpal bones of ``carpal_angles``.

    Attributes
    ----------
    SCA, LUN, TRI, CAP : BoneSpec
    """

    SCA: BoneSpec
    LUN: BoneSpec
    TRI: BoneSpec
    CAP: BoneSpec


class WristSpecimenSpec(StrictModel):
    """A ``wrist`` specimen file (WristSpecimen, module docstring).

    Attributes
    ----------
    schema_version : 1
        The file's schema version.
    name : str
        The specimen's name.
    model : 'wrist'
        The model.
    description : str
        Free text (default '').
    mount_angles : [FE, RUD, PS]
        rad, of the potted hand (default 0); RUD within +-1.2 rad (the JCS is singular at
        90 deg).
    reference_moment : float
        N*m, at which range_of_motion is given.
    angles : Angles
        Each direction's end_stiffness above its secant stiffness at the range_of_motion,
        and k0 * range_of_motion below reference_moment.
    centre_offset : [x, y, z]
        m, COR axes, within 0.05 m of the rig COR.
    translational_stiffness : [x, y, z]
        N/m, neutral axes.
    translational_damping : [x, y, z]
        N*s/m.
    carpal : Carpal
    """

    schema_version: Literal[1]
    name: str
    model: Literal['wrist']
    description: str = ''
    mount_angles: Vec3 = [0.0, 0.0, 0.0]  # rad, [FE, RUD, PS] of the potted hand
    reference_moment: Positive  # N*m, at which range_of_motion is given
    angles: Angles
    centre_offset: Vec3  # m, COR axes
    translational_stiffness: PositiveVec3  # N/m, neutral axes
    translational_damping: NonNegativeVec3  # N*s/m
    carpal: Carpal

    @model_validator(mode='after')
    def _consistent(self):
        if abs(self.mount_angles[1]) >= 1.2:
            raise ValueError('mount_angles.1 (RUD) must be within +-1.2 rad (the JCS is '
                             'singular at 90 deg)')
        if np.linalg.norm(self.centre_offset) > 0.05:
            raise ValueError('centre_offset must be within 0.05 m of the rig COR')
        Mr = self.reference_moment
        for a in ANGLES:
            s: AngleSpec = getattr(self.angles, a)
            for j in range(2):
                rom, kend = s.range_of_motion[j], s.end_stiffness[j]
                me = Mr - s.neutral_stiffness * rom
                if me <= 0.0:
                    raise ValueError(f'angles.{a}.neutral_stiffness: k0 * range_of_motion.{j}'
                                     f' reaches reference_moment {Mr} N*m: no stiffening left')
                if (kend - s.neutral_stiffness) * rom <= 1.01 * me:
                    raise ValueError(f'angles.{a}.end_stiffness.{j} ({kend:.4g} N*m/rad) must '
                                     f'exceed the secant stiffness {Mr / rom:.4g} N*m/rad at '
                                     f'the range_of_motion (the joint stiffens)')
        return self


# --- compiled kernel ----------------------------------------------------------------------

_JIT = dict(cache=True, nogil=True, error_model='numpy', fastmath=False)
# prm rows (one column per angle FE, RUD, PS)
P_K0, P_A_NEG, P_A_POS, P_TR_NEG, P_TR_POS, P_D = range(6)
N_PRM = 6
# trans rows: K_t, D_t, centre_offset
T_K, T_D, T_C = range(3)


@nb.njit(**_JIT)
def _mm(A, B):
    n, k, m = A.shape[0], A.shape[1], B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for l in range(k):
                s += A[i, l] * B[l, j]
            C[i, j] = s
    return C


@nb.njit(**_JIT)
def _mv(A, x):
    y = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        for l in range(A.shape[1]):
            y[i] += A[i, l] * x[l]
    return y


@nb.njit(**_JIT)
def _skew(v):
    S = np.zeros((3, 3))
    S[0, 1], S[0, 2], S[1, 2] = -v[2], v[1], -v[0]
    S[1, 0], S[2, 0], S[2, 1] = v[2], -v[1], v[0]
    return S


@nb.njit(**_JIT)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@nb.njit(**_JIT)
def elastic_moment(prm, i, t):
    """Resistive moment M_i(t) and its slope M_i'(t) of angle i at t rad, N*m and N*m/rad."""
    if t >= 0.0:
        a, tr, s = prm[P_A_POS, i], prm[P_TR_POS, i], 1.0
    else:
        a, tr, s = prm[P_A_NEG, i], prm[P_TR_NEG, i], -1.0
    e = math.exp(abs(t) / tr)
    return prm[P_K0, i] * t + s * a * (e - 1.0), prm[P_K0, i] + a / tr * e


@nb.njit(**_JIT)
def wrist_eval(Tn, T, V, prm, trans, Rm, jac):
    """The wrist model of the module docstring at one COR pose and twist (compiled).

    Parameters
    ----------
    Tn : (4, 4) ndarray
        T_base_neutral, m.
    T : (4, 4) ndarray
        The COR pose in base, m.
    V : (6,) ndarray
        The COR's body twist [v; w], m/s and rad/s, COR axes.
    prm : (N_PRM, 3) ndarray
        The angles' moment parameters (P_*), one column per FE, RUD, PS.
    trans : (3, 3) ndarray
        Rows K_t (N/m), D_t (N*s/m), centre_offset (m) (T_*).
    Rm : (3, 3) ndarray
        R_mount.
    jac : bool
        Whether to compute c, K and D.

    Returns
    -------
    tuple
        (wrench (6,), c (6,), K (6, 6), D (6, 6), delta (6,), theta (3,)): N and N*m,
        the linearization (c, K, D only when jac, else zeros), the deformation (m, rad)
        and the JCS angles (rad).
    """
    u = np.zeros(3)
    R = np.zeros((3, 3))
    for i in range(3):
        for k in range(3):
            u[i] += Tn[k, i] * (T[k, 3] - Tn[k, 3])
            for j in range(3):
                R[i, j] += Tn[k, i] * T[k, j]
    phi = np.empty(3)
    rotvec(R, phi)
    Rw = _mm(R, Rm)
    th = np.array([math.atan2(-Rw[0, 1], Rw[1, 1]),
                   math.atan2(Rw[2, 1], math.hypot(Rw[2, 0], Rw[2, 2])),
                   math.atan2(-Rw[2, 0], Rw[2, 2])])
    sb, cb, sc, cc = math.sin(th[1]), math.cos(th[1]), math.sin(th[2]), math.cos(th[2])
    Ei = np.array([[-sc / cb, 0.0, cc / cb], [cc, 0.0, sc], [sb * sc / cb, 1.0, -sb * cc / cb]])
    RmT = Rm.T.copy()
    A = _mm(Ei, RmT)
    v, w = V[:3], V[3:]
    thd = _mv(A, w)
    q = np.empty(3)
    dM = np.empty(3)
    for i in range(3):
        M, dM[i] = elastic_moment(prm, i, th[i])
        q[i] = -(M + prm[P_D, i] * thd[i])
    mrot = _mv(A.T.copy(), q)
    c0 = trans[T_C]
    g = v + _cross(w, c0)
    uc = u + _mv(R, c0) - c0
    Rg = _mv(R, g)
    fn = -trans[T_K] * uc - trans[T_D] * Rg
    fb = _mv(R.T.copy(), fn)
    wrench = np.concatenate((fb, mrot + _cross(c0, fb)))
    delta = np.concatenate((u, phi))
    cvec = np.zeros(6)
    K = np.zeros((6, 6))
    D = np.zeros((6, 6))
    if not jac:
        return wrench, cvec, K, D, delta, th
    # d/d eta (body perturbation of R)
    dEb = np.array([[-sc * sb / cb ** 2, 0.0, cc * sb / cb ** 2], [0.0, 0.0, 0.0],
                    [sc / cb ** 2, 0.0, -cc / cb ** 2]])
    dEc = np.array([[-cc / cb, 0.0, -sc / cb], [-sc, 0.0, cc], [sb * cc / cb, 0.0, sb * sc / cb]])
    dAb = _mm(dEb, RmT)
    dAc = _mm(dEc, RmT)
    gb, gc = _mv(dAb, w), _mv(dAc, w)
    Bq = np.zeros((3, 3))  # d theta_dot / d theta: columns 1, 2
    for i in range(3):
        Bq[i, i] = dM[i]
        Bq[i, 1] += prm[P_D, i] * gb[i]
        Bq[i, 2] += prm[P_D, i] * gc[i]
    dm = -_mm(A.T.copy(), _mm(Bq, A))
    ab, ac = _mv(dAb.T.copy(), q), _mv(dAc.T.copy(), q)
    for i in range(3):
        for j in range(3):
            dm[i, j] += ab[i] * A[1, j] + ac[i] * A[2, j]
    Cx = _skew(c0)
    KR = np.empty((3, 3))
    DR = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            KR[i, j] = trans[T_K, i] * R[i, j]
            DR[i, j] = trans[T_D, i] * R[i, j]
    RT = R.T.copy()
    df = _skew(fb) + _mm(RT, _mm(KR, Cx) + _mm(DR, _skew(g)))
    dmt = dm + _mm(Cx, df)
    # right Jacobian of exp at phi
    t2 = phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2
    t = math.sqrt(t2)
    if t < 1e-6:
        a1, a2 = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        a1, a2 = (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    P = _skew(phi)
    Jr = np.eye(3) - a1 * P + a2 * _mm(P, P)
    Kf, Km = _mm(df, Jr), _mm(dmt, Jr)
    Ku = _mm(RT, np.diag(trans[T_K]))
    Ku_m = _mm(Cx, Ku)
    DF = _mm(RT, DR)
    DFC = _mm(DF, Cx)
    Dw = _mm(A.T.copy(), _mm(np.diag(prm[P_D]), A))
    CDFC = _mm(Cx, DFC)
    CDF = _mm(Cx, DF)
    for i in range(3):
        for j in range(3):
            K[i, j] = Ku[i, j]
            K[3 + i, j] = Ku_m[i, j]
            K[i, 3 + j] = -Kf[i, j]
            K[3 + i, 3 + j] = -Km[i, j]
            D[i, j] = DF[i, j]
            D[i, 3 + j] = -DFC[i, j]
            D[3 + i, j] = CDF[i, j]
            D[3 + i, 3 + j] = Dw[i, j] - CDFC[i, j]
    cvec = wrench + _mv(K, delta) + _mv(D, V)
    return wrench, cvec, K, D, delta, th


# --- the specimen -------------------------------------------------------------------------

def fit_exponential(rom: float, moment: float, end_stiffness: float,
                    k0: float) -> tuple[float, float]:
    """Fit (A, theta_ref) of one direction's exponential (the module docstring's fit).

    k0 rom + A (e^(rom/theta_ref) - 1) = moment and k0 + A / theta_ref e^(rom/theta_ref)
    = end_stiffness.

    Parameters
    ----------
    rom : float
        Range of motion, rad.
    moment : float
        The moment there, N*m.
    end_stiffness : float
        dM/dtheta there, N*m/rad.
    k0 : float
        Neutral stiffness, N*m/rad.

    Returns
    -------
    A : float
        N*m.
    theta_ref : float
        rad.

    Raises
    ------
    ValueError
        No stiffening fit: end_stiffness not above the secant stiffness.
    """
    me = moment - k0 * rom
    r = (end_stiffness - k0) * rom / me
    if not (me > 0.0 and r > 1.0):
        raise ValueError('no stiffening fit: need end_stiffness above the secant stiffness')
    x = brentq(lambda x: x / -math.expm1(-x) - r, 1e-9, r + 2.0, xtol=1e-14, rtol=1e-14)
    return me / math.expm1(x), rom / x


class WristSpecimen(Specimen):
    """The cadaver wrist of the module docstring (stateless).

    Parameters
    ----------
    spec : WristSpecimenSpec
        The validated specimen file.
    T_base_neutral : (4, 4) array_like
        The COR pose at which it is undeformed, in base (m).

    Attributes
    ----------
    spec, name
        The file and its name.
    T_base_neutral : (4, 4) ndarray
        As given, read-only.
    R_mount : (3, 3) ndarray
        The posture the hand was potted in (mount_angles).
    """

    def __init__(self, spec: WristSpecimenSpec, T_base_neutral: npt.ArrayLike):
        self.spec = spec
        self.name = spec.name
        self.T_base_neutral = np.array(T_base_neutral, dtype=float)
        self.T_base_neutral.setflags(write=False)
        prm = np.zeros((N_PRM, 3))
        for i, a in enumerate(ANGLES):
            s: AngleSpec = getattr(spec.angles, a)
            prm[P_K0, i] = s.neutral_stiffness
            prm[P_D, i] = s.damping
            for j, (pa, pt) in enumerate(((P_A_NEG, P_TR_NEG), (P_A_POS, P_TR_POS))):
                prm[pa, i], prm[pt, i] = fit_exponential(
                    s.range_of_motion[j], spec.reference_moment, s.end_stiffness[j],
                    s.neutral_stiffness)
        self._prm = prm
        self._trans = np.array([spec.translational_stiffness, spec.translational_damping,
                                spec.centre_offset], dtype=float)
        self.R_mount = anatomy.wrist_rotation(spec.mount_angles)

    def _eval(self, T_base_cor, twist_cor, jac):
        return wrist_eval(self.T_base_neutral, np.ascontiguousarray(T_base_cor, dtype=float),
                          np.ascontiguousarray(twist_cor, dtype=float), self._prm,
                          self._trans, self.R_mount, jac)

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
            The wrench [f_b; m_rot + c x f_b], N and N*m.
        """
        return self._eval(T_base_cor, twist_cor, False)[0]

    def linearization(self, T_base_cor: npt.ArrayLike,
                      twist_cor: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The exact local model (c, K, D) in closed form, one compiled call.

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
        _, c, K, D, _, _ = self._eval(T_base_cor, twist_cor, True)
        return c, K, D

    def wrist_angles(self, T_base_cor: npt.ArrayLike) -> np.ndarray:
        """JCS [FE, RUD, PS] (rad) of the hand at COR pose(s) T (4, 4) or (N, 4, 4).

        Parameters
        ----------
        T_base_cor : (4, 4) or (N, 4, 4) array_like
            The COR pose(s) in base (m).

        Returns
        -------
        (3,) or (N, 3) ndarray
            The angles, rad.
        """
        T = np.asarray(T_base_cor, dtype=float)
        R = self.T_base_neutral[:3, :3].T @ T[..., :3, :3] @ self.R_mount
        return anatomy.joint_angles(R)

    def elastic_moment(self, angle: int, theta: npt.ArrayLike) -> np.ndarray:
        """Resistive moment M_i(theta) (N*m) of JCS angle i (0 FE, 1 RUD, 2 PS).

        Parameters
        ----------
        angle : int
            i: 0 FE, 1 RUD, 2 PS.
        theta : array_like
            Angles, rad.

        Returns
        -------
        ndarray
            M_i(theta), N*m, of theta's shape.
        """
        th = np.asarray(theta, dtype=float)
        return np.vectorize(lambda t: elastic_moment(self._prm, angle, t)[0])(th)

    def rom_at(self, moment: float | None = None) -> np.ndarray:
        """Range of motion where the elastic moment of the angle alone reaches moment.

        Parameters
        ----------
        moment : float or None, optional
            The moment, N*m (default: the file's reference_moment).

        Returns
        -------
        (3, 2) ndarray
            Range of motion, rad, [negative, positive] magnitudes per angle (FE, RUD, PS).
        """
        m = self.spec.reference_moment if moment is None else float(moment)
        out = np.empty((3, 2))
        for i in range(3):
            for j, s in enumerate((-1.0, 1.0)):
                f = lambda t: s * elastic_moment(self._prm, i, s * t)[0] - m  # noqa: E731
                hi = 0.1
                while f(hi) < 0.0:
                    hi *= 2.0
                out[i, j] = brentq(f, 0.0, hi, xtol=1e-13)
        return out

    def carpal_angles(self, wrist_angles: npt.ArrayLike) -> dict[str, np.ndarray]:
        """The carpal bones' angles at the wrist JCS angles, with this specimen's carpal spec.

        Parameters
        ----------
        wrist_angles : (3,) or (N, 3) array_like
            [FE, RUD, PS], rad.

        Returns
        -------
        dict of str to ndarray
            Per bone of BONES its [FE, RUD, PS], rad (module-level carpal_angles).
        """
        return carpal_angles(wrist_angles, self.spec.carpal)


def carpal_angles(wrist_angles: npt.ArrayLike, carpal: Carpal | None = None
                  ) -> dict[str, np.ndarray]:
    """Per bone of BONES its [FE, RUD, PS] (rad) relative to the radius (module docstring).

    Parameters
    ----------
    wrist_angles : (3,) or (N, 3) array_like
        The wrist JCS angles [FE, RUD, PS], rad.
    carpal : Carpal or None, optional
        The bones' spec (default: the default file's).

    Returns
    -------
    dict of str to ndarray
        {bone: (3,) or (N, 3)}, rad; MET is the wrist angle itself.

    Raises
    ------
    ValueError
        When wrist_angles is not (3,) or (N, 3).
    """
    th = np.asarray(wrist_angles, dtype=float)
    if th.shape[-1:] != (3,) or th.ndim > 2:
        raise ValueError(f'wrist_angles must have shape (3,) or (N, 3), got {th.shape}')
    if carpal is None:
        carpal = _default_carpal()
    fe, rud, ps = th[..., 0], th[..., 1], th[..., 2]
    out = {}
    for b in BONES[:-1]:
        s: BoneSpec = getattr(carpal, b)
        out[b] = np.stack([np.where(fe < 0, s.fe_ratio[0], s.fe_ratio[1]) * fe
                           + s.fe_quadratic * fe ** 2 + s.fe_per_rud * rud,
                           np.where(rud < 0, s.rud_ratio[0], s.rud_ratio[1]) * rud
                           + s.rud_quadratic * rud ** 2,
                           s.ps_ratio * ps], axis=-1)
    out['MET'] = th.copy()
    return out


@functools.cache
def _default_carpal() -> Carpal:
    doc = read_yaml(default_wrist_path(), SpecimenError, 'specimen file')
    return WristSpecimenSpec.model_validate(doc).carpal


def wrist_from_spec_dict(rig, data: Any, source: str) -> WristSpecimen:
    """Build a WristSpecimen from a parsed ``wrist`` document, at the rig's neutral pose.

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
    WristSpecimen
        The specimen.

    Raises
    ------
    SpecimenError
        The document is malformed; the message names the file and the field.
    """
    return WristSpecimen(validate_spec(WristSpecimenSpec, data, source),
                         rig.T_home @ rig.T_platform_cor)


def default_wrist_path() -> Path:
    """The shipped wrist file, config/specimen_cadaver_wrist.yaml."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'specimen_cadaver_wrist.yaml'))


# --- random specimens ---------------------------------------------------------------------

def random_wrist_dict(rng: np.random.Generator, base: dict | None = None,
                      name: str | None = None) -> dict:
    """A plausible random cadaver wrist document from base (default: the shipped file).

    Per JCS angle a stiffness factor s, log-uniform in [0.6, 1.6], scales the end and neutral
    stiffness and the damping; each direction's range of motion scales by s^-1/2 times a
    factor uniform in [0.85, 1.15] (stiffer joints move less; the fit stays a stiffening
    one). The translational stiffness and damping scale by one factor in [0.6, 1.6];
    centre_offset gets uniform +-3 mm per axis; every carpal ratio and coupling its own
    factor uniform in [0.85, 1.15]. mount_angles and reference_moment stay.

    Parameters
    ----------
    rng : numpy.random.Generator
        The factors' generator.
    base : dict or None, optional
        A wrist document (default: the shipped file).
    name : str or None, optional
        The document's name (default: base's name + '-random').

    Returns
    -------
    dict
        The document, validated, its description naming the factors.

    Raises
    ------
    SpecimenError
        When the shipped file cannot be read or is not YAML.
    pydantic.ValidationError
        When base or the drawn document is not a valid wrist document.
    """
    if base is None:
        base = read_yaml(default_wrist_path(), SpecimenError, 'specimen file')
    doc = WristSpecimenSpec.model_validate(base).model_dump(mode='json')
    u = rng.uniform
    factors = {}
    for a in ANGLES:
        ax = doc['angles'][a]
        s = float(np.exp(u(np.log(0.6), np.log(1.6))))
        rf = [s ** -0.5 * float(u(0.85, 1.15)) for _ in range(2)]
        factors[a] = {'stiffness': round(s, 4), 'rom': [round(f, 4) for f in rf]}
        ax['end_stiffness'] = [v * s for v in ax['end_stiffness']]
        ax['neutral_stiffness'] *= s
        ax['damping'] *= s
        ax['range_of_motion'] = [v * f for v, f in zip(ax['range_of_motion'], rf)]
    st = float(np.exp(u(np.log(0.6), np.log(1.6))))
    doc['translational_stiffness'] = [v * st for v in doc['translational_stiffness']]
    doc['translational_damping'] = [v * st for v in doc['translational_damping']]
    doc['centre_offset'] = [v + float(u(-3e-3, 3e-3)) for v in doc['centre_offset']]
    for bone in doc['carpal'].values():
        for key in ('fe_ratio', 'rud_ratio'):
            bone[key] = [v * float(u(0.85, 1.15)) for v in bone[key]]
        for key in ('ps_ratio', 'fe_per_rud'):
            bone[key] *= float(u(0.85, 1.15))
    doc['name'] = name or f'{doc["name"]}-random'
    doc['description'] = (f'random wrist from {base["name"]}: angle factors {factors}, '
                          f'translational stiffness x{st:.3f}')
    return WristSpecimenSpec.model_validate(doc).model_dump(mode='json')
