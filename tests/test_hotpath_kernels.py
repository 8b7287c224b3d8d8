"""Compiled SO(3) and setpoint kernels of the 1 kHz loops against pinocchio."""
import numpy as np
import pinocchio as pin
import pytest

from hexabio_control.protocol.cor import (
    _platform_setpoint_pin,
    _T_base_platform_setpoint_pin,
    CorSetpoint,
)
import hexabio_kinematics as hk
from hexabio_kinematics import _kernels as K


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _rotations():
    """Random rotations plus the edge cases of log3: 0, tiny, the Taylor threshold, near and
    at pi (about skewed and principal axes), and slightly non-orthonormal matrices."""
    rng = np.random.default_rng(1)
    axes = [_unit(a) for a in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 2, 3], [-3, 1, 0.5],
                               [1, -1, 1e-9])]
    angles = [0.0, 1e-12, 1e-9, 1e-7, 5e-6, 6.06e-6, 7e-6, 1e-4, 1e-3, 0.1, 1.0, 2.0, 3.0,
              np.pi - 1e-2, np.pi - 3e-3, np.pi - 2.4e-3, np.pi - 1e-4, np.pi - 1e-7, np.pi]
    Rs = [pin.exp3(a * th) for a in axes for th in angles]
    Rs += [pin.exp3(rng.normal(size=3) * rng.uniform(0, 1.2)) for _ in range(300)]
    Rs += [R + rng.normal(scale=1e-9, size=(3, 3)) for R in Rs[:40]]
    return Rs


def test_log3_is_pinocchios_log3_at_all_angles():
    out = np.empty(3)
    for R in _rotations():
        K.log3(R, out)
        np.testing.assert_allclose(out, pin.log3(R), rtol=1e-12, atol=1e-15, err_msg=str(R))


def test_log3_accepts_views_and_inverts_exp3():
    T = np.eye(4)
    T[:3, :3] = pin.exp3(np.array([0.1, -0.2, 0.3]))
    out = np.empty(3)
    K.log3(T[:3, :3], out)  # a non-contiguous view, as in the servo's pose error
    np.testing.assert_allclose(out, [0.1, -0.2, 0.3], rtol=1e-14)


@pytest.mark.parametrize('scale', [0.0, 1e-9, 1e-5, 1.2e-4, 1.3e-4, 1e-2, 0.5, 2.0, 3.1])
def test_jexp3_times_is_pinocchios_jexp3(scale):
    rng = np.random.default_rng(2)
    out = np.empty(3)
    for _ in range(50):
        r = _unit(rng.normal(size=3)) * scale
        v = rng.normal(size=3)
        K.jexp3_times(r, v, out)
        np.testing.assert_allclose(out, pin.Jexp3(r) @ v, rtol=1e-12, atol=1e-15)


def test_jexp3_of_minus_phi_is_the_left_jacobian():
    """w = J_l(phi) dphi/dt: the fixed-frame angular velocity of R(t) = exp3(phi(t))."""
    phi, dphi, h = np.array([0.3, -0.5, 0.2]), np.array([0.7, 0.1, -0.4]), 1e-6
    dR = (pin.exp3(phi + h * dphi) - pin.exp3(phi - h * dphi)) / (2 * h)
    W = dR @ pin.exp3(phi).T
    w = np.empty(3)
    K.jexp3_times(-phi, dphi, w)
    np.testing.assert_allclose(w, [W[2, 1], W[0, 2], W[1, 0]], atol=1e-8)


def test_rpy_matrix_is_pinocchios_rpy_to_matrix():
    rng = np.random.default_rng(3)
    R = np.empty((3, 3))
    for rpy in [np.zeros(3), np.array([1e-9, -2e-9, 3e-9]), np.array([0, np.pi / 2, 0]),
                *rng.uniform(-np.pi, np.pi, size=(200, 3))]:
        K.rpy_matrix(*rpy, R)
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(*rpy), rtol=1e-12, atol=1e-15)


def _offsets():
    rng = np.random.default_rng(4)
    scale = np.r_[[0.02] * 3, [0.3] * 3]
    return [(np.zeros(6), np.zeros(6))] + [(rng.uniform(-1, 1, 6) * scale,
                                            rng.uniform(-1, 1, 6) * scale) for _ in range(200)]


