"""Protocols: the shipped files load with the thesis's timings, waveforms and their rates are
right, the 1 kHz setpoint agrees with the batch sampler, analysed cycles are where the thesis
analyses them, and malformed or unsafe files are refused naming the field."""

import copy
import math
import re

import numpy as np
import pytest
import yaml

from hexabio_control.protocol import timeline
from hexabio_control.protocol.files import (
    available_protocols,
    load_protocol,
    protocol_from_dict,
    protocol_path,
)
from hexabio_control.protocol.spec import AXES, ProtocolError, ProtocolLimits
from hexabio_control.protocol.timeline import (
    EVENT_CYCLE_START,
    EVENT_PHASE_END,
    EVENT_PHASE_START,
    EVENT_TRIAL_END,
    EVENT_TRIAL_START,
)

from helpers.processes import REPO

DEG = math.pi / 180
SHIPPED = {  # name: (duration s, axis, amplitude m/rad, period s)
    'shear_x_1mm': (154.0, 'x', 0.001, 50.0),
    'shear_y_1mm': (154.0, 'y', 0.001, 50.0),
    'compression_z_0p4mm': (154.0, 'z', -0.0004, 50.0),
    'bending_x_6deg': (304.0, 'rx', 6 * DEG, 100.0),
    'bending_y_6deg': (304.0, 'ry', 6 * DEG, 100.0),
    'twist_z_6deg': (154.0, 'rz', 6 * DEG, 50.0),
}
EVERY_WAVEFORM = {
    'name': 'every_waveform', 'move_time': 1.5, 'start_pose': [0.001, 0, 0, 0, 0.01, 0],
    'preconditioning_cycles': 1,
    'phases': [
        {'name': 'smooth', 'pause_before': 0.5, 'cycles': 2, 'axes': {
            'x': {'waveform': 'haversine', 'amplitude': 0.002, 'frequency': 0.5},
            'ry': {'waveform': 'sine', 'amplitude': 0.02, 'frequency': 1.0}}},
        {'name': 'linear', 'pause_after': 0.25, 'cycles': 1, 'preconditioning_cycles': 0,
         'axes': {
             'z': {'waveform': 'triangle', 'amplitude': -0.001, 'frequency': 0.25},
             'rz': {'waveform': 'ramp_hold', 'amplitude': 0.03, 'ramp_time': 0.5,
                    'hold_time': 0.5, 'rest_time': 0.5}}},
        {'name': 'dwell', 'cycles': 1, 'axes': {'y': {'waveform': 'hold', 'duration': 2.0}}},
    ]}


def every_waveform():
    return protocol_from_dict(copy.deepcopy(EVERY_WAVEFORM))


def shipped():
    return {name: load_protocol(protocol_path(name)) for name in available_protocols()}


def test_every_required_protocol_is_shipped():
    assert set(SHIPPED) | {'spec_sine_1mm_1deg', 'demo'} <= set(available_protocols())
    assert protocol_path('demo.yaml') == protocol_path('demo')


@pytest.mark.parametrize('name', sorted(SHIPPED))
def test_thesis_protocols_have_the_thesis_timing(name):
    duration, axis, amplitude, period = SHIPPED[name]
    p = load_protocol(protocol_path(name))
    assert p.duration == pytest.approx(duration)
    (phase,) = p.phases
    assert (phase.preconditioning_cycles, phase.cycles, phase.period) == (2, 1, period)
    j = AXES.index(axis)
    t = phase.motion_start + np.array([0.0, period / 2, period, 2.5 * period, 3 * period])
    q = p.sample(t).offset
    # haversine: 0 at each cycle start, A at half a period, 0 at the end; other axes hold
    np.testing.assert_allclose(q[:, j], [0.0, amplitude, 0.0, amplitude, 0.0], atol=1e-15)
    np.testing.assert_array_equal(np.delete(q, j, axis=1), 0.0)


