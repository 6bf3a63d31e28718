"""The one interval rlcore reports: the 95% percentile bootstrap interval of a mean.

Every band of a figure, bracketed pair of the report and ``mean [low, high]`` of the command
line is the mean over seeds (or episodes) and the 95% percentile bootstrap interval of that
mean (:func:`scipy.stats.bootstrap`, 2,000 resamples from ``make_rng(0)``), named the same
way everywhere with its count (:func:`interval_name`). A percentile interval of a mean lies
between the smallest and the largest value, so returns in [0, 1] get an interval inside
[0, 1] (a mean plus or minus a multiple of the standard error need not); known bounds may
clip it further.

>>> mean, low, high = mean_interval([0.0, 1.0, 1.0, 1.0])
>>> mean, 0.0 <= low <= high <= 1.0
(0.75, True)
>>> interval_name(4)
'95% bootstrap interval over 4 seeds'
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rlcore.seeding import make_rng

__all__ = ["CONFIDENCE", "INTERVAL_NAME", "RESAMPLES", "band", "interval_name", "mean_interval"]

CONFIDENCE = 0.95
"""The intervals' confidence level."""
RESAMPLES = 2000
"""Bootstrap resamples per interval."""
INTERVAL_NAME = "95% bootstrap interval"
"""What every interval is called (with "over N seeds" or "over N episodes")."""
_BATCH_VALUES = 4_000_000  # resampled values held at once (32 MB)

Bounds = tuple[float | None, float | None]


def interval_name(count: int | None, unit: str = "seed") -> str:
    """``"95% bootstrap interval over 10 seeds"``; None: ``"... over each curve's seeds"``."""
    if count is None:
        return f"{INTERVAL_NAME} over each curve's {unit}s"
    return f"{INTERVAL_NAME} over {count} {unit}{'' if count == 1 else 's'}"


def _clip(values: np.ndarray, bounds: Bounds | None) -> np.ndarray:
    if bounds is None:
        return values
    low, high = bounds
    return np.clip(values, -np.inf if low is None else low, np.inf if high is None else high)


def band(
    values: np.ndarray, *, bounds: Bounds | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean (P,) and the interval's low (P,) and high (P,) over the seeds (axis 0) of ``values``.

    Seeds with a non-finite value anywhere are left out; with fewer than two seeds left, or
    at a point where every seed agrees, the interval is the mean itself. ``bounds`` clip it
    to a metric's known range.

    >>> mean, low, high = band(np.array([[0.0, 1.0], [0.0, 3.0], [0.0, 2.0]]))
    >>> mean.tolist(), float(low[0]), bool(1.0 <= low[1] <= 2.0 <= high[1] <= 3.0)
    ([0.0, 2.0], 0.0, True)
    """
    values = np.asarray(values, dtype=float)
    values = values[np.all(np.isfinite(values), axis=1)]
    if values.shape[0] == 0:
        empty = np.full(values.shape[1], np.nan)
        return empty, empty, empty
    mean = values.mean(axis=0)
    low, high = mean.copy(), mean.copy()
    varied = np.ptp(values, axis=0) > 0
    if values.shape[0] >= 2 and np.any(varied):
        from scipy.stats import bootstrap  # on first use: importing rlcore stays fast

        data = values[:, varied]
        interval = bootstrap(
            (data,),
            np.mean,
            axis=0,
            vectorized=True,
            confidence_level=CONFIDENCE,
            method="percentile",
            n_resamples=RESAMPLES,
            batch=max(1, min(RESAMPLES, _BATCH_VALUES // data.size)),  # memory stays bounded
            random_state=make_rng(0),
        ).confidence_interval
        low[varied] = np.minimum(np.asarray(interval.low, dtype=float), mean[varied])
        high[varied] = np.maximum(np.asarray(interval.high, dtype=float), mean[varied])
    return mean, _clip(low, bounds), _clip(high, bounds)


def mean_interval(
    samples: Sequence[float], *, bounds: Bounds | None = None
) -> tuple[float, float, float]:
    """(mean, low, high) over the finite ``samples``: :func:`band` of one point (NaN if none)."""
    values = np.asarray(samples, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.nan, math.nan, math.nan
    mean, low, high = band(values[:, None], bounds=bounds)
    return float(mean[0]), float(low[0]), float(high[0])
