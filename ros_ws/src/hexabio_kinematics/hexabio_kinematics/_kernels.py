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
