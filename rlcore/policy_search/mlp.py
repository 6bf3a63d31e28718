"""A softmax policy over a multilayer perceptron's outputs, in torch (needs ``rlcore[deep]``).

P(a | s; theta) = softmax(h(s; theta))_a with h a tanh MLP; grad_theta log P(a | s) comes
from torch's autograd. The network is float64 so that the NumPy copy of its weights, which
computes the probabilities while acting (one small matrix product per layer, far cheaper
than a torch call per step), agrees with torch to rounding.

This module is imported only when ``MLPSoftmaxPolicy`` is asked for, so that
``import rlcore.policy_search`` works without torch.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from rlcore.policy_search.policies import (
    _discrete_actions,
    check_finite_parameters,
    observation_size,
    sample_categorical,
    softmax,
)
from rlcore.seeding import make_rng
from rlcore.validation import check_integer

__all__ = ["MLPSoftmaxPolicy"]


class MLPSoftmaxPolicy:
    """A softmax over an MLP's outputs: P(a | s) = softmax(W_L tanh(... tanh(W_1 s + b_1)))_a.

    grad_theta log P(a | s) = grad h(s, a) - sum_b P(b | s) grad h(s, b), by autograd
    (Williams, 1992; Sutton and Barto, 2018, 13.3). Shapes: observation (O,), hidden sizes
    (H_1, ..., H_k), output (A,); theta flat (P,) holds every layer's weight (out, in) then
    bias (out,), layer by layer. Weights start as PyTorch's Linear default,
    U(-1/sqrt(in), 1/sqrt(in)), drawn from ``seed``; the last layer is scaled by
    ``output_scale`` so that the first policy is close to uniform.

    >>> policy = MLPSoftmaxPolicy(4, 2, hidden_sizes=(8,), seed=0)
    >>> policy.num_parameters  # (4 * 8 + 8) + (8 * 2 + 2)
    58
    """

    name: ClassVar[str] = "mlp_softmax"

    def __init__(
        self,
        observation_size: int,
        num_actions: int,
        *,
        hidden_sizes: Sequence[int] = (32, 32),
        output_scale: float = 0.01,
        seed: int = 0,
    ) -> None:
        self.observation_size = check_integer(observation_size, "observation_size", minimum=1)
        self.num_actions = check_integer(num_actions, "num_actions", minimum=1)
        self.hidden_sizes = tuple(check_integer(h, "hidden size", minimum=1) for h in hidden_sizes)
        self.output_scale, self.seed = float(output_scale), int(seed)
        sizes = [self.observation_size, *self.hidden_sizes, self.num_actions]
        rng = make_rng(seed)
        self._arrays: list[np.ndarray] = []
        for index, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            bound = 1.0 / math.sqrt(fan_in)
            scale = self.output_scale if index == len(sizes) - 2 else 1.0
            self._arrays.append(scale * rng.uniform(-bound, bound, (fan_out, fan_in)))
            self._arrays.append(scale * rng.uniform(-bound, bound, fan_out))
        self._tensors = [
            torch.tensor(a, dtype=torch.float64, requires_grad=True) for a in self._arrays
        ]

    @classmethod
    def for_env(cls, env: gym.Env[Any, Any], *, seed: int = 0) -> MLPSoftmaxPolicy:
        """A near-uniform policy sized for an env with Box observations and Discrete actions."""
        num_actions = _discrete_actions(env, cls.__name__)
        if not isinstance(env.observation_space, gym.spaces.Box):
            raise ValueError(
                f"{cls.__name__} needs a Box observation space; got {env.observation_space}"
            )
        return cls(observation_size(env), num_actions, seed=seed)

    @property
    def parameters(self) -> np.ndarray:
        """theta, flat, shape (P,) (a copy; assign to change it)."""
        return np.concatenate([a.reshape(-1) for a in self._arrays])

    @parameters.setter
    def parameters(self, value: Any) -> None:
        theta = check_finite_parameters(value, self.num_parameters)
        start = 0
        for array, tensor in zip(self._arrays, self._tensors, strict=True):
            array[...] = theta[start : start + array.size].reshape(array.shape)
            with torch.no_grad():
                tensor.copy_(torch.from_numpy(array))
            start += array.size

    @property
    def num_parameters(self) -> int:
        """P, the number of weights and biases."""
        return sum(a.size for a in self._arrays)

    @property
    def layers(self) -> list[np.ndarray]:
        """The live NumPy weights, layer by layer: weight (out, in), then bias (out,)."""
        return list(self._arrays)

    def keep_weights_in(self, arrays: Sequence[np.ndarray]) -> None:
        """Hold the weights in ``arrays`` from now on, copying the current values in.

        ``arrays`` are float64 arrays of the shapes of :attr:`layers` that the caller owns,
        e.g. slices of K policies' weights stacked for one batched product
        (:class:`rlcore.policy_search.BatchedReinforce`); the policy reads and writes them.
        """
        arrays = list(arrays)
        if len(arrays) != len(self._arrays) or any(
            a.shape != b.shape or a.dtype != np.float64
            for a, b in zip(arrays, self._arrays, strict=True)
        ):
            raise ValueError("keep_weights_in needs float64 arrays of the shapes of layers")
        for target, source in zip(arrays, self._arrays, strict=True):
            target[...] = source
        self._arrays = arrays

    def torch_parameters(self) -> list[torch.Tensor]:
        """The network's tensors (weight, bias per layer), for torch optimisers."""
        return self._tensors

    def _logits(self, observation: Any) -> np.ndarray:
        hidden = np.asarray(observation, dtype=np.float64).reshape(-1)
        last = len(self._arrays) - 2
        for index in range(0, len(self._arrays), 2):
            hidden = self._arrays[index] @ hidden + self._arrays[index + 1]
            if index < last:
                hidden = np.tanh(hidden)
        return hidden

    def _torch_logits(self, observations: Any) -> torch.Tensor:
        batch = np.asarray(observations, dtype=np.float64).reshape(-1, self.observation_size)
        hidden = torch.from_numpy(batch)
        last = len(self._tensors) - 2
        for index in range(0, len(self._tensors), 2):
            hidden = torch.nn.functional.linear(
                hidden, self._tensors[index], self._tensors[index + 1]
            )
            if index < last:
                hidden = torch.tanh(hidden)
        return hidden

    def probabilities(self, observation: Any) -> np.ndarray:
        """P(. | observation; theta), shape (A,)."""
        return softmax(self._logits(observation))

    def sample(self, observation: Any, rng: np.random.Generator) -> int:
        """One action from P(. | observation; theta), drawn with one uniform of ``rng``."""
        return sample_categorical(self.probabilities(observation), rng)

    def mode(self, observation: Any) -> int:
        """argmax_a P(a | observation; theta)."""
        return int(np.argmax(self._logits(observation)))

    def log_prob(self, observation: Any, action: Any) -> float:
        """Log P(action | observation; theta)."""
        logits = self._logits(observation)
        top = logits.max()
        return float(logits[int(action)] - top - np.log(np.exp(logits - top).sum()))

    def grad_log_prob(self, observation: Any, action: Any) -> np.ndarray:
        """grad_theta log P(action | observation; theta), shape (P,)."""
        return self.score([observation], [action], np.ones(1))

    def score(self, observations: Any, actions: Any, weights: np.ndarray) -> np.ndarray:
        """sum_t w_t grad_theta log P(a_t | s_t; theta), flat (P,), by one backward pass."""
        log_probs = torch.log_softmax(self._torch_logits(observations), dim=-1)
        index = torch.as_tensor(np.asarray(actions, dtype=np.int64).reshape(-1, 1))
        chosen = log_probs.gather(1, index).reshape(-1)
        weight = torch.as_tensor(np.asarray(weights, dtype=np.float64).reshape(-1))
        gradients = torch.autograd.grad((chosen * weight).sum(), self._tensors)
        return np.concatenate([g.numpy().reshape(-1) for g in gradients])

    def config(self) -> dict[str, Any]:
        """Constructor arguments."""
        return {
            "observation_size": self.observation_size,
            "num_actions": self.num_actions,
            "hidden_sizes": list(self.hidden_sizes),
            "output_scale": self.output_scale,
            "seed": self.seed,
        }
