"""Many seeds at once: N independent runs of one tabular learner on a TabularMDP, as arrays.

:func:`run_batched` steps N agents together: one vectorized operation chooses N actions,
samples N next states from the model and applies N updates. Seed i of the batch is exactly
the single run ``QLearning(env, ..., seed=seeds[i]).learn(total_steps)``: the same streams
(the exploration stream and the env generator that the first ``reset(seed=...)`` makes,
see :mod:`rlcore.tabular.learners`), consumed in the same order, with the same arithmetic.
So for every seed, not only for N = 1, the batch gives bit for bit the single run's
Q-table and episode returns (tested for Q-learning, SARSA and expected SARSA with constant
and visit-count learning rates).

Supported: epsilon-greedy (constant or scheduled epsilon) and greedy exploration, every
learning-rate schedule; the env is an rlcore TabularEnv (its ``max_episode_steps`` is kept)
or a TabularMDP. Shapes: N seeds, S states, A actions.

>>> from rlcore.envs import HallwayEnv
>>> result = run_batched(HallwayEnv(), seeds=4, total_steps=200, learning_rate=1.0,
...                      gamma=0.9, epsilon=0.5)
>>> result.q_values.shape, result.policies()[:, 0].tolist()
((4, 5, 2), [1, 1, 1, 1])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.mdp import TabularMDP, value_iteration
from rlcore.seeding import make_rng, spawn_seeds
from rlcore.tabular.exploration import EpsilonGreedy, Greedy, as_exploration
from rlcore.tabular.learners import LEARNERS, TabularLearner
from rlcore.tabular.schedules import Constant, Schedule, VisitCount, as_schedule
from rlcore.tabular.simulator import fast_path_env
from rlcore.tabular.vectorized import ModelArrays, QTables, SeedStreams, choose, greedy

__all__ = ["BatchedResult", "run_batched"]


@dataclass(frozen=True)
class BatchedResult:
    """N runs of one configuration; per-seed arrays lead with the seed axis."""

    seeds: np.ndarray
    """The seeds, (N,)."""
    q_values: np.ndarray
    """Q-tables, (N, S, A)."""
    visits: np.ndarray
    """Update counts n(s, a), (N, S, A)."""
    episode_returns: tuple[np.ndarray, ...]
    """For each seed, the undiscounted return of each finished episode."""
    episode_lengths: tuple[np.ndarray, ...]
    """For each seed, the length of each finished episode."""
    total_steps: int
    """Steps run by every seed."""
    record_steps: np.ndarray
    """Steps at which the exact gap was recorded, (R,) (empty without ``eval_every``)."""
    gaps: np.ndarray
    """V*(s0) - V^pi(s0) of each seed's greedy policy at each record, (R, N)."""
    first_epsilon_optimal_step: np.ndarray
    """First recorded step with a gap <= ``epsilon_optimal``, (N,); -1 if never."""
    first_epsilon_optimal_episode: np.ndarray
    """Episodes finished by then, (N,); -1 if never."""

    def policies(self) -> np.ndarray:
        """Greedy policies (N, S), ties toward the lowest action."""
        return np.argmax(self.q_values, axis=2)


def _model_source(env: TabularMDP | gym.Env[Any, Any]) -> tuple[TabularMDP, int | None]:
    if isinstance(env, TabularMDP):
        return env, None
    base = fast_path_env(env)
    if base is None:
        raise ValueError(
            "run_batched needs a TabularMDP or an rlcore TabularEnv (with at most Gymnasium's "
            f"order and checker wrappers); got {env}. For a toy-text env, pass "
            "TabularEnv(mdp_from_gymnasium(env), max_episode_steps=...)"
        )
    return base.mdp, base.max_episode_steps


