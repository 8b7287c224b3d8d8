"""Compare two trial reports figure by figure.

What the lockstep graph must reproduce of the offline runner (issue #13), and two runs of
the same trial of each other.
"""
from __future__ import annotations

import math
from typing import Any

# Below this a difference is rounding, whatever the value's size: reports are SI, and 1e-12
# (1 pm, 1 prad, 1 pN) is far below any figure's resolution; values that are zero but for
# rounding (a peak of 3e-17 m on an axis that does not move) compare equal.
ATOL = 1e-12
# Keys that describe how a trial ran, not what it measured: wall times, the bag's path, the
# metadata (trial id, mode), the plots' file names and the receive-time statistics.
RUN_KEYS = ('run', 'metadata', 'bag', 'plots', 'timing')


def report_differences(a: Any, b: Any, rtol: float = 1e-9,
                       skip: tuple[str, ...] = RUN_KEYS, path: str = '',
                       atol: float = ATOL) -> list[str]:
    """Every place where report b differs from report a.

    A float by more than rtol relative (of the larger magnitude) and more than atol
    absolute (two NaN agree), any other value (an int and a float of equal value agree), a
    key or a list length; keys in ``skip`` are left out at every level.

    Parameters
    ----------
    a, b : Any
        The reports (or parts of them): dicts, lists and values as loaded from JSON.
    rtol : float, optional
        The relative tolerance of a float.
    skip : tuple of str, optional
        Keys left out (default RUN_KEYS: how a trial ran, not what it measured).
    path : str, optional
        The path of a and b in the reports, prefixed to the messages.
    atol : float, optional
        Below this a float's difference is rounding (SI units).

    Returns
    -------
    list of str
        One message per difference, '/key/key[i]: a against b' ...; empty when the reports
        agree.
    """
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k in skip:
                continue
            if k not in a or k not in b:
                out.append(f'{path}/{k}: only in {"a" if k in a else "b"}')
            else:
                out += report_differences(a[k], b[k], rtol, skip, f'{path}/{k}', atol)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f'{path}: {len(a)} items against {len(b)}']
        return [d for i, (x, y) in enumerate(zip(a, b))
                for d in report_differences(x, y, rtol, skip, f'{path}[{i}]', atol)]
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return []
        scale = max(abs(a), abs(b))
        if a != b and not abs(a - b) <= max(rtol * scale, atol):
            return [f'{path}: {a!r} against {b!r} ({abs(a - b) / scale:.2g} relative)']
        return []
    if a != b and not (isinstance(a, (int, float)) and isinstance(b, (int, float))
                       and not isinstance(a, bool) and float(a) == float(b)):
        return [f'{path}: {a!r} against {b!r}']
    return []


def largest_relative_difference(a: Any, b: Any, skip: tuple[str, ...] = RUN_KEYS) -> float:
    """The largest relative difference of any float the two reports share.

    Parameters
    ----------
    a, b : Any
        The reports (or parts of them), as loaded from JSON; only keys in both and lists of
        one length are compared.
    skip : tuple of str, optional
        Keys left out at every level (default RUN_KEYS).

    Returns
    -------
    float
        |a - b| / max(|a|, |b|) at its largest; 0.0 when the shared floats are equal (or
        not finite).
    """
    if isinstance(a, dict) and isinstance(b, dict):
        return max([largest_relative_difference(a[k], b[k], skip) for k in a
                    if k in b and k not in skip] or [0.0])
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return max([largest_relative_difference(x, y, skip) for x, y in zip(a, b)] or [0.0])
    if isinstance(a, float) and isinstance(b, float) and a != b:
        scale = max(abs(a), abs(b))
        return abs(a - b) / scale if scale and math.isfinite(scale) else 0.0
    return 0.0
