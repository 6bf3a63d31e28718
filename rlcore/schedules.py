"""Schedules for learning rates, exploration rates and temperatures.

A schedule maps the learner's step count (and, for :class:`VisitCount`, the number of
visits n(s, a) of the pair being updated) to a value. Schedules are frozen dataclasses
without state: the position is the learner's step count and visit table, which the learner
saves and restores, so a resumed run continues exactly where it stopped.

>>> Linear(1.0, 0.1, duration=10)(5)
0.55
>>> VisitCount(power=1.0)(step=123, visits=4)
0.25
>>> parse_schedule("exponential:1.0,0.5,0.1")(3)
0.125
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

__all__ = [
    "SCHEDULES",
    "SCHEDULE_TYPES",
    "Constant",
    "Exponential",
    "Linear",
    "Schedule",
    "VisitCount",
    "as_schedule",
    "parse_schedule",
    "schedule_from_dict",
    "schedule_text",
    "schedule_to_dict",
]


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number; got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Constant:
    """The same value at every step."""

    value: float

    def __post_init__(self) -> None:
        _number(self.value, "value")

    def __call__(self, step: int, visits: int = 1) -> float:
        """Return the value."""
        return float(self.value)

    def bounds(self) -> tuple[float, float]:
        """Smallest and largest value the schedule takes."""
        return float(self.value), float(self.value)


@dataclass(frozen=True)
class Linear:
    """From ``start`` to ``end`` linearly over ``duration`` steps, then ``end``."""

    start: float
    end: float
    duration: int

    def __post_init__(self) -> None:
        _number(self.start, "start")
        _number(self.end, "end")
        if (
            isinstance(self.duration, bool)
            or not isinstance(self.duration, int)
            or self.duration < 1
        ):
            raise ValueError(f"duration must be a positive integer; got {self.duration!r}")

    def __call__(self, step: int, visits: int = 1) -> float:
        """Return the value at ``step``."""
        fraction = min(step / self.duration, 1.0)
        return self.start + fraction * (self.end - self.start)

    def bounds(self) -> tuple[float, float]:
        """Smallest and largest value the schedule takes."""
        return min(self.start, self.end), max(self.start, self.end)


@dataclass(frozen=True)
class Exponential:
    """``max(minimum, start * rate ** step)``: exponential decay toward a floor."""

    start: float
    rate: float
    minimum: float = 0.0

    def __post_init__(self) -> None:
        _number(self.start, "start")
        _number(self.minimum, "minimum")
        if not 0.0 < _number(self.rate, "rate") <= 1.0:
            raise ValueError(f"rate must be in (0, 1]; got {self.rate!r}")

    def __call__(self, step: int, visits: int = 1) -> float:
        """Return the value at ``step``."""
        return max(self.minimum, self.start * self.rate**step)

    def bounds(self) -> tuple[float, float]:
        """Smallest and largest value the schedule takes."""
        return min(self.minimum, self.start), max(self.minimum, self.start)


@dataclass(frozen=True)
class VisitCount:
    """alpha = 1 / n(s, a) ** power, n counting this update's visit (n >= 1).

    With power in (0.5, 1] the step sizes satisfy sum alpha = inf and sum alpha^2 < inf,
    the Robbins-Monro conditions under which tabular Q-learning converges (Watkins and
    Dayan, 1992; Even-Dar and Mansour, 2003, for the polynomial rates).
    """

    power: float = 1.0

    def __post_init__(self) -> None:
        if not 0.5 < _number(self.power, "power") <= 1.0:
            raise ValueError(f"power must be in (0.5, 1]; got {self.power!r}")

    def __call__(self, step: int, visits: int = 1) -> float:
        """Return 1 / visits ** power."""
        if visits < 1:
            raise ValueError(f"visits must be >= 1; got {visits!r}")
        return 1.0 / visits**self.power

    def bounds(self) -> tuple[float, float]:
        """Smallest and largest value the schedule takes."""
        return 0.0, 1.0


Schedule = Constant | Linear | Exponential | VisitCount
#: The schedule classes (``isinstance(value, SCHEDULE_TYPES)``).
SCHEDULE_TYPES = (Constant, Linear, Exponential, VisitCount)

#: Name -> schedule class: the one table used by saving, the CLI and experiment files.
SCHEDULES: dict[str, Any] = {
    "constant": Constant,
    "linear": Linear,
    "exponential": Exponential,
    "visit_count": VisitCount,
}


def as_schedule(value: Any, name: str, low: float, high: float) -> Schedule:
    """Return ``value`` as a schedule whose values all lie in [low, high], or raise."""
    if isinstance(value, SCHEDULE_TYPES):
        schedule = value
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        schedule = Constant(float(value))
    else:
        raise ValueError(f"{name} must be a number or a schedule; got {value!r}")
    smallest, largest = schedule.bounds()
    if smallest < low or largest > high:
        shown = schedule_text(value) if isinstance(value, SCHEDULE_TYPES) else value
        raise ValueError(f"{name} must stay in [{low:g}, {high:g}]; got {shown!r}")
    return schedule


def schedule_to_dict(schedule: Schedule) -> dict[str, Any]:
    """A JSON-able description: ``{"kind": "linear", "start": ..., ...}``."""
    kinds = {cls: kind for kind, cls in SCHEDULES.items()}
    return {"kind": kinds[type(schedule)], **asdict(schedule)}


def schedule_from_dict(description: dict[str, Any]) -> Schedule:
    """Rebuild a schedule from :func:`schedule_to_dict`'s dict."""
    fields = dict(description)
    kind = fields.pop("kind", None)
    if kind not in SCHEDULES:
        raise ValueError(f"unknown schedule {kind!r}; known: {', '.join(SCHEDULES)}")
    return SCHEDULES[kind](**fields)


