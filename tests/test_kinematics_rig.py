"""Rig file validation: malformed rigs are refused at load time, naming the field."""
import copy

import numpy as np
import pytest
import yaml

import hexabio_kinematics as hk


@pytest.fixture(scope='module')
def doc():
    return yaml.safe_load(hk.default_rig_path().read_text())


def _load(tmp_path, data):
    path = tmp_path / 'rig.yaml'
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return hk.load_rig(path)


def test_default_rig_loads_with_arrays_read_only():
    rig = hk.default_rig()
    assert rig.base_points.shape == rig.platform_points.shape == (6, 3)
    assert rig.sensing_base_points.shape == rig.sensing_platform_points.shape == (6, 3)
    with pytest.raises(ValueError):
        rig.base_points[0, 0] = 1.0
    assert hk.workspace_check(rig, rig.T_home, 'sensing').ok


def _mutate(doc, path, value):
    d = copy.deepcopy(doc)
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize('path, value, field, why', [
    (('actuator_legs', 'base_points'), KeyError, 'actuator_legs.base_points', 'required'),
    (('home_pose',), [0.0, 0.0, 0.45], 'home_pose', 'at least 6'),
    (('sensing_legs', 'platform_points', 2), [0.1, 0.2], 'sensing_legs.platform_points.2',
     'at least 3'),
    (('actuator_legs', 'axial_stiffness'), float('nan'), 'actuator_legs.axial_stiffness',
     'finite'),
    (('actuator_legs', 'min_length'), -0.1, 'actuator_legs.min_length', 'greater than 0'),
    (('actuator_legs', 'max_length'), 0.4, 'actuator_legs', 'max_length must exceed'),
    (('frames', 'T_platform_cor', 2), 'high', 'frames.T_platform_cor.2', 'valid number'),
    (('structure', 'platform_assembly', 'sensing_path'), {'diagonal': [1e-9] * 6,
                                                          'matrix': [[0.0] * 6] * 6},
     'structure.platform_assembly.sensing_path', 'exactly one'),
    (('structure', 'supporting_frame', 'actuator_path', 'diagonal', 3), -1e-9,
     'structure.supporting_frame.actuator_path', 'positive definite'),
    (('colour',), 'red', 'colour', 'Extra inputs'),
])
def test_malformed_rig_is_refused_naming_the_field(tmp_path, doc, path, value, field, why):
    with pytest.raises(hk.RigError) as err:
        _load(tmp_path, _mutate(doc, path, value))
    msg = str(err.value)
    assert field in msg and why in msg, msg


def test_asymmetric_compliance_is_refused(tmp_path, doc):
    C = np.diag([1e-9] * 6)
    C[0, 1] = 1e-10
    d = _mutate(doc, ('structure', 'platform_assembly', 'actuator_path'),
                {'matrix': C.tolist()})
    with pytest.raises(hk.RigError, match='platform_assembly.actuator_path: must be symmetric'):
        _load(tmp_path, d)


def test_singular_home_pose_is_refused(tmp_path, doc):
    """Evenly spaced platform joints with legs in symmetric pairs form a singular hexapod."""
    a = np.radians(np.arange(6) * 60.0 + 30.0)
    ring = np.c_[0.12 * np.cos(a), 0.12 * np.sin(a), np.full(6, -0.03)]
    b = np.radians(np.arange(6) * 60.0)
    base = np.c_[0.24 * np.cos(b), 0.24 * np.sin(b), np.full(6, 0.03)]
    d = _mutate(doc, ('sensing_legs', 'platform_points'), ring.tolist())
    d = _mutate(d, ('sensing_legs', 'base_points'), base.tolist())
    with pytest.raises(hk.RigError, match='home_pose: Jacobian near singular.*sensing legs'):
        _load(tmp_path, d)


def test_unreachable_home_pose_is_refused(tmp_path, doc):
    with pytest.raises(hk.RigError, match='home_pose: leg 0 length .* outside stroke'):
        _load(tmp_path, _mutate(doc, ('home_pose',), [0.0, 0.0, 0.7, 0.0, 0.0, 0.0]))


def test_unreadable_and_non_yaml_files(tmp_path):
    with pytest.raises(hk.RigError, match='cannot read rig file'):
        hk.load_rig(tmp_path / 'missing.yaml')
    with pytest.raises(hk.RigError, match='not valid YAML'):
        _load(tmp_path, 'name: [unclosed')
    with pytest.raises(hk.RigError, match='top level must be a mapping'):
        _load(tmp_path, '- 1\n- 2\n')


def test_with_cor_returns_a_copy():
    rig = hk.default_rig()
    moved = rig.with_cor(hk.pose_from_xyzrpy([0, 0, 0.5, 0, 0, 0]))
    assert moved.T_platform_cor[2, 3] == 0.5
    assert rig.T_platform_cor[2, 3] == pytest.approx(0.15)
