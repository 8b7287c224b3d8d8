"""Compiled kernels of the knee specimen (knee.py has the model's documentation).

``knee_eval`` is the wrench on the tibia at its frame's origin for a tibia pose and body
twist; ``knee_linearize`` the local (c, K, D) the rig's physics step uses, by central
differences of knee_eval in the displacement coordinates of specimen.py (24 evaluations,
~30 us: the rig calls it once per 1 ms cycle).

Layouts. geo (N_GEO, 3): rows G_*; cond (2, N_COND): one row per compartment [medial,
lateral]; lig (n, N_LIG): one row per ligament bundle; prm (N_PRM,): P_*.
``physics.rotvec`` is called, not copied (numba's cache is keyed on this file).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hexabio_sim.physics import rotvec

_JIT = dict(cache=True, nogil=True, error_model='numpy', fastmath=False)

# cond columns: femoral condyle centre (femur frame), its radius, plateau sphere centre
# (tibia frame), its radius, +1 concave (a cup: centre above) / -1 convex (centre below)
C_FEM = 0
C_RF = 3
C_TIB = 4
C_RT = 7
C_SHAPE = 8
N_COND = 9
# lig columns: femoral insertion (femur frame), tibial insertion (tibia frame), stiffness
# (N per unit strain), slack length (m), toe-region strain (the linear region from 2x)
L_FEM = 0
L_TIB = 3
L_K = 6
L_L0 = 7
L_EPS = 8
N_LIG = 9
# prm
P_KC = 0         # contact stiffness, N/m^1.5 (F = kc delta^1.5)
P_MU = 1         # friction coefficient of the articulation
P_VEPS = 2       # m/s, friction's regularisation speed
P_TAU = 3        # s, stiffness-proportional damping time
P_KIE = 4        # N*m/rad, internal-external rotation spring about its screw-home neutral
P_SH = 5         # rad, the screw-home internal rotation at full flexion (gamma0's limit)
P_SH_ANGLE = 6   # rad, its flexion scale: gamma0 = SH (1 - exp(-flexion / SH_ANGLE))
P_KFLEX = 7      # N*m/rad, passive flexion stiffness (about full extension)
P_SIDE = 8       # +1 right knee, -1 left (the anatomical sign of varus and internal)
N_PRM = 9


@nb.njit(**_JIT)
def blankevoort(eps, eps_l, k):
    """Return a ligament bundle's tension and its strain derivative.

    Blankevoort & Huiskes (1991): slack below zero strain, a quadratic toe up to 2 eps_l,
    linear beyond.

    Parameters
    ----------
    eps : float
        Strain of the bundle, L / L0 - 1.
    eps_l : float
        The toe-region parameter: the toe spans 0 < eps <= 2 eps_l.
    k : float
        Stiffness of the linear region, N per unit strain.

    Returns
    -------
    force : float
        Tension, N (0 when slack).
    dforce : float
        d force / d eps, N.
    """
    if eps <= 0.0:
        return 0.0, 0.0
    if eps <= 2.0 * eps_l:
        return k * eps * eps / (4.0 * eps_l), k * eps / (2.0 * eps_l)
    return k * (eps - eps_l), k


@nb.njit(**_JIT)
def _contact(j, R, p, v, w, cond, prm, P, F):
    """Compartment j's contact into P and F; returns the normal force, N (0: no contact).

    The point P (3,) on the tibial surface and the force F (3,) on the tibia there (normal,
    with its damping, plus friction), tibia axes.
    """
    c = np.empty(3)
    for i in range(3):
        c[i] = p[i] + R[i, 0] * cond[j, 0] + R[i, 1] * cond[j, 1] + R[i, 2] * cond[j, 2]
    d = c - cond[j, C_TIB:C_TIB + 3]
    dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    shape = cond[j, C_SHAPE]
    if shape > 0.0:  # a cup: the condyle inside the sphere
        delta = dist + cond[j, C_RF] - cond[j, C_RT]
    else:            # a dome: the condyle outside it
        delta = cond[j, C_RF] + cond[j, C_RT] - dist
    F[:] = 0.0
    if delta <= 0.0 or dist < 1e-12:
        P[:] = c
        return 0.0
    u = d / dist
    # the femoral centre's velocity in the tibia frame (the femur is fixed): -(v + w x c)
    vc = -(v + np.cross(w, c))
    ddelta = shape * (u[0] * vc[0] + u[1] * vc[1] + u[2] * vc[2])
    sq = math.sqrt(delta)
    f = prm[P_KC] * delta * sq + prm[P_TAU] * 1.5 * prm[P_KC] * sq * ddelta
    P[:] = cond[j, C_TIB:C_TIB + 3] + cond[j, C_RT] * u
    if f <= 0.0:
        return 0.0
    # friction against the tibia's sliding at P (relative to the fixed femur)
    vp = v + np.cross(w, P)
    vn = vp[0] * u[0] + vp[1] * u[1] + vp[2] * u[2]
    vt = vp - vn * u
    s = math.sqrt(vt[0] * vt[0] + vt[1] * vt[1] + vt[2] * vt[2] + prm[P_VEPS] ** 2)
    F[:] = shape * f * u - prm[P_MU] * f / s * vt
    return f


@nb.njit(**_JIT)
def knee_contacts(T_tf, V, cond, prm, P, F):
    """Both compartments' contact points P (2, 3) and forces on the tibia F (2, 3).

    Tibia axes, into P and F, for the femur at T_tf (4, 4) in the tibia frame, twist V (6,).
    """
    for j in range(2):
        _contact(j, T_tf[:3, :3], T_tf[:3, 3], V[:3], V[3:], cond, prm, P[j], F[j])


@nb.njit(**_JIT)
def knee_eval(T_tf, V, cond, lig, prm, out):
    """Wrench (6,) on the tibia into out, N and N*m at the tibia origin in tibia axes.

    T_tf (4, 4): the femur's pose in the tibia frame; V (6,): the tibia's body twist
    [v; w] relative to the (fixed) femur, tibia axes. Returns (flexion, varus, internal
    rotation) (rad, anatomical signs) and the two compartments' normal forces (N).
    """
    for i in range(6):
        out[i] = 0.0
    R = T_tf[:3, :3]
    p = T_tf[:3, 3]
    v, w = V[:3], V[3:]
    tau = prm[P_TAU]
    fn = np.zeros(2)
    P = np.empty(3)
    F = np.empty(3)
    for j in range(2):
        fn[j] = _contact(j, R, p, v, w, cond, prm, P, F)
        if fn[j] > 0.0:
            m = np.cross(P, F)
            for i in range(3):
                out[i] += F[i]
                out[3 + i] += m[i]
    # --- ligament bundles: tension pulls the tibial insertion towards the femoral one
    for b in range(lig.shape[0]):
        a = np.empty(3)
        for i in range(3):
            a[i] = p[i] + R[i, 0] * lig[b, 0] + R[i, 1] * lig[b, 1] + R[i, 2] * lig[b, 2]
        t = lig[b, L_TIB:L_TIB + 3]
        d = a - t
        L = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        L0 = lig[b, L_L0]
        f, df = blankevoort(L / L0 - 1.0, lig[b, L_EPS], lig[b, L_K])
        if df == 0.0:
            continue
        n = d / L
        va = -(v + np.cross(w, a))
        f += tau * df / L0 * (n[0] * va[0] + n[1] * va[1] + n[2] * va[2])
        if f <= 0.0:
            continue
        F = f * n
        m = np.cross(t, F)
        for i in range(3):
            out[i] += F[i]
            out[3 + i] += m[i]
    # --- passive rotation terms on the JCS angles (tibia in femur: R_ft = R^T)
    # R_ft = Ry(a) Rx(b) Rz(c): b = -asin(R_ft[1, 2]) = -asin(R[2, 1])
    sb = min(1.0, max(-1.0, -R[2, 1]))
    ang_b = math.asin(sb)
    ang_a = math.atan2(R[2, 0], R[2, 2])
    ang_c = math.atan2(R[0, 1], R[1, 1])
    side = prm[P_SIDE]
    flex, internal = ang_a, side * ang_c
    # angle rates: w = E theta_dot, E = [R_ft^T y, Rz(c)^T x, z] in tibia axes (R_ft^T y
    # is the femur's y axis in the tibia frame: R's column 1)
    E = np.empty((3, 3))
    E[0, 0], E[1, 0], E[2, 0] = R[0, 1], R[1, 1], R[2, 1]
    E[0, 1], E[1, 1], E[2, 1] = math.cos(ang_c), -math.sin(ang_c), 0.0
    E[0, 2], E[1, 2], E[2, 2] = 0.0, 0.0, 1.0
    rates = np.linalg.solve(E, w)
    g0 = prm[P_SH] * (1.0 - math.exp(-max(flex, 0.0) / prm[P_SH_ANGLE]))
    q = np.zeros(3)
    q[0] = -prm[P_KFLEX] * (flex + tau * rates[0])
    q[2] = -side * prm[P_KIE] * (internal - g0 + tau * side * rates[2])
    m = np.linalg.solve(E.T, q)  # E^T m = q: m . w = q . theta_dot
    for i in range(3):
        out[3 + i] += m[i]
    return flex, side * ang_b, internal, fn[0], fn[1]


@nb.njit(**_JIT)
def _exp(r, out):
    """Rotation matrix (3, 3) of a rotation vector r into out (Rodrigues)."""
    th = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    if th < 1e-12:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / (th * th)
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    out[:, :] = np.eye(3) + a * K + b * (K @ K)


@nb.njit(**_JIT)
def _femur_in_tibia(Tn, delta, T_nf, out):
    """The femur's pose (4, 4) in the tibia frame for the tibia at deformation delta, into out.

    Delta from neutral Tn (T_nf: the femur in the neutral tibia frame).
    """
    Rd = np.empty((3, 3))
    _exp(delta[3:], Rd)
    # tibia in the neutral frame: [Rd, delta[:3]]; femur in tibia = inv(that) @ T_nf
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += Rd[k, i] * T_nf[k, j]
            out[i, j] = s
        s = 0.0
        for k in range(3):
            s += Rd[k, i] * (T_nf[k, 3] - delta[k])
        out[i, 3] = s
    out[3, :3] = 0.0
    out[3, 3] = 1.0


@nb.njit(**_JIT)
def knee_linearize(Tn, T, V, T_nf, cond, lig, prm, c, K, D):
    """Local model c (6,), K (6, 6), D (6, 6) into the arrays: wrench ~= c - K delta - D V.

    At pose T (4, 4) of the tibia (the COR) and body twist V, delta = displacement(Tn, T).

    T_nf: the femur's pose in the neutral tibia frame (fixed). Central differences of
    knee_eval, h = 1e-7 m | rad and 1e-6 m/s | rad/s.
    """
    delta = np.empty(6)
    Rn = Tn[:3, :3]
    R = np.empty((3, 3))  # Rn^T R_T, by hand (numba's @ wants contiguous operands)
    for i in range(3):
        for j in range(3):
            R[i, j] = Rn[0, i] * T[0, j] + Rn[1, i] * T[1, j] + Rn[2, i] * T[2, j]
    for i in range(3):
        delta[i] = Rn[0, i] * (T[0, 3] - Tn[0, 3]) + Rn[1, i] * (T[1, 3] - Tn[1, 3]) \
            + Rn[2, i] * (T[2, 3] - Tn[2, 3])
    r = np.empty(3)
    rotvec(R, r)
    delta[3:] = r
    Tf = np.empty((4, 4))
    wp = np.empty(6)
    wm = np.empty(6)
    hd, hv = 1e-7, 1e-6
    for j in range(6):
        d = delta.copy()
        d[j] += hd
        _femur_in_tibia(Tn, d, T_nf, Tf)
        knee_eval(Tf, V, cond, lig, prm, wp)
        d[j] -= 2.0 * hd
        _femur_in_tibia(Tn, d, T_nf, Tf)
        knee_eval(Tf, V, cond, lig, prm, wm)
        for i in range(6):
            K[i, j] = -(wp[i] - wm[i]) / (2.0 * hd)
    _femur_in_tibia(Tn, delta, T_nf, Tf)
    for j in range(6):
        Vp = V.copy()
        Vp[j] += hv
        knee_eval(Tf, Vp, cond, lig, prm, wp)
        Vp[j] -= 2.0 * hv
        knee_eval(Tf, Vp, cond, lig, prm, wm)
        for i in range(6):
            D[i, j] = -(wp[i] - wm[i]) / (2.0 * hv)
    knee_eval(Tf, V, cond, lig, prm, wp)
    for i in range(6):
        s = wp[i]
        for j in range(6):
            s += K[i, j] * delta[j] + D[i, j] * V[j]
        c[i] = s
