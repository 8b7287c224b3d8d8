"""Compiled (numba) kernels of the Gough-Stewart kinematics hot path.

The 1 kHz loops need forward kinematics in tens of microseconds, which a numpy Newton loop
cannot reach (each small-array call costs ~1 us and one solve takes ~20 calls). These
kernels do the same linear algebra in compiled loops; everything outside the hot path uses
pinocchio/scipy (see transforms.py). The tests compare every kernel against them.

Kernels that call other kernels live in this one file, the estimator's and the leg servo's
1 kHz steps included: numba's on-disk cache is keyed on the defining file only, so a kernel
in another module that inlined these would keep running a stale copy after an edit here.
Their layouts are passed as data (packed ``ctx`` arrays), not imported from other modules.

Shapes: base (6, 3) joint centres in base; plat (6, 3) joint centres in platform; T (4, 4).
Jacobian rows: dL_i/dt = u_i . v + ((R p_i) x u_i) . w, twist [v; w] of the platform origin
in base.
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
    """Leg vectors (6, 3) base->platform joint in base into vec, lengths (6,) into length."""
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
        # r = R p_i, the joint position relative to the platform origin, in base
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
    """T <- (exp(dw) R, t + dv): Newton step on SE(3) in base, Rodrigues' formula."""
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
    """Write Jexp3(r) @ v into out: pinocchio's right Jacobian of exp on SO(3) at r times v.

    r, v, out are (3,).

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
    hexabio_control.protocol.cor.CorSetpoint).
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


# --- sensing-frame estimator (hexabio_kinematics.estimator) ---------------------------------
# ctx: the estimator's constants, packed (float64, flat; few arguments keep numba's per-call
# dispatch short)
EC_BASE = 0      # (18) sensing base joints B_i in base, row per leg
EC_PLAT = 18     # (18) sensing platform joints E_i in platform
EC_RHT = 36      # (9) R_home^T, row-major
EC_KPOS = 45     # (6) steady-state gains on the position [t; phi]
EC_KVEL = 51     # (6) ... and on the rate
EC_XCL = 57      # (36) force transform load cell -> COR, row-major
EC_TPC = 93      # (16) T_platform_cor, row-major
EC_LO, EC_HI, EC_DET, EC_GAP = 109, 110, 111, 112  # sensing stroke, det J sign, max_gap
EC_TOL, EC_MAXIT = 113, 114  # FK tolerance, m, and iterations
EC_SIZE = 115
# state: T_base_platform (16, row-major), filter position [t; phi] (6) and rate (6)
ES_T, ES_X, ES_XD, ES_SIZE = 0, 16, 22, 28


@nb.njit(**_JIT)
def estimator_step(L, w_lc, state, ctx, out_T, out_v, dt):
    """One estimator cycle: FK of the sensing legs, the filter, the COR twist and wrench.

    Parameters
    ----------
    L : (6,) ndarray
        Sensing leg lengths, m (NaN: unusable).
    w_lc : (6,) ndarray
        Load-cell wrench [f; m], N and N*m, load_cell axes.
    state : (ES_SIZE,) ndarray
        ES_* layout, updated (the pose only on an FK success).
    ctx : (EC_SIZE,) ndarray
        EC_* layout.
    out_T : (2, 4, 4) ndarray
        <- T_base_platform, T_base_cor.
    out_v : (3, 6) ndarray
        <- twist_platform, twist_cor ([v; w] in base, v of the named point), wrench_cor
        (N and N*m at the COR, specimen_cor axes).
    dt : float
        The time since the previous sample, s (NaN for none; the filter restarts unless
        0 < dt <= max_gap).

    Returns
    -------
    int
        fk_solve's code * 1000 + iterations.
    """
    T = state[ES_T:ES_T + 16].reshape((4, 4))
    T_new = T.copy()
    code, iters = fk_solve(L, T_new, ctx[EC_BASE:EC_BASE + 18].reshape((6, 3)),
                           ctx[EC_PLAT:EC_PLAT + 18].reshape((6, 3)), ctx[EC_LO], ctx[EC_HI],
                           ctx[EC_DET], ctx[EC_TOL], int(ctx[EC_MAXIT]))
    if code == FK_OK:
        T[:, :] = T_new
    # measurement z = [t; log3(R R_home^T)]
    Rht = ctx[EC_RHT:EC_RHT + 9].reshape((3, 3))
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = T[i, 0] * Rht[0, j] + T[i, 1] * Rht[1, j] + T[i, 2] * Rht[2, j]
    z = np.empty(6)
    z[0], z[1], z[2] = T[0, 3], T[1, 3], T[2, 3]
    log3(M, z[3:])
    x = state[ES_X:ES_X + 6]
    xd = state[ES_XD:ES_XD + 6]
    if 0.0 < dt <= ctx[EC_GAP]:
        for i in range(6):
            pred = x[i] + dt * xd[i]
            innovation = z[i] - pred
            x[i] = pred + ctx[EC_KPOS + i] * innovation
            xd[i] = xd[i] + ctx[EC_KVEL + i] * innovation
    else:  # first sample, gap or stamp going back: restart at the measurement
        for i in range(6):
            x[i] = z[i]
            xd[i] = 0.0
    # angular velocity w = J_l(phi) dphi/dt, J_l(phi) = Jexp3(-phi)
    w = np.empty(3)
    jexp3_times(-x[3:], xd[3:], w)
    T_pc = ctx[EC_TPC:EC_TPC + 16].reshape((4, 4))
    r = np.empty(3)  # platform origin -> COR in base axes
    for i in range(3):
        r[i] = T[i, 0] * T_pc[0, 3] + T[i, 1] * T_pc[1, 3] + T[i, 2] * T_pc[2, 3]
    for i in range(3):
        out_v[0, i] = xd[i]
        out_v[0, 3 + i] = w[i]
        out_v[1, 3 + i] = w[i]
    out_v[1, 0] = xd[0] + (w[1] * r[2] - w[2] * r[1])
    out_v[1, 1] = xd[1] + (w[2] * r[0] - w[0] * r[2])
    out_v[1, 2] = xd[2] + (w[0] * r[1] - w[1] * r[0])
    X = ctx[EC_XCL:EC_XCL + 36].reshape((6, 6))
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += X[i, j] * w_lc[j]
        out_v[2, i] = s
    for i in range(4):
        for j in range(4):
            out_T[0, i, j] = T[i, j]
            out_T[1, i, j] = (T[i, 0] * T_pc[0, j] + T[i, 1] * T_pc[1, j]
                              + T[i, 2] * T_pc[2, j] + T[i, 3] * T_pc[3, j])
    return code * 1000 + iters


# --- leg servo (hexabio_control.servo) -----------------------------------------------------
# ctx: the servo's constants, packed (float64, flat); SC_CTRL: 0 siso, 1 decoupled,
# 2 dynamics_pd
SC_BASE, SC_PLAT = 0, 18  # (18) actuator base / platform joints, row per leg
(SC_LO, SC_HI, SC_DT, SC_KP, SC_KI, SC_KD, SC_ILIM, SC_ALPHA, SC_VMAX, SC_EMAX_T, SC_EMAX_R,
 SC_CTRL, SC_SIZE) = range(36, 49)
# setpoint rows (4, 6): twist, leg lengths, leg rates J(T_sp) twist, setpoint acceleration
SP_TWIST, SP_L, SP_LD, SP_ACCEL = range(4)
# kernel verdicts
SP_BAD_POSE, SP_BAD_TWIST, SP_NOT_ORTHONORMAL, SP_STROKE = 1, 2, 3, 4
UP_LEGS_NOT_FINITE, UP_POSE_NOT_FINITE, UP_POSE_ERROR, UP_DYNAMICS = 1, 2, 3, 4


@nb.njit(**_JIT)
def _clip(v, lo, hi):
    """np.clip of a scalar (NaN stays NaN)."""
    return lo if v < lo else (hi if v > hi else v)


@nb.njit(**_JIT)
def servo_setpoint(T, tw, tw_prev, ctx, T_out, sp):
    """Check a setpoint pose T (4, 4) and twist tw (6,); 0 when valid, else SP_*.

    Writes T into T_out and the rows of sp (4, 6) (the leg lengths already for SP_STROKE).
    """
    for i in range(4):
        for j in range(4):
            if not np.isfinite(T[i, j]):
                return SP_BAD_POSE
    for i in range(6):
        if not np.isfinite(tw[i]):
            return SP_BAD_TWIST
    for i in range(3):
        for j in range(3):
            d = T[i, 0] * T[j, 0] + T[i, 1] * T[j, 1] + T[i, 2] * T[j, 2]
            if abs(d - (1.0 if i == j else 0.0)) > 1e-6:
                return SP_NOT_ORTHONORMAL
    base = ctx[SC_BASE:SC_BASE + 18].reshape((6, 3))
    plat = ctx[SC_PLAT:SC_PLAT + 18].reshape((6, 3))
    vec = np.empty((6, 3))
    legs(T, base, plat, vec, sp[SP_L])
    for i in range(6):
        if sp[SP_L, i] < ctx[SC_LO] or sp[SP_L, i] > ctx[SC_HI]:
            return SP_STROKE
    J = np.empty((6, 6))
    _jacobian_from_legs(T, plat, vec, sp[SP_L], J)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += J[i, j] * tw[j]
        sp[SP_LD, i] = s
        sp[SP_TWIST, i] = tw[i]
        sp[SP_ACCEL, i] = (tw[i] - tw_prev[i]) / ctx[SC_DT]
    for i in range(4):
        for j in range(4):
            T_out[i, j] = T[i, j]
    return 0


SM_VELOCITY, SM_ACCELERATION = 1, 2  # setpoint_motion verdicts


@nb.njit(**_JIT)
def setpoint_motion(Ld, t, window, vmax, ring_t, ring_Ld, out):
    """Check a setpoint's leg velocities against the legs' limit and the recent setpoints.

    Ld (6,) (J @ twist, m/s, made at t s) is checked against the legs' limit vmax and
    against the accepted ones of the last ``window`` s (ring_t (n,), ring_Ld (n, 6); -inf:
    empty). Returns 0, SM_VELOCITY (the fastest |Ld_i| > vmax) or SM_ACCELERATION (a leg's
    velocity changed by more than vmax within window; the largest change); out (3,) <- the
    leg, the value (m/s) and, for SM_ACCELERATION, the time since that setpoint (s).
    LegServo._motion_why is its formulation in numpy.
    """
    fastest = 0
    for i in range(1, 6):
        if abs(Ld[i]) > abs(Ld[fastest]):
            fastest = i
    if abs(Ld[fastest]) > vmax:
        out[0], out[1], out[2] = fastest, Ld[fastest], 0.0
        return SM_VELOCITY
    best, leg, lag = vmax, -1, 0.0
    for j in range(ring_t.shape[0]):
        dt = t - ring_t[j]
        if dt <= window:
            for i in range(6):
                d = abs(Ld[i] - ring_Ld[j, i])
                if d > best:
                    best, leg, lag = d, i, dt
    if leg >= 0:
        out[0], out[1], out[2] = leg, best, lag
        return SM_ACCELERATION
    return 0


@nb.njit(**_JIT)
def pose_error_into(T_d, T, e):
    """Write [t_d - t; log3(R_d R^T)] into e (6,) (pose_error, compiled)."""
    M = np.empty((3, 3))
    for i in range(3):
        e[i] = T_d[i, 3] - T[i, 3]
        for j in range(3):
            M[i, j] = T_d[i, 0] * T[j, 0] + T_d[i, 1] * T[j, 1] + T_d[i, 2] * T[j, 2]
    log3(M, e[3:])


@nb.njit(**_JIT)
def servo_update(L, Ld, T, tw, T_sp, sp, state, ctx, out):
    """One cycle of the siso / decoupled law (and the checks of all controllers).

    L, Ld (6,) actuator encoders; T (4, 4), tw (6,) sensing-frame pose and twist (unused by
    siso); T_sp, sp the setpoint (servo_setpoint); state (13,) integral (6), blend (6),
    blend started (1), updated; out (4, 6) <- command length, velocity, force and the pose
    error. Returns (verdict, saturated): 0 = command in out, else UP_*.
    """
    for i in range(6):
        if not (np.isfinite(L[i]) and np.isfinite(Ld[i])):
            return UP_LEGS_NOT_FINITE, False
    ctrl = int(ctx[SC_CTRL])
    e = out[3]
    if ctrl != 0:
        for i in range(4):
            for j in range(4):
                if not np.isfinite(T[i, j]):
                    return UP_POSE_NOT_FINITE, False
        for i in range(6):
            if not np.isfinite(tw[i]):
                return UP_POSE_NOT_FINITE, False
        pose_error_into(T_sp, T, e)
        et = max(abs(e[0]), abs(e[1]), abs(e[2]))
        er = max(abs(e[3]), abs(e[4]), abs(e[5]))
        if et > ctx[SC_EMAX_T] or er > ctx[SC_EMAX_R]:
            return UP_POSE_ERROR, False
        if ctrl == 2:
            return UP_DYNAMICS, False
    L_sp = sp[SP_L]
    Ld_sp = sp[SP_LD]
    err = np.empty(6)
    for i in range(6):
        err[i] = L_sp[i] - L[i]
    if ctrl == 1:  # decoupled: blend in the leg-space sensing error J(T) e
        J = jacobian(T, ctx[SC_BASE:SC_BASE + 18].reshape((6, 3)),
                     ctx[SC_PLAT:SC_PLAT + 18].reshape((6, 3)))
        blend = state[6:12]
        gap = np.empty(6)
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += J[i, j] * e[j]
            gap[i] = s - err[i]
        if state[12] == 0.0:
            blend[:] = gap
            state[12] = 1.0
        for i in range(6):
            blend[i] = blend[i] + ctx[SC_ALPHA] * (gap[i] - blend[i])
            err[i] = err[i] + blend[i]
    saturated = False
    lim, vmax = ctx[SC_ILIM], ctx[SC_VMAX]
    for i in range(6):
        state[i] = _clip(state[i] + err[i] * ctx[SC_DT], -lim, lim)
        v = (Ld_sp[i] + ctx[SC_KP] * err[i] + ctx[SC_KI] * state[i]
             + ctx[SC_KD] * (Ld_sp[i] - Ld[i]))
        vc = _clip(v, -vmax, vmax)
        if not vc == v:  # NaN counts as saturated, as np.array_equal says
            saturated = True
        out[0, i] = L_sp[i]
        out[1, i] = vc
        out[2, i] = 0.0
    return 0, saturated
