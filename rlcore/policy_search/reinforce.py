"""REINFORCE: the likelihood-ratio policy gradient with reward-to-go and a baseline.

For a batch of N episodes,

    g = (1 / N) sum_episodes sum_t grad_theta log P(a_t | s_t; theta) (G_t - b_t) / sigma,
    G_t = sum_{k >= t} gamma^(k - t) r_k,

then theta <- theta + alpha g (Adam by default). b_t is a baseline fitted to earlier
episodes (:mod:`rlcore.policy_search.baselines`), sigma the running standard deviation of
the returns-to-go when ``normalize_returns`` (else 1). As is usual in practice, the
gamma^t factor of the exact discounted gradient is left out. An episode cut by a time
limit is treated as if it ended there (its reward-to-go counts no reward past the cut).

Reference: Williams (1992), "Simple statistical gradient-following algorithms for
connectionist reinforcement learning"; Sutton and Barto (2018), section 13.3-13.4.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rlcore.policy_search.baselines import BASELINES, RunningScale
from rlcore.policy_search.loop import PolicySearchLearner, check_positive, discounted_returns
from rlcore.policy_search.optimizers import OPTIMIZERS

__all__ = ["Episode", "Reinforce", "reinforce_gradient"]


@dataclass(frozen=True)
class Episode:
    """One finished episode: observations (T, ...), actions (T, ...), rewards (T,)."""

    observations: list[Any]
    actions: list[Any]
    rewards: np.ndarray


def reinforce_gradient(
    policy: Any,
    episodes: Sequence[Episode],
    gamma: float,
    *,
    baselines: Sequence[np.ndarray] | None = None,
    scale: float = 1.0,
) -> np.ndarray:
    """(1 / N) sum_episodes sum_t grad log P(a_t | s_t) (G_t - b_t) / scale, shape (P,).

    ``baselines[i]`` is b_t for episode i, shape (T_i,); None means b = 0.
    """
    gradient = np.zeros(np.asarray(policy.parameters).size)
    for index, episode in enumerate(episodes):
        advantages = discounted_returns(episode.rewards, gamma)
        if baselines is not None:
            advantages = advantages - baselines[index]
        gradient += policy.score(episode.observations, episode.actions, advantages / scale)
    return gradient / max(len(episodes), 1)


class Reinforce(PolicySearchLearner):
    """REINFORCE with reward-to-go, a baseline and return normalisation.

    theta <- theta + alpha (1 / N) sum sum_t grad log P(a_t | s_t; theta) (G_t - b_t) / sigma
    (see the module docstring). Shapes: theta (P,); b and G per episode (T,).

    Args:
        env: a Gymnasium env.
        policy: a policy object, a name in :data:`~rlcore.policy_search.POLICIES`, or
            ``"auto"``: the MLP softmax (Box observations, needs torch), tabular softmax
            (Discrete observations) or linear Gaussian (Box actions).
        learning_rate: alpha. The defaults (0.01, Adam, one episode per update) solve
            CartPole-v1 with the MLP policy (see bench/bench_policy_search.py).
        gamma: the discount of the reward-to-go.
        baseline: True or ``"running_mean"`` (a running mean of G_t per time step t),
            ``"learned"`` (a linear state value fitted by least squares), False for none.
        seed: fixes the run (env seeds, action draws, the MLP's initial weights).
        episodes_per_update: N, the episodes in each gradient.
        normalize_returns: divide advantages by the running std of the returns-to-go.
        optimizer: ``"adam"`` or ``"sgd"`` (plain gradient ascent).

    """

    algorithm: ClassVar[str] = "reinforce"
    auto_policy: ClassVar[str] = "mlp_softmax"

    def __init__(
        self,
        env: gym.Env[Any, Any],
        policy: Any = "auto",
        *,
        learning_rate: float = 0.01,
        gamma: float = 0.99,
        baseline: bool | str = True,
        seed: int = 0,
        episodes_per_update: int = 1,
        normalize_returns: bool = True,
        optimizer: str = "adam",
    ) -> None:
        super().__init__(env, policy, gamma=gamma, seed=seed)
        self.learning_rate = check_positive(learning_rate, "learning_rate")
        self.baseline_name = _baseline_name(baseline)
        self.baseline = BASELINES[self.baseline_name](env) if self.baseline_name else None
        self.episodes_per_update = check_positive(
            episodes_per_update, "episodes_per_update", integer=True
        )
        self.normalize_returns = bool(normalize_returns)
        if optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {sorted(OPTIMIZERS)}; got {optimizer!r}")
        self.optimizer_name = optimizer
        size = np.asarray(self.policy.parameters).size
        self.optimizer = OPTIMIZERS[optimizer](size, learning_rate=self.learning_rate)
        self.scale = RunningScale()
        self.num_updates = 0
        self.last_gradient = np.zeros(size)
        self._batch: list[Episode] = []
        self._trajectory: tuple[list[Any], list[Any], list[float]] = ([], [], [])

    def update(
        self,
        observation: Any,
        action: Any,
        reward: float,
        next_observation: Any,
        terminated: bool,
        truncated: bool = False,
    ) -> dict[str, float]:
        """Store one step; at the episode's end, learn from the batch once it is full.

        Returns ``{}`` inside an episode, ``rollout/episode_return`` at its end and, after a
        policy update, ``train/gradient_norm``.
        """
        observations, actions, rewards = self._trajectory
        observations.append(observation)
        actions.append(action)
        rewards.append(float(reward))
        if not (terminated or truncated):
            return {}
        episode = Episode(observations, actions, np.asarray(rewards, dtype=np.float64))
        self._trajectory = ([], [], [])
        self._record(float(episode.rewards.sum()), len(rewards))
        self._batch.append(episode)
        metrics = {"rollout/episode_return": self.episode_returns[-1]}
        if len(self._batch) >= self.episodes_per_update:
            metrics["train/gradient_norm"] = self._improve()
        return metrics

    def _improve(self) -> float:
        """One ascent step on the batch's gradient; the baseline and scale learn after."""
        baselines = None
        if self.baseline is not None:
            baselines = [
                self.baseline.values(e.observations, np.arange(e.rewards.size))
                for e in self._batch
            ]
        scale = self.scale.std if self.normalize_returns else 1.0
        gradient = reinforce_gradient(
            self.policy, self._batch, self.gamma, baselines=baselines, scale=scale
        )
        for episode in self._batch:
            returns = discounted_returns(episode.rewards, self.gamma)
            self.scale.update(returns)
            if self.baseline is not None:
                self.baseline.update(episode.observations, np.arange(returns.size), returns)
        theta = np.asarray(self.policy.parameters, dtype=np.float64)
        self.policy.parameters = self.optimizer.step(theta, gradient)
        self.last_gradient = gradient
        self.num_updates += 1
        self._batch = []
        return float(np.linalg.norm(gradient))

    def _episode(self) -> None:
        """Act -> step -> update, from a seeded reset to the episode's end."""
        self._trajectory = ([], [], [])
        observation = self.reset_episode(len(self.episode_returns))
        step, to_env = self.env.step, self.env_action
        while True:
            action = self.act(observation)
            next_observation, reward, terminated, truncated, _ = step(to_env(action))
            self.update(
                observation, action, float(reward), next_observation, terminated, truncated
            )
            if terminated or truncated:
                return
            observation = next_observation

    def hyperparameters(self) -> dict[str, Any]:
        """Constructor keyword arguments, for saving."""
        return {
            **super().hyperparameters(),
            "learning_rate": self.learning_rate,
            "baseline": self.baseline_name or False,
            "episodes_per_update": self.episodes_per_update,
            "normalize_returns": self.normalize_returns,
            "optimizer": self.optimizer_name,
        }

    def _state_arrays(self) -> dict[str, np.ndarray]:
        arrays, _ = self.optimizer.state()
        saved = {f"optimizer/{k}": v for k, v in arrays.items()}
        if self.baseline is not None:
            saved.update({f"baseline/{k}": v for k, v in self.baseline.state().items()})
        saved["last_gradient"] = self.last_gradient
        saved.update(_batch_arrays(self._batch))
        return saved

    def _state_metadata(self) -> dict[str, Any]:
        _, state = self.optimizer.state()
        return {"optimizer": state, "scale": self.scale.state(), "num_updates": self.num_updates}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        def group(prefix: str) -> dict[str, np.ndarray]:
            return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}

        self.optimizer.restore(group("optimizer/"), metadata["optimizer"])
        if self.baseline is not None:
            self.baseline.restore(group("baseline/"))
        self.scale.restore(metadata["scale"])
        self.num_updates = int(metadata["num_updates"])
        self.last_gradient = arrays["last_gradient"].copy()
        self._batch = _batch_from_arrays(arrays, self.env.action_space)


