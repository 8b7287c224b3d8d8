"""Backlash-free preload of the six ballscrew legs with the redundant 7th leg.

Thesis ch. 3.4.3, condition of Fig 3.4.

The seven leg forces f satisfy S f = w (dynamics.InverseDynamics). With one redundant leg
the solutions form a line: f = f_p + t n, where f_p = [S6^-1 w; 0] has the redundant leg
idle and n = [S6^-1 s7; -1] spans the null space of S, scaled so that t is the redundant
leg's tension (f7 = -t). Constraints:

- backlash-free: each ballscrew leg keeps one sign with a margin, sign * f_i >= margin
  (sign +1: the legs push; the margin is a parameter);
- the ballscrew legs' force limit: sign * f_i <= max_leg_force;
- the redundant leg's force limits from the rig file: f7 in [lo, hi].

Cost (the documented choice): least actuator effort plus a penalty on changing the
redundant leg's force between cycles,
    J = sum_i f_i^2 + rho (t - t_ref)^2,   t_ref = t_prev clipped into [t_lo, t_hi],
so rho = 0 is pure least effort and a large rho holds the redundant leg's force steady
(its force loop then follows a smooth demand). The reference is the previous tension
moved into this cycle's feasible interval (the first cycle's previous tension is 0 N): a
reference outside it drove OSQP to its iteration limit at rho >= 1e3 (issue #18).

Solvers of the same problem: ``solve_closed_form`` restricts J to the line (a parabola in
t), minimises it and clips t to the feasible interval (each constraint bounds t from one
side); ``ProxsuitePreload`` (the QP path) and ``OsqpPreload`` hand the full 7-variable QP
to a QP solver, set up once and warm-started, with only S, w and the reference updated
each cycle. Tests check they agree. A QP answer is re-checked against the interval: a
solved one is put on the solution line with its tension clipped into the interval (the
solver's tolerance), any other (iteration limit, inaccurate, off the line or the bounds by
more than ``QP_TOLERANCE``) is replaced by t_ref, the feasible tension nearest the
previous one, and flagged ``inexact``.

An infeasible demand (no t satisfies every constraint) is reported with the two legs
whose constraints conflict; ``PreloadOptimizer.update`` then keeps the last feasible
solution (before the first: the tension within the redundant leg's force limits nearest
0 N, its least tension, never 0 N), so nothing NaN or outside the leg's limits leaves it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import osqp
import proxsuite
from scipy import sparse

from hexabio_core.arrays import as_f64
from hexabio_core.params import check_fields, Param, RIG_FILE, Table
from hexabio_preload import _kernels as K
from hexabio_preload.dynamics import (
    InverseDynamics,
    PayloadParams,
    platform_wrench_from_load_cell,
    PreloadModelError,
)

OK, INFEASIBLE, INVALID = 0, 1, 2
STATUS_NAMES = {OK: 'ok', INFEASIBLE: 'infeasible', INVALID: 'invalid input'}
SOLVERS = ('closed_form', 'proxsuite', 'osqp')  # PreloadParams.solver; the last two: QPs
QP_TOLERANCE = 1.0  # N: a QP answer further off the solution line or the bounds is inexact


@dataclass(frozen=True)
class PreloadParams:
    """The preload optimiser's parameters (preload_optimiser's, PRELOAD_PARAMS).

    Attributes
    ----------
    margin : float
        The least force a ballscrew leg keeps (backlash-free), N (default 600 N; measured
        on the spec test: 100 N left backlash crossings, 300 N and 600 N none).
    sign : int
        +1: the six legs push (the redundant leg pulls); -1: they pull.
    max_leg_force : float
        The ballscrew legs' force limit, N (the servo's max_force).
    smoothing : float
        rho, dimensionless: weight of (f7 - f7_prev)^2 against effort.
    solver : str
        One of SOLVERS.

    Raises
    ------
    ValueError
        When margin is not finite and >= 0 N, sign not +1 or -1, max_leg_force not finite
        and above margin, smoothing not finite and >= 0, solver not in SOLVERS, or a field
        outside the range preload_optimiser declares (PRELOAD_PARAMS).
    """

    # N: the least force a ballscrew leg keeps (backlash-free). Measured on the spec test
    # (offline, decoupled servo): the servo's own dynamic leg forces at a velocity step
    # exceed the inverse dynamics' quasi-static prediction by a few hundred N; 100 N left
    # 4-6 backlash crossings per leg, 300 N none (27 cycles touching the gap), 600 N none.
    margin: float = 600.0
    sign: int = 1                  # +1: the six legs push (the redundant leg pulls)
    max_leg_force: float = 20000.0  # N: the ballscrew legs' limit (the servo's max_force)
    smoothing: float = 0.0         # rho, -: weight of (f7 - f7_prev)^2 against effort
    solver: str = 'closed_form'    # one of SOLVERS

    def __post_init__(self):
        if not (np.isfinite(self.margin) and self.margin >= 0.0):
            raise ValueError(f'margin must be >= 0 N, got {self.margin!r}')
        if self.sign not in (1, -1):
            raise ValueError(f'sign must be +1 or -1, got {self.sign!r}')
        if not (np.isfinite(self.max_leg_force) and self.max_leg_force > self.margin):
            raise ValueError(f'max_leg_force must exceed margin, got {self.max_leg_force!r}')
        if not (np.isfinite(self.smoothing) and self.smoothing >= 0.0):
            raise ValueError(f'smoothing must be >= 0, got {self.smoothing!r}')
        if self.solver not in SOLVERS:
            raise ValueError(f'solver must be one of {SOLVERS}, got {self.solver!r}')
        check_fields(self, PRELOAD_PARAMS)  # the ranges preload_optimiser declares


# preload_optimiser's parameters (read at start-up)
PRELOAD_PARAMS: Table = (
    Param('margin', PreloadParams.margin, 'least force a ballscrew leg keeps (backlash-free)',
          'N', (0.0, 1e5)),
    Param('sign', PreloadParams.sign, '+1: the six legs push, -1: they pull', '', (-1, 1)),
    Param('max_leg_force', PreloadParams.max_leg_force, 'ballscrew leg force limit', 'N',
          (0.0, 1e6)),
    Param('smoothing', PreloadParams.smoothing,
          'weight of the redundant force change against effort', '', (0.0, 1e12)),
    Param('solver', PreloadParams.solver, 'the solver (the QP path: proxsuite)',
          choices=SOLVERS),
)

# the preload_optimiser node's own parameters (PreloadParams': PRELOAD_PARAMS)
PRELOAD_NODE_PARAMS: Table = (
    RIG_FILE,
    Param('rate', 250.0, 'solve rate', 'Hz', (1.0, 1000.0)),
    Param('stale_timeout', 0.05, 'inputs older than this are refused', 's', (1e-3, 10.0)),
    Param('accel_filter_frequency', 20.0, 'low-pass of the twist derivative (acceleration)',
          'Hz', (1e-3, 500.0)),
)


@dataclass(frozen=True)
class PreloadSolution:
    """One cycle's preload: the seven leg forces, or why there are none.

    Attributes
    ----------
    status : int
        OK, INFEASIBLE or INVALID.
    forces : (7,) ndarray
        Legs 1-6 and the redundant leg, N (+ pushes).
    tension : float
        The redundant leg's pull, -forces[6], N.
    tension_range : tuple of float
        The feasible interval of the tension, N (lo > hi when infeasible).
    message : str
        '' when OK; else which legs conflict / what is wrong.
    violated : tuple of int
        1-based legs (7 = redundant) whose limits conflict.
    inexact : bool
        OK, but a QP did not solve it: t_ref held (message why).
    """

    status: int                    # OK, INFEASIBLE or INVALID
    forces: np.ndarray             # (7,) N: legs 1-6 and the redundant leg (+ pushes)
    tension: float                 # N: the redundant leg's pull, -forces[6]
    tension_range: tuple[float, float]  # N: the feasible interval (lo > hi when infeasible)
    message: str                   # '' when OK; else which legs conflict / what is wrong
    violated: tuple[int, ...] = ()  # 1-based legs (7 = redundant) whose limits conflict
    inexact: bool = False          # OK, but a QP did not solve it: t_ref held (message why)

    @property
    def ok(self) -> bool:
        """True when status is OK."""
        return self.status == OK


class PreloadProblem:
    """The problem at one instant: the line f_p + t n and the bounds on t.

    Parameters
    ----------
    model : InverseDynamics
        The leg-space model.
    params : PreloadParams
        The constraints and the cost weight.

    Attributes
    ----------
    model, params
        As given.
    ctx : ndarray
        The compiled kernels' description (_kernels' C_* offsets).
    """

    def __init__(self, model: InverseDynamics, params: PreloadParams):
        self.model, self.params = model, params
        self._t_bounds = _t_bounds(model)
        self._W = np.ones(7)
        self.ctx = _context(model, params)  # the compiled kernels' description

    def line(self, S: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The solution line (f_p, n): all solutions of S f = w are f_p + t n, f7 = -t.

        Parameters
        ----------
        S : (6, 7) ndarray
            The structure matrix (InverseDynamics.structure_matrix).
        w : (6,) ndarray
            The required wrench, N and N*m (InverseDynamics.required_wrench).

        Returns
        -------
        f_p : (7,) ndarray
            The forces with the redundant leg idle, N.
        n : (7,) ndarray
            The forces per unit tension t (n7 = -1).

        Raises
        ------
        PreloadModelError
            When the six legs are singular at this pose.
        """
        S6 = S[:, :6]
        try:
            sol = np.linalg.solve(S6, np.column_stack((w, S[:, 6])))
        except np.linalg.LinAlgError:
            raise PreloadModelError('the six legs are singular at this pose') from None
        f_p = np.zeros(7)
        f_p[:6] = sol[:, 0]
        n = np.empty(7)
        n[:6] = sol[:, 1]
        n[6] = -1.0
        return f_p, n

    def interval(self, f_p: np.ndarray, n: np.ndarray):
        """Feasible t as (lo, hi, leg setting lo, leg setting hi); legs 1-based.

        Parameters
        ----------
        f_p, n : (7,) ndarray
            The solution line (``line``).

        Returns
        -------
        tuple
            (lo, hi, leg setting lo, leg setting hi): the tension bounds, N (lo > hi when
            infeasible), and the legs that set them (1-based, 7 = the redundant leg's own
            force limits).
        """
        p = self.params
        lo, hi = self._t_bounds
        lo_leg = hi_leg = 7
        s = p.sign
        for i in range(6):
            a, b = s * n[i], s * f_p[i]  # s f_i = b + a t
            if a > 0.0:
                t_min, t_max = (p.margin - b) / a, (p.max_leg_force - b) / a
            elif a < 0.0:
                t_min, t_max = (p.max_leg_force - b) / a, (p.margin - b) / a
            else:
                t_min, t_max = (-np.inf, np.inf) if p.margin <= b <= p.max_leg_force \
                    else (np.inf, -np.inf)
            if t_min > lo:
                lo, lo_leg = t_min, i + 1
            if t_max < hi:
                hi, hi_leg = t_max, i + 1
        return lo, hi, lo_leg, hi_leg

    def unconstrained_t(self, f_p: np.ndarray, n: np.ndarray, t_ref: float) -> float:
        """The tension t that minimises sum f_i^2 + rho (t - t_ref)^2 on the line (argmin).

        Parameters
        ----------
        f_p, n : (7,) ndarray
            The solution line (``line``).
        t_ref : float
            The reference tension, N.

        Returns
        -------
        float
            t, N, not clipped to the feasible interval.
        """
        rho = self.params.smoothing
        return float((rho * t_ref - n @ (self._W * f_p)) / (n @ (self._W * n) + rho))


