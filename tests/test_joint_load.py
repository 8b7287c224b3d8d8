"""Joint load control (hexabio_control.joint_load): parameters, load protocols, the COR offset
of a pose, and the velocity-based controller closed in-process around simulated plants
(linear springs with a delay and load-cell noise, a bilinear NZ/EZ spring, a failing spring,
the nonlinear spine specimen): tracking, adaptation, limits and failure aborts."""
import collections
import copy
import math
from pathlib import Path
import re

import numpy as np
from pydantic import ValidationError
import pytest
import yaml

import hexabio_control
from hexabio_control.joint_frames import offset_from_cor_pose
from hexabio_control.joint_load import (
    AXES,
    DOF_LOAD,
    DOF_POSITION,
    DOF_UNCONSTRAINED,
    JointLoadController,
    JointLoadParams,
    load_load_protocol,
    load_protocol_from_dict,
    MODES,
)
from hexabio_control.protocol.cor import CorSetpoint
from hexabio_control.protocol.files import protocol_path
from hexabio_control.protocol.spec import ProtocolError
from hexabio_core.hardware import FAULT_INVALID_INPUT, FAULT_LIMIT, FAULT_SPECIMEN_FAILURE
import hexabio_kinematics as hk

from helpers.processes import REPO

X, Y, Z, RX, RY, RZ = range(6)
DEG = math.pi / 180
LOAD_PROTOCOL_DIR = Path(hexabio_control.__file__).parent / 'load_protocols'
EXAMPLE = LOAD_PROTOCOL_DIR / 'flexion_ry_7p5Nm.yaml'
# raw load-cell noise at the COR, 1 sigma (N, N*m): the controller's 40 Hz filter leaves
# ~0.6 of it, a third of its noise band
NOISE = np.array([0.3, 0.3, 1.0, 0.015, 0.015, 0.015])
# nominal specimen: about the compliance_initial of the defaults (m/N, rad/(N*m) inverted),
# with the spine's coupling (flexion-anterior shear, lateral bending-axial rotation) so that
# the unconstrained DOFs have work to do
K_NOMINAL = np.array([5e4, 5e4, 1e6, 100.0, 200.0, 333.0])
C_COUPLING = np.eye(6)
C_COUPLING[RX, RZ] = 0.1
C_COUPLING[X, RY] = -0.005
DELAY = 3      # samples from a command to the offset it makes measured (12 ms at 250 Hz)
AMPLITUDE = 7.5  # N*m
FREQUENCY = 0.1  # Hz


def coupled_stiffness(scale=1.0):
    return C_COUPLING.T @ np.diag(K_NOMINAL * scale) @ C_COUPLING


# --- simulated plants --------------------------------------------------------------------

class SpringPlant:
    """A linear spring L = K (q - q0) on the COR offset, its position loop a pure delay of
    ``delay`` controller samples, Gaussian load-cell noise; the offset is measured exactly."""

    def __init__(self, K, delay=DELAY, noise=NOISE, seed=0):
        self.K = np.array(K, dtype=float)
        self.q = np.zeros(6)
        self._in_flight = collections.deque([np.zeros(6)] * (delay - 1))
        self._rng = np.random.default_rng(seed)
        self._noise = np.asarray(noise, dtype=float)

    def load(self, q):
        """True load on the specimen (N, N*m) at offset q."""
        return self.K @ q

    def measure(self):
        return self.load(self.q) + self._noise * self._rng.standard_normal(6), self.q.copy()

    def command(self, q_cmd):
        self._in_flight.append(np.array(q_cmd, dtype=float))
        self.q = self._in_flight.popleft()


class BilinearPlant(SpringPlant):
    """ry: neutral zone k_nz up to |L| = L_nz, then the elastic zone's k_ez (a 10x jump of
    the tangent stiffness every half cycle); the other DOFs linear."""

    def __init__(self, k_nz, k_ez, L_nz, **kw):
        super().__init__(np.diag(K_NOMINAL), **kw)
        self.k_nz, self.k_ez, self.q_nz = k_nz, k_ez, L_nz / k_nz

    def load(self, q):
        L = self.K @ q
        a = abs(q[RY])
        L[RY] = math.copysign(self.k_nz * min(a, self.q_nz) + self.k_ez * max(0.0, a - self.q_nz),
                              q[RY])
        return L


class FailingPlant(SpringPlant):
    """ry gives way once its load passes failure_load: its stiffness falls to residual x."""

    def __init__(self, failure_load, residual=0.05, **kw):
        super().__init__(np.diag(K_NOMINAL), **kw)
        self.failure_load, self.residual, self.failed = failure_load, residual, False

    def load(self, q):
        L = self.K @ q
        if abs(L[RY]) > self.failure_load:
            self.failed = True
        if self.failed:
            L[RY] *= self.residual
        return L


