"""Simulation steps and who sees which sample, as the lockstep graph and offline runner share.

A trial is a sequence of steps k = 0, 1, ... of one control period. Step k's sample is
stamped ``stamp_ns(k) = k * period_ns`` (simulation time from 0, integer ns, as a
builtin_interfaces/Time carries it) and every core is given the time as the wire decodes
that stamp (``time(k)``: sec + 1e-9 nanosec), so a node and the offline runner compute with
the same float.

The delays of the graph (docs/architecture.md, "Lockstep"):

- leg_servo answers state k with command k, from state k's legs, the setpoint for step k
  (a position trial: the runner's, stamped k) or the newest due one (``Rate``: a joint load
  trial's 250 Hz setpoint made from state j is used from step j + 1 on, moved along its
  twist), and on due steps the preload solution made from state j (used from j + 1 on).
- The rig applies command k over the period after sample k + ``command_latency`` (1: the
  drive takes it at the next sample tick, as the FPGA does).
- Lower-rate nodes (``Rate(every, delay)``) run on the states of their due steps
  (k % every == 0); what they make from state j is used from step j + delay on.

Pure: no rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping

from hexabio_core.params import Param, Table

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class StepClock:
    """The step grid: period_ns per step (1 kHz: 1_000_000)."""

    period_ns: int = 1_000_000
    command_latency: int = 1  # steps between state k and the period its command drives

    def __post_init__(self):
        if not (isinstance(self.period_ns, int) and self.period_ns > 0):
            raise ValueError(f'period_ns must be a positive integer, got {self.period_ns!r}')
        if not (isinstance(self.command_latency, int) and self.command_latency >= 0):
            raise ValueError(f'command_latency must be an integer >= 0, '
                             f'got {self.command_latency!r}')

    @classmethod
    def from_rate(cls, rate: float, command_latency: int = 1) -> 'StepClock':
        """The clock of a loop at ``rate`` Hz (its period rounded to 1 ns)."""
        if not (rate > 0 and rate == rate):
            raise ValueError(f'rate must be > 0 Hz, got {rate!r}')
        return cls(int(round(NS_PER_S / rate)), command_latency)

    @property
    def dt(self) -> float:
        """Period, s."""
        return self.period_ns / NS_PER_S

    def stamp_ns(self, k: int) -> int:
        """Step k's stamp, int ns of simulation time from 0."""
        return int(k) * self.period_ns

    def stamp_pair(self, k: int) -> tuple[int, int]:
        """(sec, nanosec) of step k's stamp."""
        return divmod(self.stamp_ns(k), NS_PER_S)

    @staticmethod
    def seconds(stamp_ns: int) -> float:
        """A stamp (int ns) in s, as a node decodes it."""
        sec, nsec = divmod(int(stamp_ns), NS_PER_S)
        return sec + 1e-9 * nsec

    def time(self, k: int) -> float:
        """Step k's time, s, exactly as a node decodes its stamp (sec + 1e-9 nanosec)."""
        sec, nsec = self.stamp_pair(k)
        return sec + 1e-9 * nsec

    def times(self, k0: int, count: int):
        """time(k) for k0 .. k0 + count - 1, as an array (the same floats)."""
        import numpy as np
        ns = (k0 + np.arange(count, dtype=np.int64)) * self.period_ns
        sec, nsec = np.divmod(ns, NS_PER_S)
        return sec + 1e-9 * nsec

    def step_of(self, stamp_ns: int) -> int:
        """The step a stamp (int ns) names; ValueError if it is not on the grid."""
        k, rest = divmod(int(stamp_ns), self.period_ns)
        if rest:
            raise ValueError(f'stamp {stamp_ns} ns is not on the {self.period_ns} ns grid')
        return k

    def steps(self, duration: float) -> int:
        """Steps of a trial lasting ``duration`` s: 0 .. duration inclusive."""
        return int(math.ceil(duration / self.dt)) + 1


@dataclass(frozen=True)
class Rate:
    """A lower-rate input of a loop.

    It is made on the states of due steps (k % every == 0) and used from ``delay`` steps
    later until the next one is.
    """

    every: int = 1
    delay: int = 0

    def __post_init__(self):
        if not (isinstance(self.every, int) and self.every >= 1):
            raise ValueError(f'every must be an integer >= 1, got {self.every!r}')
        if not (isinstance(self.delay, int) and self.delay >= 0):
            raise ValueError(f'delay must be an integer >= 0, got {self.delay!r}')

    def due(self, k: int) -> bool:
        """Whether state k is one this input is made from."""
        return k % self.every == 0

    def source(self, k: int) -> int:
        """The step whose output step k uses (< 0: none yet)."""
        j = k - self.delay
        return j - j % self.every if j >= 0 else -1


def rate_params(name: str, default: Rate, what: str) -> Table:
    """The parameters ``<name>_every`` and ``<name>_delay`` of a loop input's Rate.

    Parameters
    ----------
    name : str
        The input's name, the parameters' prefix.
    default : Rate
        Their defaults.
    what : str
        The input in words, for the descriptions.

    Returns
    -------
    tuple of Param
        ``<name>_every`` (0: the loop does not wait for the input) and ``<name>_delay``,
        steps.
    """
    return (
        Param(f'{name}_every', default.every,
              f'lockstep: {what} is made on every Nth state (0: do not wait for it)',
              range=(0, 1000)),
        Param(f'{name}_delay', default.delay,
              f'lockstep: steps after its state that {what} is used from', range=(0, 1000)),
    )


def rate_of(values: Mapping[str, Any], name: str) -> Rate | None:
    """The Rate of a loop input from its rate_params' values (None: ``<name>_every`` 0)."""
    every = values[f'{name}_every']
    return None if every == 0 else Rate(every, values[f'{name}_delay'])


# What each loop input of leg_servo is made from (the offline runner uses the same).
SETPOINT_EVERY_STEP = Rate(1, 0)   # the trial runner's setpoint for step k
LOAD_SETPOINT = Rate(4, 1)         # joint_load_controller at 250 Hz
PRELOAD_SOLUTION = Rate(4, 1)      # preload_optimiser at 250 Hz
