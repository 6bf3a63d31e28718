"""Prioritized sweeping: model backups ordered by how much they would change Q.

After each real step (s, a, r, s') the learner (Moore and Atkeson, *Prioritized sweeping:
reinforcement learning with less data and less time*, Machine Learning 13, 1993; Sutton and
Barto, *Reinforcement Learning: An Introduction*, 2nd ed., section 8.4) counts the step in
its model and queues (s, a) with priority |delta(s, a)|, where

    delta(s, a) = R-hat(s, a) + gamma sum_s' T-hat(s, a, s') max_a' Q(s', a') - Q(s, a)

with the maximum-likelihood model T-hat = #(s, a, s') / #(s, a) (terminal s' contribute
no bootstrap). Then, up to n times, it pops the pair of highest priority, applies the full
model backup Q(s, a) <- Q(s, a) + delta(s, a), and queues every predecessor (s-bar, a-bar)
of s whose |delta| exceeds ``priority_threshold``. A change at the goal thus sweeps
backwards through the states that lead to it, instead of waiting for visits.
"""

from __future__ import annotations

import heapq
from typing import Any

import numpy as np

from rlcore.configuration import build_config
from rlcore.exploration import EpsilonGreedy
from rlcore.model_based.config import PrioritizedSweepingConfig
from rlcore.model_based.counts import TransitionCounts
from rlcore.model_based.learner import ModelLearner

__all__ = ["PrioritizedSweeping"]


class PrioritizedSweeping(ModelLearner):
    """Prioritized sweeping with full backups on the maximum-likelihood model.

    Args:
        env: a Gymnasium env with Discrete observation and action spaces.
        seed: seeds the env's first reset and exploration.
        config: a :class:`~rlcore.model_based.config.PrioritizedSweepingConfig`; its fields
            may also be given as keywords (``planning_steps=20``), over ``config`` or the
            defaults. See PrioritizedSweepingConfig for each setting (``gamma``,
            ``epsilon``, ``q_init``, ``planning_steps``, ``priority_threshold``) and its
            default.

    Shapes: ``q_values`` (S, A); ``model.counts`` (S, A, S).

    >>> from rlcore.envs import HallwayEnv
    >>> agent = PrioritizedSweeping(HallwayEnv(), gamma=0.9, planning_steps=10, seed=0)
    >>> for state in range(4):  # one episode of experience: right, right, right, right
    ...     _ = agent.update(state, 1, 1000.0 if state == 3 else 0.0, state + 1, state == 3)
    >>> agent.q_values[:4, 1].round(6).tolist()  # swept back from d to s0 at once
    [729.0, 810.0, 900.0, 1000.0]

    """

    config_class = PrioritizedSweepingConfig
    config: PrioritizedSweepingConfig

    def __init__(
        self,
        env: Any,
        *,
        seed: int = 0,
        config: PrioritizedSweepingConfig | None = None,
        **settings: Any,
    ) -> None:
        self._setup(env, seed)
        self.config = build_config(PrioritizedSweepingConfig, config, settings, type(self).__name__)
        self.strategy = EpsilonGreedy(self.config.epsilon)
        self.model = TransitionCounts(self.num_states, self.num_actions)
        q_init = self.config.q_init
        self._q_values = np.full((self.num_states, self.num_actions), q_init)
        self._best = [q_init] * self.num_states  # max_a Q(s, a), kept as Python floats
        self._queue: list[tuple[float, int, int]] = []  # (-priority, order, row), lazily pruned
        self._queued: dict[int, float] = {}  # row -> its current priority in the queue
        self._order = 0

    def model_error(self, state: int, action: int) -> float:
        """delta(s, a) = R-hat + gamma sum_s' T-hat max_a' Q(s', .) - Q(s, a) on the model."""
        best, model = self._best, self.model
        total, expected = 0, 0.0
        for next_state, count in model.successor_counts(state, action).items():
            total += count
            if not model.is_terminal(next_state):
                expected += count * best[next_state]
        target = model.reward_mean(state, action) + self.gamma * (expected / total)
        return target - float(self._q_values[state, action])

    def _push(self, row: int, priority: float) -> None:
        if priority <= self.config.priority_threshold or priority <= self._queued.get(row, 0.0):
            return
        self._queued[row] = priority
        self._order += 1
        heapq.heappush(self._queue, (-priority, self._order, row))

    def _pop(self) -> int | None:
        while self._queue:
            negative, _, row = heapq.heappop(self._queue)
            if self._queued.get(row) == -negative:
                del self._queued[row]
                return row
        return None

    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Count the step, queue (s, a), then sweep up to ``planning_steps`` backups."""
        state, action, next_state = self._checked_step(observation, action, next_observation)
        td_error = self._td_error(state, action, reward, next_state, terminated)
        self.model.observe(state, action, reward, next_state, terminated=terminated)
        self._push(state * self.num_actions + action, abs(self.model_error(state, action)))
        backups = 0
        while backups < self.config.planning_steps:
            row = self._pop()
            if row is None:
                break
            s, a = divmod(row, self.num_actions)
            self._q_values[s, a] += self.model_error(s, a)
            self._best[s] = float(self._q_values[s].max())
            backups += 1
            for s_bar, a_bar in self.model.predecessors(s):
                self._push(s_bar * self.num_actions + a_bar, abs(self.model_error(s_bar, a_bar)))
        return {"td_error": td_error, "backups": float(backups)}

    def _arrays(self) -> dict[str, np.ndarray]:
        queued = sorted(self._queued.items())
        return {  # the heap list in its own order, so the restored heap is the same
            "queue_priorities": np.array([-entry[0] for entry in self._queue], dtype=np.float64),
            "queue_order": np.array([entry[1] for entry in self._queue], dtype=np.int64),
            "queue_rows": np.array([entry[2] for entry in self._queue], dtype=np.int64),
            "queued_rows": np.array([row for row, _ in queued], dtype=np.int64),
            "queued_priorities": np.array([value for _, value in queued], dtype=np.float64),
        }

    def _metadata(self) -> dict[str, Any]:
        return {"order": self._order}

    def _restore(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
        self._queue = [
            (-priority, order, row)
            for priority, order, row in zip(
                arrays["queue_priorities"].tolist(),
                arrays["queue_order"].tolist(),
                arrays["queue_rows"].tolist(),
                strict=True,
            )
        ]
        self._queued = dict(
            zip(arrays["queued_rows"].tolist(), arrays["queued_priorities"].tolist(), strict=True)
        )
        self._order = int(metadata["order"])
        self._best = self._q_values.max(axis=1).tolist()
