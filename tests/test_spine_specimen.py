"""The nonlinear spinal-unit specimen (hexabio_sim.specimens.spine): its closed-form linearization
against central differences and against the module docstring's formulas, the elastic curve,
ranges of motion under ideal load control against the literature values of the shipped
file, coupling, hysteresis, rate dependence, compression stiffening, failure, reset, bad
files naming the field, random specimens, and a spine specimen on the simulated rig."""
import copy
import math

import numpy as np
import pytest
import yaml

from hexabio_control.protocol.cor import CorSetpoint
from hexabio_core.hardware import LegCommand, MODE_HOLD, MODE_POSITION, STATUS_HOLDING, STATUS_OK
import hexabio_kinematics as hk
from hexabio_sim.params import load_sim_params
from hexabio_sim.sim_rig import SimRig
from hexabio_sim.specimens import load_specimen, specimen_from_dict
from hexabio_sim.specimens.base import (
    displacement,
    pose_from_displacement,
    Specimen,
    SpecimenError,
)
from hexabio_sim.specimens.spine import (
    AXES,
    coupling_matrix,
    default_spine_path,
    random_spine_dict,
    SpineSpecimen,
    SpineSpecimenSpec,
)

DEG = math.pi / 180
RX, RY, RZ = 3, 4, 5
DT = 0.004          # s, ideal-response step
F_TEST = 0.05       # Hz, the quasi-static +-10 N*m test
M_TEST = 10.0       # N*m
# literature ranges of motion at +-10 N*m (the shipped file's calibration comments:
# Buechler et al. 2021; FE split 2.5 flexion / 2.0 extension, LB and AR symmetric), deg
ROM_LITERATURE = {RX: (5.75, 5.75), RY: (2.5, 2.0), RZ: (1.3, 1.3)}  # (positive, negative)


@pytest.fixture(scope='module')
def rig():
    return hk.default_rig()


@pytest.fixture(scope='module')
def base_doc():
    """The shipped file as parsed YAML."""
    return yaml.safe_load(default_spine_path().read_text())


@pytest.fixture(scope='module')
def valid_doc(rig):
    """The shipped file as a clean document (validated, all numbers floats)."""
    return load_specimen(rig, default_spine_path()).spec.model_dump()


@pytest.fixture
def spec(rig):
    return load_specimen(rig, default_spine_path())


def edited(doc, path, value):
    """A deep copy of doc with the dotted path set to value (KeyError: deleted)."""
    doc = copy.deepcopy(doc)
    *parents, last = path.split('.')
    node = doc
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if isinstance(node, list):
        last = int(last)
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return doc


def sine_load(axis, amplitude, frequency, dt=DT, cycles=3, constant=None):
    """(t (N,), load (N, 6)): a sine on one axis (plus a constant load), from t = 0."""
    t = np.arange(0.0, cycles / frequency, dt)
    load = np.zeros((t.size, 6))
    if constant is not None:
        load += np.asarray(constant, dtype=float)
    load[:, axis] += amplitude * np.sin(2 * math.pi * frequency * t)
    return t, load


def third_cycle(t, frequency, cycles=3):
    return t >= (cycles - 1) / frequency - 1e-9


def rom(specimen, axis, amplitude=M_TEST, frequency=F_TEST, dt=DT, constant=None):
    """(max, min) deformation of axis over the third cycle of a 3-cycle sine, and delta."""
    t, load = sine_load(axis, amplitude, frequency, dt, constant=constant)
    d = specimen.ideal_response(load, dt)
    m = third_cycle(t, frequency)
    return d[m, axis].max(), d[m, axis].min(), d, load, m


# --- the default file and the linearization ----------------------------------------------

def test_default_file_loads_as_a_spine_specimen(rig, spec):
    assert isinstance(spec, SpineSpecimen)
    assert spec.name == 'ovine-lumbar-fsu-default'
    np.testing.assert_allclose(spec.T_base_neutral, rig.T_home @ rig.T_platform_cor)
    assert spec.failed_axes == []
    # the documented coupling: y_rx += 0.1 delta_rz, y_x += -0.005 delta_ry
    expected = np.eye(6)
    expected[RX, RZ] = 0.1
    expected[0, RY] = -0.005
    np.testing.assert_array_equal(spec.C, expected)
    # undeformed, relaxed: no wrench at neutral (the file's preload is zero)
    np.testing.assert_allclose(spec.wrench(spec.T_base_neutral, np.zeros(6)), 0.0, atol=1e-12)


POSES = {  # deformations away from the kinks (y_i = 0, hysteresis slip onset)
    'general': [1e-4, -2e-4, 2e-4, 3 * DEG, 1.5 * DEG, -0.8 * DEG],
    'compressed': [1e-4, -2e-4, -4e-4, -4 * DEG, 2.2 * DEG, 1.0 * DEG],
    'compressed_extension': [-3e-4, 1e-4, -2e-4, 1.5 * DEG, -1.7 * DEG, -1.2 * DEG],
}
TWIST = np.array([1e-3, -2e-3, 5e-4, 0.02, -0.03, 0.01])


