"""Baselines b for REINFORCE and the running scale used to normalise returns.

A baseline that does not depend on the action taken leaves the policy gradient unbiased,
E[grad log P(a | s) b(s)] = 0, and lowers its variance (Williams, 1992; Sutton and Barto,
2018, 13.4). Two are offered, each fitted only to earlier episodes:

- :class:`RunningMeanBaseline`: b_t, one running mean of the reward-to-go G_t per time step
  t of the episode (the mean of the first visits, then an exponential average);
- :class:`LinearValueBaseline`: a learned state value b(s) = w . phi(s), phi(s) the
  observation plus a bias (one-hot for Discrete observations), fitted by exponentially
  weighted ridge regression on (phi(s_t), G_t).

:class:`RunningScale` keeps the running standard deviation of the returns-to-go (Welford)
by which advantages are divided when ``normalize_returns`` is on.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.policy_search.policies import observation_size

__all__ = ["BASELINES", "LinearValueBaseline", "RunningMeanBaseline", "RunningScale"]


class RunningMeanBaseline:
    """b_t <- b_t + max(1 / n_t, 1 - decay) (G_t - b_t), per time step t; shapes (T,)."""

    def __init__(self, env: gym.Env[Any, Any], *, decay: float = 0.9) -> None:
        self.decay = float(decay)
        self.means = np.zeros(0)
        self.counts = np.zeros(0, dtype=np.int64)

    def _grow(self, length: int) -> None:
        if length > self.means.size:
            extra = length - self.means.size
            self.means = np.concatenate([self.means, np.zeros(extra)])
            self.counts = np.concatenate([self.counts, np.zeros(extra, dtype=np.int64)])

    def values(self, observations: Any, timesteps: np.ndarray) -> np.ndarray:
        """b_t for each step of an episode, shape (T,); 0 for steps never seen."""
        self._grow(int(timesteps.max(initial=-1)) + 1)
        return self.means[timesteps].copy()

    def update(self, observations: Any, timesteps: np.ndarray, returns: np.ndarray) -> None:
        """Move b_t toward the returns-to-go G_t of one episode."""
        self._grow(int(timesteps.max(initial=-1)) + 1)
        self.counts[timesteps] += 1
        rate = np.maximum(1.0 / self.counts[timesteps], 1.0 - self.decay)
        self.means[timesteps] += rate * (returns - self.means[timesteps])

    def state(self) -> dict[str, np.ndarray]:
        """Arrays to save."""
        return {"means": self.means, "counts": self.counts}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Put back what :meth:`state` gave."""
        self.means, self.counts = arrays["means"].copy(), arrays["counts"].copy()


class LinearValueBaseline:
    """A learned state value b(s) = w . phi(s), fitted by exponentially weighted ridge regression.

    w = (sum_k lambda^k Phi_k^T Phi_k + ridge I)^-1 sum_k lambda^k Phi_k^T G_k.

    Shapes: phi(s) (F,), w (F,); Phi_k (T_k, F) and G_k (T_k,) from the k-th last episode.
    """

    def __init__(
        self, env: gym.Env[Any, Any], *, forgetting: float = 0.9, ridge: float = 1e-3
    ) -> None:
        self.one_hot = isinstance(env.observation_space, gym.spaces.Discrete)
        size = observation_size(env)
        self.num_features = size if self.one_hot else size + 1
        self.forgetting, self.ridge = float(forgetting), float(ridge)
        self.gram = np.zeros((self.num_features, self.num_features))
        self.moment = np.zeros(self.num_features)
        self.weights = np.zeros(self.num_features)

    def _features(self, observations: Any) -> np.ndarray:
        if self.one_hot:
            states = np.asarray(observations, dtype=np.int64).reshape(-1)
            return np.eye(self.num_features)[states]
        batch = np.asarray(observations, dtype=np.float64).reshape(len(observations), -1)
        return np.hstack([batch, np.ones((batch.shape[0], 1))])

    def values(self, observations: Any, timesteps: np.ndarray) -> np.ndarray:
        """b(s_t) for each step of an episode, shape (T,)."""
        return self._features(observations) @ self.weights

    def update(self, observations: Any, timesteps: np.ndarray, returns: np.ndarray) -> None:
        """Add one episode to the weighted least-squares fit and solve for w."""
        phi = self._features(observations)
        self.gram = self.forgetting * self.gram + phi.T @ phi
        self.moment = self.forgetting * self.moment + phi.T @ returns
        system = self.gram + self.ridge * np.eye(self.num_features)
        self.weights = np.asarray(np.linalg.solve(system, self.moment), dtype=np.float64)

    def state(self) -> dict[str, np.ndarray]:
        """Arrays to save."""
        return {"gram": self.gram, "moment": self.moment, "weights": self.weights}

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Put back what :meth:`state` gave."""
        self.gram, self.moment = arrays["gram"].copy(), arrays["moment"].copy()
        self.weights = arrays["weights"].copy()


BASELINES: dict[str, type[RunningMeanBaseline] | type[LinearValueBaseline]] = {
    "running_mean": RunningMeanBaseline,
    "learned": LinearValueBaseline,
}
"""Baseline name -> class; ``baseline=True`` means ``"running_mean"``."""


class RunningScale:
    """The running standard deviation of every return-to-go seen (Welford's algorithm)."""

    def __init__(self) -> None:
        self.count, self.mean, self.sum_squares = 0, 0.0, 0.0

    @property
    def std(self) -> float:
        """Sqrt of the (population) variance; 1 until two values are seen."""
        if self.count < 2 or self.sum_squares <= 0.0:
            return 1.0
        return float(np.sqrt(self.sum_squares / self.count))

    def update(self, values: np.ndarray) -> None:
        """Add ``values`` (batched Welford / Chan et al. update)."""
        if values.size == 0:
            return
        count = self.count + values.size
        batch_mean = float(values.mean())
        delta = batch_mean - self.mean
        batch_squares = float(((values - batch_mean) ** 2).sum())
        self.sum_squares += batch_squares + delta**2 * self.count * values.size / count
        self.mean += delta * values.size / count
        self.count = count

    def state(self) -> dict[str, float]:
        """JSON to save."""
        return {"count": self.count, "mean": self.mean, "sum_squares": self.sum_squares}

    def restore(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        self.count, self.mean = int(state["count"]), float(state["mean"])
        self.sum_squares = float(state["sum_squares"])
