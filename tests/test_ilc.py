"""Iterative learning control (hexabio_control.ilc) closed in-process around simulated inner
loops (a first-order lag at 1 kHz, continuous across cycles): convergence to the known
plant-inverse correction, limits, the noise floor, the divergence guard, unlearned DOFs,
input refusals, irregular sample times, non-periodic cycles and the Q-filter's band."""
import json
import math
import re

import numpy as np
from pydantic import ValidationError
import pytest

from hexabio_control.ilc import CycleResult, ILCParams, IterativeLearning

X, Y, Z, RX, RY, RZ = range(6)
T = 2.0                 # s, the cycle (a gait-like stance phase)
DT = 1e-3               # s, the inner loop's rate (1 kHz)
TAU = 0.2               # s, the inner loop's time constant
W = 2 * math.pi / T     # rad/s, the fundamental
AMPLITUDE = np.array([0.0, 0.0, 100.0, 0.0, 2.0, 0.0])   # N, N*m: z and ry loaded
LIMITS = np.array([400.0, 400.0, 2000.0, 15.0, 15.0, 15.0])
UNITS = ('N', 'N', 'N', 'N*m', 'N*m', 'N*m')
# the tuned learning of the lag: lead ~ 0.75 tau (the lag's phase delay in the band),
# Q above the waveform's second harmonic (1 Hz), where the lag's phase is still known
TUNED = dict(gain=0.5, lead=0.15, q_cutoff=5.0)


def shape(t):
    """A two-peak gait-like waveform, 0 at rest at t = 0 (dimensionless)."""
    return (1.0 - np.cos(W * t)) + 0.8 * (1.0 - np.cos(2 * W * t))


def shape_rate(t):
    """d shape / dt (1/s)."""
    return W * np.sin(W * t) + 1.6 * W * np.sin(2 * W * t)


def shape_accel(t):
    """d^2 shape / dt^2 (1/s^2)."""
    return W ** 2 * np.cos(W * t) + 3.2 * W ** 2 * np.cos(2 * W * t)


def target(t, amplitude=AMPLITUDE):
    return shape(np.asarray(t))[:, None] * amplitude


def u_star(t, amplitude=AMPLITUDE):
    """The lag's plant-inverse correction: r_in* = r + tau dr/dt, so u* = tau dr/dt."""
    return TAU * shape_rate(np.asarray(t))[:, None] * amplitude


class Lag:
    """The inner loop: a first-order lag y' = (r_in - y) / tau per DOF (exact for a r_in held
    over each step), continuous across cycles; ``sign`` -1 inverts the correction's path
    (a sign error), ``delay`` (s) delays its input, ``noise`` (1 sigma, the caller's units)
    is added to the measurement (seeded)."""

    def __init__(self, sign=1.0, delay=0.0, noise=0.0, seed=0):
        self.y = np.zeros(6)
        self.sign, self.noise = sign, noise
        self.buffer = [np.zeros(6)] * int(round(delay / DT))
        self.rng = np.random.default_rng(seed)

    def cycle(self, t, r, u):
        """Measured (N, 6) over a cycle's phase times t (N,) for the target r and the
        correction u."""
        steps = np.diff(np.append(t, T))
        ys = np.empty_like(r)
        for i, step in enumerate(steps):
            ys[i] = self.y
            self.buffer.append(r[i] + self.sign * u[i])
            x = self.buffer.pop(0)
            a = math.exp(-step / TAU)
            self.y = a * self.y + (1.0 - a) * x
        return ys + self.noise * self.rng.standard_normal(ys.shape)


def run(ilc, plant, cycles, times=None, amplitude=AMPLITUDE, use_correction=True):
    """Runs ``cycles`` cycles: the plant is given r + the ILC's correction (with the target, so
    that r + u is within the limits at every sample) and the ILC learns from each."""
    results, corrections = [], []
    for k in range(cycles):
        t = times(k) if callable(times) else np.arange(int(round(T / DT))) * DT
        r = target(t, amplitude)
        u = ilc.correction(t, r) if use_correction else np.zeros_like(r)
        corrections.append((t, r, u))
        results.append(ilc.end_cycle(t, r, plant.cycle(t, r, u)))
    return results, corrections