def _assert_linearizations_agree(spec, delta, V):
    T = pose_from_displacement(spec.T_base_neutral, delta)
    c, K, D = (np.array(a) for a in spec.linearization(T, V))  # copies: buffers are reused
    c_fd, K_fd, D_fd = Specimen.linearization(spec, T, V)  # the base class's differences
    # mixed units: scale each entry by the geometric mean of its row's and column's
    # diagonal stiffness (N/m, N*m/rad, ...), so that 1e-5 is relative for every block
    S = np.sqrt(np.outer(np.abs(np.diag(K)), np.abs(np.diag(K))))
    assert np.all(np.abs(K - K_fd) <= 1e-5 * np.abs(K) + 1e-6 * S), np.abs(K - K_fd) / S
    SD = np.sqrt(np.outer(np.abs(np.diag(D)), np.abs(np.diag(D))))
    assert np.all(np.abs(D - D_fd) <= 1e-5 * np.abs(D) + 1e-8 * SD)
    d = displacement(spec.T_base_neutral, T)
    scale = np.abs(c - K @ d) + np.abs(K) @ np.abs(d) + 1e-9
    assert np.all(np.abs(c - c_fd) <= 1e-5 * scale), (c, c_fd)
    return c, K, D


@pytest.mark.parametrize('pose', sorted(POSES))
def test_closed_form_linearization_agrees_with_central_differences(spec, pose):
    c, K, D = _assert_linearizations_agree(spec, POSES[pose], TWIST)
    assert np.linalg.norm(c) > 0  # a deformed state, not the trivial one
    if POSES[pose][2] < 0:  # compressed: stiffening couples z into the other axes' loads
        assert abs(K[RY, 2]) > 100.0  # N*m/m; d(m f_ry)/dz
        assert abs(K[RX, 2]) > 100.0
    # the coupling makes K and D non-diagonal
    assert abs(K[0, RY]) > 0 and abs(K[RX, RZ]) > 0 and abs(D[RX, RZ]) > 0


def test_closed_form_linearization_with_evolved_internal_states(spec):
    """After a loading path the viscoelastic dashpots and hysteresis sliders have moved; the
    linearization still agrees with the differences of the (frozen-state) wrench."""
    end = np.array([2e-4, -1e-4, -3e-4, 4 * DEG, 3 * DEG, 1.5 * DEG])
    for k in range(1, 301):
        s = min(k / 200, 1.0)
        spec.advance(pose_from_displacement(spec.T_base_neutral, s * end), np.zeros(6), 1e-3)
    _assert_linearizations_agree(spec, 0.6 * end, TWIST)


def _softplus(z):
    return np.logaddexp(0.0, z)


def _reference_wrench(doc, delta, V):
    """The static wrench of a fresh (relaxed, intact) specimen, straight from the module
    docstring's formulas: y = C delta, G = m f(y) + km y + clip(kh y, +-fh), wrench
    = -C^T (G + d C V) + preload."""
    C = np.eye(6)
    for c in doc['coupling']:
        C[AXES.index(c['axis']), AXES.index(c['to'])] = c['coefficient']
    y = C @ np.asarray(delta, dtype=float)
    f = np.zeros(6)
    G = np.zeros(6)
    dmp = np.zeros(6)
    for i, a in enumerate(AXES):
        ax = doc['axes'][a]
        side = 1 if y[i] >= 0 else 0
        u, nz, k, xs, w = (abs(y[i]), ax['neutral_zone'][side], ax['elastic_stiffness'][side],
                           ax['stiffening'][side], ax['transition'])
        s = w * (_softplus((u - nz) / w) - _softplus(-nz / w))
        f[i] = math.copysign(ax['neutral_stiffness'] * u + k * (s + s * s / (2 * xs)), y[i])
        dmp[i] = ax['damping']
    cs = doc['compression_stiffening']
    m = 1 + cs['gain'] * (1 - math.exp(-max(0.0, -f[2]) / cs['force_scale']))
    for i, a in enumerate(AXES):
        ax = doc['axes'][a]
        stiff = ax.get('compression_stiffening', True) and i != 2
        kh, fh = ax['hysteresis']['stiffness'], ax['hysteresis']['slip_load']
        G[i] = ((m if stiff else 1.0) * f[i] + ax['viscoelastic']['stiffness'] * y[i]
                + float(np.clip(kh * y[i], -fh, fh)))
    return -C.T @ (G + dmp * (C @ V)) + np.asarray(doc['preload_wrench'], dtype=float)


@pytest.mark.parametrize('pose', sorted(POSES))
def test_wrench_follows_the_documented_model(rig, valid_doc, pose):
    doc = edited(valid_doc, 'preload_wrench', [1.0, -2.0, -30.0, 0.1, 0.2, -0.3])
    s = specimen_from_dict(rig, doc)
    T = pose_from_displacement(s.T_base_neutral, POSES[pose])
    np.testing.assert_allclose(s.wrench(T, TWIST), _reference_wrench(doc, POSES[pose], TWIST),
                               rtol=1e-9, atol=1e-9)