def sine_target(axis=RY, amplitude=AMPLITUDE, frequency=FREQUENCY, z_motion=0.0):
    """target(t) -> (target (6,), rate (6,)): a load sine on axis, and a z position sine."""
    w = 2 * math.pi * frequency
    wz = 2 * math.pi * 0.3

    def target(t):
        q, v = np.zeros(6), np.zeros(6)
        q[axis], v[axis] = amplitude * math.sin(w * t), amplitude * w * math.cos(w * t)
        q[Z], v[Z] = z_motion * math.sin(wz * t), z_motion * wz * math.cos(wz * t)
        return q, v

    return target


def run(ctl, plant, target, duration, before_step=None):
    """Close the loop for duration s; arrays of the history (one row per controller step)."""
    _, q = plant.measure()
    ctl.start(q)
    rows = collections.defaultdict(list)
    for k in range(int(round(duration / ctl.dt))):
        t = k * ctl.dt
        if before_step is not None:
            before_step(t, plant)
        tgt, rate = target(t)
        L, q = plant.measure()
        q_cmd, u = ctl.update(tgt, rate, L, q)
        plant.command(q_cmd)
        for name, value in (('t', t), ('target', tgt), ('rate', rate), ('true', plant.load(q)),
                            ('q', q), ('q_cmd', np.array(q_cmd)), ('u', np.array(u)),
                            ('active', ctl.active)):
            rows[name].append(value)
    return {name: np.array(v) for name, v in rows.items()}


def modes(**kw):
    m = [DOF_UNCONSTRAINED] * 6
    for a, mode in kw.items():
        m[AXES.index(a)] = mode
    return m


FLEXION = modes(ry=DOF_LOAD)


def rms_error(r, axis=RY, after=2.0, before=math.inf):
    """RMS of target - true load on axis over (after, before), relative to the amplitude."""
    m = (r['t'] > after) & (r['t'] < before)
    e = r['target'][m, axis] - r['true'][m, axis]
    return float(np.sqrt(np.mean(e ** 2)) / AMPLITUDE)


# --- parameters --------------------------------------------------------------------------

def test_default_params_are_valid_and_ordered():
    p = JointLoadParams()
    assert p.rate == 250.0 and p.adaptive
    assert p.bandwidth_min <= p.initial_bandwidth <= p.bandwidth_max
    for i in range(6):
        assert p.gain_min[i] <= p.fixed_gain[i] <= p.gain_max[i]
        assert p.compliance_min[i] <= p.compliance_initial[i] <= p.compliance_max[i]
        assert 0 < p.tolerance[i] and 0 < p.noise_band[i]


@pytest.mark.parametrize('values, field', [
    (dict(bandwidth_min=50.0), 'initial_bandwidth'),
    (dict(filter_cutoff=125.0), 'filter_cutoff'),
    (dict(initial_bandwidth=100.0), 'initial_bandwidth'),
    (dict(gain_min=[1.0] * 6), 'gain_min.x'),
    (dict(gain_max=[2e-2, 2e-2, 2e-3, 20.0, 20.0, 1e-5]), 'gain_min.rz'),
    (dict(compliance_initial=[2e-5, 2e-5, 1e-6, 0.01, 5.0, 0.003]), 'compliance_initial.ry'),
    (dict(compliance_min=[2e-7, 2e-7, 2e-8, 5e-4, 5e-4, 0.01]), 'compliance_initial.rz'),
    (dict(rate=-250.0), 'rate'),
    (dict(rate=math.nan), 'rate'),
    (dict(load_limit=[400.0] * 5), 'load_limit'),
    (dict(motion_limit=[5e-3, 5e-3, 5e-3, 0.35, -0.35, 0.35]), 'motion_limit.4'),
    (dict(sinh_scale=[5.0, 5.0, 20.0, 0.3, math.inf, 0.3]), 'sinh_scale.4'),
    (dict(adapt_up=1.0), 'adapt_up'),
    (dict(adapt_down=1.5), 'adapt_down'),
    (dict(failure_drop=math.nan), 'failure_drop'),
    (dict(oscillation_crossings=0), 'oscillation_crossings'),
    (dict(feedforward=3.0), 'feedforward'),
    (dict(adaptive='sometimes'), 'adaptive'),
    (dict(unknown_knob=1.0), 'unknown_knob'),
])
def test_bad_params_are_refused_naming_the_field(values, field):
    with pytest.raises(ValidationError) as err:
        JointLoadParams(**values)
    assert field in str(err.value), str(err.value)


@pytest.mark.parametrize('bad', [[0, 1, 2, 3, 0, 0], [1, 1, 1], [[1] * 6]])
def test_controller_refuses_bad_modes(bad):
    with pytest.raises(ValueError, match='modes'):
        JointLoadController(bad)


