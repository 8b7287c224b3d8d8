"""Compiled kernels of the nonlinear spinal-unit specimen (spine.py has the model's docs).

One call per 1 ms cycle: ``spine_linearize`` gives the local linear model (c, K, D) the
physics step uses, ``spine_advance`` moves the internal states (viscoelastic dashpots,
hysteresis sliders, the axial fluid-flow creep, failure) on by dt. Both work in the elastic
coordinates y = C delta.

Layouts. prm (N_PRM, 6): one column per axis [x, y, z, rx, ry, rz], rows P_*; glob (N_GLOB,):
G_*; state (N_STATE, 6): rows S_*. ``physics.rotvec`` is called, not copied: numba's cache
is keyed on this file, so a change to it needs the cache cleared (tools/bootstrap.sh does).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from hexabio_sim.physics import rotvec

_JIT = dict(cache=True, nogil=True, error_model='numpy', fastmath=False)

# prm rows
P_KNZ = 0        # neutral-zone stiffness
P_NZ_NEG = 1     # NZ extent towards negative deformation (magnitude)
P_NZ_POS = 2
P_KEZ_NEG = 3    # elastic-zone stiffness at the NZ boundary
P_KEZ_POS = 4
P_XS_NEG = 5     # stiffening length: EZ stiffness grows by P_KEZ per this deformation
P_XS_POS = 6
P_W = 7          # NZ/EZ transition width
P_D = 8          # viscous damping
P_KM = 9         # viscoelastic (Maxwell) branch stiffness
P_TAU = 10       # its relaxation time, s
P_KH = 11        # hysteresis (Jenkins) element stiffness
P_FH = 12        # its slip load
P_FAIL = 13      # failure load of the elastic element (inf: none)
P_STIFFEN = 14   # 1: stiffened by axial compression
N_PRM = 15
# glob
G_GAIN = 0       # compression stiffening: m = 1 + gain (1 - exp(-Fc / scale))
G_SCALE = 1
G_RESIDUAL = 2   # elastic stiffness fraction left on a failed axis
G_N_PORO = 3     # poro-viscoelastic (fluid-flow creep) branches on z in use, 0 .. MAX_PORO
G_PORO = 4       # branch j's parameters at G_PORO + PORO_WIDTH j + PORO_*
PORO_COMPLIANCE = 0  # m/N: the branch's creep at equilibrium per N of axial elastic load
PORO_TAU_OUT = 1     # s: its time constant while it compresses further (fluid exudation)
PORO_TAU_IN = 2      # s: while it recovers (imbibition)
PORO_WIDTH = 3
MAX_PORO = 4
N_GLOB = G_PORO + PORO_WIDTH * MAX_PORO
# state rows
S_Q = 0          # Maxwell dashpot position (elastic coordinates)
S_Z = 1          # Jenkins slider position
S_FAILED = 2     # 1 once the axis failed
S_W = 3          # rows S_W + j, column AXIAL: creep w_j of poro branch j, m (- = shorter)
N_STATE = S_W + MAX_PORO
AXIAL = 2        # z: the axis whose compression stiffens the others


@nb.njit(**_JIT)
def _softplus(z):
    return max(z, 0.0) + math.log1p(math.exp(-abs(z)))


@nb.njit(**_JIT)
def elastic_axis(prm, i, y, out):
    """Elastic load f(y) and stiffness f'(y) of axis i into out[0], out[1]."""
    if y >= 0.0:
        u, a, k, xs, sg = y, prm[P_NZ_POS, i], prm[P_KEZ_POS, i], prm[P_XS_POS, i], 1.0
    else:
        u, a, k, xs, sg = -y, prm[P_NZ_NEG, i], prm[P_KEZ_NEG, i], prm[P_XS_NEG, i], -1.0
    w = prm[P_W, i]
    z = (u - a) / w
    s = w * (_softplus(z) - _softplus(-a / w))  # ~ max(0, u - a), 0 at u = 0
    sig = 1.0 / (1.0 + math.exp(-z))
    out[0] = sg * (prm[P_KNZ, i] * u + k * (s + s * s / (2.0 * xs)))
    out[1] = prm[P_KNZ, i] + k * sig * (1.0 + s / xs)