def test_cor_setpoint_kernel_is_the_pinocchio_reference(rig):
    cor_setpoint = CorSetpoint(rig)
    for q, dq in _offsets():
        T, twist = cor_setpoint(q, dq)
        T_ref, twist_ref = _platform_setpoint_pin(rig, q, dq)
        np.testing.assert_allclose(T, T_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(twist, twist_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(cor_setpoint.pose(q), _T_base_platform_setpoint_pin(rig, q),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(cor_setpoint.pose(q), T)


def test_cor_setpoints_of_two_rigs_keep_their_frames_and_return_new_arrays(rig):
    """One CorSetpoint per rig: neither leaks its frames into the other's setpoints."""
    other = rig.with_cor(hk.pose_from_xyzrpy([0.01, 0.0, 0.12, 0.0, 0.1, 0.0]))
    setpoints = {id(r): CorSetpoint(r) for r in (rig, other)}
    q, dq = _offsets()[5]
    for r in (rig, other, rig, other):
        T, twist = setpoints[id(r)](q, dq)
        T_ref, twist_ref = _platform_setpoint_pin(r, q, dq)
        np.testing.assert_allclose(T, T_ref, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(twist, twist_ref, rtol=1e-12, atol=1e-15)
    T2, twist2 = setpoints[id(rig)](q, dq)
    assert T2 is not T and twist2 is not twist


def test_cor_setpoint_takes_any_rig_like_object_and_sequence(rig):
    class Mock:  # not a Rig: its frames are read when the CorSetpoint is built
        T_home = rig.T_home.copy()
        T_platform_cor = rig.T_platform_cor.copy()

    m = Mock()
    q, dq = _offsets()[7]
    np.testing.assert_allclose(CorSetpoint(m)(list(q), tuple(dq))[0],
                               _platform_setpoint_pin(rig, q, dq)[0], rtol=1e-12, atol=1e-15)
    m.T_platform_cor = hk.pose_from_xyzrpy([0, 0, 0.2, 0, 0, 0])
    np.testing.assert_allclose(CorSetpoint(m)(q, dq)[1],
                               _platform_setpoint_pin(m, q, dq)[1], rtol=1e-12, atol=1e-15)


def test_cor_setpoint_refuses_what_the_reference_refuses(rig):
    cor_setpoint = CorSetpoint(rig)
    for bad in (np.zeros(5), np.zeros((6, 1)), 'abcdef'):
        with pytest.raises(Exception) as ref:
            _platform_setpoint_pin(rig, bad, np.zeros(6))
        with pytest.raises(type(ref.value), match=None) as got:
            cor_setpoint(bad, np.zeros(6))
        assert str(got.value) == str(ref.value)


def _compiled_callees(dispatcher):
    """(name, callee dispatcher) of the compiled functions a kernel calls, directly or as an
    attribute of a module it uses (K.fk_solve)."""
    import types

    from numba.core.registry import CPUDispatcher

    py = dispatcher.py_func
    names = set(py.__code__.co_names)
    found = []
    for name in names:
        value = py.__globals__.get(name)
        if isinstance(value, CPUDispatcher):
            found.append((name, value))
        elif isinstance(value, types.ModuleType):
            found += [(f'{name}.{a}', getattr(value, a)) for a in names
                      if isinstance(getattr(value, a, None), CPUDispatcher)]
    return found


@pytest.mark.parametrize('module', ['hexabio_kinematics._kernels', 'hexabio_sim.physics',
                                    'hexabio_sim.sensors', 'hexabio_core.hardware'])
def test_kernels_call_only_kernels_of_their_own_file(module):
    """numba's cache is keyed on the defining file only: a kernel inlining one from another
    file would keep a stale copy after that file changes. Kernels that call kernels stay in
    one file (layouts are passed as data)."""
    import importlib

    from numba.core.registry import CPUDispatcher

    mod = importlib.import_module(module)
    kernels = [v for v in vars(mod).values()
               if isinstance(v, CPUDispatcher) and v.py_func.__module__ == module]
    assert kernels
    for kernel in kernels:
        for name, callee in _compiled_callees(kernel):
            assert callee.py_func.__module__ == module, (
                f'{module}.{kernel.__name__} calls {name} from {callee.py_func.__module__}')