def solve_closed_form(problem: PreloadProblem, S: np.ndarray, w: np.ndarray,
                      t_prev: float = 0.0) -> PreloadSolution:
    """The reference solve (numpy): the parabola's minimum on the line, clipped.

    Parameters
    ----------
    problem : PreloadProblem
        The problem.
    S : (6, 7) ndarray
        The structure matrix.
    w : (6,) ndarray
        The required wrench, N and N*m.
    t_prev : float, optional
        The previous cycle's tension, N (default 0 N), clipped into the feasible interval
        as the smoothing's reference.

    Returns
    -------
    PreloadSolution
        OK, or INFEASIBLE with the legs whose constraints conflict.

    Raises
    ------
    PreloadModelError
        When the six legs are singular at this pose.
    """
    f_p, n = problem.line(S, w)
    lo, hi, lo_leg, hi_leg = problem.interval(f_p, n)
    if lo > hi:
        return _infeasible(lo, hi, lo_leg, hi_leg)
    t_ref = min(max(t_prev, lo), hi)
    t = min(max(problem.unconstrained_t(f_p, n, t_ref), lo), hi)
    f = f_p + t * n
    return PreloadSolution(OK, f, t, (lo, hi), '')


def _infeasible(lo, hi, lo_leg, hi_leg) -> PreloadSolution:
    legs = tuple(sorted({lo_leg, hi_leg}))
    names = ' and '.join('the redundant leg' if k == 7 else f'leg {k}' for k in legs)
    return PreloadSolution(INFEASIBLE, np.full(7, np.nan), np.nan, (lo, hi),
                           f'no preload keeps every leg backlash-free: {names} need a '
                           f'redundant-leg tension >= {lo:.0f} N and <= {hi:.0f} N', legs)


