"""A protocol's waveforms: the models of a phase's axis motion and their compiled terms.

Each waveform is the motion of one axis from its start pose, m or rad, over one cycle of its
period (s). ``compile_term`` turns a validated waveform into a plain tuple that
``term_value`` (one time, the 1 kHz path) and ``term_values`` (an array of times) evaluate
without touching a pydantic object.
"""
from __future__ import annotations

from bisect import bisect_right
import math
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import Field

from hexabio_core.schema import Finite, NonNegative, Positive, StrictModel


class Haversine(StrictModel):
    """A (1 - cos 2 pi f t) / 2: from 0 up to A at half a period and back to 0.

    Attributes
    ----------
    waveform : 'haversine'
        The discriminator.
    amplitude : float
        A, m or rad.
    frequency : float
        f, Hz (> 0).
    """

    waveform: Literal['haversine']
    amplitude: Finite  # m or rad
    frequency: Positive  # Hz

    @property
    def period(self) -> float:
        """One cycle, s: 1 / frequency."""
        return 1.0 / self.frequency

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest value over a cycle, (min, max), m or rad."""
        return min(0.0, self.amplitude), max(0.0, self.amplitude)


class Sine(StrictModel):
    """A sin(2 pi f t + phase).

    Attributes
    ----------
    waveform : 'sine'
        The discriminator.
    amplitude : float
        A, m or rad.
    frequency : float
        f, Hz (> 0).
    phase : float
        rad (default 0; a nonzero phase starts the axis with a step: see max_step).
    """

    waveform: Literal['sine']
    amplitude: Finite  # m or rad
    frequency: Positive  # Hz
    phase: Finite = 0.0  # rad

    @property
    def period(self) -> float:
        """One cycle, s: 1 / frequency."""
        return 1.0 / self.frequency

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest value over a cycle, (min, max), m or rad."""
        return -abs(self.amplitude), abs(self.amplitude)


class Triangle(StrictModel):
    """0 -> A -> 0 -> -A -> 0 per cycle, linear in between.

    Attributes
    ----------
    waveform : 'triangle'
        The discriminator.
    amplitude : float
        A, m or rad.
    frequency : float
        Hz (> 0).
    """

    waveform: Literal['triangle']
    amplitude: Finite  # m or rad
    frequency: Positive  # Hz

    @property
    def period(self) -> float:
        """One cycle, s: 1 / frequency."""
        return 1.0 / self.frequency

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest value over a cycle, (min, max), m or rad."""
        return -abs(self.amplitude), abs(self.amplitude)

    def knots(self) -> tuple[list[float], list[float]]:
        """The knots of the piecewise-linear cycle: (times s, values m or rad), 0 to period."""
        P, A = self.period, self.amplitude
        return [0.0, P / 4, 3 * P / 4, P], [0.0, A, -A, 0.0]


class RampHold(StrictModel):
    """Per cycle: linear ramp to A in ramp_time, hold hold_time, ramp back, rest at 0.

    Attributes
    ----------
    waveform : 'ramp_hold'
        The discriminator.
    amplitude : float
        A, m or rad.
    ramp_time : float
        Each ramp, s (> 0).
    hold_time : float
        The hold at A, s (>= 0).
    rest_time : float
        The rest at 0 after the ramp back, s (>= 0, default 0).
    """

    waveform: Literal['ramp_hold']
    amplitude: Finite  # m or rad
    ramp_time: Positive  # s
    hold_time: NonNegative  # s
    rest_time: NonNegative = 0.0  # s at 0 after the ramp back

    @property
    def period(self) -> float:
        """One cycle, s: 2 ramp_time + hold_time + rest_time."""
        return 2 * self.ramp_time + self.hold_time + self.rest_time

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest value over a cycle, (min, max), m or rad."""
        return min(0.0, self.amplitude), max(0.0, self.amplitude)

    def knots(self) -> tuple[list[float], list[float]]:
        """The knots of the piecewise-linear cycle: (times s, values m or rad), 0 to period."""
        r, h, A = self.ramp_time, self.hold_time, self.amplitude
        return [0.0, r, r + h, 2 * r + h, self.period], [0.0, A, A, 0.0, 0.0]


