"""Finite-difference gradient ascent on the return (Key Equation 48).

The return R(theta) of a stochastic policy is estimated by the discounted return averaged
over ``episodes_per_estimate`` episodes, and each partial derivative by perturbing one
parameter by epsilon:

    forward:  dR/dtheta_i ~ (R(theta + epsilon e_i) - R(theta)) / epsilon
    central:  dR/dtheta_i ~ (R(theta + epsilon e_i) - R(theta - epsilon e_i)) / (2 epsilon)

then theta <- theta + eta * grad R. Every evaluation of one estimate uses common random
numbers: episode j of every perturbed and unperturbed evaluation starts from the same env
generator state and draws its actions from the same action generator state (the states at
the start of episode j of the estimate's first evaluation, kept and put back before
episode j of each other one), so the differences measure the change of theta, not the luck
of the episodes. One gradient costs (P + 1) * m episodes forward and 2 P * m central
(P = len(theta), m = ``episodes_per_estimate``).

Reference: the chapter's Key Equation 48; Peters and Schaal (2008), "Reinforcement learning
of motor skills with policy gradients", section 2.1.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rlcore.budget import Budget
from rlcore.policy_search.checkpoint import rebuild_learner, save_learner
from rlcore.policy_search.config import FiniteDifferenceConfig
from rlcore.policy_search.loop import (
    PolicySearchLearner,
    run_episodes,
)
from rlcore.saving import load_file
from rlcore.seeding import generator_from_state
from rlcore.validation import check_integer, check_number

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
    epsilon = check_number(perturbation, "perturbation", low=0.0, low_open=True)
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
    numbers (see the module docstring); each step's norm is capped by ``max_step``. Shapes:
    theta (P,); one gradient costs ``episodes_per_gradient`` = (P + 1) m (forward) or
    2 P m (central) episodes. Where every perturbed return equals R(theta) (on CartPole, every
    episode of the estimate at the time limit), g is exactly 0 and theta stays: with the
    defaults a solved policy stays solved. :meth:`predict` is the mode of the current theta,
    ``policy.parameters``, the parameters the run ends with.

    Args:
        env: a Gymnasium env.
        policy: a policy object or a name in :data:`~rlcore.policy_search.POLICIES`; None
            takes ``config.policy``, whose ``"auto"`` is linear softmax (Box observations),
            tabular softmax (Discrete observations) or linear Gaussian (Box actions).
        seed: fixes the run: the env's first reset (``env_seed(seed)``) and the actions.
        config: a :class:`~rlcore.policy_search.FiniteDifferenceConfig` (its defaults when
            None); keyword ``settings`` override its fields (``step_size=0.5``).
            a policy given here sets ``config.policy`` to its registered name.

    """

    algorithm: ClassVar[str] = "finite-difference"
    config_class: ClassVar[type[Any]] = FiniteDifferenceConfig
    config: FiniteDifferenceConfig

    def __init__(
        self,
        env: gym.Env[Any, Any],
        policy: Any = None,
        *,
        seed: int = 0,
        config: FiniteDifferenceConfig | None = None,
        **settings: Any,
    ) -> None:
        super().__init__(env, policy, seed=seed, config=config, **settings)
        size = int(np.asarray(self.policy.parameters).size)
        self._offsets = perturbations(size, self.config.perturbation, self.config.central)
        # The estimate in progress: the discounted return of each of its episodes, (rows, m);
        # how many of them have run; the generator states at the start of episode j of its
        # first row (common random numbers for the other rows).
        rows = self._offsets.shape[0]
        self.estimate_returns = np.zeros((rows, self.config.episodes_per_estimate))
        self.position = 0
        self.episode_starts: list[dict[str, Any]] = []
        self.num_gradients = 0
        self.last_gradient = np.zeros(size)

    @property
    def episodes_per_gradient(self) -> int:
        """Episodes one gradient costs: (P + 1) m forward, 2 P m central."""
        return int(self.estimate_returns.size)

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Nothing to learn from one step of experience; returns no metrics.

        Finite differences need whole returns under chosen perturbations of theta, which
        only :meth:`learn` runs.
        """
        return {}

    def learn(
        self,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[[Any], Any] | None = None,
        progress: bool = False,
    ) -> FiniteDifference:
        """Run evaluation episodes, ascending after each complete estimate.

        Every episode is one of an estimate's (P + 1) m (or 2 P m) evaluation episodes, run
        whole; theta moves after the last of them. ``total_steps``: run episodes until the
        first episode end at or after ``total_steps`` more environment steps; the steps past
        it count toward the next call's ``total_steps``, so ``learn(a); learn(b)`` runs what
        ``learn(a + b)`` runs. ``episodes``: stop after that many more episodes (estimates
        may be left halfway; the next call goes on with them). With both, whichever comes
        first. ``callback(learner)`` runs before the first episode and at the end of each
        episode in which one of its points (``every`` steps, ``every_episodes`` episodes)
        was reached; returning False stops.
        """
        run_episodes(self, Budget.of(total_steps, episodes), callback, progress)
        return self

    def run_episode(self) -> None:
        """Run the estimate's next evaluation episode; ascend after its last one."""
        row, column = divmod(self.position, self.config.episodes_per_estimate)
        if row == 0:
            self.episode_starts.append(self.stream_states())
        else:
            self.restore_streams(self.episode_starts[column])
        theta = self.policy.parameters
        self.policy.parameters = theta + self._offsets[row]
        try:
            total, discounted, length = self._rollout()
        finally:
            self.policy.parameters = theta
        self.estimate_returns[row, column] = discounted
        self.position += 1
        self.progress.record(total, length)
        if self.position == self.estimate_returns.size:
            self._ascend()

    def _rollout(self) -> tuple[float, float, int]:
        """One episode at the current parameters: (return, discounted return, length)."""
        observation = self.reset_env()
        total, discounted, discount, length = 0.0, 0.0, 1.0, 0
        sample, step, to_env = self.policy.sample, self.env.step, self.env_action
        rng, gamma = self.action_rng, self.config.gamma
        while True:
            observation, reward, terminated, truncated, _ = step(to_env(sample(observation, rng)))
            total += float(reward)
            discounted += discount * float(reward)
            discount *= gamma
            length += 1
            if terminated or truncated:
                return total, discounted, length

    def _ascend(self) -> None:
        """Theta <- theta + eta g with g from this estimate's mean returns."""
        config = self.config
        gradient = gradient_from_returns(
            self.estimate_returns.mean(axis=1), config.perturbation, config.central
        )
        step = config.step_size * gradient
        norm = float(np.linalg.norm(step))
        if config.max_step is not None and norm > config.max_step:
            step *= config.max_step / norm
        self.policy.parameters = self.policy.parameters + step
        self.last_gradient = gradient
        self.num_gradients += 1
        self.position = 0
        self.estimate_returns[...] = 0.0
        self.episode_starts = []

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write theta, the estimate in progress, the counters and the generators, atomically."""
        save_learner(
            self, path,
            arrays={"estimate_returns": self.estimate_returns, "last_gradient": self.last_gradient},
            state={
                "num_gradients": self.num_gradients,
                "position": self.position,
                "episode_starts": self.episode_starts,
            },
        )

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None
    ) -> FiniteDifference:
        """Rebuild a learner saved by :meth:`save`, ready to go on learning exactly.

        Without ``env``, the file's registered env id is made; the policy is sized by the
        env (see :func:`~rlcore.policy_search.checkpoint.rebuild_learner`).
        """
        saved = load_file(path, learner=cls.__name__)
        with saved.reading():
            learner = rebuild_learner(cls, saved, env)
            shape = learner.estimate_returns.shape
            learner.estimate_returns = saved.array("estimate_returns", shape=shape, kind="f").copy()
            learner.last_gradient = saved.array(
                "last_gradient", shape=learner.last_gradient.shape, kind="f"
            ).copy()
            state = saved.state
            learner.num_gradients = check_integer(state["num_gradients"], "num_gradients", 0)
            size = learner.estimate_returns.size
            learner.position = check_integer(state["position"], "position", 0, size - 1)
            learner.episode_starts = _checked_starts(
                state["episode_starts"], min(learner.position, shape[1])
            )
        return learner


def _checked_starts(starts: Any, count: int) -> list[dict[str, Any]]:
    """The saved ``episode_starts``: ``count`` pairs of restorable generator states."""
    if not isinstance(starts, list) or len(starts) != count:
        raise ValueError(f"episode_starts must list {count} generator states; got {starts!r}")
    for entry in starts:
        if entry["env_rng"] is not None:
            generator_from_state(entry["env_rng"])
        generator_from_state(entry["action_rng"])
    return starts
