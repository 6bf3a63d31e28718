"""Linear policies over features phi(s): a softmax for Discrete actions, a Gaussian for Box.

Features phi(s) are the flattened observation plus a constant 1, a one-hot state for
Discrete observations, or a user function ``features(observation) -> (F,)``. See
:mod:`rlcore.policy_search.policies` for the interface every policy offers.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rlcore.policy_search.policies import (
    Features,
    _discrete_actions,
    _Softmax,
    check_finite_parameters,
    observation_size,
    softmax,
)
from rlcore.validation import check_integer

__all__ = ["LinearGaussianPolicy", "LinearSoftmaxPolicy"]


class _Linear:
    """Features phi(s): the flattened observation plus a constant 1, or a user function."""

    observation_size: int
    num_features: int
    _features: Features | None
    _one_hot: bool

    def _setup_features(
        self, observation_size: int, features: Features | None, one_hot: bool
    ) -> None:
        self.observation_size = check_integer(observation_size, "observation_size", minimum=1)
        self._features, self._one_hot = features, bool(one_hot)
        if features is not None:
            self.num_features = int(np.asarray(features(np.zeros(observation_size))).size)
        else:
            self.num_features = observation_size + (0 if one_hot else 1)

    def features(self, observation: Any) -> np.ndarray:
        """phi(observation), shape (F,)."""
        if self._features is not None:
            return np.asarray(self._features(observation), dtype=np.float64).reshape(-1)
        if self._one_hot:
            phi = np.zeros(self.num_features)
            phi[int(observation)] = 1.0
            return phi
        phi = np.ones(self.num_features)
        phi[:-1] = np.asarray(observation, dtype=np.float64).reshape(-1)
        return phi

    def feature_matrix(self, observations: Any) -> np.ndarray:
        """Phi for a batch of observations, shape (T, F)."""
        if self._features is not None or self._one_hot:
            return np.stack([self.features(obs) for obs in observations])
        batch = np.asarray(observations, dtype=np.float64).reshape(-1, self.observation_size)
        return np.hstack([batch, np.ones((batch.shape[0], 1))])

    def _check_saveable(self) -> None:
        if self._features is not None:
            raise ValueError(
                "a policy with a user feature function cannot be saved (no code goes into "
                "files); rebuild it and set its parameters instead"
            )


class LinearSoftmaxPolicy(_Linear, _Softmax):
    """A softmax over linear preferences: P(a | s) proportional to exp(phi(s) . theta[:, a]).

    grad_theta log P(a | s) = phi(s) (onehot(a) - P(. | s))^T (Sutton and Barto, 2018,
    eq. 13.3 with linear preferences). Shapes: phi(s) (F,), theta (F, A), flattened (F * A,).
    Features: the observation plus a bias 1 (F = observation_size + 1), a one-hot state for
    Discrete observations (``one_hot=True``), or ``features(observation) -> (F,)``.

    >>> policy = LinearSoftmaxPolicy(observation_size=1, num_actions=2)
    >>> policy.parameters = [1.0, -1.0, 0.0, 0.0]  # theta[0] weighs the observation
    >>> round(float(policy.probabilities([0.5])[0]), 4)  # 1 / (1 + e^-1)
    0.7311
    """

    name: ClassVar[str] = "linear_softmax"

    def __init__(
        self,
        observation_size: int,
        num_actions: int,
        *,
        features: Features | None = None,
        one_hot: bool = False,
    ) -> None:
        self._setup_features(observation_size, features, one_hot)
        self.num_actions = check_integer(num_actions, "num_actions", minimum=1)
        self._theta = np.zeros((self.num_features, self.num_actions))

    @classmethod
    def for_env(cls, env: gym.Env[Any, Any], *, seed: int = 0) -> LinearSoftmaxPolicy:
        """A uniform policy over an env's Discrete actions (one-hot Discrete observations)."""
        num_actions = _discrete_actions(env, cls.__name__)
        one_hot = isinstance(env.observation_space, gym.spaces.Discrete)
        return cls(observation_size(env), num_actions, one_hot=one_hot)

    def _logits(self, observation: Any) -> np.ndarray:
        return self.features(observation) @ self._theta

    def score(self, observations: Any, actions: Any, weights: np.ndarray) -> np.ndarray:
        """sum_t w_t phi(s_t) (onehot(a_t) - P(. | s_t))^T, flat (F * A,)."""
        phi = self.feature_matrix(observations)
        actions = np.asarray(actions, dtype=np.int64).reshape(-1)
        weights = np.asarray(weights, dtype=np.float64).reshape(-1)
        terms = -softmax(phi @ self._theta) * weights[:, None]
        terms[np.arange(actions.size), actions] += weights
        return (phi.T @ terms).reshape(-1)

    def config(self) -> dict[str, Any]:
        """Constructor arguments (a user feature function cannot be saved)."""
        self._check_saveable()
        return {
            "observation_size": self.observation_size,
            "num_actions": self.num_actions,
            "one_hot": self._one_hot,
        }


