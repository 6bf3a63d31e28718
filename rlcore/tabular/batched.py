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
learning-rate schedule; the env is a TabularMDP or any env whose single runs take the
compiled kernel (:mod:`rlcore.tabular.simulator`): an rlcore TabularEnv, or Gymnasium's
FrozenLake, CliffWalking and Taxi as ``gymnasium.make`` builds them (their time limits are
kept, their dynamics read from ``unwrapped.P``). Shapes: N seeds, S states, A actions.

With ``greedy_changes=True`` (:class:`BatchedRun`) the kernel also logs every change of
each seed's greedy policy, and each :class:`SeedView` hands them on in its ``greedy_log``
exactly as the single run logs them (the learn contract of :mod:`rlcore.budget`), so exact
diagnostics find the first epsilon-optimal step of every seed exactly; :func:`run_batched`
finds it so with ``eval_every``.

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

from rlcore.budget import GreedyLog
from rlcore.configuration import build_config
from rlcore.envs import mdp_from_gymnasium
from rlcore.evaluation.metrics import ExactReference
from rlcore.exploration import EpsilonGreedy
from rlcore.mdp import TabularMDP
from rlcore.schedules import Constant, Schedule, VisitCount
from rlcore.seeding import ENV_CHILD, make_rng, spawn_seeds
from rlcore.tabular.config import TabularConfig, exploration_settings
from rlcore.tabular.learners import EXPLORE_CHILD, LEARNERS, TabularLearner
from rlcore.tabular.simulator import EnvModel, kernel_env, tabular_model
from rlcore.validation import check_integer, check_number

__all__ = ["BatchedResult", "BatchedRun", "SeedView", "run_batched"]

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
    """First step with a gap <= ``epsilon_optimal``, exact to the step (not to the records),
    (N,); -1 if never (or without ``eval_every``)."""
    first_epsilon_optimal_episode: np.ndarray
    """Episodes finished by then, (N,); -1 if never."""

    def policies(self) -> np.ndarray:
        """Greedy policies (N, S), ties toward the lowest action."""
        return np.argmax(self.q_values, axis=2)


def _model_source(env: TabularMDP | gym.Env[Any, Any]) -> tuple[EnvModel, TabularMDP, int]:
    """(the model the kernel samples, the exact model, the time limit or 0) of ``env``."""
    if isinstance(env, TabularMDP):
        return tabular_model(env), env, 0
    binding = kernel_env(env)
    if isinstance(binding, str):
        raise ValueError(
            "run_batched needs a TabularMDP, an rlcore TabularEnv or a Gymnasium toy-text env "
            f"(under gymnasium.make's wrappers only); got {env}: {binding}"
        )
    limits = [limit for limit in (binding.env_limit, binding.wrapper_limit) if limit]
    unwrapped: Any = binding.unwrapped
    mdp = mdp_from_gymnasium(unwrapped) if binding.toy_text else unwrapped.mdp
    return binding.model, mdp, min(limits, default=0)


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
    """Exact gaps of N greedy policies at once, and each seed's first epsilon-optimal step.

    The records are on the grid of ``eval_every``; the first epsilon-optimal step is exact:
    between two records, the policy after every logged change of the greedy policy is
    evaluated (:meth:`rlcore.evaluation.ExactReference.policy_values`, batched).
    """

    def __init__(self, mdp: TabularMDP, gamma: float, epsilon: float, num_seeds: int) -> None:
        if gamma >= 1.0:
            raise ValueError("eval_every needs gamma < 1 (it solves the policies' linear systems)")
        if mdp.num_states > 2000:
            raise ValueError(f"eval_every supports at most 2000 states; got {mdp.num_states}")
        self.reference = ExactReference(mdp.with_gamma(gamma))
        self.optimal = self.reference.optimal_start_value
        self.epsilon = epsilon
        self.steps: list[int] = []
        self.gaps: list[np.ndarray] = []
        self.first = np.full(num_seeds, -1, dtype=np.int64)
        self.policies: np.ndarray | None = None  # each seed's greedy policy at the last record

    def record(self, run: BatchedRun) -> None:
        """Record the gaps at ``run.step``, after the first epsilon-optimal changes before it."""
        step, policies = run.step, run.batch.q.argmax(axis=2)
        if self.policies is not None:
            self.changes(run)
        gaps = self.optimal - self.reference.policy_values(policies)
        new = (self.first < 0) & (gaps <= self.epsilon)  # reached without a logged change
        self.first[new] = step
        self.steps.append(step)
        self.gaps.append(gaps)
        self.policies = policies

    def changes(self, run: BatchedRun) -> None:
        """Evaluate each searching seed's policy after each of its changes since the record."""
        assert self.policies is not None
        searching, parts = [], []
        for index, view in enumerate(run.views):
            if view.greedy_log is None:
                continue
            steps, states, actions = view.greedy_log.take()
            if self.first[index] >= 0:
                view.greedy_log = None  # found: its changes are no longer needed
            elif steps.size:
                searching.append((index, steps))
                parts.append(GreedyLog.policies_after(self.policies[index], states, actions))
        if not parts:
            return
        gaps = self.optimal - self.reference.policy_values(np.concatenate(parts))
        offset = 0
        for index, steps in searching:
            hits = np.flatnonzero(gaps[offset : offset + steps.size] <= self.epsilon)
            offset += steps.size
            if hits.size:
                self.first[index] = steps[hits[0]]

    def first_episodes(self, lengths: tuple[np.ndarray, ...]) -> np.ndarray:
        """Episodes each seed had finished by its first epsilon-optimal step (-1: never)."""
        episodes = np.full(self.first.size, -1, dtype=np.int64)
        for index, (step, seed_lengths) in enumerate(zip(self.first, lengths, strict=True)):
            if step >= 0:
                ends = np.cumsum(seed_lengths)
                episodes[index] = int(np.searchsorted(ends, step, side="right"))
        return episodes