def test_compression_stiffening_factor_is_the_documented_one(rig, valid_doc):
    """m = 1 + gain (1 - exp(-Fc / scale)) on the elastic element: x2.11 at 500 N (the
    file's Gardner-Morse & Stokes fit), read back from the ry tangent stiffness (without the
    coupling, which adds the shear's stiffness to it)."""
    spec = specimen_from_dict(rig, edited(valid_doc, 'coupling', []))
    cs = valid_doc['compression_stiffening']
    theta = 2.0 * DEG  # beyond the ry hysteresis slip (slipping: no kh in K)
    km = valid_doc['axes']['ry']['viscoelastic']['stiffness']
    h = 1e-7
    fp = (spec.elastic_curve(RY, theta + h) - spec.elastic_curve(RY, theta - h))[0] / (2 * h)
    # the z deformation at which the elastic axial load is -500 N (bisection on the curve)
    lo, hi = -5e-3, 0.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if spec.elastic_curve(2, mid)[0] < -500.0 else (lo, mid)
    z500 = 0.5 * (lo + hi)
    for z, Fc in ((1e-4, 0.0), (z500, 500.0)):  # tension does not stiffen
        T = pose_from_displacement(spec.T_base_neutral, [0, 0, z, 0, theta, 0])
        K = spec.linearization(T, np.zeros(6))[1]
        m = (K[RY, RY] - km) / fp
        assert m == pytest.approx(1 + cs['gain'] * (1 - math.exp(-Fc / cs['force_scale'])),
                                  rel=1e-6)
    assert m == pytest.approx(2.11, abs=0.01)


def test_linearization_results_survive_the_next_call(spec):
    V = np.zeros(6)
    K1 = spec.linearization(pose_from_displacement(spec.T_base_neutral,
                                                   [0, 0, 0, 0, 1 * DEG, 0]), V)[1]
    k1 = float(K1[RY, RY])
    spec.linearization(pose_from_displacement(spec.T_base_neutral, [0, 0, 0, 0, 4 * DEG, 0]), V)
    assert K1[RY, RY] == k1


# --- elastic curve -----------------------------------------------------------------------

@pytest.mark.parametrize('axis', range(6))
def test_elastic_curve_is_monotone_odd_and_soft_in_the_neutral_zone(spec, valid_doc, axis):
    ax = valid_doc['axes'][AXES[axis]]
    nz_neg, nz_pos = ax['neutral_zone']
    y = np.linspace(-3 * nz_neg, 3 * nz_pos, 2001)
    f = spec.elastic_curve(axis, y)
    assert f.shape == y.shape
    assert np.all(np.diff(f) > 0)  # strictly increasing
    assert spec.elastic_curve(axis, 0.0)[0] == 0.0
    assert np.all(np.sign(f) == np.sign(y))
    if nz_neg == nz_pos and ax['elastic_stiffness'][0] == ax['elastic_stiffness'][1]:
        np.testing.assert_allclose(spec.elastic_curve(axis, -y), -f, rtol=1e-12, atol=1e-15)
    h = 1e-6 * nz_pos

    def tangent(u):
        return (spec.elastic_curve(axis, u + h)[0] - spec.elastic_curve(axis, u - h)[0]) / (2 * h)

    k0 = tangent(0.0)
    assert k0 == pytest.approx(ax['neutral_stiffness'], rel=0.05)  # NZ: the NZ stiffness
    for sign, nz in ((1, nz_pos), (-1, nz_neg)):
        # the tangent grows with |y| (stiffening) ...
        ks = [tangent(sign * r * nz) for r in (0.5, 1.0, 1.5, 2.0, 3.0)]
        assert np.all(np.diff(ks) > 0), ks
        # ... and the EZ is much stiffer than the NZ, except for the axial tension side
        # (the disc's NZ in z is itself stiff: 2e5 N/m against 5.3e4 N/m EZ at the boundary)
        ratio = tangent(sign * 2 * nz) / k0
        if axis == 2:
            assert ratio > 1.2
        else:
            assert ratio >= 3.0, (AXES[axis], sign, ratio)


# --- ideal load control: ranges of motion, coupling, hysteresis, rate, compression --------

@pytest.fixture(scope='module')
def default_responses(rig):
    s = load_specimen(rig, default_spine_path())
    return {axis: rom(s, axis) for axis in (RX, RY, RZ)}


@pytest.mark.parametrize('axis', [RX, RY, RZ])
def test_ranges_of_motion_match_the_literature(default_responses, axis):
    hi, lo, d, _, m = default_responses[axis]
    pos, neg = ROM_LITERATURE[axis]
    assert hi / DEG == pytest.approx(pos, rel=0.10)
    assert -lo / DEG == pytest.approx(neg, rel=0.10)
    assert (hi - lo) / DEG == pytest.approx(pos + neg, rel=0.10)
    # quasi-static and periodic: the third cycle repeats the second
    n = int(round(1 / (F_TEST * DT)))
    np.testing.assert_allclose(d[-n:, axis], d[-2 * n:-n, axis], atol=0.02 * (hi - lo))


