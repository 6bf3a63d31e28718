"""Exploration strategies over a row of Q-values: epsilon-greedy, greedy, softmax.

Each strategy chooses an action from Q(s, .) with the learner's own generator. Greedy
choices break ties uniformly at random (a zero-initialised table otherwise always picks
action 0, which never leaves FrozenLake 8x8's start); :meth:`greedy_action` with
``rng=None`` breaks ties toward the lowest action, as ``predict`` does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlcore.schedules import (
    Constant,
    Schedule,
    as_schedule,
    schedule_from_dict,
    schedule_to_dict,
)

__all__ = [
    "EpsilonGreedy",
    "Exploration",
    "Greedy",
    "Softmax",
    "as_exploration",
    "choose",
    "epsilon_greedy_probabilities",
    "exploration_from_dict",
    "greedy_action",
    "greedy_choice",
    "strategy_probabilities",
]


def greedy_action(q_row: np.ndarray, rng: np.random.Generator | None = None) -> int:
    """Arg max_a Q(s, a): ties at random with ``rng``, toward the lowest action without."""
    best = int(np.argmax(q_row))
    if rng is None:
        return best
    ties = np.flatnonzero(q_row == q_row[best])
    return best if ties.size == 1 else int(ties[rng.integers(ties.size)])


@dataclass(frozen=True)
class Greedy:
    """Always the greedy action (ties at random)."""

    def select(self, q_row: np.ndarray, step: int, rng: np.random.Generator) -> int:
        """Choose an action."""
        return greedy_action(q_row, rng)

    def probabilities(self, q_row: np.ndarray, step: int) -> np.ndarray:
        """P(a | s) under this strategy (ties share the greedy mass)."""
        best = q_row == q_row.max()
        return best / best.sum()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description."""
        return {"kind": "greedy"}


class EpsilonGreedy:
    """With probability epsilon a uniformly random action, else the greedy one.

    ``epsilon`` is a number in [0, 1] or a schedule of the step count.
    """

    def __init__(self, epsilon: float | Schedule = 0.1) -> None:
        self.epsilon = as_schedule(epsilon, "epsilon", 0.0, 1.0)

    def select(self, q_row: np.ndarray, step: int, rng: np.random.Generator) -> int:
        """Choose an action."""
        if rng.random() < self.epsilon(step):
            return int(rng.integers(q_row.shape[0]))
        return greedy_action(q_row, rng)

    def probabilities(self, q_row: np.ndarray, step: int) -> np.ndarray:
        """P(a | s): epsilon / A everywhere plus (1 - epsilon) on the greedy actions."""
        epsilon = self.epsilon(step)
        best = q_row == q_row.max()
        return epsilon / q_row.shape[0] + (1.0 - epsilon) * best / best.sum()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description."""
        return {"kind": "epsilon_greedy", "epsilon": schedule_to_dict(self.epsilon)}

    def __repr__(self) -> str:
        return f"EpsilonGreedy({self.epsilon!r})"


class Softmax:
    """Boltzmann exploration: P(a | s) proportional to exp(Q(s, a) / temperature)."""

    def __init__(self, temperature: float | Schedule = 1.0) -> None:
        self.temperature = as_schedule(temperature, "temperature", 0.0, float("inf"))
        if isinstance(self.temperature, Constant) and self.temperature.value <= 0:
            raise ValueError(f"temperature must be positive; got {temperature!r}")

    def probabilities(self, q_row: np.ndarray, step: int) -> np.ndarray:
        """P(a | s) = softmax(Q(s, .) / temperature), computed stably."""
        temperature = self.temperature(step)
        if temperature <= 0:
            raise ValueError(f"temperature must be positive; got {temperature!r} at step {step}")
        logits = (q_row - q_row.max()) / temperature
        weights = np.exp(logits)
        return weights / weights.sum()

    def select(self, q_row: np.ndarray, step: int, rng: np.random.Generator) -> int:
        """Choose an action."""
        cumulative = np.cumsum(self.probabilities(q_row, step))
        return int(
            min(
                np.searchsorted(cumulative, rng.random() * cumulative[-1], "right"),
                q_row.shape[0] - 1,
            )
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description."""
        return {"kind": "softmax", "temperature": schedule_to_dict(self.temperature)}

    def __repr__(self) -> str:
        return f"Softmax({self.temperature!r})"


