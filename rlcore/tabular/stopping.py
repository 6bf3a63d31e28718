"""Stopping rules of the tabular learning loop, and the report of why a run stopped.

Rules combine: the loop stops at the first one that fires.

- ``total_steps``: this many environment steps (in this call of ``learn``);
- ``episodes``: this many finished episodes (in this call);
- ``tol`` with ``window``: every update of the last ``window`` steps changed its Q-value by
  less than ``tol`` (the table has settled);
- ``stuck_steps``: the current episode went ``stuck_steps`` steps without entering a state
  it had not visited before in this episode: stuck in one state or cycling in a loop. With
  ``on_stuck="stop"`` learning stops and :class:`StopReason` names the states of the loop;
  with ``"reset"`` the episode is cut short (recorded as an episode) and learning goes on.

>>> StoppingRules(total_steps=10).describe()
'total_steps=10'
>>> StoppingRules()
Traceback (most recent call last):
...
ValueError: give at least one of total_steps, episodes or tol, or learning would never stop
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = ["StopReason", "StoppingRules", "check_budget"]


def check_budget(total_steps: Any, episodes: Any) -> tuple[int | None, int | None]:
    """Validate a ``learn`` budget: at least one of the two, each a non-negative integer.

    Shared by the learners whose only stopping rules are these two (model-based, deep).
    """
    if total_steps is None and episodes is None:
        raise ValueError("learn needs total_steps or episodes (or both); got neither")
    for name, value in (("total_steps", total_steps), ("episodes", episodes)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int) or value < 0
        ):
            raise ValueError(f"{name} must be a non-negative integer; got {value!r}")
    return total_steps, episodes


def _check_count(value: int | None, name: str) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be a non-negative integer or None; got {value!r}")


@dataclass(frozen=True)
class StoppingRules:
    """When the learning loop stops (see the module docstring)."""

    total_steps: int | None = None
    """Environment steps to run in this call."""
    episodes: int | None = None
    """Episodes to finish in this call."""
    tol: float | None = None
    """Largest Q-change per update that counts as settled."""
    window: int = 1000
    """Steps in a row below ``tol`` needed to stop."""
    stuck_steps: int | None = None
    """Steps without a new state in the episode that count as stuck."""
    on_stuck: Literal["stop", "reset"] = "stop"
    """What to do when stuck: stop learning, or cut the episode short and go on."""

    def __post_init__(self) -> None:
        _check_count(self.total_steps, "total_steps")
        _check_count(self.episodes, "episodes")
        _check_count(self.stuck_steps, "stuck_steps")
        if self.stuck_steps == 0:
            raise ValueError("stuck_steps must be positive; got 0")
        if self.tol is not None and (
            isinstance(self.tol, bool) or not isinstance(self.tol, (int, float)) or not self.tol > 0
        ):
            raise ValueError(f"tol must be a positive number or None; got {self.tol!r}")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise ValueError(f"window must be a positive integer; got {self.window!r}")
        if self.on_stuck not in ("stop", "reset"):
            raise ValueError(f"on_stuck must be 'stop' or 'reset'; got {self.on_stuck!r}")
        if self.total_steps is None and self.episodes is None and self.tol is None:
            raise ValueError(
                "give at least one of total_steps, episodes or tol, or learning would never stop"
            )

    def describe(self) -> str:
        """The rules in force, as ``name=value`` pairs."""
        parts = [
            f"{name}={value}"
            for name, value in (
                ("total_steps", self.total_steps),
                ("episodes", self.episodes),
                ("tol", self.tol),
                ("stuck_steps", self.stuck_steps),
            )
            if value is not None
        ]
        return ", ".join(parts)


@dataclass(frozen=True)
class StopReason:
    """Why ``learn`` returned: the rule that fired, when, and what it saw."""

    rule: Literal["total_steps", "episodes", "converged", "stuck", "callback"]
    """The rule that fired."""
    step: int
    """The learner's step count when it stopped."""
    episodes: int
    """Episodes finished so far (all calls)."""
    message: str = ""
    """A sentence for people."""
    states: tuple[int, ...] = field(default=())
    """For ``stuck``: the states visited in the stuck episode."""
    stuck_episodes: int = 0
    """Episodes cut short as stuck in this call (``on_stuck="reset"``)."""