def test_coupled_motion_with_the_default_coupling_and_none_without(rig, valid_doc,
                                                                    default_responses):
    _, _, d_rx, _, m = default_responses[RX]
    # lateral bending couples axial rotation (force coupling: G_rz = -0.1 G_rx)
    assert 0.05 * DEG < np.abs(d_rx[m, RZ]).max() < 1.0 * DEG
    assert abs(np.corrcoef(d_rx[m, RX], d_rx[m, RZ])[0, 1]) > 0.9
    # flexion drags anterior shear along: y_x = delta_x - 0.005 delta_ry ~ 0 under a pure
    # moment, i.e. 0.087 mm per deg of flexion (the file's comment)
    _, _, d_ry, _, m = default_responses[RY]
    k = np.argmax(d_ry[:, RY])
    assert d_ry[k, 0] / d_ry[k, RY] == pytest.approx(0.005, rel=0.05)
    # and axial rotation moves lateral bending (delta_rx = -0.1 delta_rz)
    _, _, d_rz, _, m = default_responses[RZ]
    k = np.argmax(d_rz[:, RZ])
    assert d_rz[k, RX] / d_rz[k, RZ] == pytest.approx(-0.1, rel=0.05)
    # without coupling a pure moment moves its own axis only
    uncoupled = specimen_from_dict(rig, edited(valid_doc, 'coupling', []))
    for axis in (RX, RY, RZ):
        hi, lo, d, _, _ = rom(uncoupled, axis)
        assert hi - lo > 1 * DEG
        np.testing.assert_allclose(np.delete(d, axis, axis=1), 0.0, atol=1e-12)


def test_lateral_bending_couples_the_documented_axial_rotation(default_responses):
    _, _, d, _, m = default_responses[RX]
    assert np.abs(d[m, RZ]).max() / DEG == pytest.approx(0.22, rel=0.2)  # the file's comment


def _loop_area(load, d, m, axis):
    """Work per cycle, the integral of load d(deformation) around the third cycle."""
    M, q = load[m, axis], d[m, axis]
    M, q = np.append(M, M[0]), np.append(q, q[0])
    return float(np.sum(0.5 * (M[1:] + M[:-1]) * np.diff(q)))


def test_hysteresis_loop_has_area_and_distinct_branches(rig, valid_doc, default_responses):
    hi, lo, d, load, m = default_responses[RY]
    t = np.arange(load.shape[0]) * DT
    area = _loop_area(load, d, m, RY)
    assert area > 0.05 * M_TEST * (hi - lo)  # dissipates, not a line
    # at zero load the unloading branch (from flexion) sits above the loading one
    k_load = np.argmin(np.abs(t - 2 / F_TEST))          # M = 0, rising
    k_unload = np.argmin(np.abs(t - 2.5 / F_TEST))      # M = 0, falling
    assert d[k_unload, RY] - d[k_load, RY] > 0.2 * DEG
    # the Jenkins element alone (no viscoelastic branch, no damping) still dissipates ...
    doc = copy.deepcopy(valid_doc)
    for a in AXES:
        doc['axes'][a]['viscoelastic']['stiffness'] = 0.0
        doc['axes'][a]['damping'] = 0.0
    hi_j, lo_j, d_j, load_j, m_j = rom(specimen_from_dict(rig, doc), RY)
    assert _loop_area(load_j, d_j, m_j, RY) > 0.02 * M_TEST * (hi_j - lo_j)
    # ... and without it too the specimen is elastic: no loop
    for a in AXES:
        doc['axes'][a]['hysteresis'] = {'stiffness': 0.0, 'slip_load': 0.0}
    hi_e, lo_e, d_e, load_e, m_e = rom(specimen_from_dict(rig, doc), RY)
    assert abs(_loop_area(load_e, d_e, m_e, RY)) < 1e-3 * M_TEST * (hi_e - lo_e)


def test_faster_loading_gives_a_smaller_range_of_motion(rig, valid_doc, default_responses):
    hi, lo, *_ = default_responses[RY]
    spec = specimen_from_dict(rig, valid_doc)
    hi_f, lo_f, *_ = rom(spec, RY, frequency=1.0, dt=1e-3)
    assert (hi_f - lo_f) < 0.97 * (hi - lo)  # the viscoelastic branch has no time to relax
    # and the rate dependence is the viscoelastic branch's (and damping's): without them,
    # the same two rates give the same range of motion
    doc = copy.deepcopy(valid_doc)
    for a in AXES:
        doc['axes'][a]['viscoelastic']['stiffness'] = 0.0
        doc['axes'][a]['damping'] = 0.0
    elastic = specimen_from_dict(rig, doc)
    hi_s, lo_s, *_ = rom(elastic, RY)
    hi_f, lo_f, *_ = rom(elastic, RY, frequency=1.0, dt=1e-3)
    assert (hi_f - lo_f) == pytest.approx(hi_s - lo_s, rel=2e-3)