Exploration = EpsilonGreedy | Greedy | Softmax


# -- choices from given uniforms ------------------------------------------------------------
# Learners draw two uniforms per choice from a buffered stream (rlcore.tabular.streams) and
# choose with the functions below; the batched mode does the same arithmetic on arrays, so
# one seed gives the same actions in both.


def greedy_choice(row: Sequence[float], uniform: float) -> int:
    """Greedy action of a Python row, ties broken uniformly at random by ``uniform`` in [0, 1).

    The tie chosen is the k-th (from 0) with k = floor(uniform * number_of_ties).

    >>> greedy_choice([0.0, 1.0, 0.0, 1.0], 0.7)
    3
    """
    best = max(row)
    count = row.count(best)
    if count == 1:
        return row.index(best)
    rank = int(uniform * count)
    for action, value in enumerate(row):
        if value == best:
            if rank == 0:
                return action
            rank -= 1
    raise ValueError(f"row {row!r} has no maximum (NaN?)")


def epsilon_greedy_probabilities(row: Sequence[float], epsilon: float) -> list[float]:
    """P(a | s) of epsilon-greedy as a Python list.

    Bit for bit equal to :meth:`EpsilonGreedy.probabilities` (same operations, same order).
    """
    best = max(row)
    count = sum(1 for value in row if value == best)
    explore = epsilon / len(row)
    greedy = explore + (1.0 - epsilon) / count
    return [greedy if value == best else explore for value in row]


def choose(
    strategy: Exploration, row: list[float], step: int, u_explore: float, u_action: float
) -> int:
    """The action ``strategy`` takes in a state with Q-values ``row``, given two uniforms.

    Epsilon-greedy explores when ``u_explore < epsilon(step)`` and then takes action
    floor(u_action * A); otherwise, and for :class:`Greedy`, the greedy action with ties
    broken by ``u_action``. Softmax samples by inversion with ``u_explore``.
    """
    if isinstance(strategy, EpsilonGreedy):
        if u_explore < strategy.epsilon(step):
            return int(u_action * len(row))
        return greedy_choice(row, u_action)
    if isinstance(strategy, Greedy):
        return greedy_choice(row, u_action)
    probabilities = strategy.probabilities(np.asarray(row), step)
    cumulative = np.cumsum(probabilities)
    position = int(np.searchsorted(cumulative, u_explore * cumulative[-1], "right"))
    return min(position, len(row) - 1)


def strategy_probabilities(strategy: Exploration, row: list[float], step: int) -> list[float]:
    """P(a | s) under ``strategy`` as a Python list (fast path for epsilon-greedy and greedy)."""
    if isinstance(strategy, EpsilonGreedy):
        return epsilon_greedy_probabilities(row, strategy.epsilon(step))
    if isinstance(strategy, Greedy):
        return epsilon_greedy_probabilities(row, 0.0)
    return [float(p) for p in strategy.probabilities(np.asarray(row), step)]


def exploration_from_dict(description: dict[str, Any]) -> Exploration:
    """Rebuild a strategy from its ``to_dict()``."""
    kind = description.get("kind")
    if kind == "greedy":
        return Greedy()
    if kind == "epsilon_greedy":
        return EpsilonGreedy(schedule_from_dict(description["epsilon"]))
    if kind == "softmax":
        return Softmax(schedule_from_dict(description["temperature"]))
    raise ValueError(f"unknown exploration {kind!r}; known: greedy, epsilon_greedy, softmax")


def as_exploration(value: Any) -> Exploration:
    """An exploration strategy, or a number / schedule taken as epsilon-greedy's epsilon."""
    if isinstance(value, (EpsilonGreedy, Greedy, Softmax)):
        return value
    return EpsilonGreedy(value)
