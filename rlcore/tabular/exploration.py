"""Exploration strategies over a row of Q-values: epsilon-greedy, greedy, softmax.

Each strategy chooses an action from Q(s, .) with the learner's own generator. Greedy
choices break ties uniformly at random (a zero-initialised table otherwise always picks
action 0, which never leaves FrozenLake 8x8's start); :meth:`greedy_action` with
``rng=None`` breaks ties toward the lowest action, as ``predict`` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rlcore.tabular.schedules import Constant, Schedule, as_schedule, schedule_to_dict

__all__ = ["EpsilonGreedy", "Exploration", "Greedy", "Softmax", "greedy_action"]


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