def test_axial_compression_stiffens_flexion(spec, default_responses):
    hi, lo, *_ = default_responses[RY]
    # -500 N along z applied to the specimen: a compression
    hi_c, lo_c, d, _, m = rom(spec, RY, constant=[0, 0, -500.0, 0, 0, 0])
    assert d[m, 2].max() < 0  # compressed throughout
    assert (hi_c - lo_c) < 0.85 * (hi - lo)
    # tension does not stiffen (Fc = max(0, -f_z))
    hi_t, lo_t, d, _, m = rom(spec, RY, constant=[0, 0, 500.0, 0, 0, 0])
    assert d[m, 2].min() > 0
    assert (hi_t - lo_t) == pytest.approx(hi - lo, rel=1e-3)


def test_an_axis_without_compression_stiffening_is_not_stiffened(rig, valid_doc,
                                                                  default_responses):
    hi, lo, *_ = default_responses[RY]
    s = specimen_from_dict(rig, edited(valid_doc, 'axes.ry.compression_stiffening', False))
    hi_c, lo_c, *_ = rom(s, RY, constant=[0, 0, -500.0, 0, 0, 0])
    assert (hi_c - lo_c) == pytest.approx(hi - lo, rel=0.01)


def test_ideal_response_holds_fixed_axes_and_counts_the_preload(rig, valid_doc):
    t, load = sine_load(RY, 5.0, 0.5, dt=1e-3, cycles=1)
    s = specimen_from_dict(rig, valid_doc)
    fixed = np.array([False, False, True, False, False, False])
    fv = np.zeros_like(load)
    fv[:, 2] = -1e-4
    d = s.ideal_response(load, 1e-3, fixed=fixed, fixed_value=fv)
    np.testing.assert_array_equal(d[:, 2], -1e-4)
    assert np.ptp(d[:, RY]) > 1 * DEG
    # the preload is a wrench on the platform: a load equal to minus it deforms nothing
    pre = [5.0, -3.0, -50.0, 0.2, -0.4, 0.1]
    sp = specimen_from_dict(rig, edited(valid_doc, 'preload_wrench', pre))
    np.testing.assert_allclose(sp.ideal_response(-np.tile(pre, (50, 1)), 1e-3), 0.0,
                               atol=1e-15)
    np.testing.assert_allclose(sp.wrench(sp.T_base_neutral, np.zeros(6)), pre, atol=1e-12)


# --- failure and reset -------------------------------------------------------------------

def _load_ry_to(spec, angle, steps=300, dt=1e-3):
    for k in range(1, steps + 1):
        a = min(k / (steps * 2 / 3), 1.0) * angle
        spec.advance(pose_from_displacement(spec.T_base_neutral, [0, 0, 0, 0, a, 0]),
                     np.zeros(6), dt)


def test_failure_past_the_failure_load_drops_the_stiffness_for_good(rig, valid_doc):
    s = specimen_from_dict(rig, edited(valid_doc, 'axes.ry.failure_load', 5.0))
    V = np.zeros(6)
    T = pose_from_displacement(s.T_base_neutral, [0, 0, 0, 0, 2 * DEG, 0])
    K_before = np.array(s.linearization(T, V)[1])
    assert s.elastic_curve(RY, 1.5 * DEG)[0] < 5.0 < s.elastic_curve(RY, 4 * DEG)[0]
    _load_ry_to(s, 1.5 * DEG)  # below the failure load
    assert s.failed_axes == []
    _load_ry_to(s, 4 * DEG)
    assert s.failed_axes == ['ry']
    K_after = np.array(s.linearization(T, V)[1])
    assert K_after[RY, RY] < 0.3 * K_before[RY, RY]
    # the other axes are intact
    for i in (0, 1, 2, RX, RZ):
        assert K_after[i, i] == pytest.approx(K_before[i, i], rel=1e-9)
    # for good: back to neutral and loaded again, still failed and soft
    _load_ry_to(s, 0.0)
    _load_ry_to(s, 2 * DEG)
    assert s.failed_axes == ['ry']
    assert np.array(s.linearization(T, V)[1])[RY, RY] < 0.3 * K_before[RY, RY]


def _z_at_axial_load(spec, load):
    """The z deformation at which the axial elastic load is load, N (bisection)."""
    lo, hi = -5e-3, 5e-3
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if spec.elastic_curve(2, mid)[0] < load else (lo, mid)
    return 0.5 * (lo + hi)


def _ry_at_elastic_load(spec, load, m=1.0):
    """The ry deformation at which m f_ry is load, N*m (bisection)."""
    lo, hi = 0.0, 30 * DEG
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if m * spec.elastic_curve(RY, mid)[0] < load else (lo, mid)
    return 0.5 * (lo + hi)


