"""Compiled 1 kHz path of the preload optimiser.

Structure matrix, inverse dynamics and the closed-form solve in one call (the
numpy/pinocchio formulation in dynamics.py and optimizer.py is the reference the tests
check this against).

ctx (float64 array, built by PreloadOptimizer): the leg joints, the lumped rigid body
(mass, COM in platform, rotational inertia at the COM in platform), gravity, the constraint
parameters and the cost weight; see the C_* offsets.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model='numpy')

C_BASE = 0        # (7, 3) base joints in base
C_PLAT = 21       # (7, 3) platform joints in platform
C_MASS = 42
C_COM = 43        # (3,) in platform
C_IC = 46         # (3, 3) at the COM, platform axes
C_G = 55          # (3,) gravity in base
C_MARGIN = 58
C_SIGN = 59
C_FMAX = 60
C_T_LO = 61       # bounds on the redundant leg's tension t = -f7
C_T_HI = 62
C_RHO = 63
C_SIZE = 64

K_OK, K_INFEASIBLE, K_SINGULAR, K_ZERO_LEG, K_NONFINITE = 0, 1, 2, 3, 4


@nb.njit(**_JIT)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@nb.njit(**_JIT)
def _solve6(A, B):
    """Solve A X = B in place (A (6, 6), B (6, k)).

    By Gaussian elimination with partial pivoting; False when A is singular.
    """
    n = 6
    k = B.shape[1]
    for c in range(n):
        p = c
        best = abs(A[c, c])
        for r in range(c + 1, n):
            if abs(A[r, c]) > best:
                best, p = abs(A[r, c]), r
        if best < 1e-12:
            return False
        if p != c:
            for j in range(n):
                A[c, j], A[p, j] = A[p, j], A[c, j]
            for j in range(k):
                B[c, j], B[p, j] = B[p, j], B[c, j]
        for r in range(c + 1, n):
            f = A[r, c] / A[c, c]
            if f != 0.0:
                for j in range(c, n):
                    A[r, j] -= f * A[c, j]
                for j in range(k):
                    B[r, j] -= f * B[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(k):
            s = B[c, j]
            for m in range(c + 1, n):
                s -= A[c, m] * B[m, j]
            B[c, j] = s / A[c, c]
    return True


@nb.njit(**_JIT)
def structure_and_wrench(T, twist, accel, wext, ctx, S, w):
    """S (6, 7) and the required wrench w (6,) (see dynamics.py); False on a zero leg."""
    R = T[:3, :3].copy()  # contiguous, for the matrix products below
    r = np.empty(3)
    u = np.empty(3)
    m3 = np.empty(3)
    for i in range(7):
        for a in range(3):
            r[a] = (R[a, 0] * ctx[C_PLAT + 3 * i] + R[a, 1] * ctx[C_PLAT + 3 * i + 1]
                    + R[a, 2] * ctx[C_PLAT + 3 * i + 2])
        L2 = 0.0
        for a in range(3):
            u[a] = r[a] + T[a, 3] - ctx[C_BASE + 3 * i + a]
            L2 += u[a] * u[a]
        if not L2 > 0.0:
            return False
        L = math.sqrt(L2)
        for a in range(3):
            u[a] /= L
        _cross(r, u, m3)
        for a in range(3):
            S[a, i] = u[a]
            S[3 + a, i] = m3[a]
    # Newton-Euler about the platform origin, base axes
    m = ctx[C_MASS]
    c = np.empty(3)
    for a in range(3):
        c[a] = R[a, 0] * ctx[C_COM] + R[a, 1] * ctx[C_COM + 1] + R[a, 2] * ctx[C_COM + 2]
    om = twist[3:]
    al = accel[3:]
    t1 = np.empty(3)
    t2 = np.empty(3)
    _cross(om, c, t1)
    _cross(om, t1, t2)           # w x (w x c)
    _cross(al, c, t1)            # alpha x c
    F = np.empty(3)
    for a in range(3):
        F[a] = m * (accel[a] + t1[a] + t2[a] - ctx[C_G + a])
    # Ic in base axes: R Ic_b R^T
    Ib = ctx[C_IC:C_IC + 9].copy().reshape(3, 3)
    Ic = R @ Ib @ R.T
    Iom = Ic @ om
    tau = Ic @ al
    _cross(om, Iom, t1)
    _cross(c, F, t2)
    for a in range(3):
        w[a] = F[a] - wext[a]
        w[3 + a] = tau[a] + t1[a] + t2[a] - wext[3 + a]
    return True


@nb.njit(**_JIT)
def line_and_interval(S, w, ctx, B, info):
    """The solution line of S f = w and the feasible tensions on it (optimizer.py).

    B (6, 2) <- [f_p, n] of the six legs (the redundant leg's: f_p7 = 0, n7 = -1), so
    f = f_p + t n; info[1:5] <- [t_lo, t_hi, leg setting t_lo, leg setting t_hi] (legs
    1-based, 7 = redundant). Returns K_OK, K_SINGULAR or K_INFEASIBLE (t_lo > t_hi).
    """
    A = np.empty((6, 6))
    for a in range(6):
        for b in range(6):
            A[a, b] = S[a, b]
        B[a, 0] = w[a]
        B[a, 1] = S[a, 6]
    if not _solve6(A, B):
        return K_SINGULAR
    margin, sign, fmax = ctx[C_MARGIN], ctx[C_SIGN], ctx[C_FMAX]
    lo, hi = ctx[C_T_LO], ctx[C_T_HI]
    lo_leg = hi_leg = 7
    for i in range(6):
        a, b = sign * B[i, 1], sign * B[i, 0]
        if a > 0.0:
            t_min, t_max = (margin - b) / a, (fmax - b) / a
        elif a < 0.0:
            t_min, t_max = (fmax - b) / a, (margin - b) / a
        elif margin <= b <= fmax:
            t_min, t_max = -np.inf, np.inf
        else:
            t_min, t_max = np.inf, -np.inf
        if t_min > lo:
            lo, lo_leg = t_min, i + 1
        if t_max < hi:
            hi, hi_leg = t_max, i + 1
    info[1], info[2], info[3], info[4] = lo, hi, lo_leg, hi_leg
    return K_INFEASIBLE if lo > hi else K_OK


@nb.njit(**_JIT)
def on_line(B, t, f):
    """Set f (7,) <- f_p + t n, the forces at tension t (B from line_and_interval)."""
    for i in range(6):
        f[i] = B[i, 0] + t * B[i, 1]
    f[6] = -t


@nb.njit(**_JIT)
def qp_forces(B, x, scale, f):
    """Set f (7,) <- the forces on the line at a QP answer's tension, -scale x[6].

    x (7,) is in 1/scale N; returns how far scale x is from f, N (the largest of the 7;
    NaN if x has a NaN).
    """
    on_line(B, -scale * x[6], f)
    off = 0.0
    for i in range(7):
        d = abs(scale * x[i] - f[i])
        if math.isnan(d):
            return d
        off = max(off, d)
    return off


@nb.njit(**_JIT)
def closed_form(S, w, t_prev, ctx, f, info):
    """The closed-form preload (optimizer.py).

    Forces f (7,); info = [t, t_lo, t_hi, leg setting t_lo, leg setting t_hi] (legs
    1-based, 7 = redundant). The smoothing pulls toward t_prev clipped into
    [t_lo, t_hi]. Returns K_*.
    """
    B = np.empty((6, 2))
    code = line_and_interval(S, w, ctx, B, info)
    if code != K_OK:
        info[0] = np.nan
        return code
    lo, hi = info[1], info[2]
    nWf = 0.0
    nWn = 1.0  # n7 = -1, f_p7 = 0
    for i in range(6):
        nWf += B[i, 1] * B[i, 0]
        nWn += B[i, 1] * B[i, 1]
    rho = ctx[C_RHO]
    t_ref = min(max(t_prev, lo), hi)
    t = (rho * t_ref - nWf) / (nWn + rho)
    t = min(max(t, lo), hi)
    info[0] = t
    on_line(B, t, f)
    return K_OK


@nb.njit(**_JIT)
def all_finite(T, twist, accel, wext):
    s = 0.0
    for i in range(4):
        for j in range(4):
            s += T[i, j]
    for i in range(6):
        s += twist[i] + accel[i] + wext[i]
    return math.isfinite(s)  # a NaN or an infinity anywhere makes the sum non-finite


@nb.njit(**_JIT)
def preload_step(T, twist, accel, wext, t_prev, ctx, S, w, f, info):
    if not all_finite(T, twist, accel, wext):
        return K_NONFINITE
    if not structure_and_wrench(T, twist, accel, wext, ctx, S, w):
        return K_ZERO_LEG
    return closed_form(S, w, t_prev, ctx, f, info)