def schedule_text(schedule: Schedule) -> str:
    """The text :func:`parse_schedule` reads back as ``schedule`` (numbers written exactly).

    >>> schedule_text(Linear(1.0, 0.05, 10000))
    'linear:1.0,0.05,10000'
    >>> parse_schedule(schedule_text(VisitCount(0.8))) == VisitCount(0.8)
    True
    """
    if isinstance(schedule, Constant):
        return repr(float(schedule.value))
    if isinstance(schedule, Linear):
        return f"linear:{float(schedule.start)!r},{float(schedule.end)!r},{schedule.duration}"
    if isinstance(schedule, Exponential):
        return (f"exponential:{float(schedule.start)!r},{float(schedule.rate)!r},"
                f"{float(schedule.minimum)!r}")
    if isinstance(schedule, VisitCount):
        return f"visit_count:{float(schedule.power)!r}"
    raise ValueError(f"not a schedule: {schedule!r}")


def parse_schedule(text: str) -> Schedule:
    """Parse a schedule from text.

    Forms: ``"0.1"`` (constant), ``"linear:1.0,0.05,10000"`` (start, end, duration),
    ``"exponential:1,0.999,0.01"`` (start, rate, minimum), ``"visit_count:0.8"`` (power).
    """
    kind, _, arguments = text.strip().partition(":")
    try:
        if not arguments:
            return Constant(float(kind))
        numbers = [float(part) for part in arguments.split(",")]
    except ValueError:
        raise ValueError(f"cannot parse schedule {text!r}") from None
    if kind not in SCHEDULES:
        raise ValueError(f"unknown schedule {kind!r} in {text!r}; known: {', '.join(SCHEDULES)}")
    if kind == "linear" and len(numbers) == 3:
        return Linear(numbers[0], numbers[1], int(numbers[2]))
    try:
        return SCHEDULES[kind](*numbers)
    except TypeError:
        raise ValueError(f"wrong number of arguments for {kind!r} in {text!r}") from None
