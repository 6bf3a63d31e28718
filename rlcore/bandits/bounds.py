"""Regret bounds and the Bernoulli KL divergence behind them.

The Kullback-Leibler divergence between Bernoulli(p) and Bernoulli(q) is

    kl(p, q) = p log(p / q) + (1 - p) log((1 - p) / (1 - q)).

Lai and Robbins (1985) proved that every consistent policy on a Bernoulli bandit has
expected regret at least, asymptotically,

    R(T) >= log(T) * sum_{a: mu_a < mu*} (mu* - mu_a) / kl(mu_a, mu*).

>>> round(bernoulli_kl(0.5, 0.9), 6)
0.510826
>>> round(lai_robbins_bound([0.1, 0.5, 0.9], 100_000), 2)
14.25
>>> round(kl_ucb_index(0.5, 10, math.log(100)), 6)   # (1 + sqrt(1 - exp(-2 log(100)/10))) / 2
0.887909
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from rlcore.validation import check_integer

__all__ = [
    "bernoulli_kl",
    "kl_ucb_index",
    "kl_ucb_indices",
    "kl_ucb_upper_bound",
    "lai_robbins_bound",
]

_EDGE = 1e-15
_NEWTON_STEPS = 30
_TOLERANCE = 1e-12


def bernoulli_kl(p: float, q: float) -> float:
    """Return kl(p, q) between Bernoulli(p) and Bernoulli(q), with 0 log 0 = 0."""
    q = min(max(q, _EDGE), 1.0 - _EDGE)
    total = 0.0
    if p > 0.0:
        total += p * math.log(p / q)
    if p < 1.0:
        total += (1.0 - p) * math.log((1.0 - p) / (1.0 - q))
    return total


def _upper_bound(mean: float, level: float) -> float:
    pinsker = mean + math.sqrt(level / 2.0)
    refined = mean + level + math.sqrt(level * level + 2.0 * mean * level)
    return min(pinsker, refined)


def kl_ucb_upper_bound(mean: float, count: float, threshold: float) -> float:
    """Return a cheap upper bound on :func:`kl_ucb_index` (at most 1).

    With ``d = threshold / count``, Pinsker's inequality kl(p, q) >= 2 (q - p)^2 gives
    ``q <= p + sqrt(d / 2)``, and kl(p, q) >= (q - p)^2 / (2 q) for q >= p gives
    ``q <= p + d + sqrt(d^2 + 2 p d)``; the smaller of the two is returned.
    """
    if count <= 0:
        return 1.0
    return min(_upper_bound(mean, max(threshold, 0.0) / count), 1.0)


def kl_ucb_index(
    mean: float, count: float, threshold: float, *, start: float | None = None
) -> float:
    """Return the KL-UCB index max{q in [mean, 1] : count * kl(mean, q) <= threshold}.

    Solved by Newton's method from an upper bound on the root (``start`` if given, else
    :func:`kl_ucb_upper_bound`): kl(mean, .) is convex and increasing on [mean, 1], so the
    iterates decrease monotonically to the root (Garivier and Cappé, 2011).
    """
    mean, count = float(mean), float(count)
    if count <= 0 or mean >= 1.0:
        return 1.0
    level = max(float(threshold), 0.0) / count
    if mean <= 0.0:
        return -math.expm1(-level)  # kl(0, q) = -log(1 - q) has a closed form
    bound = _upper_bound(mean, level) if start is None else start
    q = min(bound, 1.0 - _EDGE)
    rest = 1.0 - mean
    constant = mean * math.log(mean) + rest * math.log(rest) - level
    log = math.log
    for _ in range(_NEWTON_STEPS):
        excess = constant - mean * log(q) - rest * log(1.0 - q)
        if excess <= _TOLERANCE:
            break
        q -= excess * q * (1.0 - q) / (q - mean)
    return q


def kl_ucb_indices(
    means: np.ndarray, counts: np.ndarray, threshold: float | np.ndarray
) -> np.ndarray:
    """Return :func:`kl_ucb_index` elementwise for arrays of means and counts (vectorised)."""
    means = np.clip(np.asarray(means, dtype=float), 0.0, 1.0)
    counts = np.asarray(counts, dtype=float)
    level = np.maximum(threshold, 0.0) / np.maximum(counts, 1.0)
    refined = means + level + np.sqrt(level * level + 2.0 * means * level)
    q = np.minimum(np.minimum(means + np.sqrt(level / 2.0), refined), 1.0 - _EDGE)
    p = np.minimum(means, 1.0 - _EDGE)
    p_log_p = np.where(p > 0, p * np.log(np.maximum(p, _EDGE)), 0.0)
    rest = 1.0 - p
    rest_log_rest = rest * np.log(rest)
    for _ in range(_NEWTON_STEPS):
        kl = p_log_p - p * np.log(q) + rest_log_rest - rest * np.log1p(-q)
        excess = kl - level
        if not np.any(excess > _TOLERANCE):
            break
        step = excess * q * (1.0 - q) / np.maximum(q - p, _EDGE)
        q = np.where(excess > 0.0, np.maximum(q - step, p), q)
    q = np.where(means >= 1.0, 1.0, q)
    return np.where(counts <= 0, 1.0, q)


def lai_robbins_bound(means: ArrayLike, horizon: int) -> float:
    """Return the Lai-Robbins asymptotic lower bound on regret for Bernoulli arms at ``horizon``.

    ``log(horizon) * sum_a (mu* - mu_a) / kl(mu_a, mu*)`` over the suboptimal arms
    (Lai and Robbins, 1985). It is 0 when every arm is optimal. When the best mean is 1,
    kl(mu_a, 1) is infinite and the bound is 0 in the limit; here ``mu*`` is clipped to
    ``1 - 1e-15`` inside kl, so the value returned is small but positive.
    """
    array = np.asarray(means, dtype=float)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"means must be a non-empty 1-D array; got shape {array.shape}")
    outside = np.flatnonzero(~((array >= 0) & (array <= 1)))
    if outside.size:
        arm = int(outside[0])
        raise ValueError(f"means[{arm}] must be in [0, 1]; got {array[arm]}")
    check_integer(horizon, "horizon", minimum=1)
    best = float(array.max())
    total = 0.0
    for mean in array.tolist():
        if mean < best:
            total += (best - mean) / bernoulli_kl(mean, best)
    return math.log(horizon) * total
