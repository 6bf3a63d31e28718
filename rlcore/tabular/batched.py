"""Many seeds at once: N independent runs of one tabular learner on a TabularMDP, as arrays.

:func:`run_batched` keeps the N runs in arrays (Q-tables and visit counts (N, S, A),
states, episode counters) and advances them with a kernel compiled by Numba
(:mod:`rlcore.tabular.kernel`), a chunk of steps per call. It takes the learners'
configuration (:class:`~rlcore.tabular.config.TabularConfig`, as ``config=`` or as its
fields), and seed i of the batch is exactly the single run
``QLearning(env, config=config, seed=seeds[i]).learn(total_steps)``: the same streams
(the exploration stream and the env generator that the first ``reset(seed=...)`` makes,
see :mod:`rlcore.tabular.learners`), consumed in the same order, with the same arithmetic.
So for every seed, not only for N = 1, the batch gives bit for bit the single run's
Q-table, visit counts and episode returns and lengths (tested for Q-learning, SARSA and
expected SARSA, constant and scheduled rates, 2 to 10 actions).

The kernel is compiled on first use for each learner and number of actions and cached on
disk (Numba's ``cache=True``: in the package's ``__pycache__``, or Numba's user cache
folder where that is read-only); later processes load it.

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

from rlcore.configuration import build_config
from rlcore.envs import TabularEnv
from rlcore.exploration import EpsilonGreedy
from rlcore.mdp import TabularMDP, value_iteration
from rlcore.schedules import Constant, Schedule, VisitCount
from rlcore.seeding import ENV_CHILD, make_rng, spawn_seeds
from rlcore.tabular.config import TabularConfig, exploration_settings
from rlcore.tabular.learners import EXPLORE_CHILD, LEARNERS, TabularLearner
from rlcore.tabular.simulator import TabularSimulator, fast_path_env
from rlcore.validation import check_integer, check_number

__all__ = ["BatchedResult", "run_batched"]

#: Buffered uniforms per stream, shared out among the seeds (32 MB: at most 4096 a seed).
STREAM_UNIFORMS = 2**22
#: Room for episode records per kernel call (24 MB, touched only as episodes end): with
#: at most one episode a step, this sets the steps per call (at most 1024).
EPISODE_RECORDS = 2**20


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
    """The N runs' arrays, advanced by the compiled kernel (:mod:`rlcore.tabular.kernel`)."""

    def __init__(
        self, mdp: TabularMDP, limit: int | None, seeds: np.ndarray, algorithm: str, q_init: float
    ) -> None:
        from rlcore.tabular.kernel import SeedStreams, compiled_kernel  # imports numba: lazily

        num_seeds = seeds.size
        simulator = TabularSimulator(TabularEnv(mdp, max_episode_steps=limit))
        self.model = (
            np.asarray(simulator.indptr, dtype=np.int64),
            np.asarray(simulator.cumulative, dtype=np.float64),
            np.asarray(simulator.next_states, dtype=np.int64),
            np.asarray(simulator.entry_rewards, dtype=np.float64),
            mdp.terminal.copy(),
            np.cumsum(mdp.initial),
        )
        self.limit = 0 if limit is None else int(limit)  # the kernel reads 0 as no limit
        self.kernel = compiled_kernel(algorithm, mdp.num_actions)
        self.chunk = int(np.clip(EPISODE_RECORDS // num_seeds, 1, 1024))  # steps per call
        block = int(np.clip(STREAM_UNIFORMS // num_seeds, 8, 4096))
        children = [spawn_seeds(int(seed), max(EXPLORE_CHILD, ENV_CHILD) + 1) for seed in seeds]
        # one spawn per seed gives both: explore_seed(seed) and env_seed(seed), as single runs
        self.explore = SeedStreams([make_rng(child[EXPLORE_CHILD]) for child in children], block)
        self.env = SeedStreams([make_rng(child[ENV_CHILD]) for child in children], block)
        self.q = np.full((num_seeds, mdp.num_states, mdp.num_actions), float(q_init))
        self.visits = np.zeros(self.q.shape, dtype=np.int64)
        initial_cumulative = self.model[-1]
        u = self.env.buffer[:, 0] * initial_cumulative[-1]  # each seed's first reset
        self.state = np.minimum(
            np.searchsorted(initial_cumulative, u, side="right"), mdp.num_states - 1
        ).astype(np.int64)
        self.env.position[:] = 1
        self.step = np.zeros(num_seeds, dtype=np.int64)
        self.pending = np.full(num_seeds, -1, dtype=np.int64)
        self.episode_return = np.zeros(num_seeds)
        self.episode_length = np.zeros(num_seeds, dtype=np.int64)
        self.episodes = np.zeros(num_seeds, dtype=np.int64)
        self.finished: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.rate_table = np.array([np.nan])  # visit-count learning rates by count

    def advance(
        self, target: int, learning_rate: Schedule, epsilon: Schedule, gamma: float
    ) -> None:
        """Run every seed up to step ``target``, ``chunk`` steps per kernel call."""
        from rlcore.tabular.kernel import ENV_PER_STEP, EXPLORE_PER_STEP

        num_seeds = self.step.size
        while (start := int(self.step.min())) < target:
            end = min(target, start + self.chunk)
            epsilons = _schedule_values(epsilon, start, end + 1)
            by_visits = isinstance(learning_rate, VisitCount)
            if isinstance(learning_rate, VisitCount):
                rates = self.visit_rates(learning_rate, int(self.visits.max()) + end - start)
            else:
                rates = _schedule_values(learning_rate, start, end)
            capacity = num_seeds * (end - start)
            ended_seed = np.empty(capacity, dtype=np.int64)
            ended_return = np.empty(capacity)
            ended_length = np.empty(capacity, dtype=np.int64)
            while int(self.step.min()) < end:
                ended = self.kernel(
                    end, self.step, start, epsilons, rates, by_visits, gamma,
                    *self.model, self.limit, self.q, self.visits, self.state, self.pending,
                    self.episode_return, self.episode_length,
                    self.explore.buffer, self.explore.position,
                    self.env.buffer, self.env.position,
                    ended_seed, ended_return, ended_length,
                )  # fmt: skip
                if ended:
                    seeds = ended_seed[:ended].copy()
                    self.finished.append((seeds, ended_return[:ended].copy(),
                                          ended_length[:ended].copy()))  # fmt: skip
                    self.episodes += np.bincount(seeds, minlength=num_seeds)
                self.explore.refill(EXPLORE_PER_STEP)
                self.env.refill(ENV_PER_STEP)

    def visit_rates(self, schedule: VisitCount, largest: int) -> np.ndarray:
        """1 / n ** w for n up to ``largest``, filled by Python's pow as the schedule is."""
        if largest >= self.rate_table.size:
            size = max(2 * self.rate_table.size, largest + 1)
            extra = [schedule(0, n) for n in range(self.rate_table.size, size)]
            self.rate_table = np.concatenate([self.rate_table, extra])
        return self.rate_table

    def per_seed(self) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        num_seeds = self.step.size
        if not self.finished:
            empty = tuple(np.zeros(0) for _ in range(num_seeds))
            return empty, tuple(np.zeros(0, dtype=np.int64) for _ in range(num_seeds))
        parts = zip(*self.finished, strict=True)
        index, returns, lengths = (np.concatenate(part) for part in parts)
        order = np.argsort(index, kind="stable")
        cuts = np.cumsum(np.bincount(index, minlength=num_seeds))[:-1]
        return tuple(np.split(returns[order], cuts)), tuple(np.split(lengths[order], cuts))


def _schedule_values(schedule: Schedule, start: int, end: int) -> np.ndarray:
    """schedule(t) for t in [start, end), each value as the schedule computes it."""
    if isinstance(schedule, Constant):
        return np.full(end - start, float(schedule.value))
    return np.array([schedule(t) for t in range(start, end)], dtype=np.float64)


def run_batched(
    env: TabularMDP | gym.Env[Any, Any],
    *,
    seeds: int | Sequence[int],
    total_steps: int,
    learner: str | type[TabularLearner] = "q_learning",
    config: TabularConfig | None = None,
    eval_every: int | None = None,
    epsilon_optimal: float = 0.01,
    **settings: Any,
) -> BatchedResult:
    """Run ``total_steps`` steps of N seeds of one learner at once (see the module docstring).

    ``seeds``: a count N (seeds 0..N-1) or the seeds themselves. ``learner``: a name of
    :data:`~rlcore.tabular.learners.LEARNERS` or the class. ``config`` and ``**settings``:
    the learner's configuration, exactly as its constructor takes them
    (:class:`~rlcore.tabular.config.TabularConfig`; ``exploration`` must be epsilon-greedy
    or greedy, and ``fast`` changes nothing: every seed samples the model, which gives the
    single run's trajectory either way). ``eval_every``: record every seed's exact gap
    every that many steps (and at step 0), against the MDP solved at ``gamma``;
    ``epsilon_optimal`` sets the first-epsilon-optimal threshold.
    """
    algorithm = _algorithm(learner)
    options = build_config(TabularConfig, config, exploration_settings(settings), "run_batched")
    mdp, limit = _model_source(env)
    seed_array = _seed_list(seeds)
    check_integer(total_steps, "total_steps", minimum=0)
    if eval_every is not None:
        check_integer(eval_every, "eval_every", minimum=1)
    check_number(epsilon_optimal, "epsilon_optimal", low=0.0)
    if options.exploration not in ("epsilon_greedy", "greedy"):
        raise ValueError(
            "run_batched supports epsilon-greedy and greedy exploration; got "
            f"{options.exploration!r}"
        )
    schedule = options.learning_rate_schedule()
    strategy = options.exploration_strategy()
    epsilon_schedule = strategy.epsilon if isinstance(strategy, EpsilonGreedy) else Constant(0.0)
    gamma = options.gamma
    batch = _Batch(mdp, limit, seed_array, algorithm, options.q_init)
    gaps = _Gaps(mdp, gamma, epsilon_optimal) if eval_every is not None else None
    episodes_at: list[np.ndarray] = []
    if gaps is not None:
        for target in range(0, total_steps + 1, eval_every):  # type: ignore[arg-type]
            batch.advance(target, schedule, epsilon_schedule, gamma)
            gaps.record(target, batch.q.argmax(axis=2))
            episodes_at.append(batch.episodes.copy())
    batch.advance(total_steps, schedule, epsilon_schedule, gamma)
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
        q_values=batch.q.copy(),
        visits=batch.visits.reshape(shape),
        episode_returns=returns,
        episode_lengths=lengths,
        total_steps=total_steps,
        record_steps=record_steps,
        gaps=gap_array,
        first_epsilon_optimal_step=first_step,
        first_epsilon_optimal_episode=first_episode,
    )
