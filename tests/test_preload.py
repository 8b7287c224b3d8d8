"""Inverse dynamics and the backlash-free preload optimiser (hexabio_preload): the model
against statics and Newton-Euler by hand, the closed form against OSQP, infeasible
demands, held solutions, and the thesis's load cases kept backlash-free."""
from dataclasses import replace

import numpy as np
import pytest

import hexabio_kinematics as hk
from hexabio_preload.dynamics import InverseDynamics, PayloadParams, PreloadModelError
from hexabio_preload.optimizer import (
    INFEASIBLE,
    INVALID,
    OsqpPreload,
    PreloadOptimizer,
    PreloadParams,
    PreloadProblem,
    solve_closed_form,
)

# the thesis's load cases (ch. 3.5.2): 240 N x and y shear, 1500 N z, 60 N*m x and y
# bending, 40 N*m z torsion, as wrenches of the specimen on the platform
LOAD_CASES = {'shear_x': [240, 0, 0, 0, 0, 0], 'shear_y': [0, 240, 0, 0, 0, 0],
              'compression_z': [0, 0, -1500, 0, 0, 0], 'bending_x': [0, 0, 0, 60, 0, 0],
              'bending_y': [0, 0, 0, 0, 60, 0], 'torsion_z': [0, 0, 0, 0, 0, 40]}


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def model(rig):
    return InverseDynamics(rig)


def _pose(rig, xyzrpy):
    return rig.T_home @ hk.pose_from_xyzrpy(xyzrpy)


def test_structure_matrix_is_the_legs_wrench_and_matches_the_jacobian(rig, model):
    T = _pose(rig, [2e-3, -1e-3, 4e-3, 0.02, -0.01, 0.03])
    S = model.structure_matrix(T)
    # actuator columns: the kinematic Jacobian's rows (dL/dt = J [v; w]) by duality
    np.testing.assert_allclose(S[:, :6], hk.jacobian(rig, T).T, atol=1e-12)
    # a force f along each leg: S f is its force and its moment about the origin
    f = np.arange(1.0, 8.0)
    R, p = T[:3, :3], T[:3, 3]
    total = np.zeros(6)
    for i in range(7):
        a, b = model.base_points[i], R @ model.platform_points[i] + p
        u = (b - a) / np.linalg.norm(b - a)
        total += np.r_[f[i] * u, np.cross(b - p, f[i] * u)]
    np.testing.assert_allclose(S @ f, total, atol=1e-10)
    L7 = model.leg_lengths(T)[6]
    assert rig.redundant_leg.stroke[0] < L7 < rig.redundant_leg.stroke[1]


def test_required_wrench_at_rest_carries_the_weight_and_the_external_load(rig, model):
    T = _pose(rig, [0, 0, 0, 0.05, 0, 0])
    w = model.required_wrench(T)
    m = model.moving_mass
    c_base = T[:3, :3] @ model.inertia.lever
    np.testing.assert_allclose(w[:3], [0, 0, 9.81 * m], atol=1e-9)
    np.testing.assert_allclose(w[3:], np.cross(c_base, [0, 0, 9.81 * m]), atol=1e-9)
    ext = np.array([10.0, -5, -300, 1, 2, 3])
    np.testing.assert_allclose(model.required_wrench(T, wrench_external=ext), w - ext)
    assert m == pytest.approx(50 + 6 * 1.2 + 2.5)