def test_spec_and_demo_protocols():
    spec = load_protocol(protocol_path('spec_sine_1mm_1deg'))
    assert [p.name for p in spec.phases] == [f'sine_{a}' for a in AXES]
    assert all(p.period == 1.0 and p.cycles == 3 for p in spec.phases)
    for j, phase in enumerate(spec.phases):  # the quarter-period peak of each axis in turn
        q = spec.sample([phase.motion_start + 0.25]).offset[0]
        np.testing.assert_allclose(q, np.eye(6)[j] * (0.001 if j < 3 else DEG), atol=1e-15)
    demo = load_protocol(protocol_path('demo'))
    assert demo.duration < 40.0
    moving = np.ptp(demo.sample(np.linspace(0, demo.duration, 20001)).offset, axis=0) > 0
    assert moving.sum() >= 3


@pytest.mark.parametrize('name', sorted(SHIPPED) + ['spec_sine_1mm_1deg', 'demo', None])
def test_velocity_is_the_derivative_of_the_offset(name):
    p = every_waveform() if name is None else load_protocol(protocol_path(name))
    p = p.with_initial_offset([-0.002, 0.001, 0.0, 0.01, 0.0, -0.02])
    dt = 1e-3 if p.duration < 60 else 1e-2
    t = np.arange(-0.5, p.duration + 0.5, dt)
    s = p.sample(t)
    # integral of the rate = change of the offset, also across rate steps (each step of dv
    # costs the trapezoid rule at most dv dt / 2; steps alternate in sign)
    integral = np.concatenate([np.zeros((1, 6)), np.cumsum(
        (s.velocity[1:] + s.velocity[:-1]) / 2 * dt, axis=0)])
    vmax = np.abs(s.velocity).max(axis=0)
    assert np.all(np.abs(integral - (s.offset - s.offset[0])) <= 1e-9 + 2 * vmax * dt)
    # and pointwise, away from the kinks: central differences
    central = (s.offset[2:] - s.offset[:-2]) / (2 * dt)
    smooth = np.all(np.abs(np.diff(s.velocity, axis=0)[1:] - np.diff(s.velocity, axis=0)[:-1])
                    < 1e-2 * (np.abs(s.velocity).max(axis=0) + 1e-12), axis=1)
    err = np.abs(central - s.velocity[1:-1])[smooth]
    assert smooth.mean() > 0.9
    assert np.all(err <= 1e-3 * (np.abs(s.velocity).max(axis=0) + 1e-12))


