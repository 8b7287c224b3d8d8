"""A node's health from its counters: the level of its diagnostic_msgs/DiagnosticStatus.

No rclpy: nodes/common.publish_diagnostics asks a ``Health`` once a diagnostics period, and
the rules are tested without DDS. The levels are DiagnosticStatus's. A rule judges what
happened since the previous period, so a node recovers to OK once a problem has passed:
- ERROR: what makes a trial invalid (``hexabio_bringup.report.validity``): a rig fault, the legs
  held for a reason other than waiting for the first setpoint, a solver failure, an abort,
  more than LATE_ERROR of the cycles late.
- WARN: refused or degraded, the measurement still valid: refused inputs, infeasible
  demands answered with the last feasible one, more than LATE_WARN of the cycles late.
- STALE: the node's work counter did not move (no input: nothing to judge).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Iterable, Mapping

OK, WARN, ERROR, STALE = 0, 1, 2, 3  # diagnostic_msgs/DiagnosticStatus levels
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
# late cycles per period: the trial-validity limit (validity.LATE_FRACTION_LIMIT, 5 %) is
# ERROR; a fifth of it WARN, so a lab sees a loaded host before its trials turn invalid
LATE_ERROR = 0.05
LATE_WARN = 0.01

INCREASE, FRACTION, VALUE, ALIVE = 'increase', 'fraction', 'value', 'alive'


@dataclass(frozen=True)
class Rule:
    """One counter's verdict over a period.

    ``kind``: INCREASE (the counter's increase since the previous period), FRACTION (that
    increase over the increase of the counter ``per``), VALUE (the value as it is: a state
    such as sim_rig's status) or ALIVE (STALE when the counter did not increase). The level
    is ``level`` when the figure exceeds ``above``, ERROR when it exceeds ``error_above``.
    """

    key: str
    what: str
    kind: str = INCREASE
    level: int = WARN
    above: float = 0.0
    error_above: float = math.inf
    per: str = ''


def late_rule(key: str, per: str, what: str = 'late cycles') -> Rule:
    """Return the rule for late cycles as a fraction of the period's cycles.

    WARN above LATE_WARN, ERROR above LATE_ERROR.
    """
    return Rule(key, what, FRACTION, WARN, LATE_WARN, LATE_ERROR, per)


def _number(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


class Health:
    """Judge a node's counters once a period; ``assess`` returns (level, message)."""

    def __init__(self, rules: Iterable[Rule]):
        self.rules = tuple(rules)
        self._previous: dict[str, float] = {}

    def _increase(self, values: Mapping[str, Any], key: str) -> float:
        x = _number(values.get(key))
        if x is None:
            return 0.0
        return x - self._previous.get(key, 0.0)

    def assess(self, values: Mapping[str, Any]) -> tuple[int, str]:
        """The level of this period and what decided it ('' when OK)."""
        found: list[tuple[int, str]] = []
        for r in self.rules:
            if r.kind == ALIVE:
                if self._increase(values, r.key) <= 0:
                    found.append((STALE, f'no {r.what} in the last period'))
                continue
            if r.kind == VALUE:
                x = _number(values.get(r.key))
                text = f'{r.what} {x:g}' if x is not None else ''
            elif r.kind == FRACTION:
                n = self._increase(values, r.per)
                x = self._increase(values, r.key) / n if n > 0 else None
                text = f'{r.what} {100 * x:.1f} %' if x is not None else ''
            else:
                x = self._increase(values, r.key)
                text = f'{r.what} {x:g}'
            if x is None or not x > r.above:
                continue
            level = ERROR if x > r.error_above else r.level
            found.append((level, text))
        for key in {r.key for r in self.rules} | {r.per for r in self.rules if r.per}:
            x = _number(values.get(key))
            if x is not None:
                self._previous[key] = x
        if any(level == ERROR for level, _ in found):
            level = ERROR
        elif any(level == STALE for level, _ in found):
            level = STALE
        elif found:
            level = WARN
        else:
            return OK, ''
        return level, '; '.join(text for lv, text in found if lv == level)
