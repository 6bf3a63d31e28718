"""The small protocols that consumers (evaluation, runner, CLI) depend on.

Learners of an MDP (tabular, model-based, deep, policy search) and bandit agents implement
these by shape; nothing inherits from them.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

__all__ = ["BanditAgent", "Learner"]


@runtime_checkable
class Learner(Protocol):
    """The chapter's learner in the learner/environment loop."""

    episode_returns: list[float]
    episode_lengths: list[int]

    def act(self, observation: Any) -> Any:
        """The action taken while learning (explores)."""

    def predict(self, observation: Any) -> Any:
        """The greedy (deterministic) action."""

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Learn from one step of experience; return metrics such as ``td_error``."""

    def learn(
        self,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[..., Any] | None = None,
        progress: bool = False,
    ) -> Learner:
        """Run the loop against the learner's environment: the contract of :mod:`rlcore.budget`.

        ``total_steps`` more steps and/or ``episodes`` more finished episodes, whichever ends
        first (step learners stop exactly at the step budget; whole-episode learners at the
        first episode end at or after it, the overshoot counted toward the next call).
        ``callback(learner)`` is called before the first step and at the points
        :class:`rlcore.budget.CallbackPoints` names (every ``callback.every`` steps, every
        ``callback.every_episodes`` episode ends); returning False stops. ``learn(a);
        learn(b)`` gives the same learner as ``learn(a + b)``.
        """

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save everything needed to resume, atomically, with no code in the file."""


@runtime_checkable
class BanditAgent(Protocol):
    """A bandit agent: choose an arm, then learn from its reward."""

    def select(self, context: Any = None) -> int:
        """The arm to pull."""

    def update(self, arm: int, reward: float, context: Any = None) -> None:
        """Learn from the reward of ``arm``."""