class _QpPreload:
    """What both QP solvers share.

    The 7-variable QP in kN (forces of ~1e3 N with eps 1e-6 took OSQP ~50 iterations, in
    kN ~40), the compiled line and interval before the solve (an infeasible demand never
    reaches the solver: OSQP ran to its iteration limit on one, ~1.2 ms) and the check of
    its answer after it.
    """

    SCALE = 1e3  # N per unit of the QP's variables
    NAME = ''

    def __init__(self, problem: PreloadProblem):
        self.problem = problem
        p = problem.params
        k = 1.0 / self.SCALE
        # P: 2 diag(W) plus 2 rho on f7; q7 = -2 rho f7_ref = 2 rho t_ref (in kN)
        self._P = 2.0 * np.diag(problem._W)
        self._P[6, 6] += 2.0 * p.smoothing
        self._q = np.zeros(7)
        lo7, hi7 = problem.model.rig.redundant_leg.force_limits
        s = p.sign
        self._f_lo = k * np.r_[np.full(6, p.margin if s > 0 else -p.max_leg_force), lo7]
        self._f_hi = k * np.r_[np.full(6, p.max_leg_force if s > 0 else -p.margin), hi7]
        self._B, self._info = np.empty((6, 2)), np.empty(5)
        self._f = np.empty(7)

    def solve(self, S: np.ndarray, w: np.ndarray, t_prev: float = 0.0) -> PreloadSolution:
        """One cycle: S (6, 7), w (6,) N and N*m, t_prev N -> the checked solution."""
        B, info, f = self._B, self._info, self._f
        code = K.line_and_interval(S, w, self.problem.ctx, B, info)
        lo, hi = float(info[1]), float(info[2])
        if code == K.K_SINGULAR:
            return PreloadSolution(INVALID, np.full(7, np.nan), np.nan, (np.nan, np.nan),
                                   _KERNEL_WHY[code])
        if code == K.K_INFEASIBLE:
            return _infeasible(lo, hi, int(info[3]), int(info[4]))
        t_ref = min(max(t_prev, lo), hi)
        self._q[6] = 2.0 * self.problem.params.smoothing * t_ref / self.SCALE
        x, why = self._solve(S, w)
        if not why:
            off = K.qp_forces(B, x, self.SCALE, f)
            t = -float(f[6])
            if not off <= QP_TOLERANCE:  # NaN too
                why = f'its forces are {off:.3g} N off S f = w'
            elif not lo - QP_TOLERANCE <= t <= hi + QP_TOLERANCE:
                why = f'its tension {t:.6g} N is outside the interval'
        if why:
            K.on_line(B, t_ref, f)
            self._restart(f)
            return PreloadSolution(OK, f.copy(), t_ref, (lo, hi),
                                   f'{self.NAME}: {why}; held {t_ref:.6g} N, the tension '
                                   f'in the feasible interval [{lo:.6g}, {hi:.6g}] N '
                                   f'nearest the previous one', inexact=True)
        if not lo <= t <= hi:  # within the solver's tolerance: clipped
            t = min(max(t, lo), hi)
            K.on_line(B, t, f)
        return PreloadSolution(OK, f.copy(), t, (lo, hi), '')

    def _solve(self, S, w) -> tuple[np.ndarray, str]:
        """(x (7,) kN, '' when solved else why not) with self._q set."""
        raise NotImplementedError

    def _restart(self, f: np.ndarray) -> None:
        """After an inexact solve: the next one warm-starts from the feasible forces f."""


