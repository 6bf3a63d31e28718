"""Tabular TD learners: Q-learning, SARSA and expected SARSA, sharing all but the target.

Shapes: S = number of states, A = number of actions; ``q_values`` is (S, A), ``visits``
(S, A) counts the updates of each pair (the position of a visit-count schedule).

Every learner takes one step of experience (s, a, r, s') and applies

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma (1 - terminated) V(s'))

where the bootstrap value V(s') is max_a' Q(s', a') for Q-learning, Q(s', a') with a' the
next action taken for SARSA, and sum_a' pi(a' | s') Q(s', a') for expected SARSA.
Termination stops the bootstrap; truncation (a time limit) does not.

The hyperparameters are one :class:`~rlcore.tabular.config.TabularConfig` (``config``),
the only place their defaults are declared.

Randomness: one ``seed`` fixes a run. Child 0 of ``spawn_seeds(seed, ...)`` seeds the
exploration stream (two uniforms per action choice, see :func:`~rlcore.exploration.choose`);
the env's first ``reset`` gets :func:`rlcore.seeding.env_seed` of it, and later episodes
continue the env's generator.

The discount: ``gamma`` is the learner's own, whatever ``env.mdp.gamma`` says. Exact
diagnostics (:class:`rlcore.evaluation.ExactDiagnostics`) score the learner against the MDP
solved at the learner's gamma, the problem it solves.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from rlcore.budget import Budget, GreedyLog, StoppingRules, StopReason
from rlcore.configuration import build_config, config_from_dict
from rlcore.exploration import Exploration, choose, strategy_probabilities
from rlcore.mdp import greedy_policy
from rlcore.schedules import Schedule
from rlcore.seeding import spawn_seeds
from rlcore.tabular.checkpoint import load_learner, save_learner
from rlcore.tabular.config import TabularConfig, exploration_settings
from rlcore.tabular.loop import EpisodeProgress, Path, kernel_binding, run_loop
from rlcore.tabular.simulator import KernelEnv
from rlcore.tabular.streams import UniformStream
from rlcore.tabular.updates import expected_value, td_update
from rlcore.validation import check_discrete, check_discrete_spaces, check_seed

__all__ = [
    "EXPLORE_CHILD",
    "LEARNERS",
    "ExpectedSarsa",
    "QLearning",
    "Sarsa",
    "TabularLearner",
    "explore_seed",
]

#: The child of ``spawn_seeds(seed, ...)`` that seeds the exploration stream.
EXPLORE_CHILD = 0


def explore_seed(seed: int) -> int:
    """The seed of a learner's exploration stream: child :data:`EXPLORE_CHILD` of ``seed``.

    (Child :data:`rlcore.seeding.ENV_CHILD` seeds the env: :func:`rlcore.seeding.env_seed`.)
    """
    return spawn_seeds(seed, EXPLORE_CHILD + 1)[EXPLORE_CHILD]


class TabularLearner:
    """The shared machinery of the tabular TD learners; subclasses give the target.

    Args:
        env: a Gymnasium env with Discrete observation and action spaces.
        seed: fixes the whole run (exploration and the env's first reset).
        config: a :class:`~rlcore.tabular.config.TabularConfig` (its defaults when None).
        **settings: fields of the configuration, replacing ``config``'s
            (``learning_rate``, ``gamma``, ``epsilon``, ``exploration``, ``temperature``,
            ``q_init``, ``fast``). ``exploration`` may also be a strategy object
            (``Greedy()``, ``Softmax(temperature)``, ``EpsilonGreedy(epsilon)``).

    Attributes:
        config: the :class:`~rlcore.tabular.config.TabularConfig` (read-only).
        q_values: the (S, A) table (alias ``q``); ``visits``: the (S, A) update counts.
        num_timesteps: the steps learned from so far.
        episode_returns: the undiscounted return of every finished episode (and
            ``episode_lengths`` their lengths).
        progress: the episode in progress (:class:`~rlcore.tabular.loop.EpisodeProgress`).
        explore_stream: the uniforms exploration draws from.
        kernel_env: the env as the compiled kernel steps it
            (:class:`~rlcore.tabular.simulator.KernelEnv`), or None (see :attr:`fast_path`).
        reference_reason: why ``learn`` takes the reference path (None when it need not).
        last_stop: why the last ``learn`` returned; ``last_path``: the path it took,
            ``"kernel"`` or ``"reference"`` (None before the first).
        greedy_log: the greedy policy's changes (a :class:`~rlcore.budget.GreedyLog`) while
            ``learn``'s callback asks for them (``callback.greedy_changes``), else None.

    """

    algorithm: ClassVar[str] = ""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        seed: int = 0,
        config: TabularConfig | None = None,
        **settings: Any,
    ) -> None:
        self.num_states, self.num_actions = check_discrete_spaces(env, type(self).__name__)
        self.env = env
        self._config: TabularConfig = build_config(
            TabularConfig, config, exploration_settings(settings), type(self).__name__
        )
        self._learning_rate = self._config.learning_rate_schedule()
        self._exploration = self._config.exploration_strategy()
        self.seed = check_seed(seed)
        self.explore_stream = UniformStream.from_seed(explore_seed(self.seed))
        self.q_values = np.full((self.num_states, self.num_actions), self._config.q_init)
        self.visits = np.zeros((self.num_states, self.num_actions), dtype=np.int64)
        self.num_timesteps = 0
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        self.last_stop: StopReason | None = None
        self.last_path: Path | None = None
        self.progress = EpisodeProgress()
        binding = kernel_binding(env, self._config)
        self.kernel_env: KernelEnv | None = None if isinstance(binding, str) else binding
        self.reference_reason: str | None = binding if isinstance(binding, str) else None
        self.greedy_log: GreedyLog | None = None

    # -- the configuration, read-only -----------------------------------------------------
    @property
    def config(self) -> TabularConfig:
        """The hyperparameters (frozen; build a new learner to change them)."""
        return self._config

    @property
    def learning_rate(self) -> Schedule:
        """The learning rate alpha as a schedule (``config.learning_rate``)."""
        return self._learning_rate

    @property
    def exploration(self) -> Exploration:
        """The exploration strategy ``config`` names."""
        return self._exploration

    @property
    def gamma(self) -> float:
        """The discount (``config.gamma``)."""
        return self._config.gamma

    @property
    def q_init(self) -> float:
        """The initial Q-value (``config.q_init``)."""
        return self._config.q_init

    @property
    def q(self) -> np.ndarray:
        """Alias of :attr:`q_values`, the (S, A) table."""
        return self.q_values

    @property
    def fast_path(self) -> bool:
        """Whether ``learn`` runs in the compiled kernel (else :attr:`reference_reason` says why).

        Bit for bit the same learner either way. A call whose callback is due at every step
        still takes the reference path; :attr:`last_path` says which path a call took.
        """
        return self.kernel_env is not None

    # -- acting -------------------------------------------------------------------------
    def act(self, state: Any) -> int:
        """The exploring action in ``state`` (epsilon-greedy by default, ties at random)."""
        state = check_discrete(state, self.env.observation_space, "state")
        pending_state, pending_action = self.progress.pending
        if pending_state == state and pending_action >= 0:
            self.progress.pending = (-1, -1)
            return pending_action
        row = self.q_values[state].tolist()
        return choose(self._exploration, row, self.num_timesteps, *self.explore_stream.pair())

    def predict(self, state: Any) -> int:
        """The greedy action in ``state``, ties toward the lowest action (deterministic)."""
        state = check_discrete(state, self.env.observation_space, "state")
        return int(np.argmax(self.q_values[state]))

    def policy(self) -> np.ndarray:
        """The greedy policy (S,), ties toward the lowest action."""
        return greedy_policy(self.q_values)

    # -- learning -----------------------------------------------------------------------
    def bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        """(V(s'), next action chosen ahead or -1) for a non-terminal s': the target rule.

        ``next_row`` is Q(s', .) as a list, ``step`` the step count after this update (the
        position of the exploration schedule for the choice ahead).
        """
        raise NotImplementedError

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
        alpha = self._learning_rate(self.num_timesteps, int(self.visits[state, action]))
        self.num_timesteps += 1
        value, ahead = 0.0, -1
        if not terminated:
            value, ahead = self.bootstrap(self.q_values[next_state].tolist(), self.num_timesteps)
        self.progress.pending = (next_state, ahead) if ahead >= 0 else (-1, -1)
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
        **stopping: Any,
    ) -> TabularLearner:
        """Run the learner/environment loop until a stopping rule fires; return ``self``.

        ``total_steps``: run exactly this many more environment steps (stopping in the
        middle of an episode if need be: the next call goes on with it). ``episodes``: stop
        at the end of the episode that brings the finished episodes of this call to this
        many. With both, whichever comes first. ``**stopping`` adds the other fields of
        :class:`rlcore.budget.StoppingRules` (``tol``, ``window``, ``stuck_steps``,
        ``on_stuck``); at least one of ``total_steps``, ``episodes`` and ``tol`` is needed.
        ``learn(a); learn(b)`` gives exactly the learner ``learn(a + b)`` gives.

        ``callback(learner)`` is called before the first step, after every step that brings
        ``num_timesteps`` to a multiple of ``callback.every``, and at the end of every
        episode that brings ``len(episode_returns)`` to a multiple of
        ``callback.every_episodes`` (:class:`rlcore.budget.CallbackPoints`; with neither
        attribute, every step); returning False stops learning. While ``callback.greedy_changes``
        is True, every change of the greedy policy is logged in :attr:`greedy_log`, on either
        path, so the callback can judge the policy at the exact step it changed (the learn
        contract of :mod:`rlcore.budget`). ``progress`` shows a
        progress bar. Why it stopped is in :attr:`last_stop`, the path it took (the compiled
        kernel or the reference loop, the same learner either way) in :attr:`last_path`.
        """
        budget = Budget.of(total_steps, episodes, required=False)
        rules = config_from_dict(
            StoppingRules,
            {"total_steps": budget.total_steps, "episodes": budget.episodes, **stopping},
            owner="learn",
        )
        self.last_stop, self.last_path = run_loop(self, rules, callback, progress)
        return self

    # -- saving -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> None:
        """Save everything needed to resume exactly (atomic safetensors + JSON, no code)."""
        save_learner(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None = None) -> Any:
        """Load a saved learner; without ``env``, the file's registered env id is made.

        ``TabularLearner.load`` accepts a file of any of the three learners.
        """
        classes = {c.__name__: c for c in LEARNERS.values()}
        if cls is not TabularLearner:
            classes = {cls.__name__: cls}
        return load_learner(classes, path, env)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num_states={self.num_states}, num_actions={self.num_actions}, "
            f"seed={self.seed}, config={self._config!r}, num_timesteps={self.num_timesteps})"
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

    def bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        """(max_a' Q(s', a'), -1)."""
        return max(next_row), -1


class Sarsa(TabularLearner):
    """SARSA: on-policy TD control, bootstrapping on the next action actually taken.

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma Q(s', a')), a' drawn from the
    exploration policy in s' before the update and then taken (``update`` draws it, and
    the next ``act(s')`` returns it). Reference: Rummery and Niranjan (1994); Sutton and
    Barto (2018), section 6.4. Shapes as :class:`QLearning`.
    """

    algorithm = "sarsa"

    def bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        """(Q(s', a'), a') with a' drawn from the exploration policy (the action taken next)."""
        action = choose(self._exploration, next_row, step, *self.explore_stream.pair())
        return next_row[action], action


class ExpectedSarsa(TabularLearner):
    """Expected SARSA: bootstrap on the expectation of Q(s', .) under the exploration policy.

    Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma sum_a' pi(a' | s') Q(s', a')).
    Reference: van Seijen, van Hasselt, Whiteson and Wiering (2009); Sutton and Barto
    (2018), section 6.6. Shapes as :class:`QLearning`.
    """

    algorithm = "expected_sarsa"

    def bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        """(sum_a' pi(a' | s') Q(s', a'), -1) under the exploration policy."""
        probabilities = strategy_probabilities(self._exploration, next_row, step)
        return expected_value(next_row, probabilities), -1


#: algorithm name -> learner class: the one table saving and the batched mode look up.
LEARNERS: dict[str, type[TabularLearner]] = {
    cls.algorithm: cls for cls in (QLearning, Sarsa, ExpectedSarsa)
}