def test_mode_codes_mirror_the_status_message():
    msg = (REPO / 'ros_ws/src/hexabio_msgs/msg/LoadControlStatus.msg').read_text()
    consts = {k: int(v) for k, v in re.findall(r'^uint8 (MODE_\w+)=(\d+)', msg, re.M)}
    assert consts == {f'MODE_{name.upper()}': code for name, code in MODES.items()}


# --- load protocols ----------------------------------------------------------------------

@pytest.fixture(scope='module')
def example_doc():
    return yaml.safe_load(EXAMPLE.read_text())


def test_example_protocol_loads_with_its_timing_and_modes(example_doc):
    lp = load_load_protocol(EXAMPLE)
    assert lp.name == example_doc['name'] and lp.source == str(EXAMPLE)
    np.testing.assert_array_equal(lp.modes, FLEXION)
    assert lp.primary == RY and lp.follower_load == 0.0
    (ph_doc,) = example_doc['phases']
    wf = ph_doc['axes']['ry']
    n = example_doc.get('preconditioning_cycles', 0) + ph_doc['cycles']
    assert lp.duration == pytest.approx(example_doc['move_time'] + ph_doc['pause_before']
                                        + n / wf['frequency'] + ph_doc['pause_after'])
    (ph,) = lp.targets.phases
    # the target on ry is a load sine, peaking at the amplitude a quarter period in
    q, v = lp.targets.setpoint(ph.motion_start + 0.25 / wf['frequency'])
    assert q[RY] == pytest.approx(wf['amplitude'])
    np.testing.assert_array_equal(np.delete(q, RY), 0.0)
    q, v = lp.targets.setpoint(ph.motion_start)
    assert v[RY] == pytest.approx(wf['amplitude'] * 2 * math.pi * wf['frequency'])
    s = lp.summary()
    assert s['kind'] == 'joint_load' and s['primary'] == 'ry'
    assert s['modes'] == {a: 'load' if a == 'ry' else 'unconstrained' for a in AXES}
    # a motion protocol is not a load protocol
    with pytest.raises(ProtocolError, match='kind'):
        load_load_protocol(protocol_path('demo'))


@pytest.mark.parametrize('path', sorted(LOAD_PROTOCOL_DIR.glob('*.yaml')), ids=lambda p: p.stem)
def test_every_shipped_load_protocol_loads(path):
    lp = load_load_protocol(path)
    assert lp.modes[lp.primary] == DOF_LOAD  # the analysed DOF is load controlled
    moving = [i for ph in lp.targets.spec.phases for i, _, _ in ph.axes.items()]
    assert lp.primary in moving
    assert all(lp.modes[i] != DOF_UNCONSTRAINED for i in moving)


def test_modes_and_follower_load(example_doc):
    doc = copy.deepcopy(example_doc)
    doc['modes'] = {'ry': 'load', 'rx': 'position', 'rz': 'position'}
    doc['follower_load'] = 400.0
    lp = load_protocol_from_dict(doc)
    np.testing.assert_array_equal(lp.modes, [DOF_UNCONSTRAINED, DOF_UNCONSTRAINED,
                                             DOF_UNCONSTRAINED, DOF_POSITION, DOF_LOAD,
                                             DOF_POSITION])
    assert lp.follower_load == 400.0
    T = doc['move_time']
    q0, _ = lp.targets.setpoint(0.0)
    assert q0[Z] == 0.0  # ramped on from zero during the move ...
    q, _ = lp.targets.setpoint(0.5 * T)
    assert -400.0 < q[Z] < 0.0
    for t in (T, T + 0.5, lp.targets.phases[0].motion_start + 7.3, lp.duration):
        q, v = lp.targets.setpoint(t)  # ... then -F on z: a compression, all trial long
        assert q[Z] == pytest.approx(-400.0) and v[Z] == 0.0
    assert lp.summary()['follower_load'] == 400.0
    # z in load mode takes it too
    doc['modes'] = {'ry': 'load', 'z': 'load'}
    assert load_protocol_from_dict(doc).targets.setpoint(T + 1.0)[0][Z] == pytest.approx(-400.0)


def _phase_axes(doc, **axes):
    doc = copy.deepcopy(doc)
    doc['phases'][0]['axes'].update(axes)
    return doc


SINE_1 = {'waveform': 'sine', 'amplitude': 1.0, 'frequency': 0.05}


