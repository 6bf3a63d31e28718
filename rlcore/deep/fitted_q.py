"""Fitted Q-learning (the chapter's Definition 45): gather with Q_old, fit Q_new from scratch.

Each round gathers m = ``points_per_iteration`` experiences acting epsilon-greedily on
Q_old, adds them to the data set D, turns every experience of D into a regression pair

    x = (s, a),    y = r + gamma (1 - terminated) max_a' Q_old(s', a')

and fits Q_new from scratch on all of D, shuffled; Q_new then replaces Q_old. Q_old
starts at 0 everywhere. Reference: the chapter's Definition 45; Ernst, Geurts and
Wehenkel (2005), "Tree-based batch mode reinforcement learning"; Riedmiller (2005).

Shapes: x is the encoded state (one-hot for Discrete observations) followed by the one-hot
action, (N, D + A); ``q_values(observation)`` is (A,). Actions must be Discrete.

>>> from rlcore.envs import HallwayEnv
>>> agent = FittedQ(HallwayEnv(), points_per_iteration=50, gamma=0.9, seed=0).learn(100)
>>> agent.rounds, len(agent.dataset_rewards)
(2, 100)
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.budget import Budget, RecordsEpisodes
from rlcore.configuration import build_config
from rlcore.deep.config import FittedQConfig
from rlcore.deep.loop import EpisodeProgress, greedy_policy, run_loop
from rlcore.deep.regressors import MLPRegressor, Regressor
from rlcore.exploration import greedy_action
from rlcore.schedules import as_schedule
from rlcore.seeding import make_rng, spawn_seeds
from rlcore.validation import check_discrete, check_env, check_seed

__all__ = ["FittedQ"]


class FittedQ(RecordsEpisodes):
    """Fitted Q-learning with a pluggable regressor (a torch MLP by default).

    Each round: Q_new = fit({((s, a), r + gamma (1 - terminated) max_a' Q_old(s', a'))} over
    all of D, shuffled), then Q_old <- Q_new (Definition 45; Ernst et al., 2005). Shapes:
    features (N, D + A), ``q_values(s)`` (A,), ``policy()`` (S,) for Discrete observations.
    The data set D is ``dataset_observations``, ``dataset_actions``, ``dataset_rewards``,
    ``dataset_next_observations`` and ``dataset_terminated``, one entry per step.

    Args:
        env: a Gymnasium env with a Discrete action space and Discrete or Box observations.
        seed: fixes the run: the default regressor (child 0 of ``spawn_seeds(seed, ...)``),
            exploration (child 2); child 1 seeds the env's first reset.
        config: a :class:`~rlcore.deep.config.FittedQConfig` (None: its defaults).
        regressor: None for :class:`~rlcore.deep.regressors.MLPRegressor` with the
            configuration's settings, or any object with ``fit(X, y)`` (from scratch) and
            ``predict(X)`` (the configuration's MLP settings then go unused).
        **settings: fields of :class:`~rlcore.deep.config.FittedQConfig` overriding
            ``config``'s (``points_per_iteration``, ``gamma``, ``epsilon``, ...).

    """

    progress: EpisodeProgress
    """Where the loop stands (public; the checkpoint saves it)."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        seed: int = 0,
        config: FittedQConfig | None = None,
        regressor: Regressor | None = None,
        **settings: Any,
    ) -> None:
        check_env(env, "FittedQ")
        self.config: FittedQConfig = build_config(FittedQConfig, config, settings, "FittedQ")
        observation_space, action_space = env.observation_space, env.action_space
        if not isinstance(action_space, gym.spaces.Discrete):
            raise ValueError(f"FittedQ needs a Discrete action space; got {action_space}")
        if not isinstance(observation_space, (gym.spaces.Discrete, gym.spaces.Box)):
            raise ValueError(
                f"unsupported observation space {observation_space}: needs Discrete or Box"
            )
        self.env, self.seed = env, check_seed(seed)
        config = self.config
        self.epsilon = as_schedule(config.epsilon, "epsilon", 0.0, 1.0)
        regressor_seed, _, explore_seed = spawn_seeds(self.seed, 3)  # 1: the env's
        self.regressor: Any = (
            regressor
            if regressor is not None
            else MLPRegressor(
                config.net_arch,
                learning_rate=config.learning_rate,
                batch_size=config.batch_size,
                epochs=config.epochs,
                min_steps=config.min_steps,
                seed=regressor_seed,
            )
        )
        self.explore_rng = make_rng(explore_seed)
        self.num_actions = int(action_space.n)
        self._discrete_observations = isinstance(observation_space, gym.spaces.Discrete)
        self.dataset_observations: list[Any] = []
        self.dataset_actions: list[int] = []
        self.dataset_rewards: list[float] = []
        self.dataset_next_observations: list[Any] = []
        self.dataset_terminated: list[float] = []
        self.rounds = 0
        self.num_timesteps = 0
        self.progress = EpisodeProgress()

    @property
    def gamma(self) -> float:
        """The discount (``config.gamma``)."""
        return self.config.gamma

    @property
    def points_per_iteration(self) -> int:
        """m, the experiences gathered per round (``config.points_per_iteration``)."""
        return self.config.points_per_iteration

    # -- features -------------------------------------------------------------------------
    def _encode_states(self, observations: Any) -> np.ndarray:
        space: Any = self.env.observation_space
        if self._discrete_observations:
            indices = np.asarray(observations, dtype=np.int64).reshape(-1) - int(space.start)
            return np.eye(int(space.n), dtype=np.float32)[indices]
        array = np.asarray(observations, dtype=np.float32)
        return array.reshape(array.shape[0], -1)

    def features(self, observations: Any, actions: Any) -> np.ndarray:
        """X = [encoded s, one-hot a] for each pair: (N, D + A)."""
        states = self._encode_states(observations)
        actions = np.eye(self.num_actions, dtype=np.float32)[np.asarray(actions, dtype=np.int64)]
        return np.concatenate([states, actions], axis=1)

    def _all_q_values(self, observations: Any) -> np.ndarray:
        """Q_old(s, a) for every state of the batch and every action: (N, A)."""
        states = self._encode_states(observations)
        count = states.shape[0]
        tiled = np.repeat(states, self.num_actions, axis=0)
        actions = np.tile(np.eye(self.num_actions, dtype=np.float32), (count, 1))
        predicted = np.asarray(self.regressor.predict(np.concatenate([tiled, actions], axis=1)))
        return predicted.reshape(count, self.num_actions)

    # -- acting ---------------------------------------------------------------------------
    def q_values(self, observation: Any) -> np.ndarray:
        """Q(s, .) under the current regressor (zeros before the first round): (A,)."""
        if self.rounds == 0:
            return np.zeros(self.num_actions)
        return self._all_q_values(np.asarray(observation)[None])[0]

    def policy(self) -> np.ndarray:
        """The greedy action of every state, (S,) (Discrete observation spaces only)."""
        return greedy_policy(self, self.env.observation_space)

    def predict(self, observation: Any) -> int:
        """Arg max_a Q(s, a), ties toward the lowest action."""
        return int(np.argmax(self.q_values(observation)))

    def act(self, observation: Any) -> int:
        """Epsilon-greedy on Q_old, greedy ties broken at random."""
        if self.explore_rng.random() < self.epsilon(self.num_timesteps):
            return int(self.explore_rng.integers(self.num_actions))
        return greedy_action(self.q_values(observation), self.explore_rng)

    # -- learning -------------------------------------------------------------------------
    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Add one experience to D; after every m of them, fit Q_new (returns ``rounds``)."""
        action = check_discrete(action, self.env.action_space, "action")
        if not math.isfinite(reward):
            raise ValueError(f"reward {reward!r} at step {self.num_timesteps + 1} is not finite")
        self.dataset_observations.append(observation)
        self.dataset_actions.append(action)
        self.dataset_rewards.append(float(reward))
        self.dataset_next_observations.append(next_observation)
        self.dataset_terminated.append(float(terminated))
        self.num_timesteps += 1
        if self.num_timesteps % self.config.points_per_iteration == 0:
            return self.fit_round()
        return {}

    def fit_round(self) -> dict[str, float]:
        """Y from Q_old for all of D, then fit Q_new from scratch on D shuffled."""
        rewards = np.asarray(self.dataset_rewards)
        terminated = np.asarray(self.dataset_terminated)
        next_values = (
            self._all_q_values(self.dataset_next_observations).max(axis=1)
            if self.rounds
            else np.zeros(rewards.shape[0])
        )
        targets = rewards + self.config.gamma * (1.0 - terminated) * next_values
        if not np.all(np.isfinite(targets)):
            raise FloatingPointError(f"non-finite fitted-Q targets at step {self.num_timesteps}")
        order = self.explore_rng.permutation(rewards.shape[0])
        features = self.features(self.dataset_observations, self.dataset_actions)
        self.regressor.fit(features[order], targets[order])
        self.rounds += 1
        return {"rounds": float(self.rounds), "target_mean": float(targets.mean())}

    def learn(
        self,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[[Any], bool | None] | None = None,
        progress: bool = False,
    ) -> FittedQ:
        """Gather and fit for ``total_steps`` more steps and/or ``episodes`` more episodes.

        Stops after exactly ``total_steps`` more environment steps or at the end of the
        ``episodes``-th episode finished in this call, whichever comes first; a round is fit
        whenever the learner's whole step count reaches a multiple of m, so ``learn(n)``
        from the start runs n // m rounds and ``learn(a); learn(b)`` equals
        ``learn(a + b)`` (an episode the step budget cuts goes on in the next call).
        ``callback(agent)`` runs before the first step and at the points of
        :class:`rlcore.budget.CallbackPoints`; returning False stops learning there.
        """
        run_loop(self, Budget.of(total_steps, episodes), callback, progress)
        return self

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save the data set, the MLP and the generators (default regressor only)."""
        from rlcore.deep.fitted_q_checkpoint import save_fitted_q

        save_fitted_q(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None) -> FittedQ:
        """Load a saved FittedQ; ``env`` defaults to ``gymnasium.make`` of the saved env id."""
        from rlcore.deep.fitted_q_checkpoint import load_fitted_q

        return load_fitted_q(cls, path, env)