def rel_rms(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


# --- 1. convergence to the known result ---------------------------------------------------

def test_baseline_error_is_constant_without_learning():
    ilc = IterativeLearning(ILCParams(**TUNED), ['z', 'ry'], T, LIMITS, UNITS)
    run(ilc, Lag(), 6, use_correction=False)
    h = np.array(ilc.history)
    assert h[0, Z] > 20.0          # N: the lag's tracking error is large
    # constant once the lag's start from rest (cycle 0: 4 % more) has passed
    np.testing.assert_allclose(h[1:, [Z, RY]] / h[1, [Z, RY]], 1.0, rtol=1e-4)
    np.testing.assert_allclose(h[0, [Z, RY]], h[1, [Z, RY]], rtol=0.05)


def test_converges_to_the_plant_inverse_correction():
    ilc = IterativeLearning(ILCParams(**TUNED), ['z', 'ry'], T, LIMITS, UNITS)
    results, _ = run(ilc, Lag(), 10)
    h = np.array(ilc.history)
    baseline = h[0]
    for d in (Z, RY):
        assert h[0, d] / h[:, d].min() >= 5.0, h[:, d]
        # monotone: every cycle below the one before
        assert np.all(np.diff(h[:, d]) < 0.0), h[:, d]
    # the ratio is the same for the two DOFs (unit free, the same lag)
    assert h[-1, Z] / baseline[Z] == pytest.approx(h[-1, RY] / baseline[RY], rel=1e-6)
    assert all(r.learned for r in results) and ilc.learning and ilc.stop_reason is None
    assert [r.cycle for r in results] == list(range(10))
    # the converged correction is tau dr/dt
    g = ilc.grid
    u = ilc.correction(g)
    for d in (Z, RY):
        assert rel_rms(u[:, d], u_star(g)[:, d]) < 0.10
        assert np.corrcoef(u[:, d], u_star(g)[:, d])[0, 1] > 0.99
    # and its rate tau d^2r/dt^2
    rate = ilc.correction_rate(g)
    assert rel_rms(rate[:, Z], TAU * shape_accel(g) * AMPLITUDE[Z]) < 0.15
    assert ilc.best_cycle == 9
    s = ilc.summary()
    json.dumps(s, allow_nan=False)
    assert s['learned_dofs'] == ['z', 'ry'] and s['cycles'] == 10
    assert s['ratio_first_last']['z'] == pytest.approx(h[0, Z] / h[-1, Z])
    assert s['rms']['ry'] == pytest.approx(list(h[:, RY]))


def test_a_vectorised_correction_matches_the_scalar_one():
    ilc = IterativeLearning(ILCParams(**TUNED), ['z'], T, LIMITS)
    run(ilc, Lag(), 3)
    t = np.array([0.0, 0.0123, 0.5, 1.9999, 2.3])   # 2.3: the next period wraps to 0.3
    u = ilc.correction(t)
    assert u.shape == (5, 6)
    for i, ti in enumerate(t):
        assert ilc.correction(ti).shape == (6,)
        np.testing.assert_array_equal(ilc.correction(ti), u[i])
    np.testing.assert_allclose(u[4], ilc.correction(0.3), atol=1e-12)


# --- 2. limits ------------------------------------------------------------------------------

def test_a_limit_clips_the_correction_and_learning_stops():
    g = np.linspace(0.0, T, 20001)
    r_peak = shape(g).max() * AMPLITUDE[Z]
    needed = (target(g) + u_star(g))[:, Z].max()
    limits = LIMITS.copy()
    limits[Z] = r_peak + 0.5 * (needed - r_peak)    # N: the target fits, r + u* does not
    ilc = IterativeLearning(ILCParams(**TUNED), ['z'], T, limits, UNITS)
    results, corrections = run(ilc, Lag(), 25)
    assert sum(r.clipped for r in results) > 0
    for t, r, u in corrections:          # every correction handed to the loop
        assert np.all(np.abs(r + u)[:, Z] <= limits[Z] * (1 + 1e-12))
    on_grid = ilc.correction(ilc.grid)[:, Z] + shape(ilc.grid) * AMPLITUDE[Z]
    assert np.all(np.abs(on_grid) <= limits[Z] * (1 + 1e-12))
    assert on_grid.max() == pytest.approx(limits[Z])     # it is held at the limit
    assert not ilc.learning
    assert ilc.stop_reason.startswith('the RMS error stopped falling')
    # the clip holds the error above what the unclipped learning reaches (test 1: < 3 N)
    assert min(h[Z] for h in ilc.history) > 3.0
    stop = next(r for r in results if r.stopped)
    assert all(not r.learned for r in results[stop.cycle:])
    assert all(r.learned for r in results[:stop.cycle])


# --- 3. the noise floor ---------------------------------------------------------------------

def test_learning_stops_at_the_noise_floor():
    sigma = 10.0                                 # N, 1 sigma at 1 kHz
    ilc = IterativeLearning(ILCParams(**TUNED), ['z'], T, LIMITS, UNITS)
    results, _ = run(ilc, Lag(noise=sigma, seed=1), 30)
    # the floor: the noise's RMS on the grid (10 samples a cell: sigma / sqrt(10))
    floor = sigma / math.sqrt(10.0)
    h = np.array([r.rms[Z] for r in results])
    assert not ilc.learning
    stop = next(r for r in results if r.stopped).cycle
    assert h[:stop + 1].min() < 1.1 * floor                 # it reached the floor ...
    reached = int(np.argmax(h < 1.25 * floor))
    assert stop - reached <= 4, (h, stop)                   # ... and stopped soon after
    assert stop >= ilc.params.patience
    m = re.fullmatch(r'the RMS error stopped falling: cycle (\d+) z ([\d.]+) N against '
                     r'z ([\d.]+) N best \(cycle (\d+)\): .*', ilc.stop_reason)
    assert m, ilc.stop_reason
    assert int(m[1]) == stop
    assert float(m[2]) == pytest.approx(h[stop], rel=5e-3)
    assert float(m[3]) == pytest.approx(h[int(m[4])], rel=5e-3)
    # frozen: the correction no longer changes, but the cycles are still recorded
    u = ilc.correction(ilc.grid)
    assert len(ilc.history) == 30
    assert [r.learned for r in results[stop:]] == [False] * (30 - stop)
    np.testing.assert_array_equal(ilc.correction(ilc.grid), u)


# --- 4. the divergence guard ----------------------------------------------------------------

@pytest.mark.parametrize('plant', [dict(sign=-1.0), dict(delay=0.6)], ids=['sign', 'delay'])
def test_a_diverging_learning_reverts_to_the_best_and_stops(plant):
    # patience 4: the guard, not the stall (2 cycles without improvement), stops it
    ilc = IterativeLearning(ILCParams(gain=0.5, patience=4), ['z'], T, LIMITS, UNITS)
    results, corrections = run(ilc, Lag(**plant), 12)
    assert not ilc.learning
    assert ilc.stop_reason.startswith('the RMS error grew: cycle ')
    stop = next(r for r in results if r.stopped)
    best = ilc.best_cycle
    h = np.array([r.rms[Z] for r in results])
    assert h[stop.cycle] > 1.5 * h[best]
    assert f'best (cycle {best})' in ilc.stop_reason
    assert f'z {h[stop.cycle]:.3g} N' in ilc.stop_reason
    # reverted to the correction of the best cycle (here the baseline: none)
    _, _, u_best = corrections[best]
    np.testing.assert_allclose(ilc.correction(np.arange(2000) * DT), u_best, atol=1e-9)
    # and the error returns to the best's (or below: cycle 0 started the loop from rest)
    assert h[-1] <= 1.05 * h[best]
    assert h[-1] < 0.75 * h[stop.cycle]


# --- 5. unlearned DOFs and refusals ---------------------------------------------------------

def test_unlearned_dofs_stay_exactly_zero():
    amplitude = np.array([50.0, 0.0, 100.0, 1.0, 2.0, 0.5])   # errors on every DOF
    ilc = IterativeLearning(ILCParams(**TUNED), [False, False, True, False, True, False], T,
                            LIMITS)
    run(ilc, Lag(), 5, amplitude=amplitude)
    t = np.linspace(0.0, T, 777, endpoint=False)
    for values in (ilc.correction(t), ilc.correction_rate(t),
                   ilc.correction(t, target(t, amplitude) * 100.0)):   # beyond the limits
        assert np.all(values[:, [X, Y, RX, RZ]] == 0.0)
        assert np.any(values[:, Z] != 0.0)
    h = np.array(ilc.history)
    assert h[1, X] > 10.0 and h[-1, X] == pytest.approx(h[1, X], rel=1e-4)   # not learned
    assert h[-1, Z] < 0.5 * h[0, Z]
    assert list(ilc.summary()['rms']) == ['z', 'ry']


def good_cycle(n=200):
    t = np.arange(n) * T / n
    r = target(t)
    return t, r, 0.9 * r


@pytest.mark.parametrize('field, edit', [
    ('measured', lambda t, r, y: (t, r, np.where(np.arange(6) == Z, np.nan, y))),
    ('target', lambda t, r, y: (t, np.full_like(r, np.inf), y)),
    ('t_phase', lambda t, r, y: (np.where(t > 1.0, np.nan, t), r, y)),
    ('t_phase', lambda t, r, y: (t[::-1], r, y)),                     # not increasing
    ('t_phase', lambda t, r, y: (t + 0.5, r, y)),                     # beyond the period
    ('t_phase', lambda t, r, y: (t[:9], r[:9], y[:9])),               # 9 < min_samples
    ('t_phase', lambda t, r, y: (t[t < 1.5], r[t < 1.5], y[t < 1.5])),   # a 0.5 s gap
    ('measured', lambda t, r, y: (t, r, y[:, :5])),
])
def test_a_bad_cycle_is_refused_naming_the_field(field, edit):
    ilc = IterativeLearning(ILCParams(), ['z'], T, LIMITS)
    with pytest.raises(ValueError, match=f'^{field}: '):
        ilc.end_cycle(*edit(*good_cycle()))
    assert ilc.history == [] and ilc.learning
    ilc.end_cycle(*good_cycle())            # the good one is taken
    assert len(ilc.history) == 1


@pytest.mark.parametrize('kwargs, field', [
    (dict(gain=0.0), 'gain'), (dict(gain=1.5), 'gain'), (dict(gain=[0.5] * 5), 'gain'),
    (dict(gain=[0.5, 0.5, 0.0, 0.5, 0.5, 0.5]), 'gain'), (dict(q_cutoff=0.0), 'q_cutoff'),
    (dict(q_cutoff=float('nan')), 'q_cutoff'), (dict(lead=-0.1), 'lead'),
    (dict(min_improvement=1.0), 'min_improvement'), (dict(patience=0), 'patience'),
    (dict(divergence_factor=1.0), 'divergence_factor'), (dict(max_cycles=1), 'max_cycles'),
    (dict(samples_per_cycle=8), 'samples_per_cycle'), (dict(gian=0.5), 'gian'),
])
def test_bad_parameters_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(ValidationError) as err:
        ILCParams(**kwargs)
    assert field in {str(e['loc'][0]) for e in err.value.errors()}


def test_bad_set_up_is_refused_naming_the_field():
    with pytest.raises(ValueError, match=r'^q_cutoff: 60 Hz must be below .* 50 Hz'):
        IterativeLearning(ILCParams(q_cutoff=60.0), ['z'], T, LIMITS)   # 200 / (2 * 2 s)
    IterativeLearning(ILCParams(q_cutoff=49.0), ['z'], T, LIMITS)
    with pytest.raises(ValueError, match='^lead: '):
        IterativeLearning(ILCParams(lead=2.0), ['z'], T, LIMITS)
    with pytest.raises(ValueError, match='^limits: '):
        IterativeLearning(ILCParams(), ['z'], T, np.where(np.arange(6) == Z, np.nan, LIMITS))
    with pytest.raises(ValueError, match='^limits: '):
        IterativeLearning(ILCParams(), ['z'], T, np.zeros(6))
    with pytest.raises(ValueError, match='^period: '):
        IterativeLearning(ILCParams(), ['z'], 0.0, LIMITS)
    with pytest.raises(ValueError, match='^dofs_mask: .*zz'):
        IterativeLearning(ILCParams(), ['zz'], T, LIMITS)
    with pytest.raises(ValueError, match='^dofs_mask: '):
        IterativeLearning(ILCParams(), [1, 0, 1], T, LIMITS)
    ilc = IterativeLearning(ILCParams(), ['z'], T, LIMITS)
    with pytest.raises(ValueError, match='^t_phase: '):
        ilc.correction(np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match='^target: '):
        ilc.correction(0.1, np.zeros(5))


# --- 6. irregular sample times --------------------------------------------------------------

def test_jittered_sparse_sample_times_still_converge():
    rng = np.random.default_rng(7)

    def times(k):
        t = (np.arange(2000) + rng.uniform(-0.45, 0.45, 2000)) * DT
        t = t[(t >= 0.0) & (rng.uniform(size=2000) > 0.3)]   # 30 % dropped
        return t

    ilc = IterativeLearning(ILCParams(**TUNED), ['z', 'ry'], T, LIMITS, UNITS)
    results, _ = run(ilc, Lag(), 10, times=times)
    h = np.array(ilc.history)
    assert h[0, Z] / h[:, Z].min() >= 5.0
    g = ilc.grid
    assert rel_rms(ilc.correction(g)[:, Z], u_star(g)[:, Z]) < 0.10

    # a coarse, irregular cycle (40 samples) still learns
    ilc = IterativeLearning(ILCParams(**TUNED), ['z'], T, LIMITS, UNITS)
    run(ilc, Lag(), 10, times=lambda k: (np.arange(40) + 0.5 + rng.uniform(-0.4, 0.4, 40))
        * T / 40)
    h = np.array(ilc.history)
    assert h[0, Z] / h[:, Z].min() >= 3.0


@pytest.mark.parametrize('periodic', [True, False])
def test_sparse_irregular_samples_are_resampled_without_lag(periodic):
    rng = np.random.default_rng(3)
    n = 40
    t = (np.arange(n) + 0.5 + rng.uniform(-0.4, 0.4, n)) * T / n       # 20-80 ms apart
    e = np.sin(W * t)
    ilc = IterativeLearning(ILCParams(gain=1.0, periodic=periodic), ['z'], T, LIMITS)
    r = np.zeros((n, 6))
    y = r.copy()
    y[:, Z] = -e
    ilc.end_cycle(t, r, y)
    g = ilc.grid
    inner = (g > 0.1) & (g < T - 0.1)      # clamped ends: held beyond the first/last sample
    assert rel_rms(ilc.correction(g)[inner, Z], np.sin(W * g[inner])) < 0.02
    # the RMS of sin over the cycle, from 40 samples
    assert ilc.history[0][Z] == pytest.approx(math.sqrt(0.5), rel=0.01)


# --- the Q-filter, non-periodic cycles, max_cycles -------------------------------------------

@pytest.mark.parametrize('periodic', [True, False])
def test_q_passes_the_band_in_phase_and_removes_what_is_beyond(periodic):
    params = ILCParams(gain=0.5, q_cutoff=2.0, periodic=periodic)
    n = 4000
    t = np.linspace(0.0, T, n, endpoint=not periodic)
    window = np.sin(math.pi * t / T) ** 2 if not periodic else 1.0   # at rest at the ends
    for f, expected in ((0.5, 0.5), (20.0, 0.0)):
        e = np.sin(2 * math.pi * f * t) * window
        if f < 1.0 and not periodic:
            e = 1.0 - np.cos(2 * math.pi * f * t)     # from rest to rest, 0.5 Hz only
        ilc = IterativeLearning(params, ['z'], T, LIMITS)
        r = np.zeros((n, 6))
        y = r.copy()
        y[:, Z] = -e
        ilc.end_cycle(t, r, y)
        u = ilc.correction(t)[:, Z]
        if expected:      # 0.5 Hz: |Q|^2 = 1 / (1 + 0.25^4), no phase
            assert rel_rms(u, expected * e) < 0.01
        else:             # 20 Hz: |Q|^2 = 1e-4
            assert np.sqrt(np.mean(u ** 2)) < 1e-3


def test_a_non_periodic_cycle_from_rest_to_rest_learns():
    """A cycle that starts and ends at rest, the loop at rest in between (reset): the lead
    clamps at the end, Q pads oddly."""
    amplitude = AMPLITUDE.copy()

    def rest_target(t):
        return ((1.0 - np.cos(W * t)) ** 2)[:, None] * amplitude / 4.0

    params = ILCParams(gain=0.5, lead=0.15, q_cutoff=5.0, periodic=False)
    ilc = IterativeLearning(params, ['z'], T, LIMITS, UNITS)
    t = np.linspace(0.0, T, 2001)
    for k in range(10):
        r = rest_target(t)
        u = ilc.correction(t, r)
        ilc.end_cycle(t, r, Lag().cycle(t, r, u))     # the loop at rest at the start
    h = np.array(ilc.history)
    assert h[0, Z] / h[:, Z].min() >= 5.0
    g = ilc.grid
    assert g[-1] == pytest.approx(T)
    expected = TAU * (2.0 * (1.0 - np.cos(W * g)) * W * np.sin(W * g)) * amplitude[Z] / 4.0
    assert rel_rms(ilc.correction(g)[:, Z], expected) < 0.15
    with pytest.raises(ValueError, match='^t_phase: '):
        ilc.correction(T + 0.1)


def test_max_cycles_freezes_at_the_best():
    ilc = IterativeLearning(ILCParams(**TUNED, max_cycles=4), ['z'], T, LIMITS, UNITS)
    results, _ = run(ilc, Lag(), 6)
    assert [r.learned for r in results] == [True, True, True, False, False, False]
    assert isinstance(results[3], CycleResult) and results[3].stopped
    assert ilc.stop_reason.startswith('max_cycles = 4 cycles observed (cycle 3 z ')
    assert ilc.best_cycle == 3
    h = [r.rms[Z] for r in results]
    assert h[4] == pytest.approx(h[3], rel=0.02)    # the best cycle's correction, again