@pytest.mark.parametrize('change, field', [
    (lambda d: _phase_axes(d, rx=SINE_1), 'phases.0.axes.rx'),  # waveform on unconstrained
    (lambda d: dict(d, follower_load=300.0, modes={'ry': 'load', 'z': 'position'}),
     'follower_load'),
    (lambda d: dict(d, follower_load=-1.0), 'follower_load'),
    (lambda d: _phase_axes(d, ry=dict(SINE_1, amplitude=20.0)), 'phases.0.axes.ry.amplitude'),
    (lambda d: dict(_phase_axes(d, x=dict(SINE_1, amplitude=0.01)),
                    modes={'ry': 'load', 'x': 'position'}), 'phases.0.axes.x.amplitude'),
    (lambda d: dict(d, modes={'ry': 'force'}), 'modes.ry'),
    (lambda d: dict(d, modes={'ry': 'load', 'q': 'load'}), 'modes.q'),
    (lambda d: dict(d, primary='pitch'), 'primary'),
    (lambda d: {k: v for k, v in d.items() if k != 'kind'}, 'kind'),
    (lambda d: dict(d, kind='motion'), 'kind'),
    (lambda d: {k: v for k, v in d.items() if k != 'move_time'}, 'move_time'),
    (lambda d: dict(d, preconditioning_cycles=1.5), 'preconditioning_cycles'),
    (lambda d: dict(d, phases=[]), 'phases'),
    (lambda d: _phase_axes(d, ry=dict(SINE_1, waveform='square')), 'phases.0.axes.ry.waveform'),
    (lambda d: _phase_axes(d, ry=dict(SINE_1, frequency=-1.0)), 'phases.0.axes.ry.frequency'),
    (lambda d: dict(d, bogus=1), 'bogus'),
    (lambda d: [d], '<top level>'),
])
def test_bad_load_protocols_are_refused_naming_the_field(example_doc, change, field):
    with pytest.raises(ProtocolError) as err:
        load_protocol_from_dict(change(copy.deepcopy(example_doc)), 'bad.yaml')
    assert field in str(err.value), str(err.value)
    assert 'bad.yaml' in str(err.value)


def test_protocol_targets_are_checked_against_the_given_limits(example_doc):
    limits = [400.0, 400.0, 2000.0, 15.0, 5.0, 15.0]
    with pytest.raises(ProtocolError) as err:
        load_protocol_from_dict(copy.deepcopy(example_doc), load_limit=limits)
    assert 'phases.0.axes.ry.amplitude' in str(err.value)
    limits[RY] = 8.0
    assert load_protocol_from_dict(copy.deepcopy(example_doc), load_limit=limits).primary == RY
    doc = dict(_phase_axes(example_doc, x={'waveform': 'sine', 'amplitude': 0.001,
                                           'frequency': 0.05}),
               modes={'ry': 'load', 'x': 'position'})
    assert load_protocol_from_dict(doc).modes[X] == DOF_POSITION  # 1 mm within 5 mm
    with pytest.raises(ProtocolError, match='phases.0.axes.x.amplitude'):
        load_protocol_from_dict(doc, motion_limit=[5e-4, 5e-3, 5e-3, 0.35, 0.35, 0.35])


def test_follower_load_beyond_the_load_limit_names_the_follower_load(example_doc):
    with pytest.raises(ProtocolError) as err:
        load_protocol_from_dict(dict(example_doc, follower_load=2500.0))
    assert 'follower_load' in str(err.value) and ' N' in str(err.value), str(err.value)


def test_load_limit_messages_give_load_units(example_doc):
    with pytest.raises(ProtocolError) as err:
        load_protocol_from_dict(_phase_axes(example_doc, ry=dict(SINE_1, amplitude=20.0)))
    assert 'N*m' in str(err.value) and 'rad' not in str(err.value), str(err.value)