def test_failure_compares_the_compression_stiffened_elastic_load(rig, valid_doc):
    """Under a 500 N axial compression the ry elastic element carries m f_ry, m ~ 2.11: a
    5 N*m failure load fails it once m f_ry passes 5 N*m, where f_ry alone is ~2.4 N*m (the
    load before stiffening would not fail it before ~10.5 N*m of stiffened load)."""
    s = specimen_from_dict(rig, edited(valid_doc, 'axes.ry.failure_load', 5.0))
    cs = valid_doc['compression_stiffening']
    m = 1 + cs['gain'] * (1 - math.exp(-500.0 / cs['force_scale']))
    assert m == pytest.approx(2.11, abs=0.01)
    z500 = _z_at_axial_load(s, -500.0)
    th_stiffened = _ry_at_elastic_load(s, 5.0, m)  # m f = 5 N*m
    th_unstiffened = _ry_at_elastic_load(s, 5.0)   # f = 5 N*m
    assert th_stiffened < 0.8 * th_unstiffened
    V = np.zeros(6)

    def at(theta, z=z500):
        return pose_from_displacement(s.T_base_neutral, [0, 0, z, 0, theta, 0])

    for k in range(1, 201):  # compress first: z alone never fails ry
        s.advance(at(0.0, k / 200 * z500), V, 1e-3)
    assert s.failed_axes == []
    # ramp ry in 0.01 deg steps up to halfway between the two thresholds
    steps = np.arange(0.01, 0.5 * (th_stiffened + th_unstiffened) / DEG, 0.01) * DEG
    failed_at = None
    for theta in steps:
        s.advance(at(theta), V, 1e-3)
        if s.failed_axes and failed_at is None:
            failed_at = theta
    assert s.failed_axes == ['ry']
    assert failed_at is not None
    # it failed at the first step past m f = 5 N*m, with f itself well below 5 N*m
    assert m * s.elastic_curve(RY, failed_at)[0] > 5.0
    assert m * s.elastic_curve(RY, failed_at - 0.01 * DEG)[0] <= 5.0
    assert s.elastic_curve(RY, failed_at)[0] < 0.5 * 5.0
    # the same ramp without the compression fails only where f passes 5 N*m
    s.reset()
    for theta in steps:
        s.advance(at(theta, 0.0), V, 1e-3)
    assert s.failed_axes == []
    _load_ry_to(s, 1.02 * th_unstiffened)
    assert s.failed_axes == ['ry']


def test_without_a_failure_load_nothing_fails(spec):
    _load_ry_to(spec, 10 * DEG)
    assert spec.failed_axes == []


def test_reset_restores_the_initial_state(rig, valid_doc):
    doc = edited(valid_doc, 'axes.ry.failure_load', 5.0)
    s = specimen_from_dict(rig, doc)
    fresh = specimen_from_dict(rig, doc)
    poses = [pose_from_displacement(s.T_base_neutral, d) for d in POSES.values()]
    before = [[np.array(a) for a in s.linearization(T, TWIST)] for T in poses]
    _load_ry_to(s, 4 * DEG)
    for k in range(200):  # and a wander on every axis: sliders and dashpots move
        d = 0.5 * np.array(POSES['general']) * math.sin(k / 20)
        s.advance(pose_from_displacement(s.T_base_neutral, d), np.zeros(6), 1e-3)
    assert s.failed_axes == ['ry']
    changed = [np.array(s.linearization(T, TWIST)[0]) for T in poses]
    assert not all(np.allclose(c, b[0]) for c, b in zip(changed, before))
    s.reset()
    assert s.failed_axes == []
    for T, (c0, K0, D0) in zip(poses, before):
        c, K, D = s.linearization(T, TWIST)
        np.testing.assert_array_equal(c, c0)
        np.testing.assert_array_equal(K, K0)
        np.testing.assert_array_equal(D, D0)
        np.testing.assert_array_equal(s.wrench(T, TWIST), fresh.wrench(T, TWIST))


def test_ideal_response_runs_a_fresh_copy(rig, valid_doc):
    s = specimen_from_dict(rig, edited(valid_doc, 'axes.ry.failure_load', 5.0))
    t, load = sine_load(RY, 3.0, 0.5, dt=1e-3, cycles=1)
    first = s.ideal_response(load, 1e-3)
    _load_ry_to(s, 4 * DEG)
    assert s.failed_axes == ['ry']
    np.testing.assert_array_equal(s.ideal_response(load, 1e-3), first)
    assert s.failed_axes == ['ry']  # and it leaves the specimen's own state alone


# --- bad files ---------------------------------------------------------------------------