class Hold(StrictModel):
    """Constant A for ``duration`` s (one cycle).

    A nonzero A steps the axis: see max_step.

    Attributes
    ----------
    waveform : 'hold'
        The discriminator.
    amplitude : float
        A, m or rad (default 0).
    duration : float
        s (> 0).
    """

    waveform: Literal['hold']
    amplitude: Finite = 0.0  # m or rad
    duration: Positive  # s

    @property
    def period(self) -> float:
        """One cycle, s: the duration."""
        return self.duration

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest value over a cycle, (min, max), m or rad."""
        return self.amplitude, self.amplitude

    def knots(self) -> tuple[list[float], list[float]]:
        """The knots of the piecewise-linear cycle: (times s, values m or rad), 0 to period."""
        return [0.0, self.duration], [self.amplitude, self.amplitude]


class Table(StrictModel):
    """A sampled trajectory (e.g. a recorded joint motion), linear between its samples.

    values[k] at k * dt s of the cycle, linear in between; one cycle lasts
    (len(values) - 1) * dt.

    Attributes
    ----------
    waveform : 'table'
        The discriminator.
    dt : float
        Time between samples, s (> 0).
    values : list of float
        The samples, m or rad from the start pose (at least 2).
    """

    waveform: Literal['table']
    dt: Positive  # s between samples
    values: Annotated[list[Finite], Field(min_length=2)]  # m or rad from the start pose

    @property
    def period(self) -> float:
        """One cycle, s: (len(values) - 1) * dt."""
        return (len(self.values) - 1) * self.dt

    def extremes(self) -> tuple[float, float]:
        """The least and the greatest value over a cycle, (min, max), m or rad."""
        return min(self.values), max(self.values)

    def knots(self) -> tuple[list[float], list[float]]:
        """The knots of the piecewise-linear cycle: (times s, values m or rad), 0 to period."""
        return [k * self.dt for k in range(len(self.values))], list(self.values)


WAVEFORMS = ('haversine', 'sine', 'triangle', 'ramp_hold', 'hold', 'table')
Waveform = Annotated[Union[Haversine, Sine, Triangle, RampHold, Hold, Table],
                     Field(discriminator='waveform')]

# Compiled motion terms, (kind, axis, ...): harmonic (value c0 + c1 cos(w t + ph)) or
# piecewise linear over one period.
HARMONIC, PWL = 0, 1


def compile_term(axis: int, wf: Any) -> tuple:
    """Return the compiled term of a waveform.

    Parameters
    ----------
    axis : int
        Index of the axis in [x, y, z, rx, ry, rz].
    wf : Haversine, Sine, Triangle, RampHold, Hold or Table
        The validated waveform.

    Returns
    -------
    tuple
        ``(HARMONIC, axis, c0, c1, w, ph)`` (value c0 + c1 cos(w t + ph), m or rad; w rad/s)
        or ``(PWL, axis, P, knot times, knot values, slopes)`` (one period P, s).
    """
    if isinstance(wf, Haversine):
        return (HARMONIC, axis, wf.amplitude / 2, -wf.amplitude / 2,
                2 * math.pi * wf.frequency, 0.0)
    if isinstance(wf, Sine):
        return (HARMONIC, axis, 0.0, wf.amplitude, 2 * math.pi * wf.frequency,
                wf.phase - math.pi / 2)
    kt, kv = wf.knots()
    slopes = tuple((kv[j + 1] - kv[j]) / (kt[j + 1] - kt[j]) if kt[j + 1] > kt[j] else 0.0
                   for j in range(len(kt) - 1))
    return (PWL, axis, wf.period, tuple(kt), tuple(kv), slopes)


def term_value(term: tuple, tm: float) -> tuple[float, float]:
    """Return (value, rate) of a compiled term at one time.

    Parameters
    ----------
    term : tuple
        A ``compile_term`` result.
    tm : float
        Time from the start of the phase's motion, s.

    Returns
    -------
    value : float
        Offset of the axis from its start pose, m or rad.
    rate : float
        Its time derivative, m/s or rad/s.
    """
    if term[0] == HARMONIC:
        _, _, c0, c1, w, ph = term
        a = w * tm + ph
        return c0 + c1 * math.cos(a), -c1 * w * math.sin(a)
    _, _, P, kt, kv, sl = term
    tl = tm - P * math.floor(tm / P)
    j = min(max(bisect_right(kt, tl) - 1, 0), len(sl) - 1)
    return kv[j] + sl[j] * (tl - kt[j]), sl[j]


def term_values(term: tuple, tm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (values, rates) of a compiled term at an array of times.

    Parameters
    ----------
    term : tuple
        A ``compile_term`` result.
    tm : (N,) ndarray
        Times from the start of the phase's motion, s.

    Returns
    -------
    values : (N,) ndarray
        Offsets of the axis from its start pose, m or rad.
    rates : (N,) ndarray
        Their time derivatives, m/s or rad/s.
    """
    if term[0] == HARMONIC:
        _, _, c0, c1, w, ph = term
        a = w * tm + ph
        return c0 + c1 * np.cos(a), -c1 * w * np.sin(a)
    _, _, P, kt, kv, sl = term
    tl = tm - P * np.floor(tm / P)
    j = np.clip(np.searchsorted(kt, tl, side='right') - 1, 0, len(sl) - 1)
    sl_j = np.asarray(sl)[j]
    return np.asarray(kv)[j] + sl_j * (tl - np.asarray(kt)[j]), sl_j


def quintic(tau):
    """Return the smooth step s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and ds/dtau.

    Parameters
    ----------
    tau : float or ndarray
        Normalised time in [0, 1] (1: the end of the move).

    Returns
    -------
    s : float or ndarray
        Fraction of the move done, from 0 to 1 with zero slope and curvature at both ends.
    ds : float or ndarray
        ds/dtau (divide by the move's duration, s, for the rate per second).
    """
    return tau ** 3 * (10 + tau * (-15 + 6 * tau)), 30 * tau ** 2 * (1 + tau * (-2 + tau))