class ProxsuitePreload(_QpPreload):
    """The QP in proxsuite's dense ProxQP (the pinocchio team's solver).

    Box constraints for the legs' bounds, S f = w as equalities; set up on the first
    solve, then per cycle S, w and q updated and warm-started from the previous result.

    Measured (tests/benchmarks/bench_preload.py, the Table 3.5 stream): 3 iterations a
    cycle (median), 3.5-4x less time than OSQP at rho 0 and 1e3 (~400 ADMM iterations at
    rho 0), alike at 1e6; never inexact. The tolerances are in kN: eps 1e-5 left the
    tension 1.8 N off the closed form, 1e-6 0.4 N.

    Parameters
    ----------
    problem : PreloadProblem
        The problem.
    eps : float, optional
        ProxQP's absolute tolerance, kN (default 1e-6).
    max_iter : int, optional
        ProxQP's iteration limit (default 1000).
    """

    NAME = 'proxsuite'

    def __init__(self, problem: PreloadProblem, eps: float = 1e-6, max_iter: int = 1000):
        super().__init__(problem)
        self._qp = proxsuite.proxqp.dense.QP(7, 6, 0, True)  # 6 equalities, box on f
        st = self._qp.settings
        st.eps_abs, st.eps_rel, st.max_iter, st.verbose = eps, 0.0, max_iter, False
        st.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        self._b = np.empty(6)
        self._ready = False

    def _solve(self, S, w):
        qp = self._qp
        np.multiply(w, 1.0 / self.SCALE, out=self._b)
        if self._ready:
            qp.update(g=self._q, A=S, b=self._b)
        else:
            qp.init(self._P, self._q, S, self._b, None, None, None, self._f_lo, self._f_hi)
            self._ready = True
        qp.solve()
        status = qp.results.info.status
        return qp.results.x, '' if status == self._solved else str(status).split('.')[-1]

    def _restart(self, f):
        self._ready = False  # set up again: a cold start, not the failed iterate