def test_required_wrench_follows_newton_euler_in_motion(rig):
    model = InverseDynamics(rig, PayloadParams(gravity=(0, 0, 0)))
    T = _pose(rig, [1e-3, 0, 0, 0, 0.02, 0])
    twist = np.array([0.01, -0.02, 0.005, 0.3, -0.2, 0.5])
    accel = np.array([0.5, 0.1, -0.3, 2.0, 1.0, -1.5])
    w = model.required_wrench(T, twist, accel)
    # by hand at the COM: f = m a_c, tau_c = I_c alpha + w x I_c w
    R = T[:3, :3]
    I = model.inertia
    c = R @ I.lever
    om, a, al = twist[3:], accel[:3], accel[3:]
    a_c = a + np.cross(al, c) + np.cross(om, np.cross(om, c))
    Ic = R @ I.inertia @ R.T  # pinocchio keeps the rotational inertia at the COM
    f = I.mass * a_c
    tau = Ic @ al + np.cross(om, Ic @ om) + np.cross(c, f)
    np.testing.assert_allclose(w, np.r_[f, tau], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('case', LOAD_CASES)
def test_load_cases_are_kept_backlash_free_and_the_solvers_agree(rig, model, case):
    params = PreloadParams(margin=100.0)
    problem = PreloadProblem(model, params)
    qp = OsqpPreload(problem)
    lo7, hi7 = rig.redundant_leg.force_limits
    for xyzrpy in ([0] * 6, [3e-3, -2e-3, 5e-3, 0.05, -0.04, 0.06]):
        T = _pose(rig, xyzrpy)
        S = model.structure_matrix(T)
        for sign in (1, -1):  # the cyclic tests load both ways
            w = model.required_wrench(T, wrench_external=sign * np.array(LOAD_CASES[case]))
            idle = np.linalg.solve(S[:, :6], w)  # no preload: the redundant leg idle
            if case.startswith('shear') or (case == 'compression_z' and sign < 0):
                assert idle.min() < 0  # a leg pulls: over the cycle it changes sign
            cf = solve_closed_form(problem, S, w)
            assert cf.ok, cf.message
            assert np.all(cf.forces[:6] >= 100.0 - 1e-6)
            assert lo7 - 1e-6 <= cf.forces[6] <= hi7 + 1e-6
            np.testing.assert_allclose(S @ cf.forces, w, atol=1e-6)
            osqp = qp.solve(S, w)  # warm-started from the previous solve
            assert osqp.ok
            np.testing.assert_allclose(osqp.forces, cf.forces, atol=0.05)  # N


def test_least_effort_is_the_minimum_on_the_solution_line(rig, model):
    problem = PreloadProblem(model, PreloadParams(margin=0.0))
    T = _pose(rig, [0, 0, 0, 0.03, 0, 0])
    S, w = model.structure_matrix(T), model.required_wrench(T, wrench_external=[0, 0, 0, 60, 0, 0])
    sol = solve_closed_form(problem, S, w)
    f_p, n = problem.line(S, w)
    lo, hi = sol.tension_range
    ts = np.linspace(lo, hi, 2001)
    costs = [np.sum((f_p + t * n) ** 2) for t in ts]
    assert np.sum(sol.forces ** 2) <= min(costs) + 1e-6


def test_smoothing_holds_the_redundant_force_near_the_last_one(rig, model):
    T = _pose(rig, [0, 0, 0, 0, 0, 0])
    S, w = model.structure_matrix(T), model.required_wrench(T)
    free = solve_closed_form(PreloadProblem(model, PreloadParams()), S, w)
    smooth_problem = PreloadProblem(model, PreloadParams(smoothing=1e4))
    held = solve_closed_form(smooth_problem, S, w, t_prev=free.tension + 500.0)
    assert held.tension == pytest.approx(free.tension + 500.0, abs=5.0)
    qp = OsqpPreload(smooth_problem).solve(S, w, t_prev=free.tension + 500.0)
    assert qp.tension == pytest.approx(held.tension, abs=0.05)


def test_an_infeasible_demand_names_the_legs_and_the_last_preload_is_held(rig, model):
    opt = PreloadOptimizer(model, PreloadParams(margin=100.0))
    T = rig.T_home
    good = opt.update(T, np.zeros(6), np.zeros(6), np.zeros(6))
    assert good.ok and good.tension > 0
    # 40 kN of shear: the legs on one side would need more than the redundant leg can give
    bad = opt.update(T, np.zeros(6), np.zeros(6), [40000.0, 0, 0, 0, 0, 0])
    assert bad.status == INFEASIBLE and bad.violated
    assert 'backlash-free' in bad.message and 'leg' in bad.message
    np.testing.assert_array_equal(bad.forces, good.forces)  # held, never NaN
    assert np.isfinite(bad.forces).all()
    assert opt.infeasible_count == 1
    nan = opt.update(T, [np.nan] + [0] * 5, np.zeros(6), np.zeros(6))
    assert nan.status == INVALID and 'twist' in nan.message
    np.testing.assert_array_equal(nan.forces, good.forces)
    qp = PreloadOptimizer(model, PreloadParams(margin=100.0, solver='osqp'))
    assert qp.update(T, np.zeros(6), np.zeros(6), np.zeros(6)).ok
    bad_qp = qp.update(T, np.zeros(6), np.zeros(6), [40000.0, 0, 0, 0, 0, 0])
    assert bad_qp.status == INFEASIBLE and np.isfinite(bad_qp.forces).all()


def test_a_rig_without_a_redundant_leg_is_refused(rig):
    from dataclasses import replace
    with pytest.raises(PreloadModelError, match='redundant_leg'):
        InverseDynamics(replace(rig, redundant_leg=None))


def test_bad_parameters_are_refused():
    for kw, field in (({'margin': -1.0}, 'margin'), ({'sign': 0}, 'sign'),
                      ({'solver': 'cvx'}, 'solver'), ({'smoothing': np.nan}, 'smoothing'),
                      ({'max_leg_force': 50.0}, 'max_leg_force')):
        with pytest.raises(ValueError, match=field):
            PreloadParams(**kw)
    with pytest.raises(ValueError, match='mass'):
        PayloadParams(mass=-1.0)


def test_the_compiled_step_matches_the_reference_model_and_solve(rig, model):
    from hexabio_preload import _kernels as K
    from hexabio_preload.optimizer import _context
    params = PreloadParams(margin=80.0, smoothing=0.3)
    ctx = _context(model, params)
    problem = PreloadProblem(model, params)
    rng = np.random.default_rng(7)
    S, w, f, info = np.empty((6, 7)), np.empty(6), np.empty(7), np.empty(5)
    for _ in range(200):
        T = _pose(rig, rng.uniform(-1, 1, 6) * [4e-3, 4e-3, 4e-3, 0.05, 0.05, 0.05])
        tw, ac = rng.normal(size=6) * 0.05, rng.normal(size=6) * 0.5
        we = rng.normal(size=6) * [200, 200, 800, 40, 40, 30]
        t_prev = float(rng.uniform(0, 3000))
        code = K.preload_step(T, tw, ac, we, t_prev, ctx, S, w, f, info)
        np.testing.assert_allclose(S, model.structure_matrix(T), atol=1e-12)
        np.testing.assert_allclose(w, model.required_wrench(T, tw, ac, we), rtol=1e-10,
                                   atol=1e-9)
        ref = solve_closed_form(problem, model.structure_matrix(T),
                                model.required_wrench(T, tw, ac, we), t_prev)
        assert (code == K.K_OK) == ref.ok
        if ref.ok:
            np.testing.assert_allclose(f, ref.forces, rtol=1e-9, atol=1e-7)
            assert info[0] == pytest.approx(ref.tension)


def test_analysis_efficiency_and_load_cases(rig, model, tmp_path):
    from hexabio_studies import preload_analysis as analysis
    # the central redundant leg preloads the symmetric hexapod's legs equally at home
    assert analysis.efficiency(model, rig.T_home[None])[0] == pytest.approx(1.0)
    # the vectorised null vectors are the null space of each structure matrix
    sweeps = analysis.axis_sweeps(rig, points=11)
    q, T = sweeps['rz']
    ok = np.isfinite(T[:, 0, 0])
    n = analysis.null_vectors(model, T[ok])
    for Tk, nk in zip(T[ok], n):
        np.testing.assert_allclose(model.structure_matrix(Tk) @ nk, 0.0, atol=1e-12)
    assert analysis.sign_changes(np.array([[1.0, -1], [-1, -1], [2, 1]])).tolist() == [2, 1]
    report = analysis.run(rig, PreloadParams(margin=100.0), dead_mass=150.0,
                          out_dir=tmp_path, plot=False)
    cases = report['load_cases']
    assert sum(cases['shear_x']['none']['sign_changes_per_leg']) > 0  # backlash crossed
    for case, r in cases.items():
        assert r['active']['sign_changes_per_leg'] == [0] * 6, case
        assert r['active']['min_leg_force_N'] >= 100.0 - 1e-6
        assert r['active']['infeasible_cycles'] == 0
    assert (tmp_path / 'preload_report.json').exists()


# issue #18: the QP path must never leave the redundant leg without preload. Its own
# limits are tension-only (f7 in [-6000, -150] N), so 0 N is never a valid demand.
QP_SOLVERS = ('proxsuite', 'osqp')


def _qp(problem, solver, **settings):
    from hexabio_preload import optimizer
    name = {'osqp': 'OsqpPreload', 'proxsuite': 'ProxsuitePreload'}[solver]
    return getattr(optimizer, name)(problem, **settings)


@pytest.mark.parametrize('solver', QP_SOLVERS)
@pytest.mark.parametrize('smoothing', [1e3, 1e6])
def test_heavy_smoothing_from_idle_gives_the_feasible_optimum_at_once(rig, model, solver,
                                                                       smoothing):
    params = PreloadParams(smoothing=smoothing, solver=solver)
    qp = PreloadOptimizer(model, params)
    cf = PreloadOptimizer(model, replace(params, solver='closed_form'))
    lo7, hi7 = rig.redundant_leg.force_limits
    z = np.zeros(6)
    # the first cycle starts from 0 N, below the interval [2572, 6000] N; the shear lifts
    # its lower end (3664 N) above the previous tension; the rest move it under the held one
    for wrench in (z, z, [300.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, -60.0, 0],
                   [0, 0, -1500.0, 0, 0, 0], [0, 0, 1500.0, 0, 0, 0], z):
        a, b = qp.update(rig.T_home, z, z, wrench), cf.update(rig.T_home, z, z, wrench)
        assert a.ok and b.ok, (a.message, b.message)
        lo, hi = b.tension_range
        assert lo - 1e-6 <= a.tension <= hi + 1e-6
        assert lo7 <= a.forces[6] <= hi7
        assert np.all(a.forces[:6] >= params.margin - 1e-6)
        assert a.tension == pytest.approx(b.tension, abs=0.05)
    assert qp.invalid_count == qp.inexact_count == 0


@pytest.mark.parametrize('solver', QP_SOLVERS)
def test_an_inexact_qp_result_is_put_back_inside_the_bounds(rig, model, solver):
    problem = PreloadProblem(model, PreloadParams(margin=600.0))
    T = _pose(rig, [2e-3, 0, 0, 0, 0.03, 0])
    S = model.structure_matrix(T)
    w = model.required_wrench(T, wrench_external=[240.0, 0, 0, 0, 60.0, 0])
    ref = solve_closed_form(problem, S, w)
    lo, hi = ref.tension_range
    lo7, hi7 = rig.redundant_leg.force_limits
    # a loose tolerance (0.5 kN) ends the solve with legs below their margin, and an
    # iteration limit of 1 ends it unconverged: neither may leave the bounds
    for settings in ({'eps': 0.5}, {'max_iter': 1}):
        sol = _qp(problem, solver, **settings).solve(S, w, t_prev=0.0)
        assert sol.ok
        assert lo - 1e-9 <= sol.tension <= hi + 1e-9
        assert np.all(sol.forces[:6] >= 600.0 - 1e-6), sol.forces
        assert lo7 <= sol.forces[6] <= hi7
        np.testing.assert_allclose(S @ sol.forces, w, atol=1e-6)
        if sol.inexact:  # flagged: the feasible tension nearest the previous one
            assert sol.tension == pytest.approx(lo) and 'interval' in sol.message


@pytest.mark.parametrize('solver', ('closed_form',) + QP_SOLVERS)
def test_an_infeasible_or_invalid_first_cycle_holds_the_legs_least_tension(rig, model,
                                                                          solver):
    lo7, hi7 = rig.redundant_leg.force_limits
    z = np.zeros(6)
    opt = PreloadOptimizer(model, PreloadParams(margin=100.0, solver=solver))
    bad = opt.update(rig.T_home, z, z, [40000.0, 0, 0, 0, 0, 0])
    assert bad.status == INFEASIBLE
    assert bad.forces[6] == hi7 and bad.tension == -hi7  # 150 N: the leg's own least pull
    assert np.isfinite(bad.forces).all()
    opt = PreloadOptimizer(model, PreloadParams(margin=100.0, solver=solver))
    nan = opt.update(rig.T_home, [np.nan] + [0] * 5, z, z)
    assert nan.status == INVALID and nan.forces[6] == hi7 and np.isfinite(nan.forces).all()
    assert lo7 <= opt.hold('stale').forces[6] <= hi7
