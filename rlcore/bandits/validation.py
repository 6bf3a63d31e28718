"""Argument checks shared by the bandit agents; every error names the bad value."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = [
    "Schedule",
    "check_arm",
    "check_integer",
    "check_non_negative",
    "check_num_arms",
    "check_positive",
    "check_probability",
    "check_schedule",
]

Schedule = float | Callable[[int], float]
"""A number, or a function of the round (the number of updates so far) returning one."""


def _is_integer(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def check_integer(name: str, value: object, minimum: int = 1) -> int:
    """Return ``value`` as an int, or raise ValueError unless it is an integer >= minimum."""
    if not _is_integer(value) or int(value) < minimum:  # type: ignore[call-overload]
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)  # type: ignore[call-overload]


def check_num_arms(num_arms: object) -> int:
    """Return ``num_arms`` as an int, or raise ValueError unless it is an integer >= 1."""
    return check_integer("num_arms", num_arms)


def check_positive(name: str, value: object) -> float:
    """Return ``value`` as a float, or raise ValueError unless it is finite and > 0."""
    number = _as_float(name, value)
    if not number > 0:
        raise ValueError(f"{name} must be positive; got {value!r}")
    return number


def check_non_negative(name: str, value: object) -> float:
    """Return ``value`` as a float, or raise ValueError unless it is finite and >= 0."""
    number = _as_float(name, value)
    if not number >= 0:
        raise ValueError(f"{name} must be non-negative; got {value!r}")
    return number


def check_probability(name: str, value: object) -> float:
    """Return ``value`` as a float, or raise ValueError unless it lies in [0, 1]."""
    number = _as_float(name, value)
    if not 0.0 <= number <= 1.0:
        raise ValueError(f"{name} must be in [0, 1]; got {value!r}")
    return number


def check_schedule(name: str, value: object, check: Callable[[str, object], float]) -> Schedule:
    """Return a schedule: a callable as it is, or a number validated with ``check``."""
    if callable(value):
        return value
    return check(name, value)


def check_arm(arm: object, num_arms: int) -> int:
    """Return ``arm`` as an int, or raise ValueError unless it is an arm index."""
    if not _is_integer(arm) or not 0 <= int(arm) < num_arms:  # type: ignore[call-overload]
        raise ValueError(f"arm must be an integer in [0, {num_arms - 1}]; got {arm!r}")
    return int(arm)  # type: ignore[call-overload]


def _as_float(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number; got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be finite; got {value!r}")
    return number