class OsqpPreload(_QpPreload):
    """The QP in OSQP, warm-started.

    Set up once, then per cycle only the values of S (fixed sparsity), the bounds and q
    are updated, warm-started.

    Speed (tests/benchmarks/bench_preload.py): the per-cycle calls go to OSQP's compiled
    solver object (``OSQP._solver``, osqp pinned in tools/requirements.in) instead of the
    Python ``update``/``solve`` wrappers, which re-clip the bounds, keep a derivative
    cache and copy every info field into a namespace: ~25 us per cycle.

    Parameters
    ----------
    problem : PreloadProblem
        The problem.
    eps : float, optional
        OSQP's absolute and relative tolerance, kN (default 1e-6).
    max_iter : int, optional
        OSQP's iteration limit (default 4000).
    """

    NAME = 'OSQP'

    def __init__(self, problem: PreloadProblem, eps: float = 1e-6, max_iter: int = 4000):
        super().__init__(problem)
        # A = [S; I7]: S dense (column-major in CSC: 6 values then the identity's 1 per
        # column), kept as one pattern whose data is S's columns interleaved with ones
        rows = np.concatenate([np.r_[np.arange(6), 6 + j] for j in range(7)])
        cols = np.repeat(np.arange(7), 7)
        self._Ax = np.ones(49)
        A = sparse.csc_matrix((self._Ax, (rows, cols)), shape=(13, 7))
        A.sort_indices()
        self._s_idx = np.array([j * 7 + i for j in range(7) for i in range(6)])  # S in Ax
        self._l = np.r_[np.zeros(6), self._f_lo]
        self._u = np.r_[np.zeros(6), self._f_hi]
        solver = osqp.OSQP()
        solver.setup(P=sparse.csc_matrix(np.triu(self._P)), q=self._q, A=A, l=self._l,
                     u=self._u, eps_abs=eps, eps_rel=eps, verbose=False,
                     warm_starting=True, max_iter=max_iter,
                     # measured on the load-case sweep: polishing adds ~9 us and gains
                     # nothing (the optimum sits on a bound, forces agree with the closed
                     # form to ~1e-2 N); checking every 5 iterations instead of 25 stops a
                     # warm start sooner
                     polishing=False, check_termination=5)
        self._osqp = solver  # keeps the compiled solver's owner alive
        self._ext = solver._solver
        self._status_solved = osqp.SolverStatus.OSQP_SOLVED

    def _solve(self, S, w):
        k = 1.0 / self.SCALE
        self._Ax[self._s_idx] = S.T.ravel()  # CSC order: column by column
        self._l[:6] = self._u[:6] = k * w
        ext = self._ext
        ext.update_data_mat(P_x=None, P_i=None, A_x=self._Ax, A_i=None)
        ext.update_data_vec(q=self._q, l=self._l, u=self._u)
        ext.solve()
        # 'solved inaccurate' is not solved: its answer may sit outside the bounds
        why = '' if ext.info.status_val == self._status_solved else ext.info.status
        return np.asarray(ext.solution.x), why

    def _restart(self, f):
        self._ext.warm_start(x=f / self.SCALE, y=np.zeros(13))


