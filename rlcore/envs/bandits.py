"""Bandit environments: k-armed, general reward distributions, contextual, and a Gymnasium wrapper.

The chapter's k-armed bandit (section 13.4) has arms ``a`` and a reward-probability function
``R_p(a, r)``: the probability that pulling ``a`` pays ``r``. Every environment here exposes

- ``pull(arm)`` (``pull(arm, context)`` where contextual) returning one reward,
- ``means``: the expected reward of each arm, shape ``(K,)`` (``(C, K)`` per context where
  contextual), and ``optimal_mean``: the best expected reward (averaged over the context
  distribution where contextual),
- ``seed`` and ``reseed(seed)``: every reward is drawn from a generator made from the seed.

>>> bandit = BernoulliBandit([0.2, 0.8], seed=1)
>>> bandit.optimal_mean
0.8
>>> rewards = [bandit.pull(1) for _ in range(5)]
>>> bandit.reseed(1)
>>> [bandit.pull(1) for _ in range(5)] == rewards
True
>>> general = Bandit([0.0, 1.0, 10.0], [[0.5, 0.5, 0.0], [0.9, 0.0, 0.1]])
>>> general.means.tolist()
[0.5, 1.0]
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from rlcore.seeding import make_rng, spawn_seeds

__all__ = [
    "Bandit",
    "BanditEnv",
    "BernoulliBandit",
    "ContextualBandit",
    "GaussianBandit",
    "LinearContextualBandit",
]

_SUM_TOLERANCE = 1e-8


def _finite_array(name: str, values: ArrayLike, ndim: int) -> np.ndarray:
    """Return ``values`` as a float array of ``ndim`` dimensions, checked finite and non-empty."""
    array = np.asarray(values, dtype=float)
    if array.ndim != ndim or array.size == 0:
        raise ValueError(f"{name} must be a non-empty {ndim}-D array; got shape {array.shape}")
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        index = tuple(int(i) for i in bad[0])
        shown = index[0] if ndim == 1 else index
        raise ValueError(f"{name}[{shown}] must be finite; got {array[index]}")
    return array


def _check_probability_rows(name: str, probabilities: np.ndarray) -> None:
    """Raise ValueError unless each row of ``probabilities`` is non-negative and sums to 1."""
    negative = np.argwhere(probabilities < 0)
    if negative.size:
        index = tuple(int(i) for i in negative[0])
        raise ValueError(f"{name}{list(index)} must be non-negative; got {probabilities[index]}")
    sums = probabilities.sum(axis=-1)
    for row, total in enumerate(np.atleast_1d(sums)):
        if abs(total - 1.0) > _SUM_TOLERANCE:
            raise ValueError(
                f"{name}[{row}] must sum to 1 (within {_SUM_TOLERANCE}); got {float(total)!r}"
            )


class _KArmedBandit:
    """Shared state of the k-armed bandits: means, seed and reward generator."""

    def __init__(self, means: np.ndarray, seed: int) -> None:
        self._means = means
        self._means.setflags(write=False)
        self._mean_list: list[float] = means.tolist()
        self.num_arms = int(means.size)
        self.reseed(seed)

    @property
    def means(self) -> np.ndarray:
        """Expected reward of each arm, shape (K,) (read-only)."""
        return self._means

    @property
    def optimal_mean(self) -> float:
        """The best arm's expected reward, max_a E[r | a]."""
        return float(self._means.max())

    def reseed(self, seed: int) -> None:
        """Restart the reward stream from ``seed``."""
        self.seed = seed
        self.reward_rng = make_rng(seed)

    def pull(self, arm: int) -> float:
        """Pull ``arm`` once and return its reward."""
        raise NotImplementedError

    def _check_arm(self, arm: int) -> None:
        if not 0 <= arm < self.num_arms:
            raise ValueError(f"arm must be in [0, {self.num_arms - 1}]; got {arm!r}")