@pytest.mark.parametrize('path, value, field', [
    ('axes.ry.damping', 'stiff', 'axes.ry.damping'),                  # wrong type
    ('axes.rx.neutral_zone', 0.03, 'axes.rx.neutral_zone'),           # wrong type
    ('axes.ry.compression_stiffening', 'maybe', 'axes.ry.compression_stiffening'),
    ('axes.rz', KeyError, 'axes.rz'),                                 # missing axis
    ('axes.x.neutral_zone', [1e-4], 'axes.x.neutral_zone'),
    ('coupling.0.to', 'rx', 'coupling.0'),                            # axis == to
    ('coupling.0.axis', 'q', 'coupling.0.axis'),
    ('coupling.0.coefficient', 50.0, 'coupling'),                     # nearly singular
    ('axes.rx.neutral_stiffness', -1.0, 'axes.rx.neutral_stiffness'),  # negative stiffness
    ('axes.ry.elastic_stiffness', [156.1, -1.0], 'axes.ry.elastic_stiffness.1'),
    ('axes.z.viscoelastic.stiffness', -5.0, 'axes.z.viscoelastic.stiffness'),
    ('axes.z.transition', math.nan, 'axes.z.transition'),             # NaN
    ('compression_stiffening.force_scale', math.inf, 'compression_stiffening.force_scale'),
    ('axes.z.viscoelastic.time_constant', 0.0, 'axes.z.viscoelastic.time_constant'),
    ('axes.ry.failure_load', 0.0, 'axes.ry.failure_load'),
    ('failure_residual', 1.5, 'failure_residual'),
    ('preload_wrench', [0.0] * 5, 'preload_wrench'),
    ('axes.x.unknown_knob', 1.0, 'axes.x.unknown_knob'),
    ('schema_version', 2, 'schema_version'),
])
def test_malformed_spine_files_are_refused_naming_the_field(tmp_path, rig, valid_doc, path,
                                                            value, field):
    file = tmp_path / 'spine.yaml'
    file.write_text(yaml.safe_dump(edited(valid_doc, path, value)))
    with pytest.raises(SpecimenError) as err:
        load_specimen(rig, file)
    assert field in str(err.value), str(err.value)
    assert str(file) in str(err.value)
    # the same from a parsed document
    with pytest.raises(SpecimenError) as err:
        specimen_from_dict(rig, edited(valid_doc, path, value), 'doc')
    assert field in str(err.value), str(err.value)


def test_a_duplicated_coupling_is_refused(rig, valid_doc):
    doc = copy.deepcopy(valid_doc)
    doc['coupling'].append(dict(doc['coupling'][0], coefficient=0.05))
    with pytest.raises(SpecimenError, match='coupling.*twice'):
        specimen_from_dict(rig, doc)


def test_a_large_but_well_conditioned_coupling_is_accepted(rig, valid_doc):
    doc = edited(valid_doc, 'coupling.0.coefficient', 1.0)
    assert np.linalg.cond(coupling_matrix(SpineSpecimenSpec.model_validate(doc).coupling)) < 10
    assert isinstance(specimen_from_dict(rig, doc), SpineSpecimen)


def test_unparsable_spine_file_is_refused(tmp_path, rig):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('model: spine_fsu\naxes: [unclosed\n')
    with pytest.raises(SpecimenError, match='not valid YAML'):
        load_specimen(rig, bad)


# --- random specimens --------------------------------------------------------------------

STIFFNESS_FIELDS = ('neutral_stiffness', 'damping')
PAIR_STIFFNESS_FIELDS = ('elastic_stiffness',)
NESTED_STIFFNESS_FIELDS = (('viscoelastic', 'stiffness'), ('hysteresis', 'stiffness'))


def _axis_factors(base, doc, axis):
    """(stiffness factors of every stiffness and damping of an axis, NZ factors)."""
    b, r = base['axes'][axis], doc['axes'][axis]
    kf = [r[f] / b[f] for f in STIFFNESS_FIELDS]
    kf += [rv / bv for f in PAIR_STIFFNESS_FIELDS for rv, bv in zip(r[f], b[f])]
    kf += [r[g][f] / b[g][f] for g, f in NESTED_STIFFNESS_FIELDS]
    nf = [rv / bv for rv, bv in zip(r['neutral_zone'], b['neutral_zone'])]
    nf.append(r['transition'] / b['transition'])
    return np.array(kf), np.array(nf)


@pytest.mark.parametrize('seed', [0, 1, 2, 3, 4])
def test_random_specimens_validate_within_the_ranges(rig, valid_doc, seed):
    base = copy.deepcopy(valid_doc)
    base['axes']['ry']['failure_load'] = 8.0
    before = copy.deepcopy(base)
    doc = random_spine_dict(base, np.random.default_rng(seed))
    assert base == before  # the base is not modified
    s = specimen_from_dict(rig, doc, f'random {seed}')
    assert isinstance(s, SpineSpecimen)
    assert doc['name'] == f'{valid_doc["name"]}-random'
    for a in AXES:
        kf, nf = _axis_factors(base, doc, a)
        np.testing.assert_allclose(kf, kf[0], rtol=1e-12)  # one factor per axis
        assert 0.3 <= kf[0] <= 3.0
        np.testing.assert_allclose(nf, nf[0], rtol=1e-12)
        assert 0.5 <= nf[0] <= 2.0
        # relaxation times, slip loads and stiffening lengths stay
        for key in ('stiffening',):
            assert doc['axes'][a][key] == base['axes'][a][key]
        assert (doc['axes'][a]['viscoelastic']['time_constant']
                == base['axes'][a]['viscoelastic']['time_constant'])
        assert (doc['axes'][a]['hysteresis']['slip_load']
                == base['axes'][a]['hysteresis']['slip_load'])
        assert 'failure_load' not in doc['axes'][a]  # robustness runs must not break
    assert doc['compression_stiffening'] == base['compression_stiffening']
    assert doc['coupling'] in ([], base['coupling'])