class PreloadOptimizer:
    """Per cycle: pose, twist, acceleration, external wrench -> the seven leg forces.

    The model and the closed form run as one compiled call (_kernels.preload_step, checked
    against dynamics.py and solve_closed_form); with solver 'proxsuite' or 'osqp' the
    compiled model feeds that QP (ProxsuitePreload, OsqpPreload). Holds the last feasible
    solution when the demand is infeasible or the input invalid (the returned solution
    then carries that status and the held forces; before any feasible one, the redundant
    leg's least tension and the six legs' forces 0).

    Parameters
    ----------
    model : InverseDynamics
        The leg-space model.
    params : PreloadParams, optional
        The constraints, the cost weight and the solver.

    Attributes
    ----------
    model, params
        As given.
    problem : PreloadProblem
        The problem of ``model`` and ``params``.
    last : PreloadSolution or None
        The last feasible solution (None before the first).
    infeasible_count, invalid_count, inexact_count : int
        How many cycles were infeasible, invalid or inexact (a QP's t_ref held).
    """

    def __init__(self, model: InverseDynamics, params: PreloadParams = PreloadParams()):
        self.model, self.params = model, params
        self.problem = PreloadProblem(model, params)
        self._qp = {'proxsuite': ProxsuitePreload, 'osqp': OsqpPreload}.get(
            params.solver, lambda problem: None)(self.problem)
        self._ctx = self.problem.ctx
        self._S, self._w = np.empty((6, 7)), np.empty(6)
        self._f, self._info = np.empty(7), np.empty(5)
        self.last: PreloadSolution | None = None
        self.infeasible_count = self.invalid_count = self.inexact_count = 0

    def update(self, T_base_platform: npt.ArrayLike, twist: npt.ArrayLike,
               accel: npt.ArrayLike, wrench_external: npt.ArrayLike) -> PreloadSolution:
        """One cycle: the seven leg forces for a pose, twist, acceleration and wrench.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).
        twist : (6,) array_like
            [v; w]: v of the platform origin, m/s, and w, rad/s, both in base axes.
        accel : (6,) array_like
            The classical acceleration of the platform origin, m/s^2, and the angular
            acceleration, rad/s^2, both in base axes.
        wrench_external : (6,) array_like
            The specimen's wrench [f; m] on the platform, N and N*m, base axes, about the
            platform origin (platform_wrench_from_load_cell).

        Returns
        -------
        PreloadSolution
            The solution; when not ok (a wrong shape, a non-finite input, a singular pose,
            an infeasible demand), that status and message with the held forces.
        """
        arrays = []
        for name, a, shape in (('pose', T_base_platform, (4, 4)), ('twist', twist, (6,)),
                               ('accel', accel, (6,)), ('wrench_external', wrench_external,
                                                        (6,))):
            a = as_f64(a)
            if a.shape != shape:
                self.invalid_count += 1
                return self._held(INVALID, f'{name} must have shape {shape}')
            arrays.append(a)
        T, tw, ac, we = arrays
        t_prev = self.last.tension if self.last is not None else 0.0
        S, w, f, info = self._S, self._w, self._f, self._info
        if self._qp is None:
            code = K.preload_step(T, tw, ac, we, t_prev, self._ctx, S, w, f, info)
            if code == K.K_OK:
                sol = PreloadSolution(OK, f.copy(), float(info[0]),
                                      (float(info[1]), float(info[2])), '')
            elif code == K.K_INFEASIBLE:
                sol = _infeasible(info[1], info[2], int(info[3]), int(info[4]))
            elif code == K.K_NONFINITE:
                sol = self._nonfinite(arrays)
            else:
                sol = PreloadSolution(INVALID, f, np.nan, (np.nan, np.nan),
                                      _KERNEL_WHY[code])
        elif not K.all_finite(T, tw, ac, we):
            sol = self._nonfinite(arrays)
        elif K.structure_and_wrench(T, tw, ac, we, self._ctx, S, w):
            sol = self._qp.solve(S, w, t_prev)
            self.inexact_count += sol.inexact
        else:
            sol = PreloadSolution(INVALID, f, np.nan, (np.nan, np.nan), _KERNEL_WHY[K.K_ZERO_LEG])
        if not sol.ok:
            self.infeasible_count += sol.status == INFEASIBLE
            self.invalid_count += sol.status == INVALID
            return self._held(sol.status, sol.message, sol.violated, sol.tension_range)
        self.last = sol
        return sol

    @staticmethod
    def _nonfinite(arrays) -> PreloadSolution:
        names = [n for n, a in zip(('pose', 'twist', 'accel', 'wrench_external'), arrays)
                 if not np.isfinite(a).all()]
        return PreloadSolution(INVALID, np.full(7, np.nan), np.nan, (np.nan, np.nan),
                               f'{", ".join(names) or "input"} must be finite')

    def hold(self, message: str) -> PreloadSolution:
        """The last feasible solution again, as INVALID (e.g. its inputs went stale).

        Parameters
        ----------
        message : str
            Why.

        Returns
        -------
        PreloadSolution
            INVALID, with the held forces (before any feasible solution: the redundant
            leg's least tension and the six legs' forces 0).
        """
        self.invalid_count += 1
        return self._held(INVALID, message)

    def _held(self, status: int, message: str, violated=(), rng=(np.nan, np.nan)):
        if self.last is None:  # nothing feasible yet: the leg's limit nearest idle (its
            lo, hi = self.problem._t_bounds  # least tension: never slack)
            tension = min(max(0.0, lo), hi)
            forces = np.r_[np.zeros(6), -tension]  # the six legs' unknown: not predicted
        else:
            forces, tension = self.last.forces, self.last.tension
        return PreloadSolution(status, forces.copy(), tension, rng, message, tuple(violated))


