"""Compiled (numba) kernels of the Gough-Stewart kinematics hot path.

The 1 kHz loops need forward kinematics in tens of microseconds, which a numpy Newton loop
cannot reach (each small-array call costs ~1 us and one solve takes ~20 calls). These
kernels do the same linear algebra in compiled loops; everything outside the hot path uses
pinocchio/scipy (see transforms.py). The tests compare every kernel against them.

Shapes: base (6, 3) joint centres in {O}; plat (6, 3) joint centres in {Op}; T (4, 4).
Jacobian rows: dL_i/dt = u_i . v + ((R p_i) x u_i) . w, twist [v; w] of the platform origin
in {O}.
"""
from __future__ import annotations

import numba as nb
import numpy as np

# Return codes of fk_newton
FK_OK = 0
FK_NOT_CONVERGED = 1
FK_SINGULAR = 2
FK_OUT_OF_STROKE = 3
FK_OTHER_ASSEMBLY_MODE = 4

_JIT = dict(cache=True, nogil=True, error_model='numpy')


@nb.njit(**_JIT)
def legs(T, base, plat, vec, length):
    """Leg vectors (6, 3) base->platform joint in {O} into vec, lengths (6,) into length."""
    for i in range(6):
        for k in range(3):
            vec[i, k] = (T[k, 0] * plat[i, 0] + T[k, 1] * plat[i, 1] + T[k, 2] * plat[i, 2]
                         + T[k, 3] - base[i, k])
        length[i] = np.sqrt(vec[i, 0] ** 2 + vec[i, 1] ** 2 + vec[i, 2] ** 2)


@nb.njit(**_JIT)
def ik(T, base, plat):
    """Leg lengths (6,), m."""
    vec = np.empty((6, 3))
    length = np.empty(6)
    legs(T, base, plat, vec, length)
    return length


@nb.njit(**_JIT)
def _jacobian_from_legs(T, plat, vec, length, J):
    for i in range(6):
        ux = vec[i, 0] / length[i]
        uy = vec[i, 1] / length[i]
        uz = vec[i, 2] / length[i]
        # r = R p_i, the joint position relative to the platform origin, in {O}
        rx = T[0, 0] * plat[i, 0] + T[0, 1] * plat[i, 1] + T[0, 2] * plat[i, 2]
        ry = T[1, 0] * plat[i, 0] + T[1, 1] * plat[i, 1] + T[1, 2] * plat[i, 2]
        rz = T[2, 0] * plat[i, 0] + T[2, 1] * plat[i, 1] + T[2, 2] * plat[i, 2]
        J[i, 0] = ux
        J[i, 1] = uy
        J[i, 2] = uz
        J[i, 3] = ry * uz - rz * uy
        J[i, 4] = rz * ux - rx * uz
        J[i, 5] = rx * uy - ry * ux


@nb.njit(**_JIT)
def jacobian(T, base, plat):
    """Jacobian (6, 6) with dL/dt = J @ [v; w]."""
    vec = np.empty((6, 3))
    length = np.empty(6)
    J = np.empty((6, 6))
    legs(T, base, plat, vec, length)
    _jacobian_from_legs(T, plat, vec, length, J)
    return J


@nb.njit(**_JIT)
def solve6(A, b, x):
    """Solve A x = b (6x6) by Gaussian elimination with partial pivoting; A, b are scratch.

    Returns False when a pivot is zero to machine precision (singular A).
    """
    n = 6
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(A[i, j]))
    tiny = 1e-14 * scale
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if abs(A[p, c]) <= tiny:
            return False
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            for j in range(c, n):
                A[r, j] -= f * A[c, j]
            b[r] -= f * b[c]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for j in range(r + 1, n):
            s -= A[r, j] * x[j]
        x[r] = s / A[r, r]
    return True


