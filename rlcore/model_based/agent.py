"""ModelBasedAgent: certainty equivalence with re-planning, explored by epsilon or by R-max.

The agent of section 13.3: it counts its experience, estimates T-hat and R-hat
(:class:`~rlcore.model_based.counts.TransitionCounts`), and acts greedily on the solution of
the estimated MDP,

    Q(s, a) = R-hat(s, a) + gamma sum_s' T-hat(s, a, s') max_a' Q(s', a'),

found by :func:`rlcore.mdp.value_iteration` warm-started from the previous values (after
one step only one row of the model has changed, so a few sweeps suffice). The estimated MDP
is not rebuilt for a re-plan: an :class:`~rlcore.model_based.estimate.EstimatedMDP`
rewrites in place the rows of the pairs observed since the last one.

Exploration is epsilon-greedy, or optimism in the face of uncertainty: with R-max (Brafman
and Tennenholtz, *R-max - a general polynomial time algorithm for near-optimal
reinforcement learning*, JMLR 2002) a pair visited fewer than m times is modelled as a
self-loop paying R_max, so it is worth R_max / (1 - gamma) and the greedy policy heads for
it; distant rewards such as the hallway's are found without waiting for epsilon to
stumble on them.

>>> from rlcore.envs import HallwayEnv
>>> agent = ModelBasedAgent(HallwayEnv(), gamma=0.9, exploration="rmax", known_threshold=1)
>>> agent.learn(episodes=3).policy()[:4].tolist()  # right, right, right, right
[1, 1, 1, 1]
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlcore.configuration import build_config
from rlcore.exploration import EpsilonGreedy, greedy_action
from rlcore.mdp import TabularMDP, value_iteration
from rlcore.model_based.config import EXPLORATIONS, REPLANNING, ModelBasedConfig
from rlcore.model_based.counts import TransitionCounts
from rlcore.model_based.estimate import EstimatedMDP
from rlcore.model_based.learner import ModelLearner
from rlcore.validation import check_discrete

__all__ = ["EXPLORATIONS", "REPLANNING", "ModelBasedAgent"]


class ModelBasedAgent(ModelLearner):
    """Certainty-equivalence learner: estimate the MDP, solve it, act greedily (or explore).

    Args:
        env: a Gymnasium env with Discrete observation and action spaces.
        seed: seeds the environment's first reset and the exploration generator.
        config: a :class:`~rlcore.model_based.config.ModelBasedConfig`; its fields may also
            be given as keywords (``gamma=0.9``), over ``config`` or the defaults. See
            ModelBasedConfig for each setting and its default.

    The settings in short: ``exploration`` is ``"epsilon_greedy"`` (a random action with
    probability ``epsilon``, a number or a schedule of the step count) or ``"rmax"``
    (greedy on the optimistic model, where a pair visited fewer than ``known_threshold``
    times is a self-loop paying ``max_reward``; ``epsilon`` is then unused). ``max_reward``
    left at None is the largest reward of ``env.mdp`` (the only thing taken from the true
    model).

    ``smoothing`` is the pseudo-count c of the Laplace estimate; c = 1 is the chapter's.
    Left at None it is c = 1 / S (one pseudo-observation per pair in all, the Perks prior),
    since c = 1 adds S pseudo-observations and on FrozenLake biases the plan long after
    c = 1 / S has found the optimum; under R-max it is 0 (maximum likelihood on the known
    pairs, as in Brafman and Tennenholtz: smoothed mass would leak the optimism of unknown
    pairs into known ones). Sparse models (S * A * S >
    :data:`~rlcore.model_based.counts.DENSE_COUNT_LIMIT`) need, and get, 0.

    ``replan="doubling"`` re-plans when the visit count of the pair just updated reaches a
    power of two (1, 2, 4, ...; the doubling rule of UCRL2, Jaksch, Ortner and Auer, JMLR
    2010): the estimate of a pair only moves much when its count grows by a constant
    factor, so this costs O(S A log n) solves instead of one per step, for about the same
    sample efficiency. ``"interval"`` re-plans every ``planning_interval`` steps (1: every
    step). Either way R-max also re-plans whenever a pair becomes known. Each re-plan runs
    value iteration to ``planning_tol``.

    Shapes: ``q_values`` (S, A), ``values`` (S,), ``model.counts`` (S, A, S).

    """

    config_class = ModelBasedConfig
    config: ModelBasedConfig

    def __init__(
        self, env: Any, *, seed: int = 0, config: ModelBasedConfig | None = None, **settings: Any
    ) -> None:
        self._setup(env, seed)
        self.config = build_config(ModelBasedConfig, config, settings, type(self).__name__)
        self.strategy = EpsilonGreedy(self.config.epsilon)
        self.model = TransitionCounts(self.num_states, self.num_actions)
        self._smoothing = self._resolve_smoothing()
        self._max_reward = self._resolve_max_reward()
        self._estimate = self._estimate_of(self.model)
        self.values = np.zeros(self.num_states)
        self._q_values = np.zeros((self.num_states, self.num_actions))
        self.planning_sweeps = 0
        self.replan()

    def _resolve_smoothing(self) -> float:
        """``config.smoothing``, or its default for this model (see the class docstring)."""
        smoothing = self.config.smoothing
        if smoothing is None:
            dense_prior = self.model.dense and self.config.exploration != "rmax"
            return 1.0 / self.num_states if dense_prior else 0.0
        if not self.model.dense and smoothing != 0.0:
            raise ValueError(
                f"smoothing={smoothing!r} needs dense counts, but {self.num_states} states make "
                "a sparse model; pass smoothing=0"
            )
        return float(smoothing)

    def _resolve_max_reward(self) -> float | None:
        """``config.max_reward``, or for R-max the largest reward of ``env.mdp``."""
        if self.config.max_reward is not None or self.config.exploration != "rmax":
            return self.config.max_reward
        mdp = getattr(self.env.unwrapped, "mdp", None)
        if mdp is None:
            raise ValueError("exploration='rmax' needs max_reward (an upper bound on rewards)")
        return float(np.max(mdp.rewards))

    @property
    def exploration(self) -> str:
        """``config.exploration``: ``"epsilon_greedy"`` or ``"rmax"``."""
        return self.config.exploration

    @property
    def smoothing(self) -> float:
        """The Laplace pseudo-count in use (``config.smoothing``, None resolved)."""
        return self._smoothing

    @property
    def max_reward(self) -> float | None:
        """R-max's R_max in use (``config.max_reward``, None resolved under R-max)."""
        return self._max_reward

    # -- the model and the plan -----------------------------------------------------------
    def unknown_pairs(self) -> np.ndarray:
        """Bool mask (S, A) of the pairs R-max treats as unknown (all False otherwise)."""
        if self.exploration != "rmax":
            return np.zeros((self.num_states, self.num_actions), dtype=bool)
        return self.model.visits < self.config.known_threshold

    def _estimate_of(self, model: TransitionCounts) -> EstimatedMDP:
        """The estimated MDP of ``model`` under this agent's settings (R-max's included)."""
        rmax = self.exploration == "rmax"
        return EstimatedMDP(
            model,
            self.gamma,
            smoothing=self.smoothing,
            default_reward=self.config.default_reward,
            known_threshold=self.config.known_threshold if rmax else None,
            unknown_reward=self.max_reward,
        )

    @property
    def estimated_mdp(self) -> TabularMDP:
        """The estimated MDP of the counts so far (T-hat, R-hat; R-max's optimistic pairs).

        What the next re-plan solves: the MDP of ``model.to_mdp(gamma, ...)`` with this
        agent's settings, kept up to date in place (rows of the pairs observed since the
        last re-plan are rewritten), so read what you need before the agent steps on.
        """
        if self._estimate.counts is not self.model:  # the counts were replaced (a restore)
            self._estimate = self._estimate_of(self.model)
        return self._estimate.refresh()

    def replan(self) -> int:
        """Solve the estimated MDP, warm-started from the current values; return the sweeps."""
        tol = self.config.planning_tol
        solution = value_iteration(self.estimated_mdp, tol=tol, initial_values=self.values)
        self.values = np.array(solution.values)
        self._q_values = np.array(solution.q_values)
        self.planning_sweeps += solution.iterations
        return solution.iterations

    # -- the learner protocol -------------------------------------------------------------
    def act(self, observation: Any) -> int:
        """Epsilon-greedy on Q (R-max: greedy on the optimistic Q), ties at random."""
        if self.exploration == "rmax":
            state = check_discrete(observation, self.env.observation_space, "state")
            return greedy_action(self._q_values[state], self.explore_rng)
        return super().act(observation)

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Count (s, a, r, s') and re-plan when due; return the TD error before re-planning."""
        state, action, next_state = self._checked_step(observation, action, next_observation)
        td_error = self._td_error(state, action, reward, next_state, terminated)
        self.model.observe(state, action, reward, next_state, terminated=terminated)
        sweeps = self.replan() if self._replan_due(state, action) else 0
        return {"td_error": td_error, "planning_sweeps": float(sweeps)}

    def _replan_due(self, state: int, action: int) -> bool:
        """Whether the step just counted calls for a re-plan."""
        visits = self.model.visit_count(state, action)
        if self.exploration == "rmax" and visits == self.config.known_threshold:
            return True
        if self.config.replan == "doubling":
            return visits & (visits - 1) == 0  # 1, 2, 4, 8, ...
        return (self.progress.steps + 1) % self.config.planning_interval == 0

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"values": self.values.copy()}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        self.values = np.array(arrays["values"], dtype=np.float64)
        self.planning_sweeps = int(metadata["planning_sweeps"])

    def _metadata(self) -> dict[str, Any]:
        return {"planning_sweeps": self.planning_sweeps}
