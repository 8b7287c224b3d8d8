"""Fault injection for starvation tests: a seeded, deterministic schedule of stalls and drops.

``FaultInjection(stall_probability, stall_min, stall_max, drop_probability, seed).at(k)``
says what happens in cycle k: ``InjectedFault(stall, drop)``, a stall of ``stall`` seconds
(0.0 in most cycles) and whether the cycle's command is dropped. A node stalls that long
(sleeps, or holds its output back) and discards a dropped command; this module only
decides, it never sleeps.

Each cycle stalls with probability stall_probability, for a length uniform in
[stall_min, stall_max], and drops its command with probability drop_probability,
independently. The schedule is a function of (seed, k) alone: a node that skips cycles or
asks twice sees the same faults as one that asks once per cycle.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from numbers import Integral, Real
from typing import NamedTuple

import numpy as np

from hexabio_core.params import Param, Table

_BLOCK = 1024  # cycles drawn per Generator call (~1 us per cycle with the block cached)


class InjectedFault(NamedTuple):
    """What a cycle suffers: a stall and whether its command is dropped.

    Attributes
    ----------
    stall : float
        The stall, s (0.0: none).
    drop : bool
        True to discard the cycle's command.
    """

    stall: float
    drop: bool


NO_FAULT = InjectedFault(0.0, False)


def _number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def _probability(name: str, value) -> float:
    if not (_number(value) and 0.0 <= value <= 1.0):
        raise ValueError(f'{name} must be a probability in [0, 1], got {value!r}')
    return float(value)


def _seconds(name: str, value) -> float:
    if not (_number(value) and math.isfinite(value) and value >= 0.0):
        raise ValueError(f'{name} must be a finite number of seconds >= 0, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class FaultInjection:
    """Seeded schedule of command-path stalls and dropped commands, per cycle (SI).

    Parameters
    ----------
    stall_probability : float
        Probability that a cycle stalls, in [0, 1].
    stall_min, stall_max : float
        Range of a stall's length, s, 0 <= stall_min <= stall_max (default 20-100 ms: a
        preempted or paging host).
    drop_probability : float
        Probability that a cycle's command is dropped, in [0, 1].
    seed : int
        Seed of the schedule, >= 0.

    Raises
    ------
    ValueError
        Naming the field, when a parameter is out of range.
    """

    stall_probability: float = 0.0
    stall_min: float = 0.02
    stall_max: float = 0.1
    drop_probability: float = 0.0
    seed: int = 0
    # the two newest blocks, ((block index, (stalls, drops)), ...): a node's command callback
    # and its loop ask from two threads, near the same cycle; the tuple is swapped whole
    _cache: list = field(default_factory=lambda: [()], init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = object.__setattr__  # frozen: normalise the numbers once, here
        set_(self, 'stall_probability', _probability('stall_probability',
                                                     self.stall_probability))
        set_(self, 'drop_probability', _probability('drop_probability', self.drop_probability))
        set_(self, 'stall_min', _seconds('stall_min', self.stall_min))
        set_(self, 'stall_max', _seconds('stall_max', self.stall_max))
        if self.stall_max < self.stall_min:
            raise ValueError(f'stall_max must be >= stall_min = {self.stall_min!r} s, got '
                             f'{self.stall_max!r}')
        if not (isinstance(self.seed, Integral) and not isinstance(self.seed, bool)
                and self.seed >= 0):
            raise ValueError(f'seed must be an integer >= 0, got {self.seed!r}')
        set_(self, 'seed', int(self.seed))

    @property
    def active(self) -> bool:
        """False when no cycle can stall or drop (the schedule is all NO_FAULT)."""
        return self.stall_probability > 0.0 or self.drop_probability > 0.0

    def at(self, k: int) -> InjectedFault:
        """The fault of cycle k.

        Parameters
        ----------
        k : int
            The cycle index, an integer >= 0.

        Returns
        -------
        InjectedFault
            The cycle's stall, s, and drop (NO_FAULT when the schedule is not active).

        Raises
        ------
        ValueError
            When k is not an integer >= 0.
        """
        if not (isinstance(k, Integral) and not isinstance(k, bool) and k >= 0):
            raise ValueError(f'k must be a cycle index >= 0, got {k!r}')
        if not self.active:
            return NO_FAULT
        b, i = divmod(int(k), _BLOCK)
        recent = self._cache[0]
        for index, block in recent:
            if index == b:
                break
        else:
            block = self._draw(b)
            self._cache[0] = ((b, block),) + recent[:1]
        stall, drop = block
        return InjectedFault(float(stall[i]), bool(drop[i]))

    def _draw(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Stall lengths (s) and drops of block b's cycles; a stream keyed by (seed, b)."""
        u = np.random.default_rng([self.seed, b]).random((3, _BLOCK))
        length = self.stall_min + (self.stall_max - self.stall_min) * u[1]
        stall = np.where(u[0] < self.stall_probability, length, 0.0)
        return stall, u[2] < self.drop_probability


# the sim_rig node's parameters of its FaultInjection (real time only)
FAULT_INJECTION_PARAMS: Table = (
    Param('fault_stall_probability', FaultInjection.stall_probability,
          "real time, fault injection: probability that a cycle's state stalls on its way "
          'to the loop', range=(0.0, 1.0), field='stall_probability'),
    Param('fault_stall_min', FaultInjection.stall_min, 'shortest stall', 's', (0.0, 10.0),
          field='stall_min'),
    Param('fault_stall_max', FaultInjection.stall_max, 'longest stall', 's', (0.0, 10.0),
          field='stall_max'),
    Param('fault_drop_probability', FaultInjection.drop_probability,
          'probability that a command is dropped', range=(0.0, 1.0),
          field='drop_probability'),
    Param('fault_seed', FaultInjection.seed, 'seed of the injected faults',
          range=(0, 2 ** 62), field='seed'),
)