@nb.njit(**_JIT)
def _apply_step(T, dx):
    """T <- (exp(dw) R, t + dv): Newton step on SE(3) in {O}, Rodrigues' formula."""
    for k in range(3):
        T[k, 3] += dx[k]
    wx, wy, wz = dx[3], dx[4], dx[5]
    th = np.sqrt(wx * wx + wy * wy + wz * wz)
    if th < 1e-300:
        return
    if th < 1e-6:
        a = 1.0 - th * th / 6.0
        b = 0.5 - th * th / 24.0
    else:
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / (th * th)
    # E = I + a [w]x + b [w]x^2
    E = np.empty((3, 3))
    E[0, 0] = 1.0 - b * (wy * wy + wz * wz)
    E[1, 1] = 1.0 - b * (wx * wx + wz * wz)
    E[2, 2] = 1.0 - b * (wx * wx + wy * wy)
    E[0, 1] = -a * wz + b * wx * wy
    E[1, 0] = a * wz + b * wx * wy
    E[0, 2] = a * wy + b * wx * wz
    E[2, 0] = -a * wy + b * wx * wz
    E[1, 2] = -a * wx + b * wy * wz
    E[2, 1] = a * wx + b * wy * wz
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = E[i, 0] * T[0, j] + E[i, 1] * T[1, j] + E[i, 2] * T[2, j]
    for i in range(3):
        for j in range(3):
            T[i, j] = R[i, j]


@nb.njit(**_JIT)
def fk_newton(lengths, T, base, plat, tol, max_iter):
    """Newton-Raphson FK from the guess in T (overwritten with the solution).

    Converged when every length residual is below tol (m). Returns (code, iterations).
    """
    vec = np.empty((6, 3))
    length = np.empty(6)
    J = np.empty((6, 6))
    r = np.empty(6)
    dx = np.empty(6)
    for it in range(max_iter + 1):
        legs(T, base, plat, vec, length)
        worst = 0.0
        for i in range(6):
            r[i] = lengths[i] - length[i]
            worst = max(worst, abs(r[i]))
        if worst < tol:
            return FK_OK, it
        if it == max_iter:
            break
        _jacobian_from_legs(T, plat, vec, length, J)
        if not solve6(J, r, dx):
            return FK_SINGULAR, it
        _apply_step(T, dx)
    return FK_NOT_CONVERGED, max_iter


@nb.njit(**_JIT)
def det6(J):
    """Determinant of a 6x6 matrix (sign tells the assembly mode)."""
    A = J.copy()
    d = 1.0
    for c in range(6):
        p = c
        for r in range(c + 1, 6):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            return 0.0
        if p != c:
            for j in range(6):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            d = -d
        d *= A[c, c]
        for r in range(c + 1, 6):
            f = A[r, c] / A[c, c]
            for j in range(c, 6):
                A[r, j] -= f * A[c, j]
    return d


@nb.njit(**_JIT)
def fk_solve(lengths, T, base, plat, lo, hi, home_det_sign, tol, max_iter):
    """Checked FK: stroke (NaN fails it), Newton from the guess in T, assembly mode.

    T is overwritten with the solution. Returns (code, iterations); code is FK_OK only for
    a pose that reproduces the lengths within tol in the rig's own assembly mode.
    """
    for i in range(6):
        if not (lo <= lengths[i] <= hi):
            return FK_OUT_OF_STROKE, 0
    code, it = fk_newton(lengths, T, base, plat, tol, max_iter)
    if code == FK_OK and det6(jacobian(T, base, plat)) * home_det_sign <= 0.0:
        code = FK_OTHER_ASSEMBLY_MODE
    return code, it


@nb.njit(parallel=True, **_JIT)
def fk_batch(lengths, T_guess, base, plat, lo, hi, home_det_sign, tol, max_iter, T_out, code):
    """fk_solve for N length sets (N, 6), each from its own guess (N, 4, 4), into T_out."""
    for n in nb.prange(lengths.shape[0]):
        T = T_guess[n].copy()
        c, _ = fk_solve(lengths[n], T, base, plat, lo, hi, home_det_sign, tol, max_iter)
        code[n] = c
        T_out[n] = T


# --- SO(3) and setpoint kernels of the 1 kHz loops -------------------------------------------
# Compiled twins of pinocchio's log3, Jexp3 and rpyToMatrix (tests/test_hotpath_kernels.py
# compares them with pinocchio), for loops where a pinocchio call plus the numpy glue around
# it costs more than the whole compiled computation.

_EPS = np.finfo(np.float64).eps
LOG3_PREC = _EPS ** (1.0 / 3.0)   # pinocchio TaylorSeriesExpansion<double>::precision<2>()
JEXP3_PREC = _EPS ** (1.0 / 4.0)  # precision<3>()