def test_unreadable_load_protocol_files(tmp_path):
    with pytest.raises(ProtocolError, match='<file>'):
        load_load_protocol(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('kind: joint_load\nmodes: {ry: [load\n')
    with pytest.raises(ProtocolError, match='not valid YAML'):
        load_load_protocol(bad)


# --- the COR offset of a pose ------------------------------------------------------------

@pytest.mark.parametrize('offset', [
    [0.0] * 6,
    [1e-3, -2e-3, 5e-4, 0.01, -0.02, 0.03],
    [-4e-3, 3e-3, -2e-3, -10 * DEG, 15 * DEG, -20 * DEG],
    [0.0, 0.0, 0.0, 25 * DEG, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, -60 * DEG, 0.0],
    [2e-3, 0.0, 1e-3, 170 * DEG, 30 * DEG, -150 * DEG],
])
def test_offset_from_cor_pose_inverts_the_protocol_setpoint(offset):
    rig = hk.default_rig()
    T_home_cor = rig.T_home @ rig.T_platform_cor
    T_base_cor = CorSetpoint(rig).pose(offset) @ rig.T_platform_cor
    # the protocol's convention: T_base_cor = T_home_cor @ pose_from_xyzrpy(offset)
    np.testing.assert_allclose(T_base_cor, T_home_cor @ hk.pose_from_xyzrpy(offset),
                               atol=1e-12)
    np.testing.assert_allclose(offset_from_cor_pose(T_home_cor, T_base_cor), offset,
                               atol=1e-10)


# --- the controller on simulated plants --------------------------------------------------

def test_load_dof_tracks_unconstrained_hold_zero_and_position_follows():
    ctl = JointLoadController(modes(ry=DOF_LOAD, z=DOF_POSITION))
    plant = SpringPlant(coupled_stiffness())
    r = run(ctl, plant, sine_target(z_motion=1e-4), 12.0)
    assert r['active'].all(), ctl.abort_reason
    # LOAD: the sine, within a few percent (true load, not the noisy measurement)
    assert rms_error(r) < 0.02
    m = r['t'] > 2.0
    assert np.abs(r['target'][m, RY] - r['true'][m, RY]).max() < 0.06 * AMPLITUDE
    # UNCONSTRAINED: near zero load although the flexion drags the coupled shear along
    # (held still, x would carry K[x, ry] * q_ry ~ 9 N)
    dragged = np.abs(coupled_stiffness()[X, RY] * r['q'][m, RY]).max()
    assert dragged > 5.0
    assert np.abs(r['true'][m, X]).max() < 0.25 * dragged
    assert np.sqrt(np.mean(r['true'][m, X] ** 2)) < 1.0  # N
    assert np.abs(r['q'][m, X]).max() > 1e-5  # it moved to get there
    for axis, bound in ((Y, 1.5), (RX, 0.1), (RZ, 0.1)):
        assert np.abs(r['true'][m, axis]).max() < bound
    # POSITION: the target itself, its rate the feed-forward
    np.testing.assert_array_equal(r['q_cmd'][:, Z], r['target'][:, Z])
    np.testing.assert_array_equal(r['u'][:, Z], r['rate'][:, Z])
    assert np.ptp(r['q_cmd'][:, Z]) > 1.5e-4


@pytest.mark.parametrize('scale', [0.3, 1.0, 3.0])
def test_adaptive_control_is_stable_across_specimen_stiffness(scale):
    ctl = JointLoadController(FLEXION)
    r = run(ctl, SpringPlant(coupled_stiffness(scale), seed=int(10 * scale)), sine_target(),
            12.0)
    assert r['active'].all(), ctl.abort_reason
    assert rms_error(r, after=3.0) < 0.02
    # the on-line compliance of the LOAD DOF converges on the plant's (a 1-DOF view of it)
    c_true = np.linalg.inv(coupled_stiffness(scale))[RY, RY]
    assert ctl.compliance[RY] == pytest.approx(c_true, rel=0.3)


@pytest.mark.parametrize('delay', [DELAY, DELAY + 1])
def test_adaptive_control_recovers_from_a_tenfold_stiffness_jump(delay):
    """0.3x nominal, then 3x from t = 5 s (the sine's zero crossing, so the load does not
    step): NZ to EZ."""
    ctl = JointLoadController(FLEXION)
    plant = SpringPlant(coupled_stiffness(0.3), delay=delay)

    def jump(t, p):
        if t >= 5.0:
            p.K = coupled_stiffness(3.0)

    r = run(ctl, plant, sine_target(), 12.0, jump)
    assert r['active'].all(), ctl.abort_reason
    assert rms_error(r, after=2.0, before=5.0) < 0.02
    assert rms_error(r, after=7.0) < 0.02  # settled again in the stiff regime


def test_adaptive_control_on_a_bilinear_neutral_and_elastic_zone_spring():
    ctl = JointLoadController(FLEXION)
    r = run(ctl, BilinearPlant(60.0, 600.0, 1.0), sine_target(), 12.0)
    assert r['active'].all(), ctl.abort_reason
    assert rms_error(r, after=2.0) < 0.03


def _oscillation(r, after=2.0):
    """Sign changes per second of the ry load error beyond 0.1 N*m (~10x the filtered
    noise)."""
    m = r['t'] > after
    e = r['target'][m, RY] - r['true'][m, RY]
    s = np.sign(e[np.abs(e) > 0.1])
    return np.count_nonzero(np.diff(s)) / (r['t'][m][-1] - after)


def test_fixed_high_gain_oscillates_on_a_stiff_specimen_where_adaptive_does_not():
    high = list(JointLoadParams().fixed_gain)
    high[RY] = 0.2  # (rad/s)/(N*m): 120 1/s on a 600 N*m/rad specimen, beyond the delay
    fixed = JointLoadController(FLEXION, JointLoadParams(adaptive=False, fixed_gain=high))
    adaptive = JointLoadController(FLEXION, JointLoadParams(fixed_gain=high))
    r_fixed = run(fixed, SpringPlant(coupled_stiffness(3.0)), sine_target(), 8.0)
    r_adapt = run(adaptive, SpringPlant(coupled_stiffness(3.0)), sine_target(), 8.0)
    assert np.all(fixed.gain == high)  # fixed: never adapted
    assert rms_error(r_fixed) > 0.1 and _oscillation(r_fixed) > 5.0  # a limit cycle
    assert rms_error(r_adapt) < 0.02 and _oscillation(r_adapt) < 1.0
    assert rms_error(r_adapt) < 0.2 * rms_error(r_fixed)
    # and on a soft one the adaptive one follows within 1 % (since issue #19 its 15 Hz load
    # filter caps it at 15 1/s: it no longer beats the fixed gain's sinh-boosted 3 1/s
    # there, 0.56 against 0.41 %, but it holds on the stiff one, where the fixed gain rings)
    r_fast = run(JointLoadController(FLEXION), SpringPlant(coupled_stiffness(0.3)),
                 sine_target(), 8.0)
    assert rms_error(r_fast) < 0.01


@pytest.mark.parametrize('period', [0.08, 0.12])
def test_a_sustained_oscillation_lowers_the_adaptive_gain(period):
    ctl = JointLoadController(FLEXION)
    ctl.start(np.zeros(6))
    for k in range(250):
        L = np.zeros(6)
        L[RY] = 3.0 * math.sin(2 * math.pi * k * ctl.dt / period)  # target 0: error +-3 N*m
        ctl.update(np.zeros(6), np.zeros(6), L, np.zeros(6))
    assert ctl.bandwidth[RY] < JointLoadParams().initial_bandwidth


def test_a_fast_oscillation_lowers_the_adaptive_gain():
    ctl = JointLoadController(FLEXION)
    ctl.start(np.zeros(6))
    for k in range(250):
        L = np.zeros(6)
        L[RY] = 3.0 * math.sin(2 * math.pi * k * ctl.dt / 0.02)
        ctl.update(np.zeros(6), np.zeros(6), L, np.zeros(6))
    assert ctl.bandwidth[RY] == JointLoadParams().bandwidth_min
    assert ctl.gain_changes > 0


# --- safety ------------------------------------------------------------------------------

def _assert_frozen(ctl, r):
    """Once aborted the command holds: the same offset, zero rate, whatever comes in."""
    k = int(np.argmin(r['active']))
    assert not r['active'][k:].any()
    held = r['q_cmd'][k]
    np.testing.assert_array_equal(r['q_cmd'][k:], np.broadcast_to(held, r['q_cmd'][k:].shape))
    np.testing.assert_array_equal(r['u'][k:], 0.0)
    for L in (np.full(6, 1e3), np.zeros(6), np.full(6, math.nan)):
        q_cmd, u = ctl.update(np.ones(6), np.ones(6), L, np.ones(6))
        np.testing.assert_array_equal(q_cmd, held)
        np.testing.assert_array_equal(u, 0.0)
    assert not ctl.active
    return k


def test_load_limit_aborts_and_freezes_the_command():
    limit = list(JointLoadParams().load_limit)
    limit[RY] = 6.0
    ctl = JointLoadController(FLEXION, JointLoadParams(load_limit=limit))
    r = run(ctl, SpringPlant(coupled_stiffness()), sine_target(), 6.0)
    assert not ctl.active
    assert 'load limit' in ctl.abort_reason and 'ry' in ctl.abort_reason, ctl.abort_reason
    assert ctl.abort_code == FAULT_LIMIT
    k = _assert_frozen(ctl, r)
    assert 5.5 < r['target'][k, RY] < 7.0  # while the target passed the limit


def test_load_limit_applies_to_position_dofs_too():
    ctl = JointLoadController(modes(ry=DOF_LOAD, z=DOF_POSITION))
    r = run(ctl, SpringPlant(coupled_stiffness()), sine_target(z_motion=3e-3), 3.0)
    assert not ctl.active and 'load limit on z' in ctl.abort_reason, ctl.abort_reason
    _assert_frozen(ctl, r)


def test_motion_limit_aborts_and_freezes_the_command():
    limit = list(JointLoadParams().motion_limit)
    limit[RY] = 0.02
    ctl = JointLoadController(FLEXION, JointLoadParams(motion_limit=limit))
    r = run(ctl, SpringPlant(coupled_stiffness()), sine_target(), 6.0)
    assert 'motion limit' in ctl.abort_reason and 'ry' in ctl.abort_reason, ctl.abort_reason
    k = _assert_frozen(ctl, r)
    assert abs(r['q'][k, RY]) > 0.02 and np.abs(r['q'][:k, RY]).max() <= 0.02


def test_non_finite_load_aborts_naming_the_axis():
    class Dropout(SpringPlant):
        t = 0.0

        def measure(self):
            L, q = super().measure()
            if self.t >= 2.0:  # the rz channel drops out
                L[RZ] = math.nan
            return L, q

    ctl = JointLoadController(FLEXION)
    r = run(ctl, Dropout(coupled_stiffness()), sine_target(), 3.0,
            lambda t, p: setattr(p, 't', t))
    assert not ctl.active
    assert 'non-finite' in ctl.abort_reason and 'rz' in ctl.abort_reason, ctl.abort_reason
    assert ctl.abort_code == FAULT_INVALID_INPUT
    k = _assert_frozen(ctl, r)
    assert r['t'][k] == pytest.approx(2.0)


def test_specimen_failure_aborts():
    ctl = JointLoadController(FLEXION)
    plant = FailingPlant(failure_load=5.0)
    r = run(ctl, plant, sine_target(), 6.0)
    assert plant.failed
    assert not ctl.active
    assert 'failure' in ctl.abort_reason and 'ry' in ctl.abort_reason, ctl.abort_reason
    assert ctl.abort_code == FAULT_SPECIMEN_FAILURE
    k = _assert_frozen(ctl, r)
    # within a few tenths of a second of the failure, before the motion limit
    i_fail = int(np.argmax(np.abs(r['q'][:, RY]) * K_NOMINAL[RY] > 5.0))
    t_fail = r['t'][i_fail]
    assert JointLoadParams().failure_time <= r['t'][k] - t_fail < 0.5
    assert np.abs(r['q'][:, RY]).max() < JointLoadParams().motion_limit[RY]


@pytest.mark.parametrize('plant', ['linear', 'bilinear'])
def test_normal_unloading_is_not_a_failure(plant):
    """Two full cycles: the load falls from each peak as the motion goes back."""
    p = SpringPlant(coupled_stiffness()) if plant == 'linear' else \
        BilinearPlant(60.0, 600.0, 1.0)
    ctl = JointLoadController(FLEXION)
    r = run(ctl, p, sine_target(frequency=0.25), 8.0)
    assert r['active'].all(), ctl.abort_reason
    assert ctl.abort_reason == ''
    assert r['true'][:, RY].max() > 7.0 and r['true'][:, RY].min() < -7.0


def test_controller_on_the_spine_specimen():
    """The controller on the nonlinear spine specimen (offset ~ deformation at these small
    angles, the position loop a delay): it tracks, holds the coupled DOFs near zero load, and
    the hysteretic, viscoelastic unloading is no failure; the range of motion is the
    specimen's under ideal load control."""
    from hexabio_sim.specimens import load_specimen
    from hexabio_sim.specimens.base import pose_from_displacement
    from hexabio_sim.specimens.spine import default_spine_path

    spec = load_specimen(hk.default_rig(), default_spine_path())
    ctl = JointLoadController(FLEXION)

    class SpinePlant(SpringPlant):
        def __init__(self):
            super().__init__(np.zeros((6, 6)))
            self.q_prev = np.zeros(6)

        def load(self, q):
            V = (self.q - self.q_prev) / ctl.dt
            return -spec.wrench(pose_from_displacement(spec.T_base_neutral, q), V)

        def command(self, q_cmd):
            self.q_prev = self.q
            super().command(q_cmd)
            spec.advance(pose_from_displacement(spec.T_base_neutral, self.q),
                         (self.q - self.q_prev) / ctl.dt, ctl.dt)

    f = 0.2
    r = run(ctl, SpinePlant(), sine_target(frequency=f), 2.5 / f)
    assert r['active'].all(), ctl.abort_reason
    assert rms_error(r, after=1.0) < 0.03
    m = r['t'] > 1.0
    # the flexion drags the anterior shear along (y_x = delta_x - 0.005 delta_ry): held
    # still, x would carry this much at the peak flexion
    peak = np.zeros(6)
    peak[RY] = np.abs(r['q'][:, RY]).max()
    held = abs(load_specimen(hk.default_rig(), default_spine_path()).wrench(
        pose_from_displacement(spec.T_base_neutral, peak), np.zeros(6))[X])
    assert held > 10.0
    assert np.abs(r['true'][m, X]).max() < 0.5 * held
    t = np.arange(0.0, 2.5 / f, ctl.dt)
    load = np.zeros((t.size, 6))
    load[:, RY] = AMPLITUDE * np.sin(2 * math.pi * f * t)
    ideal = spec.ideal_response(load, ctl.dt)
    second = t >= 1 / f
    assert np.ptp(r['q'][second, RY]) == pytest.approx(np.ptp(ideal[second, RY]), rel=0.05)


# --- issue #19: estimation at small loads, coupled feed-forward, divergence vs failure -----

def test_a_small_moment_test_estimates_the_compliance_it_sees():
    """A 1.5 N*m sine on a soft unit (a cervical-like 10 N*m/rad): the compliance is observed
    over spans of 3 noise bands of load, not fixed 40 ms windows (which saw 0.02 N*m of this
    sine, inside the noise, and read the compliance 3-10x low); the primary tracks."""
    K = np.diag(K_NOMINAL)
    K[RY, RY] = 10.0
    ctl = JointLoadController(FLEXION)
    r = run(ctl, SpringPlant(K), sine_target(amplitude=1.5, frequency=0.05), 30.0)
    assert r['active'].all(), ctl.abort_reason
    assert ctl.compliance[RY] == pytest.approx(0.1, rel=0.3)
    assert rms_error(r, after=5.0) * AMPLITUDE / 1.5 < 0.02


def test_the_coupled_motion_is_fed_forward():
    """Flexion drags the anterior shear (y_x = delta_x - 0.005 delta_ry): the learned ratio
    approaches the coupling and the x error is lower than without the feed-forward."""
    K = coupled_stiffness(0.3)  # a soft unit: the x loop lags on its initial compliance
    errs = {}
    for dofs in ([], ['x', 'y', 'rx', 'rz']):
        ctl = JointLoadController(FLEXION, JointLoadParams(coupling_dofs=dofs))
        r = run(ctl, SpringPlant(K), sine_target(frequency=0.05), 40.0)
        assert r['active'].all(), ctl.abort_reason
        m = r['t'] > 20.0
        errs[bool(dofs)] = float(np.sqrt(np.mean(r['true'][m, X] ** 2)))
        if dofs:
            assert ctl.coupling[X, RY] == pytest.approx(0.005, rel=0.3)
    assert errs[True] < 0.7 * errs[False], errs


def test_a_divergence_is_named_as_such_never_a_failure():
    """A fixed gain far beyond the delay's limit rings the loop up to its load limit: the
    abort names a controller divergence, and the oscillation's drops are no failure."""
    high = list(JointLoadParams().fixed_gain)
    high[RY] = 0.5
    limit = list(JointLoadParams().load_limit)
    limit[RY] = 9.0
    ctl = JointLoadController(FLEXION, JointLoadParams(adaptive=False, fixed_gain=high,
                                                       load_limit=limit))
    r = run(ctl, SpringPlant(coupled_stiffness(3.0)), sine_target(), 8.0)
    assert not r['active'].all()
    assert 'controller divergence' in ctl.abort_reason, ctl.abort_reason
    assert 'failure' not in ctl.abort_reason


def test_a_real_failure_is_detected_within_60_ms():
    ctl = JointLoadController(FLEXION)
    plant = FailingPlant(failure_load=5.0)
    r = run(ctl, plant, sine_target(), 6.0)
    assert 'specimen failure' in ctl.abort_reason, ctl.abort_reason
    i_fail = int(np.argmax(np.abs(r['true'][:, RY]) * 0 + (np.abs(r['q'][:, RY])
                                                            * K_NOMINAL[RY] > 5.0)))
    k_abort = int(np.argmin(r['active']))
    assert r['t'][k_abort] - r['t'][i_fail] <= 0.06 + 2 * ctl.dt


def test_a_strong_two_way_coupling_is_identified_and_held():
    """Lateral bending on a unit whose LB and AR couple both ways with the same sign (the
    coupled class's hardest draws): each free DOF's two local stiffnesses are identified by
    least squares, so the learned coupled motion approaches -K_zx / K_zz and rz's own
    compliance 1 / K_zz; the rz load stays near zero, far nearer than without them."""
    C = np.eye(6)
    C[RX, RZ], C[RZ, RX] = 0.45, 0.35
    K = C.T @ np.diag(K_NOMINAL * [1, 1, 1, 0.5, 1, 1]) @ C
    lb = modes(rx=DOF_LOAD)
    errs = {}
    for dofs in ([], ['x', 'y', 'rx', 'rz']):
        ctl = JointLoadController(lb, JointLoadParams(coupling_dofs=dofs))
        r = run(ctl, SpringPlant(K), sine_target(axis=RX, frequency=0.05), 40.0)
        assert r['active'].all(), ctl.abort_reason
        m = r['t'] > 20.0
        errs[bool(dofs)] = float(np.sqrt(np.mean(r['true'][m, RZ] ** 2)))
        if dofs:
            assert ctl.coupling[RZ, RX] == pytest.approx(-K[RZ, RX] / K[RZ, RZ], rel=0.1)
            assert ctl.compliance[RZ] == pytest.approx(1.0 / K[RZ, RZ], rel=0.3)
    assert errs[True] < 0.03, errs
    assert errs[True] < 0.3 * errs[False], errs
