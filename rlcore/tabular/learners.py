"""Tabular TD learners: Q-learning, SARSA and expected SARSA, sharing all but the target.

Shapes: S = number of states, A = number of actions; ``q_values`` is (S, A), ``visits``
(S, A) counts the updates of each pair (the position of a visit-count schedule).

Every learner takes one step of experience (s, a, r, s') and applies

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma (1 - terminated) V(s'))

where the bootstrap value V(s') is max_a' Q(s', a') for Q-learning, Q(s', a') with a' the
next action taken for SARSA, and sum_a' pi(a' | s') Q(s', a') for expected SARSA.
Termination stops the bootstrap; truncation (a time limit) does not.

Randomness: one ``seed`` fixes a run. It is split (``spawn_seeds(seed, 2)``) into the
exploration stream (two uniforms per action choice, see :func:`~rlcore.exploration.choose`)
and the seed given to the env's first ``reset``; later episodes continue the env's generator.

The discount: ``gamma`` is the learner's own (0.99 by default, as API.md fixes), whatever
``env.mdp.gamma`` says. Exact diagnostics (:class:`rlcore.evaluation.ExactDiagnostics`)
score the learner against the MDP solved at the learner's gamma, the problem it solves.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np

from rlcore.budget import StoppingRules, StopReason
from rlcore.exploration import Exploration, as_exploration, choose, strategy_probabilities
from rlcore.mdp import greedy_policy
from rlcore.schedules import Constant, Schedule, as_schedule
from rlcore.seeding import spawn_seeds
from rlcore.tabular.simulator import TabularSimulator, fast_path_env
from rlcore.tabular.streams import UniformStream
from rlcore.tabular.updates import expected_value, td_update
from rlcore.validation import check_discrete, check_env

__all__ = ["ExpectedSarsa", "QLearning", "Sarsa", "TabularLearner", "check_tabular_spaces"]


def check_tabular_spaces(env: gym.Env[Any, Any], learner: str) -> tuple[int, int]:
    """(S, A) of an env with Discrete observation and action spaces starting at 0, or raise."""
    check_env(env, learner)
    spaces = {"observation": env.observation_space, "action": env.action_space}
    for what, space in spaces.items():
        if not isinstance(space, gym.spaces.Discrete):
            raise ValueError(
                f"{learner} is a tabular learner: it needs a Discrete {what} space; got {space}. "
                "Discretise the env or use a function-approximation learner (rlcore.deep)."
            )
        if int(space.start) != 0:
            raise ValueError(f"{learner} needs a Discrete {what} space starting at 0; got {space}")
    return int(spaces["observation"].n), int(spaces["action"].n)  # type: ignore[attr-defined]


def _check_number(value: Any, name: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number; got {value!r}")
    if not (low <= float(value) <= high) or math.isnan(float(value)):
        raise ValueError(f"{name} must be in [{low:g}, {high:g}]; got {value!r}")
    return float(value)


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    return int(seed)


class TabularLearner:
    """The shared machinery of the tabular TD learners; subclasses give the target.

    Args:
        env: a Gymnasium env with Discrete observation and action spaces.
        learning_rate: alpha in [0, 1], a number or a schedule (e.g. ``VisitCount(0.8)``).
        gamma: the discount in [0, 1].
        epsilon: epsilon-greedy's epsilon in [0, 1], a number or a schedule.
        q_init: the initial Q-value of every pair (0, as in the chapter; large is optimistic).
        seed: fixes the whole run (exploration and the env's first reset).
        exploration: another strategy (``Greedy()``, ``Softmax(temperature)``); replaces
            ``epsilon`` when given.
        fast: sample an rlcore TabularEnv's model directly (:mod:`rlcore.tabular.simulator`),
            which gives the same trajectory as ``env.step``, faster; False always uses
            ``env.step``.

    """

    algorithm: ClassVar[str] = ""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        learning_rate: float | Schedule = 0.1,
        gamma: float = 0.99,
        epsilon: float | Schedule = 0.1,
        q_init: float = 0.0,
        seed: int = 0,
        exploration: Exploration | None = None,
        fast: bool = True,
    ) -> None:
        self.num_states, self.num_actions = check_tabular_spaces(env, type(self).__name__)
        self.env = env
        self.learning_rate: Schedule = as_schedule(learning_rate, "learning_rate", 0.0, 1.0)
        self.gamma = _check_number(gamma, "gamma", 0.0, 1.0)
        self.exploration: Exploration = as_exploration(
            exploration if exploration is not None else epsilon
        )
        self.q_init = _check_number(q_init, "q_init", -math.inf, math.inf)
        if not math.isfinite(self.q_init):
            raise ValueError(f"q_init must be finite; got {q_init!r}")
        self.seed = _check_seed(seed)
        explore_seed, self._env_seed = spawn_seeds(self.seed, 2)
        self._stream = UniformStream.from_seed(explore_seed)
        self.q_values = np.full((self.num_states, self.num_actions), self.q_init)
        self.visits = np.zeros((self.num_states, self.num_actions), dtype=np.int64)
        self.num_timesteps = 0
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        self.last_stop: StopReason | None = None
        self._fast = bool(fast)
        base = fast_path_env(env) if fast else None
        self._simulator = TabularSimulator(base) if base is not None else None
        self._env_seeded = False
        self._observation: int | None = None  # the state of the episode in progress, if any
        self._episode_return = 0.0
        self._episode_length = 0
        self._pending = (-1, -1)  # SARSA: (state, action) chosen ahead in the last update

    @property
    def q(self) -> np.ndarray:
        """Alias of :attr:`q_values`, the (S, A) table."""
        return self.q_values

    @property
    def fast_path(self) -> bool:
        """Whether ``learn`` samples the TabularEnv's model directly."""
        return self._simulator is not None

    # -- acting -------------------------------------------------------------------------
    def act(self, state: Any) -> int:
        """The exploring action in ``state`` (epsilon-greedy by default, ties at random)."""
        state = check_discrete(state, self.env.observation_space, "state")
        pending_state, pending_action = self._pending
        if pending_state == state and pending_action >= 0:
            self._pending = (-1, -1)
            return pending_action
        row = self.q_values[state].tolist()
        return choose(self.exploration, row, self.num_timesteps, *self._stream.pair())

    def predict(self, state: Any) -> int:
        """The greedy action in ``state``, ties toward the lowest action (deterministic)."""
        state = check_discrete(state, self.env.observation_space, "state")
        return int(np.argmax(self.q_values[state]))

    def policy(self) -> np.ndarray:
        """The greedy policy (S,), ties toward the lowest action."""
        return greedy_policy(self.q_values)

    # -- learning -----------------------------------------------------------------------
    def _bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        """(V(s'), next action chosen ahead or -1) for a non-terminal s'; the target rule."""
        raise NotImplementedError

    def _alpha(self, visits: int) -> float:
        return self.learning_rate(self.num_timesteps, visits)

    def update(
        self, state: Any, action: Any, reward: float, next_state: Any, terminated: bool
    ) -> dict[str, float]:
        """Learn from one step (s, a, r, s'); return ``td_error`` and ``learning_rate``.

        Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma (1 - terminated) V(s')).
        """
        state = check_discrete(state, self.env.observation_space, "state")
        action = check_discrete(action, self.env.action_space, "action")
        next_state = check_discrete(next_state, self.env.observation_space, "next_state")
        self.visits[state, action] += 1
        alpha = self._alpha(int(self.visits[state, action]))
        self.num_timesteps += 1
        value, ahead = 0.0, -1
        if not terminated:
            value, ahead = self._bootstrap(self.q_values[next_state].tolist(), self.num_timesteps)
        self._pending = (next_state, ahead) if ahead >= 0 else (-1, -1)
        td_error = td_update(
            self.q_values, state, action, float(reward), value, bool(terminated), alpha, self.gamma
        )
        return {"td_error": td_error, "learning_rate": alpha}

    def learn(
        self,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[[Any], bool | None] | None = None,
        progress: bool = False,
        tol: float | None = None,
        window: int = 1000,
        stuck_steps: int | None = None,
        on_stuck: Literal["stop", "reset"] = "stop",
    ) -> TabularLearner:
        """Run the learner/environment loop until a stopping rule fires; return ``self``.

        ``callback(learner)`` is called before the first step and after every
        ``callback.every`` steps (attribute, default 1) when ``num_timesteps`` is a
        multiple of it; returning False stops learning. Why it stopped is in
        :attr:`last_stop`. See :mod:`rlcore.budget` for the rules.
        """
        from rlcore.tabular.loop import run_loop

        rules = StoppingRules(total_steps, episodes, tol, window, stuck_steps, on_stuck)
        self.last_stop = run_loop(self, rules, callback, progress)
        return self

    # -- saving -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> None:
        """Save everything needed to resume exactly (atomic safetensors + JSON, no code)."""
        from rlcore.tabular.checkpoint import save_learner

        save_learner(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None) -> Any:
        """Load a saved learner; without ``env``, the file's registered env id is made."""
        from rlcore.tabular.checkpoint import load_learner

        return load_learner(cls, path, env)

    def hyperparameters(self) -> dict[str, Any]:
        """The constructor's arguments as JSON-able data."""
        from rlcore.schedules import schedule_to_dict

        return {
            "learning_rate": schedule_to_dict(self.learning_rate),
            "gamma": self.gamma,
            "exploration": self.exploration.to_dict(),
            "q_init": self.q_init,
            "seed": self.seed,
            "fast": self._fast,
        }

    def __repr__(self) -> str:
        lr: Any = self.learning_rate
        if isinstance(lr, Constant):
            lr = lr.value
        return (
            f"{type(self).__name__}(num_states={self.num_states}, num_actions={self.num_actions}, "
            f"learning_rate={lr!r}, gamma={self.gamma}, exploration={self.exploration!r}, "
            f"seed={self.seed}, num_timesteps={self.num_timesteps})"
        )


class QLearning(TabularLearner):
    """Q-learning: off-policy TD control with the greedy bootstrap.

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma max_a' Q(s', a')), no bootstrap
    when s' is terminal. Reference: Watkins (1989), Watkins and Dayan (1992), "Q-learning";
    the chapter's section 13.2. Shapes: ``q_values`` (S, A), ``policy()`` (S,).

    >>> from rlcore.envs import HallwayEnv
    >>> agent = QLearning(HallwayEnv(), learning_rate=1.0, gamma=0.9)
    >>> for state in range(4):  # one trip right: s0, b, c, d, end
    ...     _ = agent.update(state, 1, 1000.0 if state == 3 else 0.0, state + 1, state == 3)
    >>> agent.q_values[:, 1].tolist()
    [0.0, 0.0, 0.0, 1000.0, 0.0]
    """

    algorithm = "q_learning"

    def _bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        return max(next_row), -1


class Sarsa(TabularLearner):
    """SARSA: on-policy TD control, bootstrapping on the next action actually taken.

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma Q(s', a')), a' drawn from the
    exploration policy in s' before the update and then taken (``update`` draws it, and
    the next ``act(s')`` returns it). Reference: Rummery and Niranjan (1994); Sutton and
    Barto (2018), section 6.4. Shapes as :class:`QLearning`.
    """

    algorithm = "sarsa"

    def _bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        action = choose(self.exploration, next_row, step, *self._stream.pair())
        return next_row[action], action


class ExpectedSarsa(TabularLearner):
    """Expected SARSA: bootstrap on the expectation of Q(s', .) under the exploration policy.

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma sum_a' pi(a' | s') Q(s', a')).
    Reference: van Seijen, van Hasselt, Whiteson and Wiering (2009); Sutton and Barto
    (2018), section 6.6. Shapes as :class:`QLearning`.
    """

    algorithm = "expected_sarsa"

    def _bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        probabilities = strategy_probabilities(self.exploration, next_row, step)
        return expected_value(next_row, probabilities), -1


#: algorithm name -> learner class: the one table saving and the batched mode look up.
LEARNERS: dict[str, type[TabularLearner]] = {
    cls.algorithm: cls for cls in (QLearning, Sarsa, ExpectedSarsa)
}