@nb.njit(**_JIT)
def deformation(T_neutral, T, delta):
    """Deformation delta (6,) = [R_n^T (p - p_n); rotvec(R_n^T R)] (specimen.displacement)."""
    Rrel = np.empty((3, 3))
    for i in range(3):
        delta[i] = (T_neutral[0, i] * (T[0, 3] - T_neutral[0, 3])
                    + T_neutral[1, i] * (T[1, 3] - T_neutral[1, 3])
                    + T_neutral[2, i] * (T[2, 3] - T_neutral[2, 3]))
        for j in range(3):
            Rrel[i, j] = T_neutral[0, i] * T[0, j] + T_neutral[1, i] * T[1, j] \
                + T_neutral[2, i] * T[2, j]
    rv = np.empty(3)
    rotvec(Rrel, rv)
    delta[3], delta[4], delta[5] = rv[0], rv[1], rv[2]


@nb.njit(**_JIT)
def axial_creep(glob, state):
    """Creep of the axial elastic element, the sum of the poro branches' w_j, m."""
    w = 0.0
    for j in range(int(glob[G_N_PORO])):
        w += state[S_W + j, AXIAL]
    return w


@nb.njit(**_JIT)
def stiffening_factor(glob, f_axial):
    """The compression stiffening m = 1 + gain (1 - exp(-Fc / scale)).

    Fc = max(0, -f_axial) the axial compression, N.
    """
    fc = -f_axial if f_axial < 0.0 else 0.0
    return 1.0 + glob[G_GAIN] * (1.0 - math.exp(-fc / glob[G_SCALE]))


@nb.njit(**_JIT)
def spine_linearize(delta, prm, glob, C, state, c, K, D):
    """Local model wrench ~= c - K delta - D V at delta, internal states frozen.

    Returns the restoring loads G (6,) in elastic coordinates (static part) for callers that
    want them; c (6,), K (6, 6), D (6, 6) are written in place. The axial elastic element
    sees y_z less the poro branches' creep (in series with it).
    """
    y = C @ delta
    G = np.empty(6)
    J = np.zeros((6, 6))
    fe = np.empty(2)
    f = np.empty(6)
    fp = np.empty(6)
    w = axial_creep(glob, state)
    for i in range(6):
        elastic_axis(prm, i, y[i] - w if i == AXIAL else y[i], fe)
        scale = glob[G_RESIDUAL] if state[S_FAILED, i] > 0.5 else 1.0
        f[i] = scale * fe[0]
        fp[i] = scale * fe[1]
    # axial compression stiffens the others
    fc = -f[AXIAL] if f[AXIAL] < 0.0 else 0.0
    e = math.exp(-fc / glob[G_SCALE])
    m = 1.0 + glob[G_GAIN] * (1.0 - e)  # stiffening_factor's, e kept for dm
    dm = -glob[G_GAIN] * e / glob[G_SCALE] * (fp[AXIAL] if f[AXIAL] < 0.0 else 0.0)  # dm/dy_z
    for i in range(6):
        if prm[P_STIFFEN, i] > 0.5 and i != AXIAL:
            G[i] = m * f[i]
            J[i, i] = m * fp[i]
            J[i, AXIAL] += dm * f[i]
        else:
            G[i] = f[i]
            J[i, i] = fp[i]
        # viscoelastic branch
        G[i] += prm[P_KM, i] * (y[i] - state[S_Q, i])
        J[i, i] += prm[P_KM, i]
        # hysteresis: the slider sticks (stiffness kh) or slips (constant load)
        h = prm[P_KH, i] * (y[i] - state[S_Z, i])
        if abs(h) < prm[P_FH, i]:
            G[i] += h
            J[i, i] += prm[P_KH, i]
        else:
            G[i] += prm[P_FH, i] if h > 0.0 else -prm[P_FH, i]
    Ky = J @ C
    Gl = G - J @ y
    for i in range(6):
        acc = 0.0
        for r in range(6):
            acc += C[r, i] * Gl[r]
        c[i] = -acc
        for j in range(6):
            kij = 0.0
            dij = 0.0
            for r in range(6):
                kij += C[r, i] * Ky[r, j]
                dij += C[r, i] * prm[P_D, r] * C[r, j]
            K[i, j] = kij
            D[i, j] = dij
    return G


