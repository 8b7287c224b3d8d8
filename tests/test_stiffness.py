"""Stiffness core: the kinematic error model against a direct deflection computation."""
import json

import numpy as np
import pytest

import hexabio_kinematics as hk
from hexabio_studies import stiffness_report


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig().with_cor(hk.pose_from_xyzrpy([0, 0, 0.5, 0, 0, 0]))


def _specimen_deflection_through_legs(rig, T, w_cor):
    """COR displacement twist when only the legs deflect, by statics + FK (no Jacobian inverse
    products): legs carry the load, shorten by f/k, the platform settles where FK says."""
    T_base_cor = T @ rig.T_platform_cor
    w_base = hk.transform_wrench(T_base_cor, w_cor)  # in {O} at the base origin
    w_origin = hk.shift_wrench(w_base, np.zeros(3), T[:3, 3])
    f = -hk.leg_forces_from_wrench(rig, T, w_origin)  # legs balance the external load
    L_loaded = hk.inverse_kinematics(rig, T) - f / rig.leg_axial_stiffness
    T_new = hk.forward_kinematics(rig, L_loaded, T, tol=1e-14)
    # small displacement of the COR frame, expressed in the COR frame
    D = np.linalg.inv(T_base_cor) @ T_new @ rig.T_platform_cor
    rot = D[:3, :3]
    dtheta = 0.5 * np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return np.r_[D[:3, 3], dtheta]


@pytest.mark.parametrize('pose', [[0, 0, 0.45, 0, 0, 0], [0.02, -0.01, 0.46, 0.05, -0.04, 0.1]])
def test_leg_compliance_matches_deflection_by_fk(rig, pose):
    T = hk.pose_from_xyzrpy(pose)
    C_legs = hk.compliance_breakdown(rig, T)['actuator_legs']
    rng = np.random.default_rng(0)
    for _ in range(5):
        w = rng.normal(size=6) * [200, 200, 2000, 20, 20, 20]
        np.testing.assert_allclose(_specimen_deflection_through_legs(rig, T, w), C_legs @ w,
                                   rtol=2e-3, atol=1e-12)


def test_structural_compliance_moves_to_the_cor_as_a_rigid_body(rig):
    """A rotation compliance at the platform origin shows up as h^2 C_ry in x at the COR."""
    parts = hk.compliance_breakdown(rig, rig.T_home)
    C0 = rig.platform_compliance_actuator
    h = rig.T_platform_cor[2, 3]
    C = parts['platform_actuator_path']
    assert C[0, 0] == pytest.approx(C0[0, 0] + h ** 2 * C0[4, 4], rel=1e-12)
    assert C[3, 3] == pytest.approx(C0[3, 3], rel=1e-12)
    np.testing.assert_allclose(C, C.T, atol=1e-25)


def test_system_stiffness_is_symmetric_positive_definite_and_designs_differ(rig):
    Kc = hk.system_stiffness(rig, rig.T_home, 'collocated')
    Kn = hk.system_stiffness(rig, rig.T_home, 'non_collocated')
    for K in (Kc, Kn):
        np.testing.assert_allclose(K, K.T, rtol=1e-9, atol=1e-6 * np.abs(K).max())
        assert np.linalg.eigvalsh(K).min() > 0
    with pytest.raises(ValueError, match='design'):
        hk.system_stiffness(rig, rig.T_home, 'hybrid')


def test_non_collocated_design_is_more_than_ten_times_stiffer_on_every_axis(rig):
    kc = hk.axis_stiffness(hk.system_compliance(rig, rig.T_home, 'collocated'))
    kn = hk.axis_stiffness(hk.system_compliance(rig, rig.T_home, 'non_collocated'))
    assert np.all(kn / kc > 10.0), kn / kc
    # the axial pose error under the thesis's 20 kN FEA case shrinks accordingly
    w = np.array([0, 0, -20000.0, 0, 0, 0])
    ec = hk.system_compliance(rig, rig.T_home, 'collocated') @ w
    en = hk.system_compliance(rig, rig.T_home, 'non_collocated') @ w
    assert abs(en[2]) < 0.1 * abs(ec[2])


def test_report_writes_json_and_plot_with_the_computed_figures(tmp_path, capsys):
    assert stiffness_report.main(['--out', str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    r = json.loads((tmp_path / 'stiffness_report.json').read_text())
    assert (tmp_path / 'stiffness.png').stat().st_size > 10_000
    rig = hk.default_rig().with_cor(hk.pose_from_xyzrpy([0, 0, 0.5, 0, 0, 0]))
    kn = hk.axis_stiffness(hk.system_compliance(rig, rig.T_home, 'non_collocated'))
    np.testing.assert_allclose(r['designs']['non_collocated']['axis_stiffness'], kn)
    assert f'{kn[2] * 1e-3:14.4g}' in printed  # z in N/mm
    assert 'ratio' in printed and 'pose error' in printed


def test_report_refuses_a_bad_rig_file(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: x\n')
    assert stiffness_report.main(['--rig', str(bad)]) == 2
    assert 'actuator_legs' in capsys.readouterr().err