def _seed_list(seeds: int | Sequence[int]) -> np.ndarray:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ValueError(f"seeds must be a positive count or a list of seeds; got {seeds!r}")
        return np.arange(int(seeds), dtype=np.int64)
    array = np.asarray(seeds)
    if array.ndim != 1 or array.size == 0 or not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"seeds must be a positive count or a list of int seeds; got {seeds!r}")
    if (array < 0).any():
        raise ValueError(f"seeds must be non-negative; got {seeds!r}")
    return array.astype(np.int64)


def _algorithm(learner: str | type[TabularLearner]) -> str:
    name = learner if isinstance(learner, str) else getattr(learner, "algorithm", "")
    if name not in LEARNERS:
        raise ValueError(f"unknown learner {learner!r}; known: {', '.join(LEARNERS)}")
    return name


class _Gaps:
    """Exact gaps of N greedy policies at once: batched linear solves on the dense model."""

    def __init__(self, mdp: TabularMDP, gamma: float, epsilon: float) -> None:
        if gamma >= 1.0:
            raise ValueError("eval_every needs gamma < 1 (it solves the policies' linear systems)")
        if mdp.num_states > 2000:
            raise ValueError(f"eval_every supports at most 2000 states; got {mdp.num_states}")
        model = mdp.with_gamma(gamma)
        self.optimal = float(mdp.initial @ value_iteration(model, tol=1e-10).values)
        keep = ~mdp.terminal
        self.transitions = np.asarray(mdp.transitions) * keep[None, None, :]
        self.rewards, self.keep, self.gamma, self.initial = mdp.rewards, keep, gamma, mdp.initial
        self.epsilon = epsilon
        self.steps: list[int] = []
        self.gaps: list[np.ndarray] = []

    def record(self, step: int, policies: np.ndarray) -> None:
        num_states = policies.shape[1]
        chunk = max(1, 8_000_000 // (num_states * num_states))
        states = np.arange(num_states)
        values = []
        for start in range(0, policies.shape[0], chunk):
            part = policies[start : start + chunk]
            p = self.transitions[states, part] * self.keep[None, :, None]
            r = self.rewards[states, part] * self.keep[None, :]
            system = np.eye(num_states)[None] - self.gamma * p
            values.append(np.linalg.solve(system, r[..., None])[..., 0] @ self.initial)
        self.steps.append(step)
        self.gaps.append(self.optimal - np.concatenate(values))

    def first(self, episodes_at: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        num_seeds = episodes_at[0].size if episodes_at else 0
        step_first = np.full(num_seeds, -1, dtype=np.int64)
        episode_first = np.full(num_seeds, -1, dtype=np.int64)
        for step, gaps, episodes in zip(self.steps, self.gaps, episodes_at, strict=True):
            new = (step_first < 0) & (gaps <= self.epsilon)
            step_first[new], episode_first[new] = step, episodes[new]
        return step_first, episode_first


class _Batch:
    """The N runs' state and one vectorized step of act -> sample -> update."""

    def __init__(
        self, model: ModelArrays, seeds: np.ndarray, algorithm: str, q_init: float
    ) -> None:
        num_seeds, num_states = seeds.size, model.num_states
        pairs = [spawn_seeds(int(seed), 2) for seed in seeds]
        self.explore = SeedStreams([make_rng(explore) for explore, _ in pairs])
        self.env = SeedStreams([make_rng(env_seed) for _, env_seed in pairs])
        self.model, self.algorithm = model, algorithm
        self.q = QTables(num_seeds, num_states, model.num_actions, q_init)
        self.visits = np.zeros(self.q.flat.size, dtype=np.int64)
        self.base = np.arange(num_seeds, dtype=np.int64) * num_states
        self.state = model.reset_states(self.env.take())
        self.episode_return = np.zeros(num_seeds)
        self.episode_length = np.zeros(num_seeds, dtype=np.int64)
        self.pending = np.full(num_seeds, -1, dtype=np.int64)
        self.episodes = np.zeros(num_seeds, dtype=np.int64)
        self.finished: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.rate_table = np.array([np.nan])  # visit-count learning rates by count

    def act(self, columns: list[np.ndarray], epsilon: float) -> np.ndarray:
        if self.algorithm != "sarsa":
            return choose(columns, epsilon, self.explore.take(), self.explore.take())
        need = self.pending < 0
        chosen = choose(columns, epsilon, self.explore.take(need), self.explore.take(need))
        return np.where(need, chosen, self.pending)

    def bootstrap(
        self, columns: list[np.ndarray], terminated: np.ndarray, epsilon: float
    ) -> np.ndarray:
        if self.algorithm == "q_learning":
            best = columns[0]
            for column in columns[1:]:
                best = np.maximum(best, column)
            return best
        if self.algorithm == "sarsa":
            need = ~terminated
            ahead = choose(columns, epsilon, self.explore.take(need), self.explore.take(need))
            self.pending = np.where(need, ahead, -1)
            value = columns[0]
            for index, column in enumerate(columns[1:], start=1):
                value = np.where(ahead == index, column, value)
            return value
        _, _, ties, count = greedy(columns, np.zeros(columns[0].size))
        explore = epsilon / len(columns)
        greedy_share = explore + (1.0 - epsilon) / count
        value = np.zeros(columns[0].size)
        for tie, column in zip(ties, columns, strict=True):  # left to right, as expected_value
            value = value + np.where(tie, greedy_share, explore) * column
        return value

    def step(self, step: int, learning_rate: Schedule, epsilon: Schedule, gamma: float) -> None:
        model = self.model
        row_index = self.base + self.state
        action = self.act(self.q.rows(row_index), epsilon(step))
        next_state, reward = model.sample(self.state * model.num_actions + action, self.env)
        terminated = model.terminal.take(next_state)
        flat = row_index * model.num_actions + action
        counts = self.visits.take(flat) + 1
        self.visits[flat] = counts
        if isinstance(learning_rate, VisitCount):
            alpha: Any = self.visit_rates(learning_rate, counts)
        else:
            alpha = learning_rate(step)
        value = self.bootstrap(self.q.rows(self.base + next_state), terminated, epsilon(step + 1))
        target = reward + (gamma * (1.0 - terminated)) * value
        self.q.flat[flat] = (1.0 - alpha) * self.q.flat.take(flat) + alpha * target
        self.episode_return += reward
        self.episode_length += 1
        done = terminated
        if model.max_episode_steps is not None:
            done = terminated | (self.episode_length >= model.max_episode_steps)
        self.state = next_state
        if done.any():
            self.end_episodes(done)

    def visit_rates(self, schedule: VisitCount, counts: np.ndarray) -> np.ndarray:
        """1 / n ** w by table lookup, the table filled by Python's pow as the schedule is."""
        largest = int(counts.max())
        if largest >= self.rate_table.size:
            size = max(2 * self.rate_table.size, largest + 1)
            extra = [schedule(0, n) for n in range(self.rate_table.size, size)]
            self.rate_table = np.concatenate([self.rate_table, extra])
        return self.rate_table[counts]

    def end_episodes(self, done: np.ndarray) -> None:
        index = np.flatnonzero(done)
        self.finished.append((index, self.episode_return[index], self.episode_length[index]))
        self.state = np.where(done, self.model.reset_states(self.env.take(done)), self.state)
        self.episode_return[index] = 0.0
        self.episode_length[index] = 0
        self.episodes[index] += 1
        self.pending[index] = -1

    def per_seed(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        num_seeds = self.base.size
        if not self.finished:
            empty = tuple(np.zeros(0) for _ in range(num_seeds))
            return empty, tuple(np.zeros(0, dtype=np.int64) for _ in range(num_seeds))
        parts = zip(*self.finished, strict=True)
        index, returns, lengths = (np.concatenate(part) for part in parts)
        order = np.argsort(index, kind="stable")
        cuts = np.cumsum(np.bincount(index, minlength=num_seeds))[:-1]
        return tuple(np.split(returns[order], cuts)), tuple(np.split(lengths[order], cuts))


def run_batched(
    env: TabularMDP | gym.Env[Any, Any],
    *,
    seeds: int | Sequence[int],
    total_steps: int,
    learner: str | type[TabularLearner] = "q_learning",
    learning_rate: float | Schedule = 0.1,
    gamma: float = 0.99,
    epsilon: float | Schedule = 0.1,
    q_init: float = 0.0,
    exploration: EpsilonGreedy | Greedy | None = None,
    eval_every: int | None = None,
    epsilon_optimal: float = 0.01,
) -> BatchedResult:
    """Run ``total_steps`` steps of N seeds of one learner at once (see the module docstring).

    ``seeds``: a count N (seeds 0..N-1) or the seeds themselves. ``learner``: a name of
    :data:`~rlcore.tabular.learners.LEARNERS` or the class. ``eval_every``: record every
    seed's exact gap every that many steps (and at step 0), against the MDP solved at
    ``gamma``; ``epsilon_optimal`` sets the first-epsilon-optimal threshold.
    """
    algorithm = _algorithm(learner)
    mdp, limit = _model_source(env)
    seed_array = _seed_list(seeds)
    if isinstance(total_steps, bool) or not isinstance(total_steps, int) or total_steps < 0:
        raise ValueError(f"total_steps must be a non-negative integer; got {total_steps!r}")
    if eval_every is not None and (isinstance(eval_every, bool) or eval_every < 1):
        raise ValueError(f"eval_every must be a positive integer; got {eval_every!r}")
    schedule = as_schedule(learning_rate, "learning_rate", 0.0, 1.0)
    strategy = as_exploration(exploration if exploration is not None else epsilon)
    if not isinstance(strategy, (EpsilonGreedy, Greedy)):
        raise ValueError(
            f"run_batched supports epsilon-greedy and greedy exploration; got {strategy!r}"
        )
    epsilon_schedule = strategy.epsilon if isinstance(strategy, EpsilonGreedy) else Constant(0.0)
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1]; got {gamma!r}")
    batch = _Batch(ModelArrays(mdp, limit), seed_array, algorithm, q_init)
    gaps = _Gaps(mdp, gamma, epsilon_optimal) if eval_every is not None else None
    episodes_at: list[np.ndarray] = []
    for step in range(total_steps + 1):
        if gaps is not None and step % eval_every == 0:  # type: ignore[operator]
            gaps.record(step, batch.q.tables().argmax(axis=2))
            episodes_at.append(batch.episodes.copy())
        if step < total_steps:
            batch.step(step, schedule, epsilon_schedule, float(gamma))
    return _result(batch, seed_array, mdp, total_steps, gaps, episodes_at)


def _result(
    batch: _Batch,
    seeds: np.ndarray,
    mdp: TabularMDP,
    total_steps: int,
    gaps: _Gaps | None,
    episodes_at: list[np.ndarray],
) -> BatchedResult:
    shape = (seeds.size, mdp.num_states, mdp.num_actions)
    returns, lengths = batch.per_seed()
    if gaps is None:
        record_steps, gap_array = np.zeros(0, dtype=np.int64), np.zeros((0, seeds.size))
        first_step = first_episode = np.full(seeds.size, -1, dtype=np.int64)
    else:
        record_steps, gap_array = np.asarray(gaps.steps), np.stack(gaps.gaps)
        first_step, first_episode = gaps.first(episodes_at)
    return BatchedResult(
        seeds=seeds,
        q_values=batch.q.tables(),
        visits=batch.visits.reshape(shape),
        episode_returns=returns,
        episode_lengths=lengths,
        total_steps=total_steps,
        record_steps=record_steps,
        gaps=gap_array,
        first_epsilon_optimal_step=first_step,
        first_epsilon_optimal_episode=first_episode,
    )
