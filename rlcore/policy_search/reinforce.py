"""REINFORCE: the likelihood-ratio policy gradient with reward-to-go and a baseline.

For a batch of N episodes,

    g = (1 / N) sum_episodes sum_t grad_theta log P(a_t | s_t; theta) (G_t - b_t) / sigma,
    G_t = sum_{k >= t} gamma^(k - t) r_k,

then theta <- theta + alpha g (Adam by default). b_t is a baseline fitted to earlier
episodes (:mod:`rlcore.policy_search.baselines`), sigma the running standard deviation of
the returns-to-go when ``normalize_returns`` (else 1). As is usual in practice, the
gamma^t factor of the exact discounted gradient is left out. An episode cut by a time
limit is treated as if it ended there (its reward-to-go counts no reward past the cut).

On a ``gymnasium.vector.VectorEnv`` of n sub-envs the episodes are gathered in parallel,
each sub-env's episode its own trajectory, and the batch fills with episodes in the order
they end; the n policies' actions come from one batched forward pass
(:func:`batch_probabilities`). An update made while other sub-envs' episodes are under way
leaves their earlier steps drawn from the previous theta (docs/policy_search.md,
"Vectorized environments").

Reference: Williams (1992), "Simple statistical gradient-following algorithms for
connectionist reinforcement learning"; Sutton and Barto (2018), section 13.3-13.4.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rlcore.budget import Budget
from rlcore.policy_search.baselines import BASELINES, RunningScale
from rlcore.policy_search.checkpoint import rebuild_learner, save_learner
from rlcore.policy_search.config import ReinforceConfig
from rlcore.policy_search.loop import (
    PolicySearchLearner,
    discounted_returns,
    run_episodes,
    run_vector_episodes,
)
from rlcore.policy_search.optimizers import OPTIMIZERS
from rlcore.policy_search.policies import softmax
from rlcore.saving import load_file
from rlcore.validation import check_integer

__all__ = ["Episode", "Reinforce", "batch_probabilities", "reinforce_gradient"]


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


def batch_probabilities(policy: Any, observations: np.ndarray) -> np.ndarray | None:
    """P(. | s; theta) of k observations in one forward pass, (k, A); None if not batchable.

    A policy's own ``batch_probabilities`` is used where it has one; else the MLP softmax
    (its documented layout: every layer's weight (out, in) then bias (out,), tanh between
    layers) is run on NumPy views of its live torch weights, and the linear softmax as
    Phi theta (theta (F, A)). Other policies (tabular softmax, Gaussian) return None and
    are sampled one observation at a time.
    """
    own = getattr(policy, "batch_probabilities", None)
    if own is not None:
        return np.asarray(own(observations))
    name = getattr(policy, "name", None)
    if name == "mlp_softmax":
        layers = [t.detach().numpy() for t in policy.torch_parameters()]
        hidden = np.asarray(observations, dtype=np.float64).reshape(len(observations), -1)
        for index in range(0, len(layers), 2):
            hidden = hidden @ layers[index].T + layers[index + 1]
            if index < len(layers) - 2:
                hidden = np.tanh(hidden)
        return softmax(hidden)
    if name == "linear_softmax":
        theta = policy.parameters.reshape(-1, policy.num_actions)
        return softmax(policy.feature_matrix(observations) @ theta)
    return None


class Reinforce(PolicySearchLearner):
    """REINFORCE with reward-to-go, a baseline and return normalisation.

    theta <- theta + alpha (1 / N) sum sum_t grad log P(a_t | s_t; theta) (G_t - b_t) / sigma
    (see the module docstring). Shapes: theta (P,); b and G per episode (T,).

    Args:
        env: a Gymnasium env.
        policy: a policy object or a name in :data:`~rlcore.policy_search.POLICIES`; None
            takes ``config.policy``, whose ``"auto"`` is the MLP softmax (Box observations,
            needs torch), tabular softmax (Discrete observations) or linear Gaussian (Box
            actions).
        seed: fixes the run: the env's first reset (``env_seed(seed)``), the actions and the
            MLP's initial weights.
        config: a :class:`~rlcore.policy_search.ReinforceConfig` (its defaults when None);
            keyword ``settings`` override its fields (``learning_rate=0.05``). ``baseline``
            also takes the older forms True (``"running_mean"``) and False (``"none"``).
            a policy given here sets ``config.policy`` to its registered name.

    """

    algorithm: ClassVar[str] = "reinforce"
    auto_policy: ClassVar[str] = "mlp_softmax"
    accepts_vector_env: ClassVar[bool] = True
    config_class: ClassVar[type[Any]] = ReinforceConfig
    config: ReinforceConfig

    def __init__(
        self,
        env: gym.Env[Any, Any] | gym.vector.VectorEnv[Any, Any, Any],
        policy: Any = None,
        *,
        seed: int = 0,
        config: ReinforceConfig | None = None,
        **settings: Any,
    ) -> None:
        super().__init__(env, policy, seed=seed, config=config, **settings)
        name = self.config.baseline
        self.baseline = BASELINES[name](self.spaces) if name != "none" else None
        size = np.asarray(self.policy.parameters).size
        self.optimizer = OPTIMIZERS[self.config.optimizer](
            size, learning_rate=self.config.learning_rate
        )
        self.scale = RunningScale()
        self.num_updates = 0
        self.last_gradient = np.zeros(size)
        self.batch: list[Episode] = []  # finished episodes not yet learned from
        self._trajectory: tuple[list[Any], list[Any], list[float]] = ([], [], [])
        # On a vector env: each sub-env's episode in progress (not saved).
        self._trajectories: list[tuple[list[Any], list[Any], list[float]]] = [
            ([], [], []) for _ in range(self.num_envs if self.vector else 0)
        ]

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
        policy update, ``train/gradient_norm``. A learner on a vector env learns from whole
        vector steps (:meth:`update_batch`).
        """
        if self.vector:
            raise ValueError(
                "this Reinforce learns from a vector env: give it whole vector steps (update_batch)"
            )
        observations, actions, rewards = self._trajectory
        observations.append(observation)
        actions.append(action)
        rewards.append(float(reward))
        if not (terminated or truncated):
            return {}
        self._trajectory = ([], [], [])
        return self.learn_episode(
            Episode(observations, actions, np.asarray(rewards, dtype=np.float64))
        )

    def learn_episode(self, episode: Episode, *, counted: bool = False) -> dict[str, float]:
        """Book a finished episode and learn from the batch once it is full.

        What :meth:`update` does at an episode's end (:class:`~rlcore.policy_search.
        BatchedReinforce` hands its seeds their episodes whole; ``counted``: its steps are
        already in the step count, as the vector loop counts them). Returns
        ``rollout/episode_return`` and, after a policy update, ``train/gradient_norm``.
        """
        self.progress.record(float(episode.rewards.sum()), episode.rewards.size, counted=counted)
        self.batch.append(episode)
        metrics = {"rollout/episode_return": self.episode_returns[-1]}
        if len(self.batch) >= self.config.episodes_per_update:
            metrics["train/gradient_norm"] = self._improve()
        return metrics

    def act_batch(self, observations: np.ndarray, live: np.ndarray) -> np.ndarray:
        """:meth:`act` for the ``live`` rows of a vector env's observations, in one forward pass.

        One uniform of ``action_rng`` per live sub-env, in sub-env order, inverts each row's
        cumulative distribution (what :meth:`act` does one at a time, so a single live row
        draws exactly what :meth:`act` draws); rows not ``live`` get a placeholder action the
        env ignores.
        """
        rows = np.flatnonzero(live)
        space = self.action_space
        shape = space.shape if isinstance(space, gym.spaces.Box) else ()
        actions = np.zeros((len(live), *shape), dtype=np.float64 if shape else np.int64)
        probabilities = None
        if rows.size > 1:
            probabilities = batch_probabilities(self.policy, observations[rows])
        if probabilities is None:
            for row in rows:
                actions[row] = self.act(observations[row])
            return actions
        cumulative = np.cumsum(probabilities, axis=1)
        draws = self.action_rng.random(rows.size) * cumulative[:, -1]
        for index, row in enumerate(rows):
            chosen = int(np.searchsorted(cumulative[index], draws[index], side="right"))
            actions[row] = min(chosen, probabilities.shape[1] - 1)
        return actions

    def update_batch(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        ended: np.ndarray,
        terminated: np.ndarray,
        stepped: np.ndarray,
    ) -> None:
        """Extend each stepped sub-env's trajectory by one step; learn from those that ended.

        Every stepped sub-env counts one step of ``num_timesteps``; the episodes that ended
        are booked in sub-env order, each learned from as :meth:`update` learns from one.
        """
        discrete = not isinstance(self.action_space, gym.spaces.Box)
        rows = np.flatnonzero(stepped)
        for row in rows:
            trajectory = self._trajectories[row]
            trajectory[0].append(observations[row])
            trajectory[1].append(int(actions[row]) if discrete else actions[row])
            trajectory[2].append(float(rewards[row]))
        self.progress.steps += int(rows.size)
        for row in np.flatnonzero(ended):
            observed, taken, earned = self._trajectories[row]
            self._trajectories[row] = ([], [], [])
            self.learn_episode(Episode(observed, taken, np.asarray(earned, dtype=np.float64)),
                         counted=True)

    def _improve(self) -> float:
        """One ascent step on the batch's gradient; the baseline and scale learn after."""
        baselines = None
        if self.baseline is not None:
            baselines = [
                self.baseline.values(e.observations, np.arange(e.rewards.size))
                for e in self.batch
            ]
        gamma = self.config.gamma
        scale = self.scale.std if self.config.normalize_returns else 1.0
        gradient = reinforce_gradient(
            self.policy, self.batch, gamma, baselines=baselines, scale=scale
        )
        for episode in self.batch:
            returns = discounted_returns(episode.rewards, gamma)
            self.scale.update(returns)
            if self.baseline is not None:
                self.baseline.update(episode.observations, np.arange(returns.size), returns)
        theta = np.asarray(self.policy.parameters, dtype=np.float64)
        self.policy.parameters = self.optimizer.step(theta, gradient)
        self.last_gradient = gradient
        self.num_updates += 1
        self.batch = []
        return float(np.linalg.norm(gradient))

    def learn(
        self,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[[Any], Any] | None = None,
        progress: bool = False,
    ) -> Reinforce:
        """Run whole episodes, learning after every ``episodes_per_update`` of them.

        ``total_steps``: run episodes until the first episode end at or after
        ``total_steps`` more environment steps; the steps past it count toward the next
        call's ``total_steps``, so ``learn(a); learn(b)`` runs what ``learn(a + b)`` runs.
        ``episodes``: stop after that many more episodes (a batch may be left part full;
        the next call fills it). With both, whichever comes first. ``callback(learner)``
        runs before the first episode and at the end of each episode in which one of its
        points (``every`` steps, ``every_episodes`` episodes) was reached; returning False
        stops.
        """
        budget = Budget.of(total_steps, episodes)
        if self.vector:
            run_vector_episodes(self, budget, callback, progress)
        else:
            run_episodes(self, budget, callback, progress)
        return self

    def run_episode(self) -> None:
        """Act -> step -> update, from a reset to the episode's end."""
        self._trajectory = ([], [], [])
        observation = self.reset_env()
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

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write theta, the optimizer, baseline, scale, batch and generators, atomically."""
        optimizer_arrays, optimizer_state = self.optimizer.state()
        arrays = {f"optimizer/{k}": v for k, v in optimizer_arrays.items()}
        if self.baseline is not None:
            arrays.update({f"baseline/{k}": v for k, v in self.baseline.state().items()})
        arrays["last_gradient"] = self.last_gradient
        arrays.update(_batch_arrays(self.batch))
        state = {
            "optimizer": optimizer_state,
            "scale": self.scale.state(),
            "num_updates": self.num_updates,
        }
        save_learner(self, path, arrays=arrays, state=state)

    @classmethod
    def load(cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None) -> Reinforce:
        """Rebuild a learner saved by :meth:`save`, ready to go on learning exactly.

        Without ``env``, the file's registered env id is made; the policy is sized by the
        env (see :func:`~rlcore.policy_search.checkpoint.rebuild_learner`).
        """
        saved = load_file(path, learner=cls.__name__)
        with saved.reading():
            learner = rebuild_learner(cls, saved, env)
            state = saved.state
            learner.optimizer.restore(saved.arrays_under("optimizer/"), state["optimizer"])
            if learner.baseline is not None:
                learner.baseline.restore(saved.arrays_under("baseline/"))
            learner.scale.restore(state["scale"])
            learner.num_updates = check_integer(state["num_updates"], "num_updates", 0)
            learner.last_gradient = saved.array(
                "last_gradient", shape=learner.last_gradient.shape, kind="f"
            ).copy()
            learner.batch = _batch_from_arrays(saved.arrays, learner.action_space)
        return learner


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
