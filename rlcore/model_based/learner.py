"""What every model-based learner shares: its environment, loop, greedy policy and checkpoint.

A learner keeps its configuration (``config``, a frozen dataclass of
:mod:`rlcore.model_based.config`), ``q_values`` (S, A), a :class:`TransitionCounts` model, a
generator per purpose (``explore_rng``, and ``planning_rng`` where planning samples) and the
loop's position (``progress``). Its checkpoint is one safetensors file (arrays) with JSON
metadata (the seed and configuration, generator states, loop position): no pickle, written
atomically.

Seeds: the env's first reset gets :func:`rlcore.seeding.env_seed` of the learner's seed
(child 1 of :func:`rlcore.seeding.spawn_seeds`); the generators take the other children in
the order of ``generator_names`` (``explore_rng`` child 0, ``planning_rng`` child 2).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar, cast

import gymnasium as gym
import numpy as np

from rlcore.budget import RecordsEpisodes
from rlcore.configuration import config_from_dict, config_to_dict
from rlcore.envs import env_for_file
from rlcore.exploration import EpsilonGreedy
from rlcore.mdp import greedy_policy
from rlcore.model_based.counts import TransitionCounts
from rlcore.model_based.loop import (
    EpisodeProgress,
    progress_from_dict,
    progress_to_dict,
    run_loop,
)
from rlcore.saving import SavedFile, load_file, save_file
from rlcore.seeding import ENV_CHILD, generator_from_state, generator_state, make_rng, spawn_seeds
from rlcore.validation import check_discrete, check_discrete_spaces, check_seed

__all__ = ["ModelLearner", "generator_seeds"]

LearnerT = TypeVar("LearnerT", bound="ModelLearner")


def generator_seeds(seed: int, count: int) -> list[int]:
    """``count`` children of ``spawn_seeds(seed, ...)`` for a learner's generators.

    Every child but :data:`rlcore.seeding.ENV_CHILD`, which seeds the env:

    >>> from rlcore.seeding import spawn_seeds
    >>> generator_seeds(0, 2) == [spawn_seeds(0, 3)[0], spawn_seeds(0, 3)[2]]
    True
    """
    children = spawn_seeds(seed, count + 1)
    return [child for index, child in enumerate(children) if index != ENV_CHILD]


class ModelLearner(RecordsEpisodes):
    """Base of the model-based learners: the loop, greedy policy, diagnostics and saving.

    Subclasses set ``config_class``, build ``config`` with
    :func:`rlcore.configuration.build_config`, call ``_setup``, set ``model``
    (TransitionCounts), ``strategy`` and ``_q_values``, and implement ``update`` and, for
    state beyond the model, Q-values and generators, ``_arrays`` / ``_metadata`` /
    ``_restore``.
    """

    #: The configuration dataclass of the learner (what :meth:`load` rebuilds).
    config_class: ClassVar[type[Any]]
    #: Names of the generators the learner owns (saved and restored with the checkpoint).
    generator_names: ClassVar[tuple[str, ...]] = ("explore_rng",)

    config: Any
    env: gym.Env[Any, Any]
    seed: int
    num_states: int
    num_actions: int
    model: TransitionCounts
    progress: EpisodeProgress
    explore_rng: np.random.Generator
    strategy: EpsilonGreedy
    _q_values: np.ndarray

    def _setup(self, env: Any, seed: int) -> None:
        self.num_states, self.num_actions = check_discrete_spaces(env, type(self).__name__)
        self.env = env
        self.seed = check_seed(seed)
        self.progress = EpisodeProgress()
        children = generator_seeds(self.seed, len(self.generator_names))
        for name, child in zip(self.generator_names, children, strict=True):
            setattr(self, name, make_rng(child))

    @property
    def gamma(self) -> float:
        """The discount (``config.gamma``)."""
        return float(self.config.gamma)

    def act(self, observation: Any) -> int:
        """Epsilon-greedy on Q(s, .) with ``explore_rng`` (ties at random)."""
        state = check_discrete(observation, self.env.observation_space, "state")
        return self.strategy.select(self._q_values[state], self.progress.steps, self.explore_rng)

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Learn from one step of experience; return metrics (``td_error``)."""
        raise NotImplementedError

    # -- the greedy policy and diagnostics ----------------------------------------------
    def _checked_step(
        self, observation: Any, action: Any, next_observation: Any
    ) -> tuple[int, int, int]:
        """(state, action, next_state) of one step, each checked against its space."""
        spaces = self.env.observation_space, self.env.action_space
        state = check_discrete(observation, spaces[0], "state")
        next_state = check_discrete(next_observation, spaces[0], "next_state")
        return state, check_discrete(action, spaces[1], "action"), next_state

    def _td_error(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> float:
        """R + gamma max_a' Q(s', a') - Q(s, a) (no bootstrap through termination)."""
        bootstrap = 0.0 if terminated else self.gamma * float(self._q_values[next_state].max())
        return float(reward) + bootstrap - float(self._q_values[state, action])

    @property
    def q_values(self) -> np.ndarray:
        """Q(s, a), shape (S, A) (read-only view)."""
        view = self._q_values.view()
        view.flags.writeable = False
        return view

    @property
    def q(self) -> np.ndarray:
        """Alias of :attr:`q_values`."""
        return self.q_values

    def predict(self, observation: Any) -> int:
        """The greedy action arg max_a Q(s, a), ties toward the lowest action."""
        state = check_discrete(observation, self.env.observation_space, "state")
        return int(np.argmax(self._q_values[state]))

    def policy(self) -> np.ndarray:
        """The greedy policy (S,) of the current Q-values."""
        return greedy_policy(self._q_values)

    @property
    def num_timesteps(self) -> int:
        """Environment steps taken so far."""
        return self.progress.steps

    def learn(
        self: LearnerT,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[[Any], Any] | None = None,
        progress: bool = False,
    ) -> LearnerT:
        """Run the loop for ``total_steps`` more steps and/or ``episodes`` more episodes.

        The learner learns from every step, so it stops exactly at the budget: after
        ``total_steps`` more environment steps, or at the end of the ``episodes``-th episode
        finished in this call, whichever comes first (at least one of the two, see
        :class:`rlcore.budget.Budget`). A call may stop in the middle of an episode; the next
        call goes on with it, so ``learn(a); learn(b)`` gives the same learner as
        ``learn(a + b)``.

        ``callback(learner)`` (e.g. :class:`rlcore.evaluation.ExactDiagnostics`) is called
        before the first step and at the points of :class:`rlcore.budget.CallbackPoints`
        (every ``callback.every`` steps, default 1, and every ``callback.every_episodes``
        episodes); returning False stops the loop. ``progress`` shows a progress bar.
        """
        run_loop(self, total_steps, episodes, callback, progress)
        return self

    # -- saving -------------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        return {}

    def _metadata(self) -> dict[str, Any]:
        return {}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        """Restore learner-specific state after the model, Q-values and generators."""

    def save(self, path: str | os.PathLike[str]) -> None:
        """Save model, Q-values, generators and loop position: atomic, no code in the file."""
        arrays = {"q_values": np.array(self._q_values), **self.model.to_arrays(), **self._arrays()}
        state = {
            "generators": {
                name: generator_state(getattr(self, name)) for name in self.generator_names
            },
            "progress": progress_to_dict(self.progress, self.env),
            "learner": self._metadata(),
        }
        config = {"seed": self.seed, **config_to_dict(self.config)}
        save_file(path, arrays, learner=type(self).__name__, config=config, state=state,
                  env=self.env)

    @classmethod
    def load(cls: type[LearnerT], path: str | os.PathLike[str], env: Any = None) -> LearnerT:
        """Load a learner saved by :meth:`save`; without ``env``, the file's registered env id."""
        saved = load_file(path, learner=cls.__name__)
        env = env_for_file(saved, env)
        with saved.reading():
            settings = dict(saved.config)
            seed = settings.pop("seed")
            config = config_from_dict(cls.config_class, settings, owner=cls.__name__)
            learner = cast(Any, cls)(env, seed=seed, config=config)
            learner.restore(saved)
        return cast(LearnerT, learner)

    def restore(self, saved: SavedFile) -> None:
        """Put this learner where the run saved in ``saved`` stopped (what :meth:`load` does).

        The learner must have been built with the file's seed, configuration and a matching
        env; every saved array is checked against this learner's sizes, never the file's.
        """
        shape = (self.num_states, self.num_actions)
        self.model = TransitionCounts.from_arrays(*shape, saved.arrays, dense=self.model.dense)
        q_values = saved.array("q_values", shape=shape, kind="f")
        self._q_values = np.array(q_values, dtype=np.float64)
        generators = saved.state["generators"]
        if set(generators) != set(self.generator_names):
            raise ValueError(f"generators {sorted(generators)}; expected {self.generator_names}")
        for name, state in generators.items():
            setattr(self, name, generator_from_state(state))
        self.progress = progress_from_dict(saved.state["progress"], self.env)
        self._restore(saved.arrays, saved.state["learner"])
