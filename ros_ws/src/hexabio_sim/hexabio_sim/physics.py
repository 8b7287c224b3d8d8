"""Compiled physics of the simulated rig, stepped at the physics rate.

Six ballscrew legs and drives, the platform, the structure's quasi-static compliance and
the specimen.

Why compiled: the step runs at >= 5 kHz inside the 1 kHz loop and the offline runner must
reach 20x real time, so ten substeps get ~20 us; a Python substep alone costs more.

Model (SI; spatial vectors [linear; angular]):
- Leg i: a nut driven by the motor through the ballscrew (reflected mass m_eq = J (2 pi /
  lead)^2) sets the length L_nut; the leg between the nut and the joint centres A_i, P_i is
  a spring of the rig's axial stiffness k behind a dead zone of the backlash b:
  f = k dz(L_nut - L_geo, b / 2) + c d/dt(L_nut - L_geo) while engaged (clipped so that
  an engaged side only pushes or only pulls), f > 0 pushes the platform away from A_i.
- Drive i (FPGA inner loops at the physics rate): POSITION = P position loop on the
  (quantised) motor encoder into the velocity loop; VELOCITY = PI velocity loop; FORCE =
  torque f lead / (2 pi eta); the torque saturates at the peak torque and lags through a
  first-order current loop. HOLD = the brake locks the nut; the drive keeps its torque on the
  load behind the brake, so releasing is bumpless. Friction on the nut: exact implicit
  stick-slip Coulomb + viscous.
- Platform: the rigid body of the actuator joints P_i (the "platform" frame platform), body
  twist V at its origin, Newton-Euler with its spatial inertia (built with pinocchio),
  loaded by the legs, gravity and the specimen wrench; semi-implicit Euler.
- Structure (massless, quasi-static, from the last specimen wrench w): the specimen mount
  is T_platform Exp(C_pa w_p); the sensing hub (joints E_i) is the mount Exp(-C_ps w_p); the
  actuator and sensing base joints A_i, B_i move rigidly by C_fa w_h, C_fs w_h about the
  home platform origin (w_p: w at the platform origin in platform axes; w_h: at the home
  platform origin in base axes). The reaction mount is fixed: it is the specimen's ground.
- Specimen: the local linear model c - K delta - D V_cor of specimen.Specimen (delta: COR
  displacement from neutral, see specimen.py), refreshed once per cycle by the caller.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numba as nb
import numpy as np
import pinocchio as pin

from hexabio_core.hardware import MODE_FORCE, MODE_HOLD, MODE_POSITION
from hexabio_kinematics.transforms import force_transform

_JIT = dict(cache=True, nogil=True, error_model='numpy',
            fastmath={'contract', 'arcp', 'nsz', 'reassoc'})
_INLINE = dict(_JIT, inline='always')

# --- state vector x (float64) ---------------------------------------------------------------
X_LNUT = 0     # (6) leg length set by the nut (motor encoder length), m
X_VNUT = 6     # (6) nut velocity, m/s
X_TORQUE = 12  # (6) motor torque (current-loop output), N m
X_INTEG = 18   # (6) velocity-loop integrator, N m
X_POS = 24     # (3) platform origin in base, m
X_ROT = 27     # (9) R_base_platform, row-major
X_TWIST = 36   # (6) platform body twist at its origin, platform axes, m/s and rad/s
X_WCOR = 42    # (6) specimen wrench on the platform at the COR, COR axes, N and N m
X_FLEG = 48    # (6) leg axial force, N (+ = push)
X_LGEO = 54    # (6) actuator leg joint-centre distance |P_i - A_i|, m
X_LSEN = 60    # (6) sensing leg length |E_i - B_i|, m
X_RCOR = 66    # (9) R_base_cor of the specimen mount, row-major
X_PCOR = 75    # (3) COR of the specimen mount in base, m
X_VCOR = 78    # (6) COR body twist, COR axes
X_UB = 84      # (18) actuator leg unit vectors in platform axes, row per leg
X_WNET = 102   # (6) net wrench on the platform at its origin, platform axes
X_BRAKED = 108  # 1.0 while the nuts are locked
X_SIZE = 109

# --- parameter vector prm -------------------------------------------------------------------
P_MEQ = 0      # reflected mass at the nut, kg
P_KV = 1       # velocity-loop gain, N m / (m/s)
P_TI = 2       # velocity-loop integral time, s
P_KP = 3       # position-loop gain, 1/s
P_TPEAK = 4    # peak motor torque, N m
P_TAU_I = 5    # current-loop time constant, s
P_GAMMA = 6    # nut force per motor torque, N / (N m)
P_FC = 7       # Coulomb friction, N
P_CV = 8       # viscous friction, N s/m
P_HB = 9       # half backlash, m
P_CLEG = 10    # leg damping, N s/m
P_VMAX = 11    # drive speed limit of the position loop, m/s
P_RES = 12     # motor encoder resolution at the nut, m (0: ideal)
P_LO = 13      # actuator stroke, m
P_HI = 14
P_G = 15       # (3) gravity in base, m/s^2
P_KLEG = 18    # (6) leg axial stiffness, N/m
P_MASS = 24    # platform mass, kg
P_COM = 25     # (3) platform COM in platform, m
P_SIZE = 28

# geo (4, 6, 3): joint centres
G_A, G_P, G_B, G_E = 0, 1, 2, 3
# mats (9, 6, 6)
M_CPA, M_CPS, M_CFA, M_CFS, M_INERTIA, M_INERTIA_INV, M_XF_PCOR, M_KSPEC, M_DSPEC = range(9)
# frames (3, 4, 4)
F_PCOR, F_NEUTRAL, F_HOME = 0, 1, 2
# command / input vector inp
I_MODE = 0     # one of MODE_*
I_LEN = 1      # (6) m
I_VEL = 7      # (6) m/s
I_FORCE = 13   # (6) N
I_WSPEC = 19   # (6) constant term c of the specimen's linear model (plus external wrench)
I_WPLAT = 25   # (6) wrench on the platform body at its origin, platform axes, that bypasses the
#                load cell (the redundant leg's), held over a step
I_SIZE = 31

STEP_OK = -1
STEP_NOT_FINITE = -2

# scratch vector of evaluate/_platform (no allocation inside the substep loop)
S_WP, S_DPA, S_DPS, S_WH, S_DFA, S_DFS, S_DELTA, S_KD, S_DV, S_ACC = range(0, 60, 6)
S_RM = 60      # (9)
S_RREL = 69    # (9)
S_RV = 78      # (3)
S_E = 81       # (9)
S_OUT = 90     # (9)
S_H = 99       # (6)
S_R = 105      # (6)
S_SIZE = 111


@dataclass(frozen=True, eq=False)
class PhysicsModel:
    """The constant arrays of the compiled step (see the layout constants above).

    Attributes
    ----------
    prm : (P_SIZE,) ndarray
        Drive, leg and platform parameters (P_*), SI; read-only.
    geo : (4, 6, 3) ndarray
        Joint centres (G_*): actuator base A_i and platform P_i, sensing base B_i and hub
        E_i, m, in base (A, B) and platform (P, E); read-only.
    mats : (9, 6, 6) ndarray
        Compliances, the platform's spatial inertia and its inverse, the force transform
        COR -> platform and the specimen's K and D (M_*); writable (for K and D).
    frames : (3, 4, 4) ndarray
        T_platform_specimen_cor, the neutral COR pose in base and T_base_platform at home
        (F_*), m; read-only.
    """

    prm: np.ndarray
    geo: np.ndarray
    mats: np.ndarray
    frames: np.ndarray


def platform_inertia(params) -> pin.Inertia:
    """Spatial inertia of the platform at its origin (platform) from params.platform.

    Parameters
    ----------
    params : SimParams
        The simulation's parameters (platform mass, kg, COM, m, inertia diagonal, kg*m^2).

    Returns
    -------
    pinocchio.Inertia
        At the platform origin, platform axes.
    """
    p = params.platform
    return pin.Inertia(p.mass, np.array(p.com, dtype=float), np.diag(p.inertia_diagonal))


def build_model(rig, params) -> PhysicsModel:
    """Pack a Rig (hexabio_kinematics) and SimParams into the compiled step's arrays.

    The specimen's K and D (mats[M_KSPEC], mats[M_DSPEC]) start at zero: the caller writes
    the specimen's linearization there (the arrays are writable for that reason only).

    Parameters
    ----------
    rig : Rig
        The rig: joints, stroke, leg stiffness, compliances and frames.
    params : SimParams
        The simulation's parameters.

    Returns
    -------
    PhysicsModel
        The arrays (prm, geo and frames read-only).
    """
    d = params.drive
    gamma = d.force_per_torque
    m_eq = d.reflected_mass
    prm = np.zeros(P_SIZE)
    prm[P_MEQ] = m_eq
    prm[P_KV] = m_eq * 2 * math.pi * d.velocity_loop_bandwidth / gamma
    prm[P_TI] = d.velocity_integral_time
    prm[P_KP] = d.position_loop_gain
    prm[P_TPEAK] = d.motor_peak_torque
    prm[P_TAU_I] = 1.0 / (2 * math.pi * d.current_loop_bandwidth)
    prm[P_GAMMA] = gamma
    prm[P_FC] = d.coulomb_friction
    prm[P_CV] = d.viscous_friction
    prm[P_HB] = 0.5 * d.backlash
    prm[P_CLEG] = d.leg_damping
    prm[P_VMAX] = params.limits.max_leg_velocity
    prm[P_RES] = d.encoder_resolution
    prm[P_LO], prm[P_HI] = rig.actuator_stroke
    prm[P_G:P_G + 3] = params.physics.gravity
    prm[P_KLEG:P_KLEG + 6] = rig.leg_axial_stiffness
    prm[P_MASS] = params.platform.mass
    prm[P_COM:P_COM + 3] = params.platform.com
    geo = np.ascontiguousarray([rig.base_points, rig.platform_points,
                                rig.sensing_base_points, rig.sensing_platform_points],
                               dtype=float)
    M = platform_inertia(params).matrix()
    mats = np.zeros((9, 6, 6))
    mats[M_CPA] = rig.platform_compliance_actuator
    mats[M_CPS] = rig.platform_compliance_sensing
    mats[M_CFA] = rig.frame_compliance_actuator
    mats[M_CFS] = rig.frame_compliance_sensing
    mats[M_INERTIA] = M
    mats[M_INERTIA_INV] = np.linalg.inv(M)
    mats[M_XF_PCOR] = force_transform(rig.T_platform_cor)
    frames = np.ascontiguousarray([rig.T_platform_cor, rig.T_home @ rig.T_platform_cor,
                                   rig.T_home], dtype=float)
    for a in (prm, geo, frames):
        a.setflags(write=False)
    return PhysicsModel(prm=prm, geo=geo, mats=mats, frames=frames)


# --- small compiled helpers -----------------------------------------------------------------

@nb.njit(**_INLINE)
def _matvec6(A, v, out):
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += A[i, j] * v[j]
        out[i] = s


@nb.njit(**_INLINE)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@nb.njit(**_INLINE)
def _rot(R, k, v0, v1, v2):
    """Row k of R (flat, row-major 3x3) times v."""
    return R[3 * k] * v0 + R[3 * k + 1] * v1 + R[3 * k + 2] * v2


@nb.njit(**_INLINE)
def _rotT(R, k, v0, v1, v2):
    """Row k of R^T times v."""
    return R[k] * v0 + R[3 + k] * v1 + R[6 + k] * v2


@nb.njit(**_JIT)
def rotvec(R, out):
    """Rotation vector (3,) of a 3x3 rotation R (2-D array); angles below pi - 1e-6.

    Parameters
    ----------
    R : (3, 3) ndarray
        The rotation.
    out : (3,) ndarray
        Receives the rotation vector, rad.
    """
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    sx = 0.5 * (R[2, 1] - R[1, 2])
    sy = 0.5 * (R[0, 2] - R[2, 0])
    sz = 0.5 * (R[1, 0] - R[0, 1])
    s = math.sqrt(sx * sx + sy * sy + sz * sz)
    th = math.atan2(s, c)
    k = 1.0 + th * th / 6.0 if s < 1e-9 else th / s
    out[0] = k * sx
    out[1] = k * sy
    out[2] = k * sz


@nb.njit(**_JIT)
def platform_acceleration(M, Minv, V, F, a, scratch):
    """Body spatial acceleration (6,) into a: a = M^-1 (F - V x* (M V)).

    This is the free-flyer dynamics pinocchio's aba computes without gravity.

    Parameters
    ----------
    M, Minv : (6, 6) ndarray
        Spatial inertia at the body origin, body axes (kg, kg*m, kg*m^2), and its inverse.
    V : (6,) ndarray
        Body twist [v; w], m/s and rad/s.
    F : (6,) ndarray
        Applied body wrench [f; m] at the origin, body axes, N and N*m.
    a : (6,) ndarray
        Receives the acceleration, m/s^2 and rad/s^2.
    scratch : (12,) ndarray
        Scratch.
    """
    h = scratch[0:6]
    r = scratch[6:12]
    _matvec6(M, V, h)
    b0, b1, b2 = _cross(V[3], V[4], V[5], h[0], h[1], h[2])
    c0, c1, c2 = _cross(V[3], V[4], V[5], h[3], h[4], h[5])
    d0, d1, d2 = _cross(V[0], V[1], V[2], h[0], h[1], h[2])
    r[0] = F[0] - b0
    r[1] = F[1] - b1
    r[2] = F[2] - b2
    r[3] = F[3] - c0 - d0
    r[4] = F[4] - c1 - d1
    r[5] = F[5] - c2 - d2
    _matvec6(Minv, r, a)


@nb.njit(**_JIT)
def _rotate_body(R, h, w0, w1, w2, E, out):
    """R <- R Exp(h w): body-frame rotation update, Rodrigues' formula.

    R flat row-major; E, out (9,) scratch.
    """
    wx, wy, wz = h * w0, h * w1, h * w2
    th2 = wx * wx + wy * wy + wz * wz
    if th2 < 1e-30:
        return
    th = math.sqrt(th2)
    if th < 1e-4:
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    E[0] = 1.0 - b * (wy * wy + wz * wz)
    E[4] = 1.0 - b * (wx * wx + wz * wz)
    E[8] = 1.0 - b * (wx * wx + wy * wy)
    E[1] = -a * wz + b * wx * wy
    E[3] = a * wz + b * wx * wy
    E[2] = a * wy + b * wx * wz
    E[6] = -a * wy + b * wx * wz
    E[5] = -a * wx + b * wy * wz
    E[7] = a * wx + b * wy * wz
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = (R[3 * i] * E[j] + R[3 * i + 1] * E[3 + j]
                              + R[3 * i + 2] * E[6 + j])
    for k in range(9):
        R[k] = out[k]


@nb.njit(**_JIT)
def _orthonormalise(R, S, out):
    """One polar-decomposition iteration R <- R (3 I - R^T R) / 2.

    R flat row-major; S, out (9,) scratch.
    """
    for i in range(3):
        for j in range(3):
            S[3 * i + j] = -0.5 * (R[i] * R[j] + R[3 + i] * R[3 + j] + R[6 + i] * R[6 + j])
        S[4 * i] += 1.5
    for i in range(3):
        for j in range(3):
            out[3 * i + j] = (R[3 * i] * S[j] + R[3 * i + 1] * S[3 + j]
                              + R[3 * i + 2] * S[6 + j])
    for k in range(9):
        R[k] = out[k]


# --- the step -------------------------------------------------------------------------------

@nb.njit(**_JIT)
def evaluate(x, prm, geo, mats, frames, inp, s, sensing):
    """Forces and measurements at the current state, written into x's output slots.

    The structure's deflection (from the specimen wrench stored in x), leg lengths and
    forces, the new specimen wrench and the net platform wrench, all written into x's
    output slots (X_WCOR .. X_WNET); the sensing leg lengths too when sensing is True (the
    dynamics do not need them).

    Parameters
    ----------
    x : (X_SIZE,) ndarray
        The state (X_*), SI; its outputs updated.
    prm, geo, mats, frames : ndarray
        PhysicsModel's arrays.
    inp : (I_SIZE,) ndarray
        The command and inputs (I_*).
    s : (S_SIZE,) ndarray
        Scratch.
    sensing : bool
        Whether to compute the sensing leg lengths (X_LSEN) too.
    """
    R = x[X_ROT:X_ROT + 9]
    px, py, pz = x[X_POS], x[X_POS + 1], x[X_POS + 2]
    V = x[X_TWIST:X_TWIST + 6]
    T_pc = frames[F_PCOR]
    T_n = frames[F_NEUTRAL]
    hx, hy, hz = frames[F_HOME, 0, 3], frames[F_HOME, 1, 3], frames[F_HOME, 2, 3]
    wp = s[S_WP:S_WP + 6]
    dpa = s[S_DPA:S_DPA + 6]
    dps = s[S_DPS:S_DPS + 6]
    wh = s[S_WH:S_WH + 6]
    dfa = s[S_DFA:S_DFA + 6]
    dfs = s[S_DFS:S_DFS + 6]
    # structure deflection from the last specimen wrench
    _matvec6(mats[M_XF_PCOR], x[X_WCOR:X_WCOR + 6], wp)
    _matvec6(mats[M_CPA], wp, dpa)
    f0, f1, f2 = _rot(R, 0, wp[0], wp[1], wp[2]), _rot(R, 1, wp[0], wp[1], wp[2]), \
        _rot(R, 2, wp[0], wp[1], wp[2])
    m0, m1, m2 = _cross(px - hx, py - hy, pz - hz, f0, f1, f2)
    wh[0], wh[1], wh[2] = f0, f1, f2
    wh[3] = _rot(R, 0, wp[3], wp[4], wp[5]) + m0
    wh[4] = _rot(R, 1, wp[3], wp[4], wp[5]) + m1
    wh[5] = _rot(R, 2, wp[3], wp[4], wp[5]) + m2
    _matvec6(mats[M_CFA], wh, dfa)
    # specimen mount COR pose: T_platform Exp(dpa) T_platform_cor (first order in dpa)
    cx, cy, cz = T_pc[0, 3], T_pc[1, 3], T_pc[2, 3]
    e0, e1, e2 = _cross(dpa[3], dpa[4], dpa[5], cx, cy, cz)
    bx, by, bz = cx + e0 + dpa[0], cy + e1 + dpa[1], cz + e2 + dpa[2]
    x[X_PCOR] = px + _rot(R, 0, bx, by, bz)
    x[X_PCOR + 1] = py + _rot(R, 1, bx, by, bz)
    x[X_PCOR + 2] = pz + _rot(R, 2, bx, by, bz)
    Rm = s[S_RM:S_RM + 9].reshape((3, 3))  # R (I + [dpa_w]x)
    for i in range(3):
        r0, r1, r2 = R[3 * i], R[3 * i + 1], R[3 * i + 2]
        Rm[i, 0] = r0 + r1 * dpa[5] - r2 * dpa[4]
        Rm[i, 1] = r1 + r2 * dpa[3] - r0 * dpa[5]
        Rm[i, 2] = r2 + r0 * dpa[4] - r1 * dpa[3]
    for i in range(3):
        for j in range(3):
            x[X_RCOR + 3 * i + j] = Rm[i, 0] * T_pc[0, j] + Rm[i, 1] * T_pc[1, j] \
                + Rm[i, 2] * T_pc[2, j]
    # COR body twist (deflection rates neglected): Ad(T_pc^-1) V
    u0, u1, u2 = _cross(V[3], V[4], V[5], cx, cy, cz)
    vl0, vl1, vl2 = V[0] + u0, V[1] + u1, V[2] + u2
    for k in range(3):
        x[X_VCOR + k] = T_pc[0, k] * vl0 + T_pc[1, k] * vl1 + T_pc[2, k] * vl2
        x[X_VCOR + 3 + k] = T_pc[0, k] * V[3] + T_pc[1, k] * V[4] + T_pc[2, k] * V[5]
    # specimen: w = c - K delta - D V_cor
    delta = s[S_DELTA:S_DELTA + 6]
    dx, dy, dz = x[X_PCOR] - T_n[0, 3], x[X_PCOR + 1] - T_n[1, 3], x[X_PCOR + 2] - T_n[2, 3]
    Rrel = s[S_RREL:S_RREL + 9].reshape((3, 3))
    for i in range(3):
        delta[i] = T_n[0, i] * dx + T_n[1, i] * dy + T_n[2, i] * dz
        for j in range(3):
            Rrel[i, j] = (T_n[0, i] * x[X_RCOR + j] + T_n[1, i] * x[X_RCOR + 3 + j]
                          + T_n[2, i] * x[X_RCOR + 6 + j])
    rv = s[S_RV:S_RV + 3]
    rotvec(Rrel, rv)
    delta[3], delta[4], delta[5] = rv[0], rv[1], rv[2]
    kd = s[S_KD:S_KD + 6]
    dv = s[S_DV:S_DV + 6]
    _matvec6(mats[M_KSPEC], delta, kd)
    _matvec6(mats[M_DSPEC], x[X_VCOR:X_VCOR + 6], dv)
    for k in range(6):
        x[X_WCOR + k] = inp[I_WSPEC + k] - kd[k] - dv[k]
    # net wrench on the platform, body axes at its origin: specimen + gravity + the
    # redundant leg + the actuator legs
    W = x[X_WNET:X_WNET + 6]
    _matvec6(mats[M_XF_PCOR], x[X_WCOR:X_WCOR + 6], W)
    m = prm[P_MASS]
    g0 = m * _rotT(R, 0, prm[P_G], prm[P_G + 1], prm[P_G + 2])
    g1 = m * _rotT(R, 1, prm[P_G], prm[P_G + 1], prm[P_G + 2])
    g2 = m * _rotT(R, 2, prm[P_G], prm[P_G + 1], prm[P_G + 2])
    n0, n1, n2 = _cross(prm[P_COM], prm[P_COM + 1], prm[P_COM + 2], g0, g1, g2)
    W[0] += g0 + inp[I_WPLAT]
    W[1] += g1 + inp[I_WPLAT + 1]
    W[2] += g2 + inp[I_WPLAT + 2]
    W[3] += n0 + inp[I_WPLAT + 3]
    W[4] += n1 + inp[I_WPLAT + 4]
    W[5] += n2 + inp[I_WPLAT + 5]
    A = geo[G_A]
    P = geo[G_P]
    hb = prm[P_HB]
    cleg = prm[P_CLEG]
    for i in range(6):
        # base joint moved rigidly with the supporting frame about the home origin
        ax0, ax1, ax2 = A[i, 0] - hx, A[i, 1] - hy, A[i, 2] - hz
        q0, q1, q2 = _cross(dfa[3], dfa[4], dfa[5], ax0, ax1, ax2)
        a0, a1, a2 = A[i, 0] + dfa[0] + q0, A[i, 1] + dfa[1] + q1, A[i, 2] + dfa[2] + q2
        l0 = px + _rot(R, 0, P[i, 0], P[i, 1], P[i, 2]) - a0
        l1 = py + _rot(R, 1, P[i, 0], P[i, 1], P[i, 2]) - a1
        l2 = pz + _rot(R, 2, P[i, 0], P[i, 1], P[i, 2]) - a2
        L = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
        ub0 = _rotT(R, 0, l0, l1, l2) / L
        ub1 = _rotT(R, 1, l0, l1, l2) / L
        ub2 = _rotT(R, 2, l0, l1, l2) / L
        s0, s1, s2 = _cross(V[3], V[4], V[5], P[i, 0], P[i, 1], P[i, 2])
        Ldot = ub0 * (V[0] + s0) + ub1 * (V[1] + s1) + ub2 * (V[2] + s2)
        e = x[X_LNUT + i] - L
        ed = x[X_VNUT + i] - Ldot
        k = prm[P_KLEG + i]
        if e > hb:
            f = max(0.0, k * (e - hb) + cleg * ed)
        elif e < -hb:
            f = min(0.0, k * (e + hb) + cleg * ed)
        else:
            f = 0.0
        x[X_FLEG + i] = f
        x[X_LGEO + i] = L
        x[X_UB + 3 * i] = ub0
        x[X_UB + 3 * i + 1] = ub1
        x[X_UB + 3 * i + 2] = ub2
        t0, t1, t2 = _cross(P[i, 0], P[i, 1], P[i, 2], ub0, ub1, ub2)
        W[0] += f * ub0
        W[1] += f * ub1
        W[2] += f * ub2
        W[3] += f * t0
        W[4] += f * t1
        W[5] += f * t2
    if not sensing:
        return
    # sensing legs: E_i on the hub T_platform Exp(dpa) Exp(-dps), B_i moved with the frame
    _matvec6(mats[M_CPS], wp, dps)
    _matvec6(mats[M_CFS], wh, dfs)
    B = geo[G_B]
    E = geo[G_E]
    for i in range(6):
        q0, q1, q2 = _cross(dpa[3] - dps[3], dpa[4] - dps[4], dpa[5] - dps[5],
                            E[i, 0], E[i, 1], E[i, 2])
        eb0 = E[i, 0] + q0 + dpa[0] - dps[0]
        eb1 = E[i, 1] + q1 + dpa[1] - dps[1]
        eb2 = E[i, 2] + q2 + dpa[2] - dps[2]
        bx0, bx1, bx2 = B[i, 0] - hx, B[i, 1] - hy, B[i, 2] - hz
        r0, r1, r2 = _cross(dfs[3], dfs[4], dfs[5], bx0, bx1, bx2)
        l0 = px + _rot(R, 0, eb0, eb1, eb2) - (B[i, 0] + dfs[0] + r0)
        l1 = py + _rot(R, 1, eb0, eb1, eb2) - (B[i, 1] + dfs[1] + r1)
        l2 = pz + _rot(R, 2, eb0, eb1, eb2) - (B[i, 2] + dfs[2] + r2)
        x[X_LSEN + i] = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)


@nb.njit(**_JIT)
def _drives(h, x, prm, inp):
    """Advance the six drives and nuts by h from the leg forces in x.

    Returns the index of the first nut that left the stroke (the nuts are then braked),
    else STEP_OK.
    """
    mode = int(inp[I_MODE])
    gamma = prm[P_GAMMA]
    if mode == MODE_HOLD:
        tpk = prm[P_TPEAK]
        for i in range(6):
            x[X_VNUT + i] = 0.0
            x[X_TORQUE + i] = min(tpk, max(-tpk, x[X_FLEG + i] / gamma))
            x[X_INTEG + i] = x[X_TORQUE + i]
        x[X_BRAKED] = 1.0
        return STEP_OK
    if x[X_BRAKED] > 0.5:  # bumpless release: the integrator takes over the held load
        for i in range(6):
            ff = inp[I_FORCE + i] / gamma if mode != MODE_FORCE else 0.0
            x[X_INTEG + i] = x[X_TORQUE + i] - ff
        x[X_BRAKED] = 0.0
    m = prm[P_MEQ]
    kv = prm[P_KV]
    tpk = prm[P_TPEAK]
    res = prm[P_RES]
    alpha = 1.0 - math.exp(-h / prm[P_TAU_I])
    fc = prm[P_FC]
    hit = STEP_OK
    for i in range(6):
        v = x[X_VNUT + i]
        if mode == MODE_FORCE:
            t_ref = min(tpk, max(-tpk, inp[I_FORCE + i] / gamma))
        else:
            if mode == MODE_POSITION:
                # position-velocity command: between commands the drive moves its position
                # reference on at the commanded velocity (PVT), so a late command does not
                # leave a moving leg pulling back to a stale length
                inp[I_LEN + i] += h * inp[I_VEL + i]
                L = x[X_LNUT + i]
                Lq = res * math.floor(L / res + 0.5) if res > 0.0 else L
                vmax = prm[P_VMAX]
                v_ref = min(vmax, max(-vmax, inp[I_VEL + i] + prm[P_KP] * (inp[I_LEN + i] - Lq)))
            else:  # MODE_VELOCITY
                v_ref = inp[I_VEL + i]
            err = v_ref - v
            t_unsat = kv * err + x[X_INTEG + i] + inp[I_FORCE + i] / gamma
            t_ref = min(tpk, max(-tpk, t_unsat))
            # conditional integration (anti-windup): stop integrating into the saturation
            if t_ref == t_unsat or err * t_unsat < 0.0:
                x[X_INTEG + i] += kv * err * h / prm[P_TI]
        x[X_TORQUE + i] += alpha * (t_ref - x[X_TORQUE + i])
        # nut: m dv/dt = gamma tau - f_leg - viscous - Coulomb, implicit stick-slip
        s = m * v / h + gamma * x[X_TORQUE + i] - x[X_FLEG + i]
        if abs(s) <= fc:
            v_new = 0.0
        else:
            v_new = (s - math.copysign(fc, s)) / (m / h + prm[P_CV])
        x[X_VNUT + i] = v_new
        x[X_LNUT + i] += h * v_new
        if hit == STEP_OK and not (prm[P_LO] <= x[X_LNUT + i] <= prm[P_HI]):
            hit = i
    if hit != STEP_OK:
        inp[I_MODE] = MODE_HOLD
        for i in range(6):
            x[X_VNUT + i] = 0.0
        x[X_BRAKED] = 1.0
    return hit


@nb.njit(**_JIT)
def _platform(h, x, mats, s):
    """Advance the platform by h under the net wrench in x (semi-implicit Euler)."""
    V = x[X_TWIST:X_TWIST + 6]
    a = s[S_ACC:S_ACC + 6]
    platform_acceleration(mats[M_INERTIA], mats[M_INERTIA_INV], V, x[X_WNET:X_WNET + 6], a,
                          s[S_H:S_H + 12])
    for k in range(6):
        V[k] += h * a[k]
    R = x[X_ROT:X_ROT + 9]
    for k in range(3):
        x[X_POS + k] += h * _rot(R, k, V[0], V[1], V[2])
    _rotate_body(R, h, V[3], V[4], V[5], s[S_E:S_E + 9], s[S_OUT:S_OUT + 9])


def evaluate_state(model: PhysicsModel, x: np.ndarray, inp: np.ndarray) -> None:
    """evaluate() from Python: refresh x's outputs at its current state (no time step).

    Parameters
    ----------
    model : PhysicsModel
        The compiled step's arrays.
    x : (X_SIZE,) ndarray
        The state (X_*); its outputs, sensing lengths included, updated.
    inp : (I_SIZE,) ndarray
        The command and inputs (I_*).
    """
    evaluate(x, model.prm, model.geo, model.mats, model.frames, inp, np.empty(S_SIZE), True)


@nb.njit(**_JIT)
def step(n, h, x, prm, geo, mats, frames, inp):
    """Advance the rig by n substeps of h seconds.

    Precondition: x's outputs describe its current state (as after evaluate_state(), or a
    previous step()); call evaluate_state() after changing the specimen inputs. Afterwards
    they describe the end state.

    Parameters
    ----------
    n : int
        Number of substeps.
    h : float
        Substep, s.
    x : (X_SIZE,) ndarray
        The state (X_*), advanced in place.
    prm, geo, mats, frames : ndarray
        PhysicsModel's arrays.
    inp : (I_SIZE,) ndarray
        The command and inputs (I_*); in MODE_POSITION its lengths move on at the commanded
        velocities.

    Returns
    -------
    int
        STEP_OK, the index of the first leg whose nut left the actuator stroke (the nuts
        are then braked and inp[I_MODE] set to MODE_HOLD) or STEP_NOT_FINITE.
    """
    code = STEP_OK
    s = np.empty(S_SIZE)
    for k in range(n):
        hit = _drives(h, x, prm, inp)
        if code == STEP_OK:
            code = hit
        _platform(h, x, mats, s)
        if k == n - 1:
            _orthonormalise(x[X_ROT:X_ROT + 9], s[S_E:S_E + 9], s[S_OUT:S_OUT + 9])
        evaluate(x, prm, geo, mats, frames, inp, s, k == n - 1)
    for k in range(X_SIZE):
        if not math.isfinite(x[k]):
            return STEP_NOT_FINITE
    return code