def test_random_specimens_honour_custom_ranges_and_the_coupling_choice(valid_doc):
    for seed in range(8):
        rng = np.random.default_rng(seed)
        doc = random_spine_dict(valid_doc, rng, stiffness_range=(1.5, 1.6),
                                neutral_zone_range=(0.8, 0.9), coupling=True, name='r')
        assert doc['name'] == 'r'
        assert doc['coupling'] == valid_doc['coupling']
        for a in AXES:
            kf, nf = _axis_factors(valid_doc, doc, a)
            assert 1.5 <= kf[0] <= 1.6 and 0.8 <= nf[0] <= 0.9
        assert random_spine_dict(valid_doc, rng, coupling=False)['coupling'] == []
    # coupling=None: either, at random
    kept = {bool(random_spine_dict(valid_doc, np.random.default_rng(s))['coupling'])
            for s in range(20)}
    assert kept == {True, False}
    with pytest.raises(ValueError):
        random_spine_dict(valid_doc, np.random.default_rng(0), stiffness_range=(3.0, 0.3))
    with pytest.raises(ValueError):
        random_spine_dict(valid_doc, np.random.default_rng(0), neutral_zone_range=(0.0, 2.0))


def test_random_specimens_are_reproducible_per_seed_and_differ_between_seeds(rig, valid_doc):
    a = random_spine_dict(valid_doc, np.random.default_rng(7))
    b = random_spine_dict(valid_doc, np.random.default_rng(7))
    c = random_spine_dict(valid_doc, np.random.default_rng(8))
    assert a == b
    assert a['axes'] != c['axes']
    # and they behave differently: other ranges of motion
    ra = rom(specimen_from_dict(rig, a), RY, frequency=0.5, dt=1e-3)
    rc = rom(specimen_from_dict(rig, c), RY, frequency=0.5, dt=1e-3)
    assert abs((ra[0] - ra[1]) - (rc[0] - rc[1])) > 0.01 * DEG


def test_random_specimen_from_a_parsed_file(rig, base_doc):
    """From the document as yaml.safe_load gives it, where YAML 1.1 reads 2.0e4 (no exponent
    sign) as a string that only validation converts."""
    doc = random_spine_dict(base_doc, np.random.default_rng(0))
    assert isinstance(specimen_from_dict(rig, doc), SpineSpecimen)
    raw = yaml.safe_load(default_spine_path().read_text().replace(
        'neutral_stiffness: 60.0', 'neutral_stiffness: 6.0e1'))
    assert raw['axes']['ry']['neutral_stiffness'] == '6.0e1'
    doc = random_spine_dict(raw, np.random.default_rng(0))
    kf, _ = _axis_factors(SpineSpecimenSpec.model_validate(raw).model_dump(), doc, 'ry')
    np.testing.assert_allclose(kf, kf[0], rtol=1e-12)


# --- on the simulated rig ----------------------------------------------------------------

def test_sim_rig_runs_the_spine_specimen(rig, spec):
    sim = SimRig(rig, load_sim_params(), spec)
    sim.configure()
    dt = 1e-3
    state = sim.read(0.0, dt)

    def cycle(command):
        sim.write(sim.sim_time, dt, command)
        return sim.read(sim.sim_time, dt)

    def hold(n):
        nonlocal state
        wrenches = []
        for _ in range(n):
            state = cycle(LegCommand(sim.sim_time, MODE_HOLD, length=state.actuator_length))
            assert state.status == STATUS_HOLDING and state.fault == '', state.fault
            wrenches.append(sim.true_specimen_wrench())
        return np.array(wrenches)

    w = hold(200)  # at home: undeformed, no load
    np.testing.assert_allclose(w, 0.0, atol=1e-6)
    # into flexion, lateral bending and some compression, then hold there
    L0 = state.actuator_length.copy()
    L1 = hk.inverse_kinematics(rig, CorSetpoint(rig).pose(
        [1e-4, 0.0, -1e-4, 1 * DEG, 2 * DEG, 0.5 * DEG]))
    for k in range(300):
        s = min(1.0, (k + 1) / 250)
        state = cycle(LegCommand(sim.sim_time, MODE_POSITION, length=L0 + s * (L1 - L0)))
        assert state.status == STATUS_OK and state.fault == '', state.fault
    w = hold(300)
    assert np.isfinite(w).all()
    delta = displacement(spec.T_base_neutral, sim.true_specimen_pose())
    assert delta[RY] > 1.5 * DEG and delta[2] < 0
    # the rig's specimen wrench is the specimen's at the rig's pose (at rest: zero twist)
    expected = spec.wrench(sim.true_specimen_pose(), np.zeros(6))
    assert expected[RY] < -5.0  # flexion is resisted
    np.testing.assert_allclose(sim.true_specimen_wrench(), expected, rtol=1e-3,
                               atol=1e-3 * np.abs(expected).max())
    # the rig advances the specimen's internal states: it relaxes while held
    assert abs(w[-1, RY]) < abs(w[0, RY]) - 0.05
    assert spec.failed_axes == []