class LinearGaussianPolicy(_Linear):
    """A Gaussian over Box actions: a ~ N(phi(s) . W, diag(exp(2 log_std))).

    log P(a | s) = sum_d [-(a_d - mu_d)^2 / (2 sigma_d^2) - log sigma_d - log(2 pi) / 2];
    grad_W = phi(s) ((a - mu) / sigma^2)^T and grad_log_std = (a - mu)^2 / sigma^2 - 1
    (Williams, 1992). Shapes: phi(s) (F,), W (F, D), log_std (D,); theta = [W.flat, log_std],
    (F * D + D,). Actions are not clipped here; the learners clip what they send to the env.

    >>> policy = LinearGaussianPolicy(observation_size=1, action_size=1)
    >>> round(policy.density([0.0], [0.0]), 4)  # N(0; 0, 1)
    0.3989
    """

    name: ClassVar[str] = "linear_gaussian"

    def __init__(
        self,
        observation_size: int,
        action_size: int,
        *,
        features: Features | None = None,
        one_hot: bool = False,
        log_std: float = 0.0,
    ) -> None:
        self._setup_features(observation_size, features, one_hot)
        self.action_size = check_integer(action_size, "action_size", minimum=1)
        if not math.isfinite(log_std):
            raise ValueError(f"log_std must be finite; got {log_std!r}")
        self.initial_log_std = float(log_std)
        self._weights = np.zeros((self.num_features, self.action_size))
        self._log_std = np.full(self.action_size, self.initial_log_std)

    @classmethod
    def for_env(cls, env: gym.Env[Any, Any], *, seed: int = 0) -> LinearGaussianPolicy:
        """A zero-mean, unit-deviation policy sized for an env with Box actions."""
        space = env.action_space
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"{cls.__name__} needs a Box action space; got {space}")
        one_hot = isinstance(env.observation_space, gym.spaces.Discrete)
        return cls(observation_size(env), math.prod(space.shape), one_hot=one_hot)

    @property
    def parameters(self) -> np.ndarray:
        """Theta = [W.flat, log_std], shape (F * D + D,) (a copy; assign to change it)."""
        return np.concatenate([self._weights.reshape(-1), self._log_std])

    @parameters.setter
    def parameters(self, value: Any) -> None:
        theta = check_finite_parameters(value, self._weights.size + self.action_size)
        self._weights = np.array(theta[: self._weights.size].reshape(self._weights.shape))
        self._log_std = theta[self._weights.size :].copy()

    @property
    def num_parameters(self) -> int:
        """P = F * D + D."""
        return int(self._weights.size + self.action_size)

    def mean(self, observation: Any) -> np.ndarray:
        """mu(s) = phi(s) . W, shape (D,)."""
        return self.features(observation) @ self._weights

    @property
    def std(self) -> np.ndarray:
        """Sigma = exp(log_std), shape (D,)."""
        return np.exp(self._log_std)

    def sample(self, observation: Any, rng: np.random.Generator) -> np.ndarray:
        """mu(s) + sigma * z with z ~ N(0, I) from ``rng``, shape (D,)."""
        return self.mean(observation) + self.std * rng.standard_normal(self.action_size)

    def mode(self, observation: Any) -> np.ndarray:
        """The mean mu(s), shape (D,)."""
        return self.mean(observation)

    def log_prob(self, observation: Any, action: Any) -> float:
        """Log N(action; mu(s), diag(sigma^2))."""
        z = (np.asarray(action, dtype=np.float64).reshape(-1) - self.mean(observation)) / self.std
        normaliser = 0.5 * self.action_size * np.log(2 * np.pi)
        return float(np.sum(-0.5 * z**2 - self._log_std) - normaliser)

    def density(self, observation: Any, action: Any) -> float:
        """The probability density N(action; mu(s), diag(sigma^2))."""
        return math.exp(self.log_prob(observation, action))

    def grad_log_prob(self, observation: Any, action: Any) -> np.ndarray:
        """grad_theta log N(action; mu(s), sigma^2), shape (F * D + D,)."""
        return self.score([observation], [action], np.ones(1))

    def score(self, observations: Any, actions: Any, weights: np.ndarray) -> np.ndarray:
        """sum_t w_t grad_theta log N(a_t; mu(s_t), sigma^2), shape (F * D + D,)."""
        phi = self.feature_matrix(observations)
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, self.action_size)
        weights = np.asarray(weights, dtype=np.float64).reshape(-1, 1)
        variance = self.std**2
        residual = actions - phi @ self._weights
        grad_weights = phi.T @ (weights * residual / variance)
        grad_log_std = np.sum(weights * (residual**2 / variance - 1.0), axis=0)
        return np.concatenate([grad_weights.reshape(-1), grad_log_std])

    def config(self) -> dict[str, Any]:
        """Constructor arguments (a user feature function cannot be saved)."""
        self._check_saveable()
        return {
            "observation_size": self.observation_size,
            "action_size": self.action_size,
            "one_hot": self._one_hot,
            "log_std": self.initial_log_std,
        }
