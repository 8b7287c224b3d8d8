"""Iterative learning control (ILC) of repeated cycles: the pure core (no rclpy).

A trial repeats a cycle (the stance phase of gait, a flexion-extension cycle): per DOF
[x, y, z, rx, ry, rz] a load (N, N*m) or motion (m, rad) target r(t), t in [0, T) the phase
time (s). An inner closed loop (the velocity-based load controller of
hexabio_control.joint_load, or a position loop) tracks its input but lags it: the same error
comes back every cycle. ILC adjusts the inner loop's *reference*: during cycle k the loop is
given r(t) + u_k(t), and after the cycle the correction learns from that cycle's error
e_k(t) = r(t) - y_k(t) (y the measured load or motion):

    u_{k+1}(t) = Q[ u_k(t) + L e_k(t + lead) ]

then clipped so that r + u_{k+1} stays within the trial's limits. Cycle 0 is the baseline
(u_0 = 0); the correction the caller reads during cycle k + 1 is u_{k+1}.

Convergence. With P the inner loop's response (y = P (r + u)) the correction's error
u_k - u*, u* = (1 - P) r / P the plant-inverse correction, evolves as
u_{k+1} - u* ~ Q (1 - L e^{j w lead} P) (u_k - u*): the learning converges monotonically
when |Q (1 - L e^{j w lead} P)| < 1 at every frequency w. Well inside the loop's bandwidth
P ~ 1 and the factor is 1 - L; the lead cancels the loop's phase lag (its delay, ~ the time
constant of a first-order lag), so that |1 - L e^{j w lead} P| < 1 holds to higher
frequencies. Beyond the loop's bandwidth P's phase is not known well (the specimen's
stiffness changes it; a delay turns it without bound), and 1 - L P may exceed 1 there:
Q removes those frequencies from the learning.

Q is a 2nd-order Butterworth low-pass (scipy.signal.butter) at ``q_cutoff`` Hz, run
forward and backward (scipy.signal.filtfilt): zero phase, so the learned correction does
not lag the cycle (a causal filter's lag would itself be a delay in the learning loop); its
magnitude |H|^2 = 1 / (1 + (f / q_cutoff)^4). The price: at frequency f the learning
converges to (1 - |Q|) / (1 - |Q| + |Q L P|) short of u* (at f = q_cutoff / 2, with
L |P| = 0.3, ~17 %): learning is exact only well below the cut-off, so the cut-off is set
above the cycle's main harmonics and below the frequency where the loop's phase is lost.

Cycles are resampled on a fixed grid of ``samples_per_cycle`` phase times; the caller gives
a finished cycle's (phase times, targets, measured) at any rate, irregular times allowed.
A grid value is the mean over its grid cell of the samples' linear interpolant (for sparse
samples the interpolation itself; for dense ones a box average, so that the load cell's
noise above the grid's Nyquist frequency is averaged, not aliased into the learning). The
correction for any phase time of the next cycle is interpolated linearly on the grid.

Periodic or not (``periodic``). A periodic cycle (the end joins the start: continuous
cycling) wraps around: the lead reads the error of the next cycle's start near the end,
and Q filters the cycle's periodic extension. A non-periodic cycle (one that starts and
ends at rest, with rest between cycles) clamps: the lead holds the error's final value
beyond the end (the cycle ends at rest, so its error there is steady) and Q pads with
``padtype='odd'`` (a point reflection about the end value: the padded signal continues
the correction's value and slope, so the filter sees no step or kink at the ends and the
end values are kept; ``'even'`` would force a zero end slope, a correction that is rising
at the start -- a lag's u* = tau dr/dt -- would be bent flat there).

Stopping. Each cycle's RMS error per DOF (on the grid) is kept in ``history``; a cycle's
score is the RMS over the learned DOFs of their RMS errors relative to cycle 0's (unit
free). Learning stops (the correction freezes at the best cycle's, ``learning`` false,
``stop_reason`` says why with the cycle and the figures) when
- the score has not fallen ``min_improvement`` below the best cycle's for ``patience``
  cycles (the error stopped falling: a noise floor, or a limit the correction is held by);
- the score grew above ``divergence_factor`` times the best's (the learning amplifies the
  error: a sign error, a delay beyond the lead): the correction reverts to the best
  cycle's at once;
- ``max_cycles`` cycles have been observed.
The frozen correction is always one that was measured (the best cycle's), never an
untested update.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Annotated, Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt
from pydantic import Field, ValidationError
from scipy import signal

from hexabio_control.protocol.spec import AXES, validation_fields
from hexabio_core.schema import read_yaml, StrictModel

Gain = Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=1.0)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0.0)]


class ILCParams(StrictModel):
    """ILC parameters (SI; per-DOF lists in [x, y, z, rx, ry, rz] order).

    Defaults (project choices):
    - samples_per_cycle 200: 10 ms on a 2 s gait cycle, a Nyquist frequency (50 Hz) far above
      the learning band, and a grid cheap to filter once a cycle;
    - gain 0.5: half the error a cycle. L = 1 converges fastest where P ~ 1 but hands each
      cycle's measurement noise to the correction in full; with L the correction keeps a
      noise variance ~ L / (2 - L) of the measurement noise's (1/3 at 0.5, 1 at 1; Q cuts
      it further), and 0.5 keeps |1 - L P| < 1 for a loop whose gain is up to 4x off;
    - lead 0 s: no assumption about the inner loop. A lag-type loop (a first-order lag, a
      velocity integrator loop) converges without lead (|1 - L P| < 1 for a positive-real
      P); set the lead to the loop's delay (~ its time constant) for faster learning. A
      lead larger than the delay hurts as much as a lag;
    - q_cutoff 2 Hz: above the main harmonics of gait-like cycles (0.5-1 Hz at T = 1-2 s)
      and below where the load loop's phase is lost (its ~4 Hz crossover and the
      specimen's stiffness changes). A safe start, not the most exact: Q's bias at 1 Hz
      (|Q|^2 = 0.94) leaves ~13 % of u* unlearned on a 0.2 s lag (tests/test_ilc.py);
      raise it where the loop's phase is known further up (5 Hz: 2 %);
    - min_improvement 0.05, patience 2: cycle-to-cycle scatter of a noisy RMS error is a few
      % at the noise floor; a single noisy cycle does not stop the learning;
    - divergence_factor 1.5: scatter is a few %, a 50 % growth over the best is the learning
      amplifying the error (converging learning never grows the error by that much).

    Attributes
    ----------
    samples_per_cycle : int
        Grid samples per cycle (>= 16).
    gain : float or list of 6 float
        Learning gain L (dimensionless, of the error per cycle), in (0, 1]: one for all
        DOFs, or per DOF.
    lead : float
        The error advance, s (>= 0, shorter than the period).
    q_cutoff : float
        The Q-filter's cut-off, Hz (below the grid's Nyquist frequency).
    periodic : bool
        The cycle wraps around (else: clamped ends).
    min_improvement : float
        In (0, 1): the score must fall this fraction below the best cycle's.
    patience : int
        Cycles without improvement before learning stops (>= 1).
    divergence_factor : float
        A score above this times the best's stops the learning (> 1).
    max_cycles : int or None
        Cycles observed before learning stops (>= 2; None: no limit).
    dofs : list of str or None
        The DOFs that learn when a load protocol's cycles are learned
        (joint_load.CycleLearning), by the protocol's DOF names (x..rz, or a JCS protocol's:
        distraction, ...); None: every LOAD DOF.
    min_samples : int
        A cycle's fewest samples (>= 2).
    max_gap : float
        The longest gap between a cycle's samples (and to its ends), as a fraction of the
        period, in (0, 1]: across a longer gap the interpolant would cut off a feature of
        the waveform and the ILC would learn a wrong correction.
    """

    samples_per_cycle: Annotated[int, Field(strict=True, ge=16)] = 200  # grid samples/cycle
    # learning gain L (dimensionless, of the error per cycle): one for all DOFs, or per DOF
    gain: Union[Gain, Annotated[list[Gain], Field(min_length=6, max_length=6)]] = 0.5
    lead: Annotated[float, Field(allow_inf_nan=False, ge=0.0)] = 0.0  # s, the error advance
    q_cutoff: Positive = 2.0                   # Hz, the Q-filter's cut-off (below Nyquist)
    periodic: bool = True                      # the cycle wraps around (else: clamped ends)
    min_improvement: Annotated[float, Field(allow_inf_nan=False, gt=0.0, lt=1.0)] = 0.05
    patience: Annotated[int, Field(strict=True, ge=1)] = 2        # cycles without improvement
    divergence_factor: Annotated[float, Field(allow_inf_nan=False, gt=1.0)] = 1.5  # x best
    max_cycles: Optional[Annotated[int, Field(strict=True, ge=2)]] = None  # cycles observed
    # the DOFs that learn when a load protocol's cycles are learned (joint_load.CycleLearning),
    # by the protocol's DOF names (x..rz, or a JCS protocol's: distraction, ...); None: every
    # LOAD DOF
    dofs: Optional[list[str]] = None
    min_samples: Annotated[int, Field(strict=True, ge=2)] = 10    # a cycle's fewest samples
    # the longest gap between a cycle's samples (and to its ends), as a fraction of the
    # period: across a longer gap the interpolant would cut off a feature of the waveform
    # (a gait's load peaks are ~0.1-0.2 T wide) and the ILC would learn a wrong correction
    max_gap: Annotated[float, Field(allow_inf_nan=False, gt=0.0, le=1.0)] = 0.1


@dataclass(frozen=True)
class CycleResult:
    """One finished cycle, as end_cycle judged it.

    Attributes
    ----------
    cycle : int
        The cycle's index (0: the baseline, without correction).
    rms : (6,) ndarray
        RMS error per DOF (N, N*m or m, rad: the caller's units).
    score : float
        RMS over the learned DOFs of rms / cycle 0's rms (1).
    learned : bool
        The correction was updated from this cycle.
    clipped : int
        Grid samples x DOFs the limits clipped in this update.
    stopped : bool
        Learning stopped at this cycle (see stop_reason).
    """

    cycle: int            # the cycle's index (0: the baseline, without correction)
    rms: np.ndarray       # (6,) RMS error per DOF (N, N*m or m, rad: the caller's units)
    score: float          # RMS over the learned DOFs of rms / cycle 0's rms (1)
    learned: bool         # the correction was updated from this cycle
    clipped: int          # grid samples x DOFs the limits clipped in this update
    stopped: bool         # learning stopped at this cycle (see stop_reason)


def _finite(name: str, value: Any, shape: tuple) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ValueError(f'{name}: shape {a.shape}, expected {shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: NaN or inf')
    return a


class IterativeLearning:
    """ILC by reference adjustment over repeated cycles of period ``period`` (s).

    Parameters
    ----------
    params : ILCParams
        The learning's parameters.
    dofs_mask : sequence of 6 bool or of str
        The DOFs that learn, 6 bools or axis names ('z', 'ry'); the others' correction stays
        exactly 0.
    period : float
        The cycle's period, s (> 0).
    limits : (6,) array_like
        The trial's load/motion limits (> 0, the caller's units): |r + u| <= limits
        wherever the correction is asked for.
    units : sequence of 6 str, optional
        Only label the figures of ``stop_reason``.

    Attributes
    ----------
    params : ILCParams
        As given.
    mask : (6,) ndarray of bool
        The DOFs that learn.
    period : float
        s.
    limits : (6,) ndarray
        As given.
    units : tuple of 6 str
        As given ('' each by default).
    step : float
        The grid's spacing, s.
    grid : (samples_per_cycle,) ndarray
        The grid's phase times, s.

    Raises
    ------
    TypeError
        params is not an ILCParams.
    ValueError
        A bad dofs_mask, period, limits or units; q_cutoff not below the grid's Nyquist
        frequency samples_per_cycle / (2 period); a lead not shorter than the period.
    """

    def __init__(self, params: ILCParams, dofs_mask: Sequence, period: float,
                 limits: npt.ArrayLike, units: Optional[Sequence[str]] = None):
        if not isinstance(params, ILCParams):
            raise TypeError('params: expected an ILCParams')
        self.params = params
        self.mask = self._mask(dofs_mask)
        period = float(period)
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f'period: must be finite and > 0 s, got {period}')
        self.period = period
        self.limits = _finite('limits', limits, (6,))
        if np.any(self.limits <= 0.0):
            raise ValueError('limits: must be > 0')
        self.units = tuple(units) if units is not None else ('',) * 6
        if len(self.units) != 6:
            raise ValueError('units: expected 6 strings')
        p = params
        n = p.samples_per_cycle
        self.step = period / n if p.periodic else period / (n - 1)  # s, the grid's spacing
        self.grid = np.arange(n) * self.step                     # s, the grid's phase times
        fs = 1.0 / self.step
        if not p.q_cutoff < 0.5 * fs:
            raise ValueError(f'q_cutoff: {p.q_cutoff:g} Hz must be below the grid\'s Nyquist '
                             f'frequency samples_per_cycle / (2 period) = {0.5 * fs:.4g} Hz')
        if not p.lead < period:
            raise ValueError(f'lead: {p.lead} s must be shorter than the period {period} s')
        self._b, self._a = signal.butter(2, p.q_cutoff, fs=fs)
        # the filter's transient decays with time constant sqrt(2) / (2 pi f_c): 9 of them
        # (1e-4) of padding on each side
        self._pad = int(math.ceil(9.0 * math.sqrt(2.0) / (2.0 * math.pi * p.q_cutoff) * fs))
        self._gain = np.broadcast_to(np.asarray(p.gain, dtype=float), (6,)).copy()
        self._u = np.zeros((n, 6))           # the correction for the next cycle
        self._u_rate = np.zeros((n, 6))
        self._u_best = self._u.copy()
        self._scale = np.ones(6)
        self._history: list[np.ndarray] = []
        self._scores: list[float] = []
        self._clipped: list[int] = []
        self._best: Optional[int] = None
        self._stall = 0
        self._learning = True
        self._stop_reason: Optional[str] = None

    @staticmethod
    def _mask(dofs_mask: Sequence) -> np.ndarray:
        items = list(dofs_mask)
        if items and all(isinstance(d, str) for d in items):
            bad = [d for d in items if d not in AXES]
            if bad:
                raise ValueError(f'dofs_mask: unknown axes {bad}; axes are {", ".join(AXES)}')
            return np.array([a in items for a in AXES])
        if len(items) != 6 or not all(isinstance(d, (bool, np.bool_)) for d in items):
            raise ValueError('dofs_mask: expected 6 bools or a list of axis names')
        return np.array(items, dtype=bool)

    # --- state --------------------------------------------------------------------------

    @property
    def history(self) -> list[np.ndarray]:
        """The RMS error per DOF (6,) of each cycle so far, cycle 0 first."""
        return [h.copy() for h in self._history]

    @property
    def scores(self) -> list[float]:
        """Each cycle's score: RMS over the learned DOFs of rms / cycle 0's rms (1)."""
        return list(self._scores)

    @property
    def best_cycle(self) -> Optional[int]:
        """The cycle with the lowest score (None before the first cycle)."""
        return self._best

    @property
    def learning(self) -> bool:
        """True while end_cycle still updates the correction."""
        return self._learning

    @property
    def stop_reason(self) -> Optional[str]:
        """Why learning stopped (None while it learns)."""
        return self._stop_reason

    @property
    def cycles(self) -> int:
        """The number of cycles ended so far."""
        return len(self._history)

    # --- the correction -----------------------------------------------------------------

    def _phase(self, t_phase: npt.ArrayLike) -> np.ndarray:
        t = np.asarray(t_phase, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError('t_phase: NaN or inf')
        if self.params.periodic:
            return np.mod(t, self.period)
        if np.any(t < 0.0) or np.any(t > self.period * (1.0 + 1e-9)):
            raise ValueError(f't_phase: must lie in [0, {self.period}] s (a non-periodic '
                             f'cycle)')
        return t

    def _interp(self, values: np.ndarray, t_phase: npt.ArrayLike) -> np.ndarray:
        t = self._phase(t_phase)
        period = self.period if self.params.periodic else None
        out = np.stack([np.interp(t, self.grid, values[:, i], period=period)
                        for i in range(6)], axis=-1)
        out[..., ~self.mask] = 0.0
        return out

    def correction(self, t_phase: npt.ArrayLike,
                   target: Optional[npt.ArrayLike] = None) -> np.ndarray:
        """The correction u to add to the target at phase time ``t_phase`` of the next cycle.

        On the grid r + u is within the limits; between grid points the interpolated target
        may differ from the true one, so pass ``target`` to have |target + u| <= limits
        exactly there too (a target beyond a limit gets the correction that brings it back
        to the limit; unlearned DOFs stay 0).

        Parameters
        ----------
        t_phase : float or (N,) array_like
            Phase time(s) of the next cycle, s.
        target : (6,) or (N, 6) array_like, optional
            The target at t_phase, the caller's units.

        Returns
        -------
        (6,) or (N, 6) ndarray
            u, the caller's units.

        Raises
        ------
        ValueError
            A non-finite t_phase or target, a target of another shape than u, or (a
            non-periodic cycle) t_phase outside [0, period].
        """
        u = self._interp(self._u, t_phase)
        if target is not None:
            r = _finite('target', target, u.shape)
            m = self.mask
            u[..., m] = np.clip(u[..., m], -self.limits[m] - r[..., m],
                                self.limits[m] - r[..., m])
        return u

    def correction_rate(self, t_phase: npt.ArrayLike) -> np.ndarray:
        """du/dt at phase time ``t_phase``: the correction's rate.

        For the inner loop's feed-forward.

        Parameters
        ----------
        t_phase : float or (N,) array_like
            Phase time(s) of the next cycle, s.

        Returns
        -------
        (6,) or (N, 6) ndarray
            du/dt, units/s (central differences on the grid, interpolated).

        Raises
        ------
        ValueError
            A non-finite t_phase or (a non-periodic cycle) one outside [0, period].
        """
        return self._interp(self._u_rate, t_phase)

    # --- a finished cycle ---------------------------------------------------------------

    def _resample(self, t: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Cell means on the grid of the samples' linear interpolant (values (N, m))."""
        T, h = self.period, self.step
        if self.params.periodic:
            tt = np.concatenate([t - T, t, t + T])
            vv = np.concatenate([values, values, values])
        else:   # hold the end values to the cycle's ends
            tt, vv = t, values
            if t[0] > 0.0:
                tt, vv = np.concatenate([[0.0], tt]), np.concatenate([vv[:1], vv])
            if t[-1] < T:
                tt, vv = np.concatenate([tt, [T]]), np.concatenate([vv, vv[-1:]])
        dt = np.diff(tt)[:, None]
        F = np.concatenate([np.zeros((1, vv.shape[1])),
                            np.cumsum(0.5 * (vv[1:] + vv[:-1]) * dt, axis=0)])
        edges = (np.arange(self.params.samples_per_cycle + 1) - 0.5) * h
        if not self.params.periodic:
            edges = np.clip(edges, 0.0, T)
        j = np.clip(np.searchsorted(tt, edges, side='right') - 1, 0, len(tt) - 2)
        s = (edges - tt[j])[:, None]
        slope = (vv[j + 1] - vv[j]) / dt[j]
        F_edges = F[j] + s * (vv[j] + 0.5 * slope * s)
        return np.diff(F_edges, axis=0) / np.diff(edges)[:, None]

    def _point(self, t: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The samples' linear interpolant at the grid's points (wrapped or clamped)."""
        period = self.period if self.params.periodic else None
        return np.stack([np.interp(self.grid, t, values[:, i], period=period)
                         for i in range(values.shape[1])], axis=-1)

    def _check_cycle(self, t_phase, target, measured) -> tuple[np.ndarray, ...]:
        t = np.asarray(t_phase, dtype=float)
        if t.ndim != 1:
            raise ValueError(f't_phase: expected a 1-d array of phase times, got shape '
                             f'{t.shape}')
        if len(t) < self.params.min_samples:
            raise ValueError(f't_phase: {len(t)} samples in the cycle, at least '
                             f'min_samples = {self.params.min_samples} needed')
        t = _finite('t_phase', t, t.shape)
        r = _finite('target', target, (len(t), 6))
        y = _finite('measured', measured, (len(t), 6))
        if np.any(np.diff(t) <= 0.0):
            raise ValueError('t_phase: must increase strictly (the samples in time order)')
        T = self.period
        if t[0] < 0.0 or (t[-1] >= T if self.params.periodic else t[-1] > T):
            end = ')' if self.params.periodic else ']'
            raise ValueError(f't_phase: must lie in [0, {T}{end} s, got [{t[0]:.6g}, '
                             f'{t[-1]:.6g}]')
        ends = [t[0] + T] if self.params.periodic else [T]
        gaps = np.diff(np.concatenate([[0.0] if not self.params.periodic else [], t, ends]))
        if gaps.max() > self.params.max_gap * T * (1.0 + 1e-9):
            i = int(np.argmax(gaps))
            raise ValueError(f't_phase: a gap of {gaps.max():.4g} s in the cycle (at sample '
                             f'{i}) is longer than max_gap = {self.params.max_gap} of the '
                             f'period')
        return t, r, y

    def _advance(self, e: np.ndarray) -> np.ndarray:
        """e(t + lead) on the grid: wrapped (periodic) or held at the end (clamped)."""
        lead = self.params.lead
        if lead == 0.0:
            return e
        if self.params.periodic:
            t = self.grid + lead
            period = self.period
        else:
            t = np.minimum(self.grid + lead, self.period)
            period = None
        return np.stack([np.interp(t, self.grid, e[:, i], period=period)
                         for i in range(6)], axis=-1)

    def _q(self, x: np.ndarray) -> np.ndarray:
        """The zero-phase Q-filter along the grid (axis 0)."""
        n = len(x)
        if self.params.periodic:   # the periodic extension: the transient dies in the pad
            idx = np.arange(-self._pad, n + self._pad)
            ext = np.take(x, idx, axis=0, mode='wrap')
            out = signal.filtfilt(self._b, self._a, ext, axis=0, padlen=0)
            return out[self._pad:self._pad + n]
        return signal.filtfilt(self._b, self._a, x, axis=0, padtype='odd',
                               padlen=min(n - 1, self._pad))

    def _rate(self, u: np.ndarray) -> np.ndarray:
        if self.params.periodic:
            return (np.roll(u, -1, axis=0) - np.roll(u, 1, axis=0)) / (2.0 * self.step)
        return np.gradient(u, self.step, axis=0)

    def _set(self, u: np.ndarray) -> None:
        self._u = u
        self._u_rate = self._rate(u)

    def _figures(self, rms: np.ndarray) -> str:
        return ', '.join(f'{AXES[i]} {rms[i]:.3g} {self.units[i]}'.rstrip()
                         for i in np.flatnonzero(self.mask))

    def _stop(self, reason: str) -> None:
        self._learning = False
        self._stop_reason = reason
        self._set(self._u_best.copy())

    def end_cycle(self, t_phase: npt.ArrayLike, target: npt.ArrayLike,
                  measured: npt.ArrayLike) -> CycleResult:
        """Learn from a finished cycle.

        Updates the correction for the next cycle unless learning stopped.

        Parameters
        ----------
        t_phase : (N,) array_like
            The cycle's phase times, s, increasing, in [0, period) (non-periodic:
            [0, period]); N >= min_samples, no gap longer than max_gap of the period.
        target : (N, 6) array_like
            The targets, the caller's units (the target without the correction).
        measured : (N, 6) array_like
            The measured values, the caller's units.

        Returns
        -------
        CycleResult
            The cycle as judged.

        Raises
        ------
        ValueError
            The samples break one of the conditions above, or are not finite.
        """
        t, r, y = self._check_cycle(t_phase, target, measured)
        p = self.params
        grid = self._resample(t, np.concatenate([r, y], axis=1))
        r_grid, y_grid = grid[:, :6], grid[:, 6:]
        e = r_grid - y_grid
        rms = np.sqrt(np.mean(e ** 2, axis=0))
        k = len(self._history)
        m = self.mask
        if k == 0:
            # cycle 0's RMS scales the score (a floor keeps a perfect baseline finite)
            self._scale = np.maximum(rms, 1e-12 * self.limits)
        score = (float(np.sqrt(np.mean((rms[m] / self._scale[m]) ** 2)))
                 if m.any() else 0.0)
        applied = self._u     # the correction in effect during this cycle
        self._history.append(rms)
        self._scores.append(score)
        stopped = False
        if self._learning:
            if k == 0:
                self._best, self._u_best = 0, applied.copy()
            else:
                b = self._best
                best = self._scores[b]
                if score > p.divergence_factor * best:
                    self._stop(f'the RMS error grew: cycle {k} {self._figures(rms)} against '
                               f'{self._figures(self._history[b])} best (cycle {b}), more '
                               f'than divergence_factor = {p.divergence_factor:g} times the '
                               f'best; the correction reverted to cycle {b}\'s')
                    stopped = True
                elif score < best * (1.0 - p.min_improvement):
                    self._best, self._u_best, self._stall = k, applied.copy(), 0
                else:
                    if score < best:
                        self._best, self._u_best = k, applied.copy()
                    self._stall += 1
                    if self._stall >= p.patience:
                        self._stop(f'the RMS error stopped falling: cycle {k} '
                                   f'{self._figures(rms)} against '
                                   f'{self._figures(self._history[b])} best (cycle {b}): less '
                                   f'than min_improvement = {p.min_improvement:.0%} below the '
                                   f'best for {self._stall} cycles; the correction frozen '
                                   f'at cycle {self._best}\'s')
                        stopped = True
            if self._learning and p.max_cycles is not None and k + 1 >= p.max_cycles:
                self._stop(f'max_cycles = {p.max_cycles} cycles observed (cycle {k} '
                           f'{self._figures(rms)}); the correction frozen at the best cycle '
                           f'{self._best}\'s ({self._figures(self._history[self._best])})')
                stopped = True
        clipped = 0
        learned = False
        if self._learning:
            u = np.zeros_like(applied)
            v = applied[:, m] + self._gain[m] * self._advance(e)[:, m]
            q = self._q(v)
            # the limits hold at the grid's points: the target there is interpolated, not
            # averaged (a cell mean of a peak is below the peak)
            r_point = self._point(t, r)[:, m]
            lo, hi = -self.limits[m] - r_point, self.limits[m] - r_point
            u[:, m] = np.clip(q, lo, hi)
            clipped = int(np.count_nonzero((q < lo) | (q > hi)))
            self._set(u)
            learned = True
        self._clipped.append(clipped)
        return CycleResult(cycle=k, rms=rms.copy(), score=score, learned=learned,
                           clipped=clipped, stopped=stopped)

    def summary(self) -> dict:
        """A JSON-ready account of the learning.

        Returns
        -------
        dict
            Per learned DOF the RMS error per cycle and the ratio of the first cycle's to
            the last's (None if the last is 0), the scores, clips per cycle, the best cycle
            and the stop reason.
        """
        learned = [AXES[i] for i in np.flatnonzero(self.mask)]
        rms = {a: [float(h[AXES.index(a)]) for h in self._history] for a in learned}
        ratio = {a: (v[0] / v[-1] if v and v[-1] > 0.0 else None) for a, v in rms.items()}
        return {
            'cycles': len(self._history),
            'learned_dofs': learned,
            'units': {a: self.units[AXES.index(a)] for a in learned},
            'rms': rms,
            'ratio_first_last': ratio,
            'score': [float(s) for s in self._scores],
            'clipped': list(self._clipped),
            'best_cycle': self._best,
            'learning': self._learning,
            'stop_reason': self._stop_reason,
        }


def load_ilc_params(path: str | Path) -> ILCParams:
    """ILCParams from a YAML file of its fields.

    Parameters
    ----------
    path : str or Path
        The YAML file (empty: the defaults).

    Returns
    -------
    ILCParams
        The parameters.

    Raises
    ------
    ValueError
        The file cannot be read or parsed, or a field is invalid; naming the file and the
        field.
    """
    path = Path(path)
    data = read_yaml(path, ValueError, 'ILC parameters') or {}
    try:
        return ILCParams.model_validate(data)
    except ValidationError as err:
        fields = '; '.join(f'{f}: {m}' for f, m in validation_fields(err))
        raise ValueError(f'invalid ILC parameters {path}: {fields}') from None