class _Batch:
    """The N runs' arrays, advanced by the compiled kernel (:mod:`rlcore.tabular.kernel`)."""

    def __init__(
        self, model: EnvModel, shape: tuple[int, int], limit: int, seeds: np.ndarray,
        algorithm: str, q_init: float, greedy_changes: bool,
    ) -> None:  # fmt: skip
        from rlcore.tabular.kernel import SeedStreams, compiled_kernel  # imports numba: lazily

        num_seeds, (num_states, num_actions) = seeds.size, shape
        self.model = model.arrays()
        self.limit = limit  # the kernel reads 0 as no limit
        self.kernel = compiled_kernel(algorithm, num_actions)
        self.chunk = int(np.clip(EPISODE_RECORDS // num_seeds, 1, 1024))  # steps per call
        block = int(np.clip(STREAM_UNIFORMS // num_seeds, 8, 4096))
        children = [spawn_seeds(int(seed), max(EXPLORE_CHILD, ENV_CHILD) + 1) for seed in seeds]
        # one spawn per seed gives both: explore_seed(seed) and env_seed(seed), as single runs
        self.explore = SeedStreams([make_rng(child[EXPLORE_CHILD]) for child in children], block)
        self.env = SeedStreams([make_rng(child[ENV_CHILD]) for child in children], block)
        self.q = np.full((num_seeds, num_states, num_actions), float(q_init))
        self.visits = np.zeros(self.q.shape, dtype=np.int64)
        self.state = _first_states(model, self.env.buffer[:, 0])
        self.env.position[:] = 1
        self.step = np.zeros(num_seeds, dtype=np.int64)
        self.pending = np.full(num_seeds, -1, dtype=np.int64)
        self.episode_return = np.zeros(num_seeds)
        self.episode_length = np.zeros(num_seeds, dtype=np.int64)
        self.episodes = np.zeros(num_seeds, dtype=np.int64)
        self.finished: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.rate_table = np.array([np.nan])  # visit-count learning rates by count
        # the greedy policies' changes (while log_on): (N, chunk) rows the kernel fills
        self.log_on = greedy_changes
        self.greedy = np.ascontiguousarray(self.q.argmax(axis=2), dtype=np.int64)
        room = (num_seeds, self.chunk) if greedy_changes else (1, 1)
        self.log = tuple(np.empty(room, dtype=np.int64) for _ in range(3))
        self.logged = np.zeros(num_seeds, dtype=np.int64)
        self.changes: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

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
                    self.log_on, self.greedy, *self.log, self.logged,
                )  # fmt: skip
                if ended:
                    seeds = ended_seed[:ended].copy()
                    self.finished.append((seeds, ended_return[:ended].copy(),
                                          ended_length[:ended].copy()))  # fmt: skip
                    self.episodes += np.bincount(seeds, minlength=num_seeds)
                if self.log_on:
                    self.take_changes()
                self.explore.refill(EXPLORE_PER_STEP)
                self.env.refill(ENV_PER_STEP)

    def take_changes(self) -> None:
        """Move the kernel's logged changes to :attr:`changes` (seed, step, state, action)."""
        if not self.logged.any():
            return
        mask = np.arange(self.chunk)[None, :] < self.logged[:, None]
        seeds = np.nonzero(mask)[0]
        steps, states, actions = (column[mask] for column in self.log)
        self.changes.append((seeds, steps, states, actions))
        self.logged[:] = 0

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


def _first_states(model: EnvModel, uniforms: np.ndarray) -> np.ndarray:
    """Each seed's first reset from its first env uniform (as the kernel's resets)."""
    cumulative = model.initial_cumulative
    if model.toy_text:  # categorical_sample: the first entry above u, 0 when none is
        position = np.searchsorted(cumulative, uniforms, side="right")
        return np.where(position < cumulative.size, position, 0).astype(np.int64)
    position = np.searchsorted(cumulative, uniforms * cumulative[-1], side="right")
    return np.minimum(position, cumulative.size - 1).astype(np.int64)


def _schedule_values(schedule: Schedule, start: int, end: int) -> np.ndarray:
    """schedule(t) for t in [start, end), each value as the schedule computes it."""
    if isinstance(schedule, Constant):
        return np.full(end - start, float(schedule.value))
    return np.array([schedule(t) for t in range(start, end)], dtype=np.float64)


class SeedView:
    """One seed of a :class:`BatchedRun` as a learner reads: Q-table, counters, episodes.

    What measuring code reads of a single run's learner (``q_values``, ``visits``,
    ``num_timesteps``, ``gamma``, ``episode_returns``, ``episode_lengths``, ``predict``,
    ``policy``, and ``greedy_log``), each equal to the single run's at the same step;
    views of the batch's arrays, valid until the batch advances. ``greedy_log`` is a
    :class:`~rlcore.budget.GreedyLog` of the seed's greedy changes when the run was made
    with ``greedy_changes=True`` (the same events as the single run's log), else None; set
    it to None to stop logging the seed (for good).
    """

    def __init__(self, run: BatchedRun, index: int) -> None:
        self.index = index
        self.seed = int(run.seeds[index])
        self.gamma = run.gamma
        self.q_values: np.ndarray = run.batch.q[index]
        self.visits: np.ndarray = run.batch.visits[index]
        self.num_timesteps = 0
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        batch = run.batch
        self.greedy_log = GreedyLog(batch.greedy[index]) if batch.log_on else None

    def predict(self, state: Any) -> int:
        """The greedy action in ``state``, ties toward the lowest action (as the learner's)."""
        return int(np.argmax(self.q_values[state]))

    def policy(self) -> np.ndarray:
        """The greedy policy (S,), ties toward the lowest action."""
        return np.argmax(self.q_values, axis=1)


class BatchedRun:
    """N seeds of one learner advanced together; :meth:`advance` runs them to a step.

    The stepping behind :func:`run_batched`, for callers that look at every seed between
    steps (the experiment runner measures each seed at its points through :attr:`views`).
    Arguments as :func:`run_batched`'s; ``greedy_changes=True`` logs each seed's greedy
    policy's changes in the kernel and hands them to its view's ``greedy_log`` in
    :meth:`advance` (the seeds whose log is not None; none left: logging stops).
    """

    def __init__(
        self,
        env: TabularMDP | gym.Env[Any, Any],
        *,
        seeds: int | Sequence[int],
        learner: str | type[TabularLearner] = "q_learning",
        config: TabularConfig | None = None,
        greedy_changes: bool = False,
        **settings: Any,
    ) -> None:
        algorithm = _algorithm(learner)
        options = build_config(TabularConfig, config, exploration_settings(settings), "run_batched")
        model, self.mdp, limit = _model_source(env)
        self.seeds = _seed_list(seeds)
        if options.exploration not in ("epsilon_greedy", "greedy"):
            raise ValueError(
                "run_batched supports epsilon-greedy and greedy exploration; got "
                f"{options.exploration!r}"
            )
        self.learning_rate = options.learning_rate_schedule()
        strategy = options.exploration_strategy()
        self.epsilon = strategy.epsilon if isinstance(strategy, EpsilonGreedy) else Constant(0.0)
        self.gamma = options.gamma
        shape = (self.mdp.num_states, self.mdp.num_actions)
        self.batch = _Batch(
            model, shape, limit, self.seeds, algorithm, options.q_init, bool(greedy_changes)
        )
        self.views = [SeedView(self, index) for index in range(self.seeds.size)]
        self._taken = 0  # records of self.batch.finished already handed to the views

    @property
    def step(self) -> int:
        """The step every seed stands at."""
        return int(self.batch.step.min())

    def advance(self, target: int) -> None:
        """Run every seed to step ``target``; bring :attr:`views` up to date."""
        check_integer(target, "target", minimum=self.step)
        self.batch.advance(target, self.learning_rate, self.epsilon, self.gamma)
        new = self.batch.finished[self._taken :]
        self._taken = len(self.batch.finished)
        if new:
            index, returns, lengths = (np.concatenate(part) for part in zip(*new, strict=True))
            order = np.argsort(index, kind="stable")
            cuts = np.cumsum(np.bincount(index, minlength=self.seeds.size))[:-1]
            by_seed = zip(np.split(returns[order], cuts), np.split(lengths[order], cuts),
                          strict=True)  # fmt: skip
            for view, (seed_returns, seed_lengths) in zip(self.views, by_seed, strict=True):
                view.episode_returns.extend(seed_returns.tolist())
                view.episode_lengths.extend(seed_lengths.tolist())
        for view in self.views:
            view.num_timesteps = target
        self._hand_changes()

    def _hand_changes(self) -> None:
        """Each view's new greedy changes into its log; stop logging when no view wants them."""
        batch = self.batch
        new, batch.changes = batch.changes, []
        if not batch.log_on:
            return
        if new:
            seeds, steps, states, actions = (np.concatenate(part) for part in zip(*new,
                                                                                  strict=True))
            order = np.argsort(seeds, kind="stable")
            cuts = np.cumsum(np.bincount(seeds, minlength=self.seeds.size))[:-1]
            by_seed = [np.split(column[order], cuts) for column in (steps, states, actions)]
            for index, view in enumerate(self.views):
                if view.greedy_log is not None:
                    view.greedy_log.extend(*(column[index] for column in by_seed))
        batch.log_on = any(view.greedy_log is not None for view in self.views)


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
    every that many steps (and at step 0), against the MDP solved at ``gamma``, and find
    each seed's first epsilon-optimal step exactly (evaluating the greedy policy after each
    of its changes between the records); ``epsilon_optimal`` sets its threshold.
    """
    run = BatchedRun(env, seeds=seeds, learner=learner, config=config,
                     greedy_changes=eval_every is not None, **settings)  # fmt: skip
    check_integer(total_steps, "total_steps", minimum=0)
    if eval_every is not None:
        check_integer(eval_every, "eval_every", minimum=1)
    check_number(epsilon_optimal, "epsilon_optimal", low=0.0)
    gaps = None
    if eval_every is not None:
        gaps = _Gaps(run.mdp, run.gamma, epsilon_optimal, run.seeds.size)
        for target in range(0, total_steps + 1, eval_every):
            run.advance(target)
            gaps.record(run)
    run.advance(total_steps)
    if gaps is not None and gaps.steps[-1] < total_steps:
        gaps.changes(run)  # the changes after the last record count too
    return _result(run.batch, run.seeds, run.mdp, total_steps, gaps)


def _result(
    batch: _Batch,
    seeds: np.ndarray,
    mdp: TabularMDP,
    total_steps: int,
    gaps: _Gaps | None,
) -> BatchedResult:
    shape = (seeds.size, mdp.num_states, mdp.num_actions)
    returns, lengths = batch.per_seed()
    if gaps is None:
        record_steps, gap_array = np.zeros(0, dtype=np.int64), np.zeros((0, seeds.size))
        first_step = first_episode = np.full(seeds.size, -1, dtype=np.int64)
    else:
        record_steps, gap_array = np.asarray(gaps.steps), np.stack(gaps.gaps)
        first_step, first_episode = gaps.first, gaps.first_episodes(lengths)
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
