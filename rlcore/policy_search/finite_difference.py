"""Finite-difference gradient ascent on the return (Key Equation 48).

The return R(theta) of a stochastic policy is estimated by the discounted return averaged
over ``episodes_per_estimate`` episodes, and each partial derivative by perturbing one
parameter by epsilon:

    forward:  dR/dtheta_i ~ (R(theta + epsilon e_i) - R(theta)) / epsilon
    central:  dR/dtheta_i ~ (R(theta + epsilon e_i) - R(theta - epsilon e_i)) / (2 epsilon)

then theta <- theta + eta * grad R. Every evaluation of one estimate uses common random
numbers: episode j of every perturbed and unperturbed evaluation starts from the same env
seed and draws its actions from the same generator seed, so the differences measure the
change of theta, not the luck of the episodes. One gradient costs (P + 1) * m episodes
forward and 2 P * m central (P = len(theta), m = ``episodes_per_estimate``).

Reference: the chapter's Key Equation 48; Peters and Schaal (2008), "Reinforcement learning
of motor skills with policy gradients", section 2.1.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rlcore.policy_search.loop import (
    ACTION_STREAM,
    ENV_STREAM,
    PolicySearchLearner,
    check_positive,
    derived_seed,
)
from rlcore.seeding import make_rng

__all__ = [
    "FiniteDifference",
    "finite_difference_gradient",
    "gradient_from_returns",
    "perturbations",
]


def perturbations(num_parameters: int, perturbation: float, central: bool = False) -> np.ndarray:
    """The offsets added to theta, one row per evaluation: shape (P + 1, P) or (2 P, P).

    Forward: row 0 is 0 (theta itself), row i is epsilon e_i. Central: rows 2i and 2i + 1
    are +epsilon e_i and -epsilon e_i.

    >>> perturbations(2, 0.1).tolist()
    [[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]
    """
    epsilon = check_positive(perturbation, "perturbation")
    eye = epsilon * np.eye(num_parameters)
    if central:
        return np.stack([eye, -eye], axis=1).reshape(2 * num_parameters, num_parameters)
    return np.vstack([np.zeros((1, num_parameters)), eye])


def gradient_from_returns(returns: Any, perturbation: float, central: bool = False) -> np.ndarray:
    """Key Equation 48 from the mean return of each row of :func:`perturbations`, (P,)."""
    values = np.asarray(returns, dtype=np.float64).reshape(-1)
    if central:
        return (values[0::2] - values[1::2]) / (2.0 * perturbation)
    return (values[1:] - values[0]) / perturbation


def finite_difference_gradient(
    objective: Callable[[np.ndarray], float],
    theta: Any,
    perturbation: float,
    central: bool = False,
) -> np.ndarray:
    """The finite-difference gradient of ``objective`` at ``theta``, shape (P,).

    >>> finite_difference_gradient(lambda t: float(t @ t), np.array([1.0, 2.0]), 1e-3, True)
    array([2., 4.])
    """
    theta = np.asarray(theta, dtype=np.float64)
    offsets = perturbations(theta.size, perturbation, central)
    returns = [objective(theta + offset) for offset in offsets]
    return gradient_from_returns(returns, perturbation, central)


class FiniteDifference(PolicySearchLearner):
    """Gradient ascent with finite-difference gradients (Key Equation 48).

    theta <- theta + eta * g, g_i = (R(theta + epsilon e_i) - R(theta)) / epsilon (or the
    central difference), R the discounted return averaged over m episodes with common random
    numbers (see the module docstring). Shapes: theta (P,); one gradient costs
    ``episodes_per_gradient`` = (P + 1) m (forward) or 2 P m (central) episodes.

    Args:
        env: a Gymnasium env.
        policy: a policy object, a name in :data:`~rlcore.policy_search.POLICIES`, or
            ``"auto"``: linear softmax (Box observations), tabular softmax (Discrete
            observations) or linear Gaussian (Box actions).
        step_size: eta. The default 0.1 with ``perturbation`` 0.1 and m = 2 solves
            CartPole-v1 with the linear softmax policy (see bench/bench_policy_search.py).
        perturbation: epsilon > 0.
        episodes_per_estimate: m, the episodes averaged for each R(theta').
        central: central instead of forward differences.
        gamma: the discount of R.
        seed: fixes the run (every episode's env seed and action generator).
        max_step: the largest norm of eta * g (a trust region; None for none). With few
            parameters and a near-deterministic policy, a difference of two returns can be
            huge; the cap keeps one bad estimate from throwing theta far away.

    """

    algorithm: ClassVar[str] = "finite-difference"

    def __init__(
        self,
        env: gym.Env[Any, Any],
        policy: Any = "auto",
        *,
        step_size: float = 0.1,
        perturbation: float = 0.1,
        episodes_per_estimate: int = 2,
        central: bool = False,
        gamma: float = 0.99,
        seed: int = 0,
        max_step: float | None = 1.0,
    ) -> None:
        super().__init__(env, policy, gamma=gamma, seed=seed)
        self.step_size = check_positive(step_size, "step_size")
        self.perturbation = check_positive(perturbation, "perturbation")
        self.episodes_per_estimate = check_positive(
            episodes_per_estimate, "episodes_per_estimate", integer=True
        )
        self.central = bool(central)
        self.max_step = None if max_step is None else check_positive(max_step, "max_step")
        self._theta = np.asarray(self.policy.parameters, dtype=np.float64)
        self._offsets = perturbations(self._theta.size, self.perturbation, self.central)
        self._returns = np.zeros((self._offsets.shape[0], self.episodes_per_estimate))
        self._position = 0  # episodes of the current estimate already run
        self.num_gradients = 0
        self.last_gradient = np.zeros_like(self._theta)

    @property
    def episodes_per_gradient(self) -> int:
        """Episodes one gradient costs: (P + 1) m forward, 2 P m central."""
        return int(self._returns.size)

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Nothing to learn from one step of experience; returns no metrics.

        Finite differences need whole returns under chosen perturbations of theta, which
        only :meth:`learn` runs.
        """
        return {}

    def _episode(self) -> None:
        row, column = divmod(self._position, self.episodes_per_estimate)
        key = (self.num_gradients, column)
        self.policy.parameters = self._theta + self._offsets[row]
        rng = make_rng(derived_seed(self.seed, ACTION_STREAM, *key))
        observation, _ = self.env.reset(seed=derived_seed(self.seed, ENV_STREAM, *key))
        total, discounted, discount, length = 0.0, 0.0, 1.0, 0
        sample, step, to_env, gamma = self.policy.sample, self.env.step, self.env_action, self.gamma
        while True:
            observation, reward, terminated, truncated, _ = step(to_env(sample(observation, rng)))
            total += float(reward)
            discounted += discount * float(reward)
            discount *= gamma
            length += 1
            if terminated or truncated:
                break
        self.policy.parameters = self._theta
        self._returns[row, column] = discounted
        self._position += 1
        self._record(total, length)
        if self._position == self._returns.size:
            self._ascend()

    def _ascend(self) -> None:
        """Theta <- theta + eta g with g from this estimate's mean returns."""
        gradient = gradient_from_returns(
            self._returns.mean(axis=1), self.perturbation, self.central
        )
        step = self.step_size * gradient
        norm = float(np.linalg.norm(step))
        if self.max_step is not None and norm > self.max_step:
            step *= self.max_step / norm
        self._theta = self._theta + step
        self.policy.parameters = self._theta
        self.last_gradient = gradient
        self.num_gradients += 1
        self._position = 0
        self._returns[...] = 0.0

    def hyperparameters(self) -> dict[str, Any]:
        """Constructor keyword arguments, for saving."""
        return {
            **super().hyperparameters(),
            "step_size": self.step_size,
            "perturbation": self.perturbation,
            "episodes_per_estimate": self.episodes_per_estimate,
            "central": self.central,
            "max_step": self.max_step,
        }

    def _state_arrays(self) -> dict[str, np.ndarray]:
        return {"estimate_returns": self._returns, "last_gradient": self.last_gradient}

    def _state_metadata(self) -> dict[str, Any]:
        return {"num_gradients": self.num_gradients, "position": self._position}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        self._theta = np.asarray(self.policy.parameters, dtype=np.float64)
        self._returns[...] = arrays["estimate_returns"]
        self.last_gradient = arrays["last_gradient"].copy()
        self.num_gradients = int(metadata["num_gradients"])
        self._position = int(metadata["position"])