class BernoulliBandit(_KArmedBandit):
    """The chapter's k-armed bandit with rewards in {0, 1}.

    Description: pulling arm ``a`` pays 1 with probability ``means[a]`` and 0 otherwise.
    Action space: arms 0..K-1. Observation space: none (see :class:`BanditEnv`).
    Reward: Bernoulli(means[a]). Episode end: every pull is one round.
    Arguments: ``means`` (K,) in [0, 1]; ``seed`` for the reward stream.
    """

    def __init__(self, means: ArrayLike, *, seed: int = 0) -> None:
        array = _finite_array("means", means, 1)
        outside = np.flatnonzero((array < 0) | (array > 1))
        if outside.size:
            arm = int(outside[0])
            raise ValueError(f"means[{arm}] must be in [0, 1]; got {array[arm]}")
        super().__init__(array, seed)

    def pull(self, arm: int) -> float:
        """Pull ``arm`` once and return its reward, 0.0 or 1.0."""
        self._check_arm(arm)
        return 1.0 if self.reward_rng.random() < self._mean_list[arm] else 0.0

    def sample_rewards(self, arms: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draw one reward for each entry of ``arms`` from ``rng`` (the batched runner's path)."""
        return (rng.random(arms.shape) < self._means[arms]).astype(float)


class GaussianBandit(_KArmedBandit):
    """A k-armed bandit with Gaussian rewards N(means[a], std[a]^2).

    Arguments: ``means`` (K,); ``std`` a positive number or one per arm; ``seed``.
    """

    def __init__(self, means: ArrayLike, std: float | ArrayLike = 1.0, *, seed: int = 0) -> None:
        array = _finite_array("means", means, 1)
        stds = np.broadcast_to(np.asarray(std, dtype=float), array.shape)
        bad = np.flatnonzero(~(np.isfinite(stds) & (stds > 0)))
        if bad.size:
            raise ValueError(f"std must be positive and finite; got {stds[int(bad[0])]}")
        self.std = stds.copy()
        self._std_list: list[float] = self.std.tolist()
        super().__init__(array, seed)

    def pull(self, arm: int) -> float:
        """Pull ``arm`` once and return a Gaussian reward."""
        self._check_arm(arm)
        normal = self.reward_rng.standard_normal()
        return self._mean_list[arm] + self._std_list[arm] * float(normal)

    def sample_rewards(self, arms: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draw one reward for each entry of ``arms`` from ``rng``."""
        return self._means[arms] + self.std[arms] * rng.standard_normal(arms.shape)


class Bandit(_KArmedBandit):
    """The general k-armed bandit: a reward set and one probability row per arm, R_p(a, r).

    ``reward_values`` is the reward set, shape (R,) shared by all arms or (K, R) per arm;
    ``reward_probabilities[a, j]`` is the probability that arm ``a`` pays ``reward_values[j]``
    (shape (K, R), rows non-negative and summing to 1). ``means[a] = sum_r r R_p(a, r)``.
    """

    def __init__(
        self, reward_values: ArrayLike, reward_probabilities: ArrayLike, *, seed: int = 0
    ) -> None:
        probabilities = _finite_array("reward_probabilities", reward_probabilities, 2)
        raw_values = np.asarray(reward_values, dtype=float)
        values = _finite_array("reward_values", raw_values, 2 if raw_values.ndim == 2 else 1)
        if values.ndim == 1 and values.shape[0] == probabilities.shape[1]:
            values = np.broadcast_to(values, probabilities.shape)
        if values.shape != probabilities.shape:
            raise ValueError(
                f"reward_values has shape {np.shape(reward_values)} but reward_probabilities has "
                f"shape {probabilities.shape}; they must agree (R,) or (K, R) with (K, R)"
            )
        _check_probability_rows("reward_probabilities", probabilities)
        self.reward_values = values.copy()
        self.reward_probabilities = probabilities
        cumulative = np.cumsum(probabilities, axis=1)
        cumulative[:, -1] = np.inf  # a uniform draw always lands in some reward
        self._cumulative = cumulative
        self._cumulative_lists = [row.tolist() for row in cumulative]
        self._value_lists = [row.tolist() for row in self.reward_values]
        super().__init__((probabilities * values).sum(axis=1), seed)

    def pull(self, arm: int) -> float:
        """Pull ``arm`` once and return one of its reward values, drawn with R_p(arm, .)."""
        self._check_arm(arm)
        index = bisect.bisect_right(self._cumulative_lists[arm], self.reward_rng.random())
        return self._value_lists[arm][index]

    def sample_rewards(self, arms: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Draw one reward for each entry of ``arms`` from ``rng``."""
        uniforms = rng.random(arms.shape)
        index = (uniforms[..., None] >= self._cumulative[arms]).sum(axis=-1)
        return self.reward_values[arms, index]


def _context_distribution(probabilities: ArrayLike | None, num_contexts: int) -> np.ndarray:
    if probabilities is None:
        return np.full(num_contexts, 1.0 / num_contexts)
    array = _finite_array("context_probabilities", probabilities, 1)
    if array.size != num_contexts:
        raise ValueError(
            f"context_probabilities has {array.size} entries; expected one per context "
            f"({num_contexts})"
        )
    _check_probability_rows("context_probabilities", array[None, :])
    return array


class ContextualBandit:
    """The chapter's contextual bandit: each context has its own k-armed bandit.

    Each round a context ``c`` is drawn from ``context_probabilities`` (uniform by default) by
    :meth:`draw_context`; pulling ``arm`` in context ``c`` pays like ``bandits[c]``. Give
    ``bandits`` as a (C, K) array of Bernoulli means, or a sequence of bandit environments with
    the same number of arms. ``means`` has shape (C, K); ``optimal_mean`` is
    ``sum_c p(c) max_a means[c, a]``.
    """

    def __init__(
        self,
        bandits: ArrayLike | Sequence[_KArmedBandit],
        context_probabilities: ArrayLike | None = None,
        *,
        seed: int = 0,
    ) -> None:
        if isinstance(bandits, Sequence) and bandits and isinstance(bandits[0], _KArmedBandit):
            self.bandits: list[_KArmedBandit] = list(bandits)  # type: ignore[arg-type]
        else:
            rows = _finite_array("bandits", bandits, 2)  # type: ignore[arg-type]
            self.bandits = [BernoulliBandit(row) for row in rows]
        arms = {bandit.num_arms for bandit in self.bandits}
        if len(arms) != 1:
            raise ValueError(f"every context's bandit must have the same arms; got {sorted(arms)}")
        self.num_arms = arms.pop()
        self.num_contexts = len(self.bandits)
        self.context_probabilities = _context_distribution(context_probabilities, self.num_contexts)
        self.means = np.stack([bandit.means for bandit in self.bandits])
        self.optimal_mean = float(self.context_probabilities @ self.means.max(axis=1))
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """Restart the context stream and every context's reward stream from ``seed``."""
        self.seed = seed
        seeds = spawn_seeds(seed, self.num_contexts + 1)
        self.context_rng = make_rng(seeds[0])
        for bandit, child in zip(self.bandits, seeds[1:], strict=False):
            bandit.reseed(child)

    def draw_context(self) -> int:
        """Draw the next round's context index from the context distribution."""
        return int(self.context_rng.choice(self.num_contexts, p=self.context_probabilities))

    def context_means(self, context: int) -> np.ndarray:
        """Expected reward of each arm in ``context``, shape (K,)."""
        return self.means[context]

    def pull(self, arm: int, context: int) -> float:
        """Pull ``arm`` in ``context`` and return its reward."""
        if not 0 <= context < self.num_contexts:
            raise ValueError(f"context must be in [0, {self.num_contexts - 1}]; got {context!r}")
        return self.bandits[context].pull(arm)


class LinearContextualBandit:
    """A linear contextual bandit: reward = theta_a . x + Gaussian noise.

    Each round a feature vector ``x`` is drawn from the rows of ``features`` (C, d) with
    ``context_probabilities``; ``arm_parameters`` (K, d) holds each arm's theta_a. The context
    handed to agents is the feature vector itself. ``means = features @ arm_parameters.T``
    has shape (C, K). :meth:`random` builds a problem with unit-norm features and parameters.
    """

    def __init__(
        self,
        arm_parameters: ArrayLike,
        features: ArrayLike,
        *,
        context_probabilities: ArrayLike | None = None,
        noise_std: float = 0.1,
        seed: int = 0,
    ) -> None:
        self.arm_parameters = _finite_array("arm_parameters", arm_parameters, 2)
        self.features = _finite_array("features", features, 2)
        if self.features.shape[1] != self.arm_parameters.shape[1]:
            raise ValueError(
                f"features have dimension {self.features.shape[1]} but arm_parameters have "
                f"dimension {self.arm_parameters.shape[1]}"
            )
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be non-negative and finite; got {noise_std}")
        self.noise_std = float(noise_std)
        self.num_arms, self.dimension = self.arm_parameters.shape
        self.num_contexts = self.features.shape[0]
        self.context_probabilities = _context_distribution(context_probabilities, self.num_contexts)
        self.means = self.features @ self.arm_parameters.T
        self.optimal_mean = float(self.context_probabilities @ self.means.max(axis=1))
        self.reseed(seed)

    @classmethod
    def random(
        cls, num_arms: int, dimension: int, *, num_contexts: int = 100, noise_std: float = 0.1,
        seed: int = 0,
    ) -> LinearContextualBandit:
        """Return a problem with unit-norm arm parameters and features drawn from ``seed``."""
        rng = make_rng(seed)
        parameters = rng.standard_normal((num_arms, dimension))
        features = rng.standard_normal((num_contexts, dimension))
        parameters /= np.linalg.norm(parameters, axis=1, keepdims=True)
        features /= np.linalg.norm(features, axis=1, keepdims=True)
        return cls(parameters, features, noise_std=noise_std, seed=seed)

    def reseed(self, seed: int) -> None:
        """Restart the context and reward streams from ``seed``."""
        self.seed = seed
        self.reward_rng = make_rng(seed)

    def draw_context(self) -> np.ndarray:
        """Draw the next round's feature vector, shape (d,)."""
        row = self.reward_rng.choice(self.num_contexts, p=self.context_probabilities)
        return self.features[row]

    def context_means(self, context: np.ndarray) -> np.ndarray:
        """Expected reward of each arm for feature vector ``context``, shape (K,)."""
        return self.arm_parameters @ np.asarray(context, dtype=float)

    def pull(self, arm: int, context: np.ndarray) -> float:
        """Pull ``arm`` for feature vector ``context`` and return a noisy linear reward."""
        if not 0 <= arm < self.num_arms:
            raise ValueError(f"arm must be in [0, {self.num_arms - 1}]; got {arm!r}")
        mean = float(self.arm_parameters[arm] @ np.asarray(context, dtype=float))
        return mean + self.noise_std * float(self.reward_rng.standard_normal())


AnyBandit = _KArmedBandit | ContextualBandit | LinearContextualBandit


class BanditEnv(gym.Env[Any, np.int64]):
    """A one-step Gymnasium environment over a bandit, so bandits run through the generic loop.

    Description: each episode is one round: ``reset`` shows the context, ``step(arm)`` pulls.
    Action space: ``Discrete(K)``. Observation space: ``Discrete(1)`` (always 0) for a k-armed
    bandit, ``Discrete(C)`` for :class:`ContextualBandit`, ``Box(d)`` for
    :class:`LinearContextualBandit`. Starting state: a context drawn from the context
    distribution. Reward: the pulled arm's reward. Episode end: terminated after one step.
    Arguments: ``bandit``; ``reset(seed=s)`` reseeds the bandit with ``s``.
    """

    metadata = {"render_modes": []}  # noqa: RUF012  (Gymnasium declares it per instance)

    def __init__(self, bandit: AnyBandit) -> None:
        self.bandit = bandit
        self.action_space = gym.spaces.Discrete(bandit.num_arms)
        self.observation_space: gym.Space[Any]
        if isinstance(bandit, LinearContextualBandit):
            low, high = bandit.features.min(axis=0), bandit.features.max(axis=0)
            self.observation_space = gym.spaces.Box(low, high, dtype=np.float64)
        elif isinstance(bandit, ContextualBandit):
            self.observation_space = gym.spaces.Discrete(bandit.num_contexts)
        else:
            self.observation_space = gym.spaces.Discrete(1)
        self._context: Any = None

    def _observation(self) -> Any:
        if isinstance(self.bandit, LinearContextualBandit):
            return np.asarray(self._context, dtype=np.float64).copy()
        return np.int64(self._context if self._context is not None else 0)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start a one-round episode; a ``seed`` reseeds the bandit."""
        super().reset(seed=seed)
        if seed is not None:
            self.bandit.reseed(seed)
        bandit = self.bandit
        self._context = bandit.draw_context() if not isinstance(bandit, _KArmedBandit) else None
        return self._observation(), {}

    def step(self, action: np.int64) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Pull ``action``; the episode terminates after this one step."""
        arm = int(action)
        if isinstance(self.bandit, _KArmedBandit):
            reward = self.bandit.pull(arm)
        else:
            reward = self.bandit.pull(arm, self._context)
        return self._observation(), float(reward), True, False, {}
