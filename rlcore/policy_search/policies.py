"""Stochastic, differentiable policies P(a | s; theta) in NumPy (Definition 46, Concept 47).

Every policy keeps its parameters theta as one flat float64 array (``parameters``, shape
(P,)) and offers, for an observation s and an action a:

- ``probabilities(s) -> (A,)`` (softmax policies) or ``density(s, a)`` (Gaussian);
- ``sample(s, rng)``: one action drawn with the caller's generator. Softmax policies use one
  uniform u per draw and invert the cumulative distribution, so equal generator states give
  equal actions at nearby parameters (what common random numbers need);
- ``mode(s)``: the most probable action (the learners' ``predict``);
- ``log_prob(s, a)`` and ``grad_log_prob(s, a) -> (P,)``: log P(a | s; theta) and its gradient
  with respect to theta, analytic;
- ``score(observations, actions, weights) -> (P,)``: sum_t w_t grad log P(a_t | s_t; theta),
  batched over an episode, which is all REINFORCE needs.

For a softmax over preferences h(s, .; theta): P(a | s) = exp h(s, a) / sum_b exp h(s, b) and
grad log P(a | s) = grad h(s, a) - sum_b P(b | s) grad h(s, b) (Sutton and Barto, 2018, 13.2).

The registry :data:`POLICIES` maps each policy's name to ``"module:Class"``: the tabular
softmax is here, the linear policies in :mod:`rlcore.policy_search.linear`, and the torch MLP
policy in :mod:`rlcore.policy_search.mlp`, imported only when it is asked for.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import Any, ClassVar, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from rlcore.validation import check_integer

__all__ = [
    "POLICIES",
    "Policy",
    "TabularSoftmaxPolicy",
    "auto_policy_name",
    "make_policy",
    "policy_class",
]

Features = Callable[[Any], np.ndarray]

POLICIES: dict[str, str] = {
    "tabular_softmax": "rlcore.policy_search.policies:TabularSoftmaxPolicy",
    "linear_softmax": "rlcore.policy_search.linear:LinearSoftmaxPolicy",
    "linear_gaussian": "rlcore.policy_search.linear:LinearGaussianPolicy",
    "mlp_softmax": "rlcore.policy_search.mlp:MLPSoftmaxPolicy",
}
"""Policy name -> ``"module:Class"``; the one table that names accepted by learners use."""


@runtime_checkable
class Policy(Protocol):
    """What the policy-search learners need from a policy (all policies here have it)."""

    name: ClassVar[str]

    @property
    def parameters(self) -> np.ndarray:
        """theta, flat, shape (P,)."""

    @parameters.setter
    def parameters(self, value: np.ndarray) -> None: ...

    def sample(self, observation: Any, rng: np.random.Generator) -> Any:
        """One action drawn from P(. | observation; theta)."""

    def mode(self, observation: Any) -> Any:
        """The most probable action."""

    def log_prob(self, observation: Any, action: Any) -> float:
        """Log P(action | observation; theta)."""

    def grad_log_prob(self, observation: Any, action: Any) -> np.ndarray:
        """grad_theta log P(action | observation; theta), shape (P,)."""

    def score(self, observations: Any, actions: Any, weights: np.ndarray) -> np.ndarray:
        """sum_t weights[t] grad log P(actions[t] | observations[t]), shape (P,)."""

    def config(self) -> dict[str, Any]:
        """The constructor's JSON-serialisable arguments (parameters excluded)."""


