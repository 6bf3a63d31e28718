"""Monte Carlo evaluation of a learner's greedy policy, for envs without a known model.

>>> from rlcore.envs import HallwayEnv
>>> class Right:
...     def predict(self, state):
...         return 1
>>> result = evaluate(Right(), HallwayEnv(), episodes=3, seed=0)
>>> result.mean_return, result.mean_length
(1000.0, 4.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["EvaluationResult", "evaluate"]


@dataclass(frozen=True)
class EvaluationResult:
    """Returns and lengths of ``episodes`` greedy episodes, shapes (episodes,)."""

    returns: np.ndarray
    """Undiscounted return of each episode."""
    lengths: np.ndarray
    """Steps of each episode."""
    truncated: np.ndarray
    """Whether each episode was cut by a time limit (the env's, or ``max_episode_steps``)."""

    @property
    def mean_return(self) -> float:
        """The average return."""
        return float(np.mean(self.returns))

    @property
    def std_return(self) -> float:
        """The standard deviation of the returns."""
        return float(np.std(self.returns))

    @property
    def mean_length(self) -> float:
        """The average episode length."""
        return float(np.mean(self.lengths))

    @property
    def standard_error(self) -> float:
        """Standard error of :attr:`mean_return`."""
        count = self.returns.size
        return float(np.std(self.returns, ddof=1) / np.sqrt(count)) if count > 1 else float("nan")


def evaluate(
    agent: Any,
    env: gym.Env[Any, Any],
    *,
    episodes: int,
    seed: int,
    max_episode_steps: int = 10_000,
) -> EvaluationResult:
    """Run ``episodes`` episodes with ``agent.predict`` and return their statistics.

    The first reset is ``env.reset(seed=seed)``, later ones continue the env's generator, so
    the result is reproducible. Episodes longer than ``max_episode_steps`` are cut (a greedy
    policy may loop forever in an env without a time limit). Use an env other than the one
    a learner trains on, which would otherwise lose its episode in progress.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer; got {episodes!r}")
    if isinstance(max_episode_steps, bool) or max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be a positive integer; got {max_episode_steps!r}")
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    cut = np.zeros(episodes, dtype=bool)
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed if episode == 0 else None)
        total, length, done, truncated = 0.0, 0, False, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(agent.predict(observation))
            total += float(reward)
            length += 1
            truncated = bool(truncated) or (not terminated and length >= max_episode_steps)
            done = bool(terminated) or truncated
        returns[episode], lengths[episode], cut[episode] = total, length, truncated
    return EvaluationResult(returns, lengths, cut)