def _baseline_name(baseline: bool | str | None) -> str | None:
    if baseline is True:
        return "running_mean"
    if baseline is False or baseline is None:
        return None
    if baseline not in BASELINES:
        raise ValueError(
            f"baseline must be True, False or one of {sorted(BASELINES)}; got {baseline!r}"
        )
    return str(baseline)


def _batch_arrays(batch: list[Episode]) -> dict[str, np.ndarray]:
    """The finished episodes of a batch not yet learned from, concatenated."""
    if not batch:
        return {}
    return {
        "batch/observations": np.concatenate([np.asarray(e.observations) for e in batch]),
        "batch/actions": np.concatenate([np.asarray(e.actions) for e in batch]),
        "batch/rewards": np.concatenate([e.rewards for e in batch]),
        "batch/lengths": np.asarray([e.rewards.size for e in batch], dtype=np.int64),
    }


def _batch_from_arrays(arrays: dict[str, np.ndarray], action_space: Any) -> list[Episode]:
    if "batch/lengths" not in arrays:
        return []
    bounds = np.cumsum(np.concatenate([[0], arrays["batch/lengths"]]))
    discrete = isinstance(action_space, gym.spaces.Discrete)
    batch = []
    for start, stop in itertools.pairwise(bounds):
        observations = list(arrays["batch/observations"][start:stop])
        actions = [int(a) if discrete else a for a in arrays["batch/actions"][start:stop]]
        batch.append(Episode(observations, actions, arrays["batch/rewards"][start:stop].copy()))
    return batch
