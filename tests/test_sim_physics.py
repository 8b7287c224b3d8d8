"""Simulated rig physics: rigid body vs pinocchio, equilibrium, structure vs the stiffness
model, backlash."""
import numpy as np
import pinocchio as pin
import pytest
import yaml

import hexabio_kinematics as hk
from hexabio_sim import physics as ph
from hexabio_sim.params import default_sim_params_path, sim_params_from_dict
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens import load_specimen
from hexabio_sim.specimens.base import no_specimen

DT = 1e-3


def params_with(**sections):
    """Default parameters with some fields replaced, validated: params_with(drive={...})."""
    data = yaml.safe_load(default_sim_params_path().read_text())
    for name, values in sections.items():
        data[name].update(values)
    return sim_params_from_dict(data)


def pose_error(T_ref, T):
    """Small displacement twist (6,) of T relative to T_ref, in T_ref's frame."""
    D = np.linalg.inv(T_ref) @ T
    R = D[:3, :3]
    return np.r_[D[:3, 3], 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0],
                                           R[1, 0] - R[0, 1]])]


def run(sim, seconds, command=None):
    for _ in range(round(seconds / DT)):
        sim.write(sim.sim_time, DT, command)


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig().with_cor(hk.pose_from_xyzrpy([0, 0, 0.5, 0, 0, 0]))


def free_flyer(params, gravity):
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), 'platform')
    model.appendBodyToJoint(joint, ph.platform_inertia(params), pin.SE3.Identity())
    model.gravity = pin.Motion(np.r_[gravity, 0.0, 0.0, 0.0])
    return model, model.createData()


def test_rigid_body_acceleration_matches_pinocchio_aba():
    params = params_with()
    model, data = free_flyer(params, np.zeros(3))
    M = ph.platform_inertia(params).matrix()
    Minv = np.linalg.inv(M)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = pin.randomConfiguration(model, -np.ones(7), np.ones(7))
        V = rng.normal(size=6) * [0.1, 0.1, 0.1, 2.0, 2.0, 2.0]
        F = rng.normal(size=6) * [500, 500, 5000, 50, 50, 50]
        a = np.empty(6)
        ph.platform_acceleration(M, Minv, V, F, a, np.empty(12))
        np.testing.assert_allclose(a, pin.aba(model, data, q, V, F), rtol=1e-10, atol=1e-10)


def test_free_platform_substep_matches_aba_with_gravity(rig):
    """Legs slack (nuts in the middle of a 1 mm dead zone): one substep of the compiled step
    changes the twist by h * aba(q, v, 0) with gravity, and the pose as pin.integrate."""
    params = params_with(drive={'backlash': 1e-3})
    sim = SimRig(rig, params)
    sim.configure()
    x = sim._x
    x[ph.X_LNUT:ph.X_LNUT + 6] = sim.true_actuator_lengths()
    V = np.array([0.01, -0.02, 0.005, 0.3, -0.2, 0.5])
    x[ph.X_TWIST:ph.X_TWIST + 6] = V
    ph.evaluate_state(sim._model, x, sim._inp)
    assert np.all(sim.true_leg_forces() == 0.0)
    T0 = sim.true_platform_pose()
    q = pin.SE3ToXYZQUAT(hk.transforms.se3(T0))
    model, data = free_flyer(params, np.array(params.physics.gravity))
    h = 1e-4
    m = sim._model
    ph.step(1, h, x, m.prm, m.geo, m.mats, m.frames, sim._inp)
    a = pin.aba(model, data, q, V, np.zeros(6))
    np.testing.assert_allclose(sim.true_platform_twist(), V + h * a, rtol=1e-12, atol=1e-14)
    T_pin = pin.XYZQUATToSE3(pin.integrate(model, q, h * sim.true_platform_twist())).homogeneous
    np.testing.assert_allclose(pose_error(T_pin, sim.true_platform_pose()), 0, atol=1e-9)


def test_platform_at_rest_stays_at_home_with_legs_held(rig):
    sim = SimRig(rig, params_with(), load_specimen(rig))
    sim.configure()
    np.testing.assert_allclose(sim.true_platform_pose(), rig.T_home, atol=1e-12)
    # the legs carry the weight: J^T f balances gravity (no specimen load at its neutral pose)
    f = sim.true_leg_forces()
    assert np.all(f > 0)
    weight = sim.params.platform.mass * 9.80665
    w = hk.wrench_from_leg_forces(rig, rig.T_home, f)
    assert w[2] == pytest.approx(weight, rel=1e-6)
    run(sim, 2.0)
    np.testing.assert_allclose(pose_error(rig.T_home, sim.true_platform_pose()), 0, atol=1e-10)
    np.testing.assert_allclose(sim.true_platform_twist(), 0, atol=1e-9)


