"""What every model-based learner shares: its environment, loop, greedy policy and checkpoint.

A learner keeps ``q_values`` (S, A), a :class:`TransitionCounts` model, a generator per
purpose (``explore_rng``, and ``planning_rng`` where planning samples) and the loop's
position. Its checkpoint is one safetensors file (arrays) with JSON metadata (the
configuration, generator states, loop position): no pickle, written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar, cast

import gymnasium as gym
import numpy as np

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
from rlcore.saving import load_file, save_file
from rlcore.seeding import generator_from_state, generator_state, make_rng
from rlcore.validation import check_env

__all__ = ["ModelLearner", "check_discrete_env", "check_state"]

LearnerT = TypeVar("LearnerT", bound="ModelLearner")


def check_discrete_env(env: Any, learner: str = "a model-based learner") -> tuple[int, int]:
    """Return (S, A) of an env with Discrete observation and action spaces, or raise."""
    check_env(env, learner)
    for name in ("observation_space", "action_space"):
        space = getattr(env, name)
        if not isinstance(space, gym.spaces.Discrete) or int(space.start) != 0:
            raise ValueError(
                f"a tabular learner needs a Discrete {name} starting at 0; got {space!r}"
            )
    return int(env.observation_space.n), int(env.action_space.n)


def check_state(value: Any, num_states: int, name: str = "state") -> int:
    """Return ``value`` as a state index in 0..S-1, or raise naming it."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer state; got {value!r}")
    if not 0 <= int(value) < num_states:
        raise ValueError(f"{name} {value!r} is outside 0..{num_states - 1}")
    return int(value)


def check_number(
    value: Any, name: str, low: float, high: float, *, open_low: bool = False
) -> float:
    """Return ``value`` as a float in [low, high] ((low, high] with ``open_low``), or raise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number; got {value!r}")
    number = float(value)
    if not (low < number if open_low else low <= number) or not number <= high:
        bracket = "(" if open_low else "["
        raise ValueError(f"{name} must be in {bracket}{low:g}, {high:g}]; got {value!r}")
    return number


def check_finite(value: Any, name: str) -> float:
    """Return ``value`` as a finite float, or raise naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number; got {value!r}")
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite; got {value!r}")
    return float(value)


def check_integer(value: Any, name: str, minimum: int) -> int:
    """Return ``value`` as an int >= ``minimum``, or raise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


class ModelLearner:
    """Base of the model-based learners: the loop, greedy policy, diagnostics and saving.

    Subclasses set ``num_states``, ``num_actions``, ``model`` (TransitionCounts),
    ``_q_values`` and the generators, and implement ``act``, ``update``, ``config`` and
    ``_arrays`` / ``_restore``.
    """

    #: Names of the generators the learner owns (saved and restored with the checkpoint).
    generator_names: ClassVar[tuple[str, ...]] = ("explore_rng",)

    env: Any
    seed: int
    num_states: int
    num_actions: int
    gamma: float
    model: TransitionCounts
    progress: EpisodeProgress
    explore_rng: np.random.Generator
    strategy: EpsilonGreedy
    _q_values: np.ndarray

    def _setup(self, env: Any, seed: int) -> None:
        self.num_states, self.num_actions = check_discrete_env(env, type(self).__name__)
        self.env = env
        self.seed = check_integer(seed, "seed", 0)
        self.progress = EpisodeProgress()
        children = np.random.SeedSequence(self.seed).spawn(len(self.generator_names))
        for name, child in zip(self.generator_names, children, strict=True):
            setattr(self, name, make_rng(child))

    def act(self, observation: Any) -> int:
        """Epsilon-greedy on Q(s, .) with ``explore_rng`` (ties at random)."""
        state = check_state(observation, self.num_states, "observation")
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
        state = check_state(observation, self.num_states, "observation")
        next_state = check_state(next_observation, self.num_states, "next_observation")
        return state, check_state(action, self.num_actions, "action"), next_state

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
        state = check_state(observation, self.num_states, "observation")
        return int(np.argmax(self._q_values[state]))

    def policy(self) -> np.ndarray:
        """The greedy policy (S,) of the current Q-values."""
        return greedy_policy(self._q_values)

    @property
    def episode_returns(self) -> list[float]:
        """Undiscounted return of every finished episode: the reward earned while learning."""
        return self.progress.returns

    @property
    def episode_lengths(self) -> list[int]:
        """Length of every finished episode."""
        return self.progress.lengths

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

        ``callback(learner)`` (e.g. :class:`rlcore.evaluation.ExactDiagnostics`) runs every
        ``callback.every`` steps (default 1); returning False stops the loop.
        Calling ``learn`` again continues where it stopped, mid-episode included.
        """
        if self.env is None:
            raise RuntimeError("this learner has no environment; load it with env=...")
        run_loop(self, total_steps, episodes, callback, progress)
        return self

    # -- saving -------------------------------------------------------------------------
    def config(self) -> dict[str, Any]:
        """The constructor's keyword arguments as JSON."""
        raise NotImplementedError

    @classmethod
    def _kwargs_from_config(cls, config: dict[str, Any]) -> dict[str, Any]:
        """Constructor keywords from :meth:`config`'s JSON (schedules rebuilt)."""
        return dict(config)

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
        save_file(
            path, arrays, learner=type(self).__name__, config=self.config(), state=state,
            env=self.env,
        )

    @classmethod
    def load(cls: type[LearnerT], path: str | os.PathLike[str], env: Any = None) -> LearnerT:
        """Load a learner saved by :meth:`save`; without ``env``, the file's registered env id."""
        saved = load_file(path, learner=cls.__name__)
        env = env_for_file(saved, env)
        with saved.reading():
            learner = cast(Any, cls)(env, **cls._kwargs_from_config(saved.config))
            shape = (learner.num_states, learner.num_actions)
            learner.model = TransitionCounts.from_arrays(
                *shape, saved.arrays, dense=learner.model.dense
            )
            q_values = saved.array("q_values", shape=shape, kind="f")
            learner._q_values = np.array(q_values, dtype=np.float64)
            generators = saved.state["generators"]
            if set(generators) != set(cls.generator_names):
                raise ValueError(f"generators {sorted(generators)}; expected {cls.generator_names}")
            for name, state in generators.items():
                setattr(learner, name, generator_from_state(state))
            learner.progress = progress_from_dict(saved.state["progress"], env)
            learner._restore(saved.arrays, saved.state["learner"])
        return cast(LearnerT, learner)