@pytest.mark.parametrize('name', sorted(SHIPPED) + ['spec_sine_1mm_1deg', 'demo', None])
def test_setpoint_equals_sample(name):
    p = every_waveform() if name is None else load_protocol(protocol_path(name))
    p = p.with_initial_offset([0.003, 0.0, -0.001, 0.0, 0.02, 0.0])
    rng = np.random.default_rng(3)
    boundaries = [b for ph in p.phases for b in (ph.start, ph.motion_start, ph.motion_end)]
    t = np.concatenate([rng.uniform(-1.0, p.duration + 1.0, 2000), boundaries,
                        np.nextafter(boundaries, -np.inf), [0.0, p.move_time, p.duration]])
    s = p.sample(t)
    for i, ti in enumerate(t):
        q, v = p.setpoint(float(ti))
        np.testing.assert_allclose(q, s.offset[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(v, s.velocity[i], rtol=0, atol=1e-14)


def test_move_goes_smoothly_from_the_initial_offset_to_the_start_pose():
    p = every_waveform().with_initial_offset([0.004, 0, 0, 0, -0.05, 0])
    s = p.sample([-1.0, 0.0, p.move_time / 2, p.move_time])
    np.testing.assert_allclose(s.offset[:2], [[0.004, 0, 0, 0, -0.05, 0]] * 2, atol=1e-15)
    np.testing.assert_allclose(s.offset[2], [0.0025, 0, 0, 0, -0.02, 0], atol=1e-15)
    np.testing.assert_allclose(s.offset[3], p.start_pose, atol=1e-15)
    np.testing.assert_allclose(s.velocity[[0, 1, 3]], 0.0, atol=1e-15)
    np.testing.assert_allclose(p.sample([p.duration + 5]).offset[0], p.start_pose)


def test_analysed_marks_only_the_analysed_cycles():
    p = load_protocol(protocol_path('bending_x_6deg'))
    (ph,) = p.phases
    t = np.arange(-1.0, p.duration + 1.0, 0.01)
    s = p.sample(t)
    expected = (t >= ph.motion_start + 2 * ph.period) & (t < ph.motion_end)  # the 3rd cycle
    np.testing.assert_array_equal(s.analysed, expected)
    assert p.analysed_intervals() == [(ph.motion_start + 200.0, ph.motion_end)]
    in_motion = (t >= ph.motion_start) & (t < ph.motion_end)
    np.testing.assert_array_equal(s.cycle_index[~in_motion], -1)
    np.testing.assert_array_equal(s.cycle_index[in_motion],
                                  np.floor((t[in_motion] - ph.motion_start) / 100.0))
    np.testing.assert_array_equal(s.phase_index, np.where((t >= ph.start) & (t < ph.end), 0, -1))

    w = every_waveform()
    s = w.sample(np.arange(0.0, w.duration, 1e-3))
    for k, phase in enumerate(w.phases):
        in_phase = s.phase_index == k
        cycles = set(s.cycle_index[in_phase & s.analysed])
        assert cycles == set(range(phase.preconditioning_cycles,
                                   phase.preconditioning_cycles + phase.cycles))
        assert not (s.analysed & (s.cycle_index < phase.preconditioning_cycles)
                    & in_phase).any()


def test_phase_duration_follows_the_slowest_axis():
    w = every_waveform()
    smooth, linear, dwell = w.phases
    assert smooth.period == 2.0 and smooth.motion_end - smooth.motion_start == 6.0
    assert linear.period == 4.0 and linear.motion_end - linear.motion_start == 4.0
    assert dwell.period == 2.0 and dwell.motion_end - dwell.motion_start == 4.0  # 1 + 1
    assert w.duration == pytest.approx(1.5 + 0.5 + 6.0 + 4.0 + 0.25 + 4.0)


def test_events_follow_the_timeline_and_use_trial_event_ids():
    msg = (REPO / 'ros_ws/src/hexabio_msgs/msg/TrialEvent.msg').read_text()
    ids = {n: int(v) for n, v in re.findall(r'^uint8 (EVENT_\w+)=(\d+)', msg, re.M)}
    assert ids == {n: getattr(timeline, n) for n in ids}
    w = every_waveform()
    events = w.events()
    assert events[0][:2] == (0.0, EVENT_TRIAL_START)
    assert events[-1][:2] == (w.duration, EVENT_TRIAL_END)
    assert [e.t for e in events] == sorted(e.t for e in events)
    for ph in w.phases:
        mine = [e for e in events if e.phase == ph.name]
        assert (mine[0].event, mine[0].t) == (EVENT_PHASE_START, ph.start)
        assert (mine[-1].event, mine[-1].t) == (EVENT_PHASE_END, ph.end)
        cycles = [e for e in mine if e.event == EVENT_CYCLE_START]
        assert [e.cycle for e in cycles] == list(range(ph.preconditioning_cycles + ph.cycles))
        for e in cycles:  # each cycle event is where the sampler starts that cycle
            assert w.sample([e.t]).cycle_index[0] == e.cycle
            assert w.sample([e.t]).analysed[0] == (e.message == 'analysed')


def _mutated(mutate):
    data = copy.deepcopy(EVERY_WAVEFORM)
    mutate(data)
    return data


def _axis(phase, axis):
    return lambda d: d['phases'][phase]['axes'][axis]


MALFORMED = [  # (mutation, field path, words of the message)
    (lambda d: _axis(0, 'x')(d).pop('frequency'), 'phases.0.axes.x.frequency',
     'Field required'),
    (lambda d: d.pop('move_time'), 'move_time', 'Field required'),
    (lambda d: _axis(0, 'ry')(d).update(amplitude=float('nan')), 'phases.0.axes.ry.amplitude',
     'finite'),
    (lambda d: _axis(1, 'z')(d).update(waveform='square'), 'phases.1.axes.z.waveform',
     "unknown waveform 'square'"),
    (lambda d: d['phases'][1]['axes'].update(pitch={'waveform': 'hold', 'duration': 1}),
     'phases.1.axes.pitch', 'unknown axis'),
    (lambda d: _axis(0, 'ry')(d).update(frequency=-1.0), 'phases.0.axes.ry.frequency',
     'Input should be greater than 0'),
    (lambda d: _axis(0, 'x')(d).update(amplitude=0.06), 'phases.0.axes.x.amplitude',
     'beyond the limit'),
    (lambda d: _axis(0, 'ry')(d).update(amplitude=0.6), 'phases.0.axes.ry.amplitude',
     'beyond the limit'),
    (lambda d: d['phases'][2].update(axes={}), 'phases.2.axes', 'at least one axis'),
    (lambda d: d['phases'][0].update(cycles=0), 'phases.0.cycles', 'greater than or equal'),
    (lambda d: d.update(start_pose=[0.0] * 5), 'start_pose', 'at least 6'),
    (lambda d: d.update(start_pose=[0.049, 0, 0, 0, 0, 0]), 'phases.0.axes.x.amplitude',
     'start_pose + waveform'),
    (lambda d: _axis(0, 'ry')(d).update(phase=0.5), 'phases.0.axes.ry.phase', 'step'),
    (lambda d: _axis(2, 'y')(d).update(amplitude=0.001), 'phases.2.axes.y.amplitude', 'step'),
    (lambda d: _axis(0, 'ry')(d).update(frequency=0.8), 'phases.0.axes.ry.frequency', 'step'),
    (lambda d: d['phases'][0].update(repeat=2), 'phases.0.repeat', 'Extra inputs'),
]


@pytest.mark.parametrize('mutate, field, words', MALFORMED,
                         ids=[f'{m[1]}:{m[2]}' for m in MALFORMED])
def test_malformed_protocols_are_refused_naming_the_field(mutate, field, words):
    with pytest.raises(ProtocolError) as info:
        protocol_from_dict(_mutated(mutate), 'test.yaml')
    assert f'  {field}: ' in str(info.value)
    assert words in dict(info.value.fields)[field]


def test_malformed_files_are_refused(tmp_path):
    data = _mutated(lambda d: None)
    text = yaml.safe_dump(data).replace('amplitude: 0.02', 'amplitude: .nan')
    (tmp_path / 'nan.yaml').write_text(text)
    with pytest.raises(ProtocolError, match=r'phases\.0\.axes\.ry\.amplitude: .*finite'):
        load_protocol(tmp_path / 'nan.yaml')
    (tmp_path / 'bad.yaml').write_text('name: [unclosed\n')
    with pytest.raises(ProtocolError, match='not valid YAML'):
        load_protocol(tmp_path / 'bad.yaml')
    with pytest.raises(ProtocolError, match='cannot read'):
        load_protocol(tmp_path / 'missing.yaml')
    with pytest.raises(ProtocolError, match='available: .*demo'):
        protocol_path('no_such_protocol')


def test_limits_are_parameters_of_validation():
    big = _mutated(lambda d: _axis(0, 'x')(d).update(amplitude=0.06))
    with pytest.raises(ProtocolError):
        protocol_from_dict(copy.deepcopy(big))
    p = protocol_from_dict(big, limits=ProtocolLimits.uniform(0.1, 0.5))
    assert p.sample([p.phases[0].motion_start + 1.0]).offset[0, 0] == pytest.approx(0.061)
    stepped = _mutated(lambda d: _axis(2, 'y')(d).update(amplitude=0.001))
    p = protocol_from_dict(stepped, limits=ProtocolLimits.uniform(0.05, 0.5, step=0.002))
    assert p.setpoint(p.phases[2].motion_start)[0][1] == 0.001
    with pytest.raises(ProtocolError, match='beyond the limit'):
        protocol_from_dict(copy.deepcopy(EVERY_WAVEFORM),
                           limits=ProtocolLimits.uniform(0.0015, 0.5))