@nb.njit(**_JIT)
def log3(R, out):
    """Rotation vector (3,) of a 3x3 rotation R into out, rad.

    pinocchio's log3, step for step: the columns are renormalised first, angles near 0 use
    its Taylor expansion and angles near pi the axis from the largest diagonal element.
    """
    # renormalize_rotation_matrix: c0 = R0 / |R0|, c1 = R1 / |R1|, c2 = c0 x c1, c0 = c1 x c2
    n0 = np.sqrt(R[0, 0] * R[0, 0] + R[1, 0] * R[1, 0] + R[2, 0] * R[2, 0])
    n1 = np.sqrt(R[0, 1] * R[0, 1] + R[1, 1] * R[1, 1] + R[2, 1] * R[2, 1])
    Q = np.empty((3, 3))
    for k in range(3):
        Q[k, 0] = R[k, 0] / n0
        Q[k, 1] = R[k, 1] / n1
    Q[0, 2] = Q[1, 0] * Q[2, 1] - Q[2, 0] * Q[1, 1]
    Q[1, 2] = Q[2, 0] * Q[0, 1] - Q[0, 0] * Q[2, 1]
    Q[2, 2] = Q[0, 0] * Q[1, 1] - Q[1, 0] * Q[0, 1]
    a0 = Q[1, 1] * Q[2, 2] - Q[2, 1] * Q[1, 2]
    a1 = Q[2, 1] * Q[0, 2] - Q[0, 1] * Q[2, 2]
    a2 = Q[0, 1] * Q[1, 2] - Q[1, 1] * Q[0, 2]
    Q[0, 0], Q[1, 0], Q[2, 0] = a0, a1, a2
    tr = Q[0, 0] + Q[1, 1] + Q[2, 2]
    cos_value = (tr - 1.0) / 2.0
    prec = LOG3_PREC
    if cos_value >= -1.0 + prec:
        # (tr >= -1 + 2 prec here, so pinocchio's pi - expansion branch cannot occur)
        if tr <= 3.0 - prec:
            theta = np.arccos(cos_value)
        else:
            theta = np.sqrt(2.0 * (1.0 - cos_value) + _EPS * _EPS)
        s0 = 0.5 * (Q[2, 1] - Q[1, 2])
        s1 = 0.5 * (Q[0, 2] - Q[2, 0])
        s2 = 0.5 * (Q[1, 0] - Q[0, 1])
        if theta >= prec:
            t = theta / np.sin(theta)
        else:
            n2 = s0 * s0 + s1 * s1 + s2 * s2
            t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
        out[0] = t * s0
        out[1] = t * s1
        out[2] = t * s2
        return
    # near pi: the axis from the largest of 2 R_ii - tr + 1 (pinocchio's compute_theta_axis)
    v0 = 2.0 * Q[0, 0] - tr + 1.0
    v1 = 2.0 * Q[1, 1] - tr + 1.0
    v2 = 2.0 * Q[2, 2] - tr + 1.0
    if v0 >= v1:
        i0 = 0 if v0 >= v2 else 2
    else:
        i0 = 1 if v1 >= v2 else 2
    val = v0 if i0 == 0 else (v1 if i0 == 1 else v2)
    i1 = (i0 + 1) % 3
    i2 = (i0 + 2) % 3
    s = np.sqrt(val + _EPS + _EPS * _EPS) * (1.0 if Q[i2, i1] >= Q[i1, i2] else -1.0)
    ax = np.empty(3)
    ax[i0] = s / 2.0
    ax[i1] = 1.0 / (2.0 * s) * (Q[i1, i0] + Q[i0, i1])
    ax[i2] = 1.0 / (2.0 * s) * (Q[i2, i0] + Q[i0, i2])
    w = 1.0 / (2.0 * s) * (Q[i2, i1] - Q[i1, i2])
    norm = np.sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
    theta = 2.0 * np.arctan2(norm, w)
    for k in range(3):
        out[k] = theta * (ax[k] / norm)


@nb.njit(**_JIT)
def jexp3_times(r, v, out):
    """out = Jexp3(r) @ v: pinocchio's right Jacobian of exp on SO(3) at r (3,) times v (3,).

    Jexp3(-phi) is the left Jacobian J_l(phi): w = J_l(phi) dphi/dt is the angular velocity
    in the fixed frame of R = exp3(phi).
    """
    n2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    n = np.sqrt(n2)
    if n < JEXP3_PREC:
        a = 1.0 - n2 / 6.0
        b = -1.0 / 2.0 - n2 / 24.0
        c = 1.0 / 6.0 - n2 / 120.0
    else:
        n_inv = 1.0 / n
        n2_inv = n_inv * n_inv
        a = np.sin(n) * n_inv
        b = -(1.0 - np.cos(n)) * n2_inv
        c = n2_inv * (1.0 - a)
    J = np.empty((3, 3))
    J[0, 0] = J[1, 1] = J[2, 2] = a
    J[0, 1] = -b * r[2]
    J[1, 0] = b * r[2]
    J[0, 2] = b * r[1]
    J[2, 0] = -b * r[1]
    J[1, 2] = -b * r[0]
    J[2, 1] = b * r[0]
    for i in range(3):
        ci = c * r[i]
        for j in range(3):
            J[i, j] += ci * r[j]
    for i in range(3):
        out[i] = J[i, 0] * v[0] + J[i, 1] * v[1] + J[i, 2] * v[2]