@nb.njit(**_JIT)
def spine_advance(delta, dt, prm, glob, C, state):
    """Internal states on by dt at deformation delta; returns the number of axes that failed.

    The axes that failed in this step: their elastic load passed P_FAIL (m f_i on the axes
    that compression stiffens, m at the axial load before this step's creep update, as
    spine_linearize; f_i elsewhere).

    Poro branch j (Kelvin element in series with the axial elastic element, driven by its
    load F): w_j -> compliance_j F with PORO_TAU_OUT while w_j decreases (compresses
    further), PORO_TAU_IN while it increases (recovers); exact for F constant over dt.
    """
    y = C @ delta
    fe = np.empty(2)
    failed = 0
    n_poro = int(glob[G_N_PORO])
    w = axial_creep(glob, state)
    elastic_axis(prm, AXIAL, y[AXIAL] - w, fe)
    load = fe[0] * (glob[G_RESIDUAL] if state[S_FAILED, AXIAL] > 0.5 else 1.0)
    m = stiffening_factor(glob, load)  # the elastic elements' loads are m f_i (failure)
    if n_poro > 0:
        for j in range(n_poro):
            b = G_PORO + PORO_WIDTH * j
            target = glob[b + PORO_COMPLIANCE] * load
            wj = state[S_W + j, AXIAL]
            tau = glob[b + PORO_TAU_OUT] if target < wj else glob[b + PORO_TAU_IN]
            state[S_W + j, AXIAL] = target - (target - wj) * math.exp(-dt / tau)
    for i in range(6):
        tau = prm[P_TAU, i]
        state[S_Q, i] = y[i] - (y[i] - state[S_Q, i]) * math.exp(-dt / tau)
        kh = prm[P_KH, i]
        if kh > 0.0:
            lim = prm[P_FH, i] / kh
            if y[i] - state[S_Z, i] > lim:
                state[S_Z, i] = y[i] - lim
            elif y[i] - state[S_Z, i] < -lim:
                state[S_Z, i] = y[i] + lim
        if state[S_FAILED, i] < 0.5:
            elastic_axis(prm, i, y[i] - w if i == AXIAL else y[i], fe)
            if prm[P_STIFFEN, i] > 0.5 and i != AXIAL:
                fe[0] *= m
            if abs(fe[0]) > prm[P_FAIL, i]:
                state[S_FAILED, i] = 1.0
                failed += 1
    return failed


@nb.njit(**_JIT)
def ideal_load_response(load, fixed, fixed_value, dt, prm, glob, C, state, iterations):
    """The specimen under ideal control, step by step.

    Rows of load (N, 6) are the loads applied to it (the negative of its wrench on the
    platform), axes with fixed[i] are held at fixed_value[k, i] instead. Returns delta
    (N, 6); state is advanced.
    """
    n = load.shape[0]
    out = np.empty((n, 6))
    d = np.zeros(6)
    d_prev = np.zeros(6)
    c = np.empty(6)
    K = np.empty((6, 6))
    D = np.empty((6, 6))
    free = np.empty(6, dtype=np.int64)
    nf = 0
    for i in range(6):
        if not fixed[i]:
            free[nf] = i
            nf += 1
    A = np.empty((nf, nf))
    b = np.empty(nf)
    for k in range(n):
        for i in range(6):
            if fixed[i]:
                d[i] = fixed_value[k, i]
        for _ in range(iterations):
            spine_linearize(d, prm, glob, C, state, c, K, D)
            # free rows: K d + D (d - d_prev) / dt - c = load
            for a in range(nf):
                i = free[a]
                r = load[k, i] + c[i]
                for j in range(6):
                    Kd = K[i, j] + D[i, j] / dt
                    if fixed[j]:
                        r -= Kd * d[j]
                    r += D[i, j] / dt * d_prev[j]
                b[a] = r
                for q in range(nf):
                    A[a, q] = K[i, free[q]] + D[i, free[q]] / dt
            if nf:
                x = np.linalg.solve(A, b)
                for a in range(nf):
                    d[free[a]] = x[a]
        spine_advance(d, dt, prm, glob, C, state)
        out[k] = d
        d_prev[:] = d
    return out