_KERNEL_WHY = {K.K_SINGULAR: 'the six legs are singular at this pose',
               K.K_ZERO_LEG: 'a leg has zero length'}


def _context(model: InverseDynamics, params: PreloadParams) -> np.ndarray:
    ctx = np.zeros(K.C_SIZE)
    ctx[K.C_BASE:K.C_BASE + 21] = model.base_points.ravel()
    ctx[K.C_PLAT:K.C_PLAT + 21] = model.platform_points.ravel()
    I = model.inertia
    ctx[K.C_MASS] = I.mass
    ctx[K.C_COM:K.C_COM + 3] = I.lever
    ctx[K.C_IC:K.C_IC + 9] = np.asarray(I.inertia).ravel()
    ctx[K.C_G:K.C_G + 3] = model.gravity
    ctx[K.C_MARGIN], ctx[K.C_SIGN], ctx[K.C_FMAX] = params.margin, params.sign, \
        params.max_leg_force
    ctx[K.C_T_LO], ctx[K.C_T_HI] = _t_bounds(model)
    ctx[K.C_RHO] = params.smoothing
    return ctx


def _t_bounds(model: InverseDynamics) -> tuple[float, float]:
    lo7, hi7 = model.rig.redundant_leg.force_limits
    return -hi7, -lo7  # f7 = -t