def policy_class(name: str) -> type[Any]:
    """The policy class registered under ``name`` (imports its module on demand)."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {sorted(POLICIES)}")
    module, attribute = POLICIES[name].split(":")
    return getattr(importlib.import_module(module), attribute)


def auto_policy_name(env: gym.Env[Any, Any], box_observations: str) -> str:
    """The policy ``"auto"`` picks for ``env``.

    Linear Gaussian for Box actions, tabular softmax for Discrete observations, else
    ``box_observations``.
    """
    if isinstance(env.action_space, gym.spaces.Box):
        return "linear_gaussian"
    if isinstance(env.observation_space, gym.spaces.Discrete):
        return "tabular_softmax"
    return box_observations


def make_policy(
    policy: Any, env: gym.Env[Any, Any], *, seed: int = 0, auto: str = "linear_softmax"
) -> Any:
    """``policy`` itself, or the policy named ``policy`` sized for ``env`` by ``for_env``.

    ``"auto"`` means :func:`auto_policy_name` with ``auto`` for Box observations.
    """
    if policy == "auto":
        policy = auto_policy_name(env, auto)
    if isinstance(policy, str):
        return policy_class(policy).for_env(env, seed=seed)
    if not isinstance(policy, Policy):
        raise ValueError(
            f"policy must be a policy object or one of {sorted(POLICIES)}; got {policy!r}"
        )
    return policy


def check_finite_parameters(value: Any, size: int) -> np.ndarray:
    """``value`` as a float64 (size,) array, or a ValueError naming the bad entry."""
    array = np.array(value, dtype=np.float64).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"parameters must have {size} entries; got shape {np.shape(value)}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(
            f"parameters must be finite; got {float(array[bad[0]])!r} at index {int(bad[0])}"
        )
    return array


def _discrete_actions(env: gym.Env[Any, Any], policy: str) -> int:
    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete) or int(space.start) != 0:
        raise ValueError(
            f"{policy} needs a Discrete action space starting at 0; got {space}. "
            "Use LinearGaussianPolicy for Box actions."
        )
    return int(space.n)


def observation_size(env: gym.Env[Any, Any]) -> int:
    """Length of a flattened observation (a Discrete space counts its states, one-hot)."""
    space = env.observation_space
    if isinstance(space, gym.spaces.Discrete):
        return int(space.n)
    if isinstance(space, gym.spaces.Box):
        return math.prod(space.shape)
    raise ValueError(f"policies need a Box or Discrete observation space; got {space}")


def softmax(logits: np.ndarray) -> np.ndarray:
    """exp(h - max h) / sum exp(h - max h) along the last axis (stable)."""
    shifted = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return shifted / shifted.sum(axis=-1, keepdims=True)


def sample_categorical(probabilities: np.ndarray, rng: np.random.Generator) -> int:
    """Invert the cumulative distribution at one uniform draw."""
    cumulative = np.cumsum(probabilities)
    index = int(np.searchsorted(cumulative, rng.random() * cumulative[-1], side="right"))
    return min(index, probabilities.shape[0] - 1)


class _Softmax:
    """Shared code of the softmax policies: subclasses give ``_logits`` and the features."""

    name: ClassVar[str] = ""
    num_actions: int
    _theta: np.ndarray

    @property
    def parameters(self) -> np.ndarray:
        """theta, flat, shape (P,) (a copy; assign to change it)."""
        return self._theta.reshape(-1).copy()

    @parameters.setter
    def parameters(self, value: Any) -> None:
        self._theta = check_finite_parameters(value, self._theta.size).reshape(self._theta.shape)

    @property
    def num_parameters(self) -> int:
        """P, the length of theta."""
        return int(self._theta.size)

    def _logits(self, observation: Any) -> np.ndarray:
        raise NotImplementedError

    def score(self, observations: Any, actions: Any, weights: np.ndarray) -> np.ndarray:
        """sum_t w_t grad log P(a_t | s_t; theta), shape (P,); subclasses give it."""
        raise NotImplementedError

    def probabilities(self, observation: Any) -> np.ndarray:
        """P(. | observation; theta), shape (A,)."""
        return softmax(self._logits(observation))

    def sample(self, observation: Any, rng: np.random.Generator) -> int:
        """One action from P(. | observation; theta), drawn with one uniform of ``rng``."""
        return sample_categorical(self.probabilities(observation), rng)

    def mode(self, observation: Any) -> int:
        """argmax_a P(a | observation; theta) (ties toward the lowest action)."""
        return int(np.argmax(self._logits(observation)))

    def log_prob(self, observation: Any, action: Any) -> float:
        """Log P(action | observation; theta) = h(s, a) - log sum_b exp h(s, b)."""
        logits = self._logits(observation)
        top = logits.max()
        return float(logits[int(action)] - top - np.log(np.exp(logits - top).sum()))

    def grad_log_prob(self, observation: Any, action: Any) -> np.ndarray:
        """grad_theta log P(action | observation; theta), shape (P,)."""
        return self.score([observation], [action], np.ones(1))


class TabularSoftmaxPolicy(_Softmax):
    """One preference per (state, action): P(a | s) = exp theta[s, a] / sum_b exp theta[s, b].

    grad_theta log P(a | s) is onehot(a) - P(. | s) in row s and 0 elsewhere (Sutton and
    Barto, 2018, eq. 13.9). Shapes: theta (S, A), flattened to (S * A,) in ``parameters``.

    >>> policy = TabularSoftmaxPolicy(2, 2)
    >>> policy.probabilities(1).tolist()
    [0.5, 0.5]
    >>> policy.grad_log_prob(1, 0).tolist()
    [0.0, 0.0, 0.5, -0.5]
    """

    name: ClassVar[str] = "tabular_softmax"

    def __init__(self, num_states: int, num_actions: int) -> None:
        self.num_states = check_integer(num_states, "num_states", minimum=1)
        self.num_actions = check_integer(num_actions, "num_actions", minimum=1)
        self._theta = np.zeros((self.num_states, self.num_actions))

    @classmethod
    def for_env(cls, env: gym.Env[Any, Any], *, seed: int = 0) -> TabularSoftmaxPolicy:
        """A uniform policy sized for an env with Discrete observations and actions."""
        num_actions = _discrete_actions(env, cls.__name__)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Discrete) or int(space.start) != 0:
            raise ValueError(
                f"{cls.__name__} needs a Discrete observation space starting at 0; got {space}"
            )
        return cls(int(space.n), num_actions)

    def _logits(self, observation: Any) -> np.ndarray:
        return self._theta[int(observation)]

    def table(self) -> np.ndarray:
        """P(a | s) for every state, shape (S, A): the (S, A) policy policy_evaluation takes."""
        return softmax(self._theta)

    def __call__(self) -> np.ndarray:
        """The greedy policy argmax_a P(a | s), shape (S,), as tabular learners' ``policy()``."""
        return np.argmax(self._theta, axis=1)

    def score(self, observations: Any, actions: Any, weights: np.ndarray) -> np.ndarray:
        """sum_t w_t (onehot(a_t) - P(. | s_t)) placed in row s_t, flat (S * A,)."""
        states = np.asarray(observations, dtype=np.int64).reshape(-1)
        actions = np.asarray(actions, dtype=np.int64).reshape(-1)
        weights = np.asarray(weights, dtype=np.float64).reshape(-1)
        terms = -softmax(self._theta[states]) * weights[:, None]
        terms[np.arange(states.size), actions] += weights
        gradient = np.zeros_like(self._theta)
        np.add.at(gradient, states, terms)
        return gradient.reshape(-1)

    def config(self) -> dict[str, Any]:
        """Constructor arguments."""
        return {"num_states": self.num_states, "num_actions": self.num_actions}
