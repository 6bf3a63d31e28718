"""The one interval, as the command line prints it: ``mean [low, high]`` and its name.

Every ``mean [low, high]`` an rlcore command prints (a greedy evaluation's returns over its
episodes, an experiment's final figures over seeds, a bandit's regret over seeds) is
:func:`rlcore.evaluation.intervals.mean_interval`, the report's interval too, named the
same way everywhere with its count: "95% bootstrap interval over 10 seeds".

>>> estimate = bootstrap_estimate([0.0, 1.0, 1.0, 1.0])
>>> estimate.mean, 0.0 <= estimate.low <= estimate.high <= 1.0
(0.75, True)
>>> interval_name(estimate.count, "seed")
'95% bootstrap interval over 4 seeds'
>>> estimate_text(bootstrap_estimate([1000.0, 1000.0]))
'1000 [1000, 1000]'
>>> estimate_text(bootstrap_estimate([3.0]))  # one value: no interval
'3'
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from rlcore.evaluation.intervals import CONFIDENCE, INTERVAL_NAME, RESAMPLES, mean_interval
from rlcore.evaluation.intervals import interval_name as evaluation_interval_name

__all__ = [
    "CONFIDENCE",
    "INTERVAL",
    "RESAMPLES",
    "Estimate",
    "bootstrap_estimate",
    "estimate_text",
    "interval_name",
    "interval_text",
    "number_text",
]

#: The interval's name, as every command prints it (with "over N seeds" or "over N episodes").
INTERVAL = INTERVAL_NAME


@dataclass(frozen=True)
class Estimate:
    """A mean over ``count`` finite values and its bootstrap interval (NaN: no interval)."""

    mean: float
    """The mean of the finite values (NaN when there are none)."""
    low: float
    """The interval's lower end (NaN for fewer than two values)."""
    high: float
    """The interval's upper end (NaN for fewer than two values)."""
    count: int
    """How many finite values the mean is over."""


def bootstrap_estimate(values: Iterable[float]) -> Estimate:
    """The mean of the finite ``values`` and its 95% percentile bootstrap interval."""
    data = [value for value in values if math.isfinite(value)]
    mean, low, high = mean_interval(data)
    if len(data) < 2:
        low = high = math.nan
    return Estimate(mean, low, high, len(data))


def interval_name(count: int, unit: str) -> str:
    """``"95% bootstrap interval over 10 seeds"``: the interval's name with its count."""
    return evaluation_interval_name(count, unit)


def number_text(value: float) -> str:
    """A figure in three significant digits: ``1000``, ``0.542``, ``16.4``, ``3.21e-11``."""
    if not math.isfinite(value):
        return "-" if math.isnan(value) else str(value)
    if value == 0:
        return "0"
    size = abs(value)
    if size >= 1e6:
        return f"{value:.3e}"
    if size >= 1e3:
        return f"{value:.0f}"
    if size < 1e-3:
        return f"{value:.2e}"
    return f"{value:.3g}"


def interval_text(estimate: Estimate) -> str:
    """``"[0.62, 0.74]"``, or ``""`` when there is no interval (fewer than two values)."""
    if not math.isfinite(estimate.low):
        return ""
    return f"[{number_text(estimate.low)}, {number_text(estimate.high)}]"


def estimate_text(estimate: Estimate) -> str:
    """``"0.68 [0.62, 0.74]"``; the mean alone when there is no interval; ``-`` for no values."""
    if estimate.count == 0:
        return "-"
    return f"{number_text(estimate.mean)} {interval_text(estimate)}".strip()