@nb.njit(**_JIT)
def rpy_matrix(rx, ry, rz, R):
    """R (3x3) = Rz(rz) Ry(ry) Rx(rx), X-Y-Z fixed angles (pinocchio's rpyToMatrix)."""
    cx, sx = np.cos(rx), np.sin(rx)
    cy, sy = np.cos(ry), np.sin(ry)
    cz, sz = np.cos(rz), np.sin(rz)
    R[0, 0] = cz * cy
    R[1, 0] = sz * cy
    R[2, 0] = -sy
    R[0, 1] = cz * sy * sx - sz * cx
    R[1, 1] = sz * sy * sx + cz * cx
    R[2, 1] = cy * sx
    R[0, 2] = cz * sy * cx + sz * sx
    R[1, 2] = sz * sy * cx - cz * sx
    R[2, 2] = cy * cx


@nb.njit(**_JIT)
def cor_setpoint(q, dq, T_home_cor, T_platform_cor, T, twist):
    """Platform pose T (4, 4) and twist (6,) in base for a COR offset q (6,) and its rate dq.

    T = T_home_cor pose_from_xyzrpy(q) inv(T_platform_cor); twist [v; w] of the platform
    origin, base axes, with w = R_hc (drx Rz Ry e_x + dry Rz e_y + drz e_z) (see
    hexabio_control.protocol.platform_setpoint).
    """
    cy, sy = np.cos(q[4]), np.sin(q[4])
    cz, sz = np.cos(q[5]), np.sin(q[5])
    Rq = np.empty((3, 3))
    rpy_matrix(q[3], q[4], q[5], Rq)
    # w in home-COR axes: drx Rz Ry e_x + dry Rz e_y + drz e_z
    wl0 = dq[3] * (cz * cy) - dq[4] * sz
    wl1 = dq[3] * (sz * cy) + dq[4] * cz
    wl2 = dq[3] * (-sy) + dq[5]
    Rc = np.empty((3, 3))  # COR axes in base: R_hc Rq
    for i in range(3):
        for j in range(3):
            Rc[i, j] = (T_home_cor[i, 0] * Rq[0, j] + T_home_cor[i, 1] * Rq[1, j]
                        + T_home_cor[i, 2] * Rq[2, j])
    # platform axes in base R = Rc R_pc^T; r = R t_pc: platform origin -> COR
    r = np.empty(3)
    for i in range(3):
        for j in range(3):
            T[i, j] = (Rc[i, 0] * T_platform_cor[j, 0] + Rc[i, 1] * T_platform_cor[j, 1]
                       + Rc[i, 2] * T_platform_cor[j, 2])
    for i in range(3):
        r[i] = (T[i, 0] * T_platform_cor[0, 3] + T[i, 1] * T_platform_cor[1, 3]
                + T[i, 2] * T_platform_cor[2, 3])
        p_cor = (T_home_cor[i, 0] * q[0] + T_home_cor[i, 1] * q[1] + T_home_cor[i, 2] * q[2]
                 + T_home_cor[i, 3])
        T[i, 3] = p_cor - r[i]
        T[3, i] = 0.0
    T[3, 3] = 1.0
    for i in range(3):
        twist[3 + i] = T_home_cor[i, 0] * wl0 + T_home_cor[i, 1] * wl1 + T_home_cor[i, 2] * wl2
    w0, w1, w2 = twist[3], twist[4], twist[5]
    for i in range(3):
        twist[i] = T_home_cor[i, 0] * dq[0] + T_home_cor[i, 1] * dq[1] + T_home_cor[i, 2] * dq[2]
    twist[0] -= w1 * r[2] - w2 * r[1]
    twist[1] -= w2 * r[0] - w0 * r[2]
    twist[2] -= w0 * r[1] - w1 * r[0]
