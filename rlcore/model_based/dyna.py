"""Dyna-Q: Q-learning plus n planning updates per real step, replayed from the learned model.

After each real step (s, a, r, s') Dyna-Q (Sutton, *Integrated architectures for learning,
planning, and reacting based on approximating dynamic programming*, ICML 1990; Sutton and
Barto, *Reinforcement Learning: An Introduction*, 2nd ed., section 8.2)

1. applies the Q-learning update
   Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma (1 - terminated) max_a' Q(s', a'));
2. counts (s, a, r, s') in its model (:class:`~rlcore.model_based.counts.TransitionCounts`);
3. n times: picks a previously observed pair (s~, a~) uniformly at random, draws
   s~' ~ T-hat(s~, a~, .) (the empirical distribution, so stochastic environments are
   modelled, not only their last outcome) with r~ = R-hat(s~, a~), and applies the same
   Q-learning update to (s~, a~, r~, s~').

The planning updates carry a reward back many states per real step, the remedy for the
slow propagation of section 13.2.8 (one state per episode for one-step Q-learning).

>>> from rlcore.envs import HallwayEnv
>>> agent = DynaQ(HallwayEnv(), learning_rate=1.0, gamma=0.9, planning_steps=50, seed=0)
>>> for state in range(4):  # one episode of experience: right, right, right, right
...     _ = agent.update(state, 1, 1000.0 if state == 3 else 0.0, state + 1, state == 3)
>>> round(float(agent.q_values[0, 1]), 6)  # 0.9^3 * 1000 at s0 already; Q-learning: 0
729.0
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlcore.configuration import build_config
from rlcore.exploration import EpsilonGreedy
from rlcore.model_based.config import DynaQConfig
from rlcore.model_based.counts import TransitionCounts
from rlcore.model_based.learner import ModelLearner
from rlcore.schedules import as_schedule
from rlcore.tabular.updates import q_learning_update

__all__ = ["DynaQ", "sample_model"]


def sample_model(
    model: TransitionCounts, rows: list[int], rng: np.random.Generator
) -> tuple[int, int, float, int, bool]:
    """One simulated step (s, a, r, s', terminated) from the model, s and a among ``rows``.

    ``rows`` lists the observed pairs as s * A + a; s' is drawn with probability
    #(s, a, s') / #(s, a) and r is R-hat(s, a).
    """
    row = rows[int(rng.integers(len(rows)))]
    state, action = divmod(row, model.num_actions)
    next_states, counts = model.successors(state, action)
    draw = rng.random() * float(counts.sum())
    index = min(int(np.searchsorted(np.cumsum(counts), draw, side="right")), counts.size - 1)
    next_state = int(next_states[index])
    reward = model.reward_mean(state, action)
    return state, action, reward, next_state, model.is_terminal(next_state)


class DynaQ(ModelLearner):
    """Dyna-Q: Q-learning on real steps and on ``planning_steps`` replayed model steps each.

    Args:
        env: a Gymnasium env with Discrete observation and action spaces.
        seed: seeds the env's first reset, exploration and the planning draws.
        config: a :class:`~rlcore.model_based.config.DynaQConfig`; its fields may also be
            given as keywords (``planning_steps=50``), over ``config`` or the defaults. See
            DynaQConfig for each setting (``learning_rate``, ``gamma``, ``epsilon``,
            ``q_init``, ``planning_steps``) and its default.

    The learning rate is a number or a schedule of the step count and the pair's visit
    count; a planning update uses the visit count of the pair it replays.

    Shapes: ``q_values`` (S, A); ``model.counts`` (S, A, S).

    """

    config_class = DynaQConfig
    config: DynaQConfig
    generator_names = ("explore_rng", "planning_rng")

    def __init__(
        self, env: Any, *, seed: int = 0, config: DynaQConfig | None = None, **settings: Any
    ) -> None:
        self._setup(env, seed)
        self.config = build_config(DynaQConfig, config, settings, type(self).__name__)
        self.learning_rate = as_schedule(self.config.learning_rate, "learning_rate", 0.0, 1.0)
        self.strategy = EpsilonGreedy(self.config.epsilon)
        self.model = TransitionCounts(self.num_states, self.num_actions)
        self._q_values = np.full((self.num_states, self.num_actions), self.config.q_init)
        self.planning_rng: np.random.Generator
        self._observed_rows: list[int] = []

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """One real Q-learning update, then ``planning_steps`` from the model; the real TD error."""
        state, action, next_state = self._checked_step(observation, action, next_observation)
        if self.model.visit_count(state, action) == 0:
            self._observed_rows.append(state * self.num_actions + action)
        self.model.observe(state, action, reward, next_state, terminated=terminated)
        visits = self.model.visit_count(state, action)
        alpha = self.learning_rate(self.progress.steps, visits)
        q_values, gamma = self._q_values, self.gamma
        td_error = q_learning_update(
            q_values, state, action, float(reward), next_state, bool(terminated), alpha, gamma
        )
        for _ in range(self.config.planning_steps):
            s, a, r, s_next, done = sample_model(self.model, self._observed_rows, self.planning_rng)
            planning_alpha = self.learning_rate(self.progress.steps, self.model.visit_count(s, a))
            q_learning_update(q_values, s, a, r, s_next, done, planning_alpha, gamma)
        return {"td_error": td_error, "learning_rate": alpha}

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"observed_rows": np.asarray(self._observed_rows, dtype=np.int64)}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        self._observed_rows = arrays["observed_rows"].tolist()