def test_undamped_platform_on_held_legs_conserves_energy(rig):
    """Semi-implicit Euler on the conservative platform + leg springs + gravity: the energy
    oscillates (shadow Hamiltonian) but does not drift. Without the redundant leg: its
    shock absorber dissipates."""
    from dataclasses import replace
    params = params_with(drive={'backlash': 0.0, 'leg_damping': 0.0})
    sim = SimRig(replace(rig, redundant_leg=None), params)
    sim.configure()
    x = sim._x
    x[ph.X_TWIST:ph.X_TWIST + 6] = [1e-4, -2e-4, 3e-4, 1e-3, -2e-3, 1e-3]
    ph.evaluate_state(sim._model, x, sim._inp)
    M = ph.platform_inertia(params).matrix()
    k = rig.leg_axial_stiffness
    m, g = params.platform.mass, np.array(params.physics.gravity)
    com = np.array(params.platform.com)

    def energy():
        V = sim.true_platform_twist()
        T = sim.true_platform_pose()
        e = sim.true_nut_lengths() - sim.true_actuator_lengths()
        return 0.5 * V @ M @ V + 0.5 * np.sum(k * e ** 2) - m * g @ (T[:3, :3] @ com + T[:3, 3])

    E = []
    for _ in range(2000):
        sim.write(sim.sim_time, 1e-4, None)
        E.append(energy())
    E = np.array(E) - E[0]
    scale = 0.5 * sim.true_platform_twist() @ M @ sim.true_platform_twist() + np.ptp(E)
    assert abs(E[-500:].mean() - E[:500].mean()) < 0.02 * scale
    assert np.ptp(E[-500:]) < 1.2 * np.ptp(E[:500]) + 1e-12


@pytest.mark.parametrize('w_ext', [[0, 0, -20000.0, 0, 0, 0],
                                   [800.0, -500.0, -15000.0, 20.0, -30.0, 10.0]])
def test_static_load_deflection_matches_the_stiffness_model(rig, w_ext):
    """20 kN class load at the COR 0.5 m above the platform, nuts held (backlash 0, ideal
    sensing encoders): the specimen pose moves by the collocated compliance, and the pose the
    sensing legs measure (FK) differs from it by the non-collocated compliance."""
    params = params_with(drive={'backlash': 0.0}, sensing_encoder={'resolution': 0.0})
    sim = SimRig(rig, params, load_specimen(rig))
    sim.configure()
    C_before, w_before = sim.true_specimen_pose(), sim.true_specimen_wrench()
    sim.set_external_wrench(w_ext)
    run(sim, 0.4)
    C_after, w_after = sim.true_specimen_pose(), sim.true_specimen_wrench()
    assert w_after[2] < -14000  # the load is on (the specimen takes a little of it)
    C_col = hk.system_compliance(rig, rig.T_home, 'collocated')
    expected = C_col @ (w_after - w_before)
    np.testing.assert_allclose(pose_error(C_before, C_after), expected, rtol=0.03,
                               atol=0.03 * np.abs(expected).max())
    T_measured = hk.forward_kinematics(rig, sim.true_sensing_lengths(), rig.T_home,
                                       legs='sensing', tol=1e-14)
    C_non = hk.system_compliance(rig, rig.T_home, 'non_collocated')
    expected = C_non @ w_after
    np.testing.assert_allclose(pose_error(T_measured @ rig.T_platform_cor, C_after), expected,
                               rtol=0.03, atol=0.03 * np.abs(expected).max())


def _lift_displacement(rig, backlash):
    """Platform origin displacement (3,) between -2 kN and +2 kN on the held legs."""
    sim = SimRig(rig, params_with(drive={'backlash': backlash}), no_specimen(rig))
    sim.configure()
    poses, forces = [], []
    for fz in (-2000.0, 2000.0):
        sim.set_external_wrench([0, 0, fz, 0, 0, 0])
        run(sim, 0.3)
        poses.append(sim.true_platform_pose())
        forces.append(sim.true_leg_forces())
    assert np.all(forces[0] > 0) and np.all(forces[1] < 0)  # every leg reversed
    return poses[1][:3, 3] - poses[0][:3, 3]


def test_load_reversal_on_held_legs_crosses_the_backlash(rig):
    b = 20e-6
    with_backlash = _lift_displacement(rig, b)
    without = _lift_displacement(rig, 0.0)
    # every leg lengthens by b: the platform rises by J^-1 b (about b / cos 29 deg)
    expected = np.linalg.solve(hk.jacobian(rig, rig.T_home), np.full(6, b))[:3]
    np.testing.assert_allclose(with_backlash - without, expected, rtol=0.02,
                               atol=0.02 * np.abs(expected).max())
    # without backlash the reversal is elastic only: well below the backlash
    assert 0 < without[2] < 0.8 * expected[2]