class PreloadStep:
    """The preload_optimiser node's cycle, as the node (lockstep) and the offline runner run it.

    The platform acceleration is the low-passed derivative of every twist sample (first
    order, ``accel_filter_frequency`` Hz); a solve takes a state's pose, twist and
    load-cell wrench.

    Parameters
    ----------
    rig : Rig
        The rig, with its redundant leg (the payload: PayloadParams' defaults).
    params : PreloadParams, optional
        The optimiser's parameters.
    accel_filter_frequency : float, optional
        The low-pass's cut-off frequency, Hz (default 20 Hz).

    Attributes
    ----------
    rig
        As given.
    optimizer : PreloadOptimizer
        The optimiser.
    f_acc : float
        ``accel_filter_frequency``, Hz.
    accel : (6,) ndarray
        The filtered platform acceleration, m/s^2 and rad/s^2, base axes.

    Raises
    ------
    ValueError
        When accel_filter_frequency is not > 0 Hz.
    """

    def __init__(self, rig, params: PreloadParams = PreloadParams(),
                 accel_filter_frequency: float = 20.0):
        if not accel_filter_frequency > 0:
            raise ValueError(f'accel_filter_frequency: must be > 0 Hz, got '
                             f'{accel_filter_frequency!r}')
        self.rig = rig
        self.optimizer = PreloadOptimizer(InverseDynamics(rig, PayloadParams()), params)
        self.f_acc = accel_filter_frequency
        self.accel = np.zeros(6)
        self._twist = self._stamp = None

    def observe_twist(self, stamp: float, twist: np.ndarray) -> None:
        """Update the filtered acceleration with a twist sample.

        A sample less than 0.1 s after the previous one (and after it) updates ``accel``;
        any sample becomes the previous one.

        Parameters
        ----------
        stamp : float
            The sample's time, s.
        twist : (6,) ndarray
            The platform's twist [v; w], m/s and rad/s, base axes.
        """
        if self._twist is not None:
            h = stamp - self._stamp
            if 0.0 < h < 0.1:
                a = 1.0 - np.exp(-2 * np.pi * self.f_acc * h)
                self.accel += a * ((twist - self._twist) / h - self.accel)
        self._twist, self._stamp = twist, stamp

    def solve(self, T_base_platform, twist, wrench_load_cell):
        """One cycle at a state's pose, twist and load-cell wrench, with the filtered accel.

        Parameters
        ----------
        T_base_platform : (4, 4) array_like
            T_base_platform, the platform's pose in base (m).
        twist : (6,) array_like
            The platform's twist [v; w], m/s and rad/s, base axes.
        wrench_load_cell : (6,) array_like
            The load cell's reading [f; m], N and N*m, in load_cell.

        Returns
        -------
        PreloadSolution
            PreloadOptimizer.update's.
        """
        w_ext = platform_wrench_from_load_cell(self.rig, T_base_platform, wrench_load_cell)
        return self.optimizer.update(T_base_platform, twist, self.accel, w_ext)
