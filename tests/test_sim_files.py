"""Simulation parameter and specimen files: defaults, validation errors naming the field,
and the specimen model behind its interface."""
import copy
import math

import numpy as np
import pytest
import yaml

import hexabio_kinematics as hk
from hexabio_sim.params import default_sim_params_path, load_sim_params, SimParamsError
from hexabio_sim.specimens import default_specimen_path, load_specimen
from hexabio_sim.specimens.base import (
    displacement,
    LinearSpecimen,
    pose_from_displacement,
    Specimen,
    SpecimenError,
)


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def params_doc():
    return yaml.safe_load(default_sim_params_path().read_text())


@pytest.fixture(scope='module')
def specimen_doc():
    return yaml.safe_load(default_specimen_path().read_text())


def write(tmp_path, doc, name='file.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


def test_default_params_load_with_the_documented_values():
    p = load_sim_params()
    assert p.physics.rate >= 5000
    assert p.drive.reflected_mass == pytest.approx((1.59e-4 + 4.0e-4) * (2 * math.pi / 0.005)
                                                   ** 2)
    assert p.drive.peak_force == pytest.approx(9455, rel=1e-3)
    assert p.limits.max_leg_force <= p.drive.peak_force
    assert p.limits.watchdog_timeout == 0.02


def edit(doc, path, value):
    doc = copy.deepcopy(doc)
    *parents, last = path.split('.')
    node = doc
    for key in parents:
        node = node[key]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return doc


@pytest.mark.parametrize('path, value, field', [
    ('physics.rate', KeyError, 'physics.rate'),
    ('physics.rate', 2000.0, 'physics.rate'),
    ('drive.backlash', math.nan, 'drive.backlash'),
    ('drive.coulomb_friction', -1.0, 'drive.coulomb_friction'),
    ('physics.gravity', [0.0, -9.8], 'physics.gravity'),
    ('load_cell.full_scale', [1.0] * 5, 'load_cell.full_scale'),
    ('load_cell.bandwidth', 600.0, 'load_cell'),
    ('platform.inertia_diagonal', [1.0, 1.0, 5.0], 'platform'),
    ('limits.max_leg_force', 20000.0, 'limits.max_leg_force'),
    ('drive.unknown_knob', 1.0, 'drive.unknown_knob'),
    ('seed', 'abc', 'seed'),
])
def test_malformed_params_are_refused_naming_the_field(tmp_path, params_doc, path, value,
                                                       field):
    with pytest.raises(SimParamsError) as err:
        load_sim_params(write(tmp_path, edit(params_doc, path, value)))
    assert field in str(err.value), str(err.value)


def test_unreadable_params_file_is_refused_naming_the_file(tmp_path):
    with pytest.raises(SimParamsError, match='cannot read'):
        load_sim_params(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('physics: [unclosed')
    with pytest.raises(SimParamsError, match='not valid YAML'):
        load_sim_params(bad)


def test_default_specimen_is_the_documented_linear_fsu(rig):
    s = load_specimen(rig)
    K = s.stiffness
    assert K[2, 2] == pytest.approx(1.0e6)  # 1000 N/mm
    assert K[0, 0] == pytest.approx(1.25e5)  # 125 N/mm
    assert K[4, 4] == pytest.approx(1.5 * 180 / math.pi, rel=1e-3)  # 1.5 N m/deg
    assert K[5, 5] == pytest.approx(3.0 * 180 / math.pi, rel=1e-3)  # 3 N m/deg
    np.testing.assert_allclose(s.T_base_neutral, rig.T_home @ rig.T_platform_cor)
    np.testing.assert_array_equal(s.preload_wrench, 0.0)


@pytest.mark.parametrize('path, value, field', [
    ('stiffness', KeyError, 'stiffness'),
    ('stiffness.diagonal', [1.0] * 5, 'stiffness.diagonal'),
    ('damping.diagonal', [1.0, 1.0, math.nan, 1.0, 1.0, 1.0], 'damping.diagonal'),
    ('preload_wrench', [0.0, 0.0, math.inf, 0.0, 0.0, 0.0], 'preload_wrench'),
    ('stiffness.diagonal', [1.0, 1.0, -1.0, 1.0, 1.0, 1.0], 'stiffness'),
    ('model', 'nonlinear', 'model'),
    ('schema_version', 2, 'schema_version'),
])
def test_malformed_specimen_files_are_refused_naming_the_field(tmp_path, rig, specimen_doc,
                                                               path, value, field):
    with pytest.raises(SpecimenError) as err:
        load_specimen(rig, write(tmp_path, edit(specimen_doc, path, value)))
    assert field in str(err.value), str(err.value)


def test_asymmetric_specimen_matrix_is_refused(tmp_path, rig, specimen_doc):
    M = np.eye(6).tolist()
    M[0][1] = 5.0
    doc = edit(specimen_doc, 'stiffness', {'matrix': M})
    with pytest.raises(SpecimenError, match='stiffness.*symmetric'):
        load_specimen(rig, write(tmp_path, doc))


def test_linear_specimen_restores_towards_neutral(rig):
    s = load_specimen(rig)
    d = np.array([1e-4, -2e-4, -5e-4, 0.01, -0.02, 0.03])
    T = pose_from_displacement(s.T_base_neutral, d)
    np.testing.assert_allclose(displacement(s.T_base_neutral, T), d, atol=1e-15)
    V = np.array([1e-3, 0, 0, 0, 0.1, 0])
    np.testing.assert_allclose(s.wrench(T, V), -s.stiffness @ d - s.damping @ V)
    assert s.wrench(T, np.zeros(6))[2] > 0  # compressed: pushes the platform back up


class _WrappedSpecimen(Specimen):
    """A specimen with no closed-form linearization (uses the interface's default)."""

    def __init__(self, inner):
        self.inner = inner
        self.name = 'wrapped'
        self.T_base_neutral = inner.T_base_neutral

    def wrench(self, T_base_cor, twist_cor):
        return self.inner.wrench(T_base_cor, twist_cor)


def test_default_linearization_recovers_a_linear_model(rig):
    inner = load_specimen(rig)
    inner = LinearSpecimen(inner.stiffness, inner.damping, [5, 0, -300, 0, 1, 0],
                           inner.T_base_neutral)
    T = pose_from_displacement(inner.T_base_neutral, [2e-4, 0, -1e-4, 0.01, 0, -0.02])
    c, K, D = _WrappedSpecimen(inner).linearization(T, np.array([0, 0, 1e-3, 0, 0, 0]))
    np.testing.assert_allclose(K, inner.stiffness, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(D, inner.damping, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(c, inner.preload_wrench, atol=1e-3)
