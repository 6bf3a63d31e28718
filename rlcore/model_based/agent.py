"""ModelBasedAgent: certainty equivalence with re-planning, explored by epsilon or by R-max.

The agent of section 13.3: it counts its experience, estimates T-hat and R-hat
(:class:`~rlcore.model_based.counts.TransitionCounts`), and acts greedily on the solution of
the estimated MDP,

    Q(s, a) = R-hat(s, a) + gamma sum_s' T-hat(s, a, s') max_a' Q(s', a'),

found by :func:`rlcore.mdp.value_iteration` warm-started from the previous values (after
one step only one row of the model has changed, so a few sweeps suffice).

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

from rlcore.exploration import EpsilonGreedy, greedy_action
from rlcore.mdp import value_iteration
from rlcore.model_based.counts import TransitionCounts
from rlcore.model_based.learner import (
    ModelLearner,
    check_finite,
    check_integer,
    check_number,
    check_state,
)
from rlcore.schedules import Schedule, schedule_from_dict, schedule_to_dict

__all__ = ["EXPLORATIONS", "REPLANNING", "ModelBasedAgent"]

#: The exploration strategies of :class:`ModelBasedAgent`.
EXPLORATIONS = ("epsilon_greedy", "rmax")
#: When :class:`ModelBasedAgent` re-plans: when a pair's count doubles, or every k steps.
REPLANNING = ("doubling", "interval")


class ModelBasedAgent(ModelLearner):
    """Certainty-equivalence learner: estimate the MDP, solve it, act greedily (or explore).

    Args:
        env: a Gymnasium env with Discrete observation and action spaces.
        gamma: discount of the estimated MDP, in [0, 1).
        exploration: ``"epsilon_greedy"`` (a random action with probability ``epsilon``)
            or ``"rmax"`` (greedy on the optimistic model; ``epsilon`` is ignored).
        epsilon: exploration rate, a number in [0, 1] or a schedule of the step count.
        smoothing: pseudo-count c of the Laplace estimate; c = 1 is the chapter's, and
            default ``None`` takes c = 1 / S (one pseudo-observation per pair in all, the
            Perks prior), since c = 1 adds S pseudo-observations and on FrozenLake biases
            the plan long after c = 1 / S has found the optimum. R-max defaults to 0
            (maximum likelihood on the known pairs, as in Brafman and Tennenholtz: smoothed
            mass would leak the optimism of unknown pairs into known ones). Sparse models
            (S * A * S > :data:`~rlcore.model_based.counts.DENSE_COUNT_LIMIT`) need, and
            default to, 0.
        known_threshold: R-max's m: a pair is known after m visits.
        max_reward: R-max's R_max, an upper bound on every reward; default: the largest
            reward of ``env.mdp`` (the only thing taken from the true model).
        default_reward: R-hat of unvisited pairs under epsilon-greedy.
        replan: ``"doubling"`` re-plans when the visit count of the pair just updated
            reaches a power of two (1, 2, 4, ...; the doubling rule of UCRL2, Jaksch, Ortner
            and Auer, JMLR 2010): the estimate of a pair only moves much when its count
            grows by a constant factor, so this costs O(S A log n) solves instead of one
            per step, for about the same sample efficiency (docs/model_based.md).
            ``"interval"`` re-plans every ``planning_interval`` steps (1: every step).
            Either way R-max also re-plans whenever a pair becomes known.
        planning_interval: k of ``replan="interval"``.
        planning_tol: value-iteration tolerance of each re-plan.
        seed: seeds the environment's first reset and the exploration generator.

    Shapes: ``q_values`` (S, A), ``values`` (S,), ``model.counts`` (S, A, S).

    """

    def __init__(
        self,
        env: Any,
        *,
        gamma: float = 0.99,
        exploration: str = "epsilon_greedy",
        epsilon: float | Schedule = 0.1,
        smoothing: float | None = None,
        known_threshold: int = 5,
        max_reward: float | None = None,
        default_reward: float = 0.0,
        replan: str = "doubling",
        planning_interval: int = 1,
        planning_tol: float = 1e-6,
        seed: int = 0,
    ) -> None:
        self._setup(env, seed)
        self.gamma = check_number(gamma, "gamma", 0.0, 1.0)
        if self.gamma >= 1.0:
            raise ValueError(f"gamma must be below 1 for re-planning; got {gamma!r}")
        if exploration not in EXPLORATIONS:
            raise ValueError(f"exploration must be one of {EXPLORATIONS}; got {exploration!r}")
        self.exploration = exploration
        self.strategy = EpsilonGreedy(epsilon)
        self.model = TransitionCounts(self.num_states, self.num_actions)
        if smoothing is None:
            dense_prior = self.model.dense and exploration != "rmax"
            smoothing = 1.0 / self.num_states if dense_prior else 0.0
        self.smoothing = check_number(smoothing, "smoothing", 0.0, float("inf"))
        self.known_threshold = check_integer(known_threshold, "known_threshold", 1)
        self.max_reward = self._check_max_reward(max_reward)
        self.default_reward = check_finite(default_reward, "default_reward")
        if replan not in REPLANNING:
            raise ValueError(f"replan must be one of {REPLANNING}; got {replan!r}")
        self.replan_rule = replan
        self.planning_interval = check_integer(planning_interval, "planning_interval", 1)
        self.planning_tol = check_number(planning_tol, "planning_tol", 0.0, np.inf, open_low=True)
        if not self.model.dense and self.smoothing != 0.0:
            raise ValueError(
                f"smoothing={smoothing!r} needs dense counts, but {self.num_states} states make "
                "a sparse model; pass smoothing=0"
            )
        self.values = np.zeros(self.num_states)
        self._q_values = np.zeros((self.num_states, self.num_actions))
        self.planning_sweeps = 0
        self.replan()

    def _check_max_reward(self, max_reward: float | None) -> float | None:
        if self.exploration != "rmax":
            if max_reward is None:
                return None
            return check_finite(max_reward, "max_reward")
        if max_reward is None:
            mdp = getattr(self.env.unwrapped, "mdp", None)
            if mdp is None:
                raise ValueError("exploration='rmax' needs max_reward (an upper bound on rewards)")
            return float(np.max(mdp.rewards))
        return check_finite(max_reward, "max_reward")

    def config(self) -> dict[str, Any]:
        """The constructor's keyword arguments as JSON."""
        return {
            "gamma": self.gamma,
            "exploration": self.exploration,
            "epsilon": schedule_to_dict(self.strategy.epsilon),
            "smoothing": self.smoothing,
            "known_threshold": self.known_threshold,
            "max_reward": self.max_reward,
            "default_reward": self.default_reward,
            "replan": self.replan_rule,
            "planning_interval": self.planning_interval,
            "planning_tol": self.planning_tol,
            "seed": self.seed,
        }

    @classmethod
    def _kwargs_from_config(cls, config: dict[str, Any]) -> dict[str, Any]:
        return {**config, "epsilon": schedule_from_dict(config["epsilon"])}

    # -- the model and the plan -----------------------------------------------------------
    def unknown_pairs(self) -> np.ndarray:
        """Bool mask (S, A) of the pairs R-max treats as unknown (all False otherwise)."""
        if self.exploration != "rmax":
            return np.zeros((self.num_states, self.num_actions), dtype=bool)
        return self.model.visits < self.known_threshold

    def replan(self) -> int:
        """Solve the estimated MDP, warm-started from the current values; return the sweeps."""
        estimated = self.model.to_mdp(
            self.gamma,
            smoothing=self.smoothing,
            default_reward=self.default_reward,
            unknown=self.unknown_pairs(),
            unknown_reward=self.max_reward,
        )
        solution = value_iteration(estimated, tol=self.planning_tol, initial_values=self.values)
        self.values = np.array(solution.values)
        self._q_values = np.array(solution.q_values)
        self.planning_sweeps += solution.iterations
        return solution.iterations

    # -- the learner protocol -------------------------------------------------------------
    def act(self, observation: Any) -> int:
        """Epsilon-greedy on Q (R-max: greedy on the optimistic Q), ties at random."""
        if self.exploration == "rmax":
            state = check_state(observation, self.num_states, "observation")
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
        if self.exploration == "rmax" and visits == self.known_threshold:
            return True
        if self.replan_rule == "doubling":
            return visits & (visits - 1) == 0  # 1, 2, 4, 8, ...
        return (self.progress.steps + 1) % self.planning_interval == 0

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"values": self.values.copy()}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        self.values = np.array(arrays["values"], dtype=np.float64)
        self.planning_sweeps = int(metadata["planning_sweeps"])

    def _metadata(self) -> dict[str, Any]:
        return {"planning_sweeps": self.planning_sweeps}
