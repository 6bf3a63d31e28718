"""The tabular learning loop: act -> step -> update, until a stopping rule fires.

``learn`` takes one of two paths, which give the same learner bit for bit:

- **the kernel** (:mod:`rlcore.tabular.kernel`): the run is stepped by compiled code that
  reads the env's model in place of ``env.step`` (:mod:`rlcore.tabular.simulator`), in
  chunks between the points where Python must look: the callback's points, the episode
  budget, the stopping rules, the end of the step budget (and the progress bar's ticks).
  Between chunks the learner and the env stand exactly where the reference would have left
  them, so a callback sees (and a checkpoint saves) the same thing on either path.
- **the reference** (:func:`_reference`): the loop as the chapter writes it, over the
  learner's own ``act`` and ``update`` (the pure rules of :mod:`rlcore.tabular.updates`)
  and the env's ``env.step``. It runs when the kernel cannot: an env or wrapper the kernel
  does not know, softmax exploration, ``fast=False``, or a callback due at every step
  (the kernel would hand back to Python at every step anyway).

Either way the loop reaches the learner only through :class:`LoopLearner` (public
attributes) and keeps the episode in progress in its :class:`EpisodeProgress`, so a later
``learn`` call, or a checkpoint, goes on exactly where this one stopped.

**The greedy policy's changes.** When the callback asks for them (``greedy_changes``, the
learn contract of :mod:`rlcore.budget`), both paths log in ``learner.greedy_log`` (a
:class:`~rlcore.budget.GreedyLog`) every step after which the updated row's first arg max
differs from the log's greedy policy, built from the Q-table when logging starts: the
reference after each ``update``, the kernel in compiled code (moved into the log after
each chunk). The events are the same on both paths, and logging only reads Q.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from rlcore.budget import (
    CallbackPoints,
    GreedyLog,
    StoppingRules,
    StopReason,
    wants_greedy_changes,
)
from rlcore.exploration import EpsilonGreedy, Exploration
from rlcore.schedules import Constant, Schedule
from rlcore.seeding import env_seed
from rlcore.tabular.config import TabularConfig
from rlcore.tabular.simulator import KernelEnv, kernel_env
from rlcore.tabular.streams import UniformStream

__all__ = ["EpisodeProgress", "LoopLearner", "Path", "kernel_binding", "run_loop"]

Callback = Callable[[Any], "bool | None"]
#: The two paths of ``learn`` (see the module docstring).
Path = Literal["kernel", "reference"]

#: Episodes the kernel records before handing them to Python (and greedy-policy changes).
EPISODE_ROOM = LOG_ROOM = 4096
#: Exploration uniforms laid out for a chunk: at first, and at most (doubling in between).
FIRST_LOOKAHEAD, MAX_LOOKAHEAD = 1 << 13, 1 << 20
NO_POINT = 1 << 62


@dataclass
class EpisodeProgress:
    """Where a learner's loop stands between ``learn`` calls (and in its checkpoint)."""

    observation: int | None = None
    """The state of the episode in progress; None between episodes."""
    episode_return: float = 0.0
    """The undiscounted return of the episode in progress (of the last one between episodes)."""
    episode_length: int = 0
    """Steps into the episode in progress (the last one's length between episodes)."""
    pending: tuple[int, int] = (-1, -1)
    """SARSA: the (state, action) its last update chose ahead, taken next; (-1, -1): none."""
    env_seeded: bool = False
    """Whether the env had its first reset, the seeded one (:func:`rlcore.seeding.env_seed`)."""


class LoopLearner(Protocol):
    """What :func:`run_loop` needs of a tabular learner."""

    algorithm: ClassVar[str]
    env: gym.Env[Any, Any]
    seed: int
    num_states: int
    num_actions: int
    q_values: np.ndarray
    visits: np.ndarray
    num_timesteps: int
    episode_returns: list[float]
    episode_lengths: list[int]
    progress: EpisodeProgress
    explore_stream: UniformStream
    kernel_env: KernelEnv | None
    greedy_log: GreedyLog | None

    @property
    def exploration(self) -> Exploration:
        """The exploration strategy."""

    @property
    def learning_rate(self) -> Schedule:
        """The learning rate as a schedule."""

    @property
    def gamma(self) -> float:
        """The discount."""

    def act(self, state: Any) -> int:
        """The exploring action in ``state``."""

    def update(
        self, state: Any, action: Any, reward: float, next_state: Any, terminated: bool
    ) -> dict[str, float]:
        """Learn from one step."""


def kernel_binding(env: gym.Env[Any, Any], config: TabularConfig) -> KernelEnv | str:
    """The env as the kernel steps it, or why ``learn`` takes the reference path."""
    if not config.fast:
        return "fast=False asks for the reference path"
    if config.exploration == "softmax":
        return "softmax exploration (NumPy's exp, which it uses, has no bit-exact compiled twin)"
    return kernel_env(env)


class _Run:
    """One call of ``learn``: its rules, the callback points and the progress bar."""

    def __init__(
        self, learner: LoopLearner, rules: StoppingRules, callback: Callback | None,
        show_progress: bool,
    ) -> None:  # fmt: skip
        self.learner, self.rules, self.callback = learner, rules, callback
        self.points = CallbackPoints(callback) if callback is not None else None
        self.every = (self.points.every or 0) if self.points is not None else 0
        self.every_episodes = (self.points.every_episodes or 0) if self.points is not None else 0
        self.start = start = learner.num_timesteps
        self.stop_step = start + rules.total_steps if rules.total_steps is not None else math.inf
        finished = len(learner.episode_returns)
        self.episodes_target = finished + rules.episodes if rules.episodes is not None else math.inf
        self.bar = tqdm(total=rules.total_steps, unit="step", disable=not show_progress)
        self.progress_every = max((rules.total_steps or 0) // 100, 10_000) if show_progress else 0
        self.stuck_episodes = 0

    def reset(self) -> int:
        """Begin an episode: the env's reset, seeded by ``env_seed(seed)`` the first time."""
        learner, progress = self.learner, self.learner.progress
        seed = None if progress.env_seeded else env_seed(learner.seed)
        progress.env_seeded = True
        observation, _ = learner.env.reset(seed=seed)
        progress.observation, progress.episode_return, progress.episode_length = (
            int(observation), 0.0, 0,
        )  # fmt: skip
        progress.pending = (-1, -1)
        return int(observation)

    def next_point(self, step: int) -> int:
        """The next step after ``step`` at which Python must look (NO_POINT: none)."""
        point = self.stop_step
        for every in (self.every, self.progress_every):
            if every:
                point = min(point, (step // every + 1) * every)
        return int(point) if point != math.inf else NO_POINT

    def start_call(self) -> StopReason | None:
        """Before the first step: the callback, and budgets of nothing."""
        learner, step = self.learner, self.learner.num_timesteps
        log = learner.greedy_log
        if log is not None and wants_greedy_changes(self.callback):  # Q moved outside learn?
            greedy = _greedy(learner.q_values)
            for state in np.flatnonzero(greedy != log.greedy).tolist():
                log.record(step, state, int(greedy[state]))
        self.sync_log()
        if self.callback is not None and self.call() is False:
            return self.stop("callback", "the callback returned False")
        if step >= self.stop_step:
            return self.stop("total_steps", "a budget of 0 steps")
        if len(learner.episode_returns) >= self.episodes_target:
            return self.stop("episodes", "a budget of 0 episodes")
        return None

    def after_step(
        self, ended: bool, stuck: tuple[int, ...] | None, converged: bool
    ) -> StopReason | None:
        """The rules after a step, in order: stuck, episodes, converged, callback, steps."""
        learner, rules = self.learner, self.rules
        step, finished = learner.num_timesteps, len(learner.episode_returns)
        reason = None
        if stuck is not None:
            reason = self.stuck(stuck)
        elif ended and finished >= self.episodes_target:
            reason = self.stop("episodes", f"finished {rules.episodes} episodes")
        elif converged:
            reason = self.stop("converged", f"no Q-value moved by {rules.tol:g} in "
                               f"{rules.window} steps")  # fmt: skip
        if self.progress_every and step % self.progress_every == 0:
            self.bar.update(step - self.start - self.bar.n)
        points = self.points
        if points is not None and self.callback is not None and (
            points.at_step(step) or (ended and points.at_episode(finished))
        ):
            if self.call() is False and reason is None:
                reason = self.stop("callback", "the callback returned False")
        if step >= self.stop_step and reason is None:
            reason = self.stop("total_steps", f"ran {rules.total_steps} steps")
        return reason

    def call(self) -> bool | None:
        """Call the callback; then start or stop the greedy log as it now asks."""
        assert self.callback is not None
        answer = self.callback(self.learner)
        self.sync_log()
        return answer

    def sync_log(self) -> None:
        """``greedy_log``: begun from the Q-table when the callback asks, None when it does not."""
        learner = self.learner
        if not wants_greedy_changes(self.callback):
            learner.greedy_log = None
        elif learner.greedy_log is None:
            learner.greedy_log = GreedyLog(_greedy(learner.q_values))

    def stuck(self, visited: tuple[int, ...]) -> StopReason:
        """The report of the stuck rule: the states the episode kept to."""
        states = tuple(sorted(visited))
        shown = ", ".join(map(str, states[:20])) + (", ..." if len(states) > 20 else "")
        message = (f"stuck: {self.rules.stuck_steps} steps without a new state; the episode "
                   f"keeps to the states {shown}")  # fmt: skip
        return self.stop("stuck", message, states)

    def stop(self, rule: Any, message: str, states: tuple[int, ...] = ()) -> StopReason:
        """The report of the rule that fired."""
        learner = self.learner
        episodes = len(learner.episode_returns)
        return StopReason(
            rule, learner.num_timesteps, episodes, message, states, self.stuck_episodes
        )

    def close(self) -> None:
        """Bring the progress bar to the last step and close it."""
        if self.progress_every:
            self.bar.update(self.learner.num_timesteps - self.start - self.bar.n)
        self.bar.close()


def run_loop(
    learner: LoopLearner, rules: StoppingRules, callback: Callback | None, show_progress: bool
) -> tuple[StopReason, Path]:
    """Run ``learner`` against its env until one of ``rules`` fires; return why, and the path.

    ``callback(learner)`` is called at :class:`rlcore.budget.CallbackPoints`: before the
    first step, after every step that brings ``num_timesteps`` to a multiple of
    ``callback.every``, and at the end of every episode that brings the finished episodes
    to a multiple of ``callback.every_episodes``; returning False stops the loop there.
    """
    run = _Run(learner, rules, callback, show_progress)
    path: Path = "kernel" if _kernel_fits(learner, run) else "reference"
    try:
        reason = run.start_call()
        if reason is None:
            reason = _Chunks(learner, run).loop() if path == "kernel" else _reference(learner, run)
    finally:
        run.close()
    return reason, path


def _greedy(q_values: np.ndarray) -> np.ndarray:
    """The greedy policy (S,) as int64, ties toward the lowest action (np.argmax)."""
    return np.ascontiguousarray(np.argmax(q_values, axis=1), dtype=np.int64)


def _log_change(log: GreedyLog, q_values: np.ndarray, state: int | None, step: int) -> None:
    """Log row ``state``'s first arg max at ``step`` if it differs from ``log.greedy``."""
    assert state is not None
    best = int(np.argmax(q_values[state]))
    if best != log.greedy[state]:
        log.record(step, state, best)


def _kernel_fits(learner: LoopLearner, run: _Run) -> bool:
    """Whether this call can run in the kernel (module docstring)."""
    q, visits, binding = learner.q_values, learner.visits, learner.kernel_env
    observation = learner.progress.observation
    return (
        binding is not None
        and run.every != 1
        and (observation is None or binding.state() == observation)
        and q.dtype == np.float64 and visits.dtype == np.int64
        and q.flags.c_contiguous and visits.flags.c_contiguous
    )  # fmt: skip


class _Visits:
    """The stuck rule's memory of one episode: the states it entered, steps since a new one."""

    def __init__(self, state: int | None) -> None:
        self.states: set[int] = set() if state is None else {state}
        self.since_new = 0

    def stuck_after(self, state: int, limit: int) -> bool:
        """Enter ``state``; whether ``limit`` steps have passed without a new state."""
        if state not in self.states:
            self.states.add(state)
            self.since_new = 0
            return False
        self.since_new += 1
        return self.since_new >= limit


def _reference(learner: LoopLearner, run: _Run) -> StopReason:
    """The readable loop: act, env.step, update, then the episode's end and the rules."""
    env, progress, rules = learner.env, learner.progress, run.rules
    tol, stuck_limit = rules.tol, rules.stuck_steps
    visits, last_change = _Visits(progress.observation), learner.num_timesteps
    reason = None
    while reason is None:
        if progress.observation is None:
            visits = _Visits(run.reset())
        state = progress.observation
        action = learner.act(state)
        next_state, reward, terminated, truncated, _ = env.step(action)
        next_state, reward, terminated = int(next_state), float(reward), bool(terminated)
        old = float(learner.q_values[state, action])
        learner.update(state, action, reward, next_state, terminated)
        if learner.greedy_log is not None:  # did row ``state``'s first arg max change?
            _log_change(learner.greedy_log, learner.q_values, state, learner.num_timesteps)
        if tol is not None and abs(float(learner.q_values[state, action]) - old) >= tol:
            last_change = learner.num_timesteps
        progress.episode_return += reward
        progress.episode_length += 1
        ended, stuck = terminated or bool(truncated), None
        if not ended:
            progress.observation = next_state
            if stuck_limit is not None and visits.stuck_after(next_state, stuck_limit):
                if rules.on_stuck == "stop":
                    stuck = tuple(visits.states)
                else:  # cut the episode short: it ends here like any other
                    ended, run.stuck_episodes = True, run.stuck_episodes + 1
        if ended:
            progress.observation = None
            learner.episode_returns.append(progress.episode_return)
            learner.episode_lengths.append(progress.episode_length)
        converged = tol is not None and learner.num_timesteps - last_change >= rules.window
        reason = run.after_step(ended, stuck, converged)
    return reason


class _Chunks:
    """The kernel's side of one ``learn`` call: its arrays, and the learner between chunks."""

    def __init__(self, learner: LoopLearner, run: _Run) -> None:
        from rlcore.tabular import kernel  # imports numba: lazily

        assert learner.kernel_env is not None
        self.kernel, self.learner, self.run = kernel, learner, run
        self.env = learner.kernel_env
        self.step_kernel = kernel.compiled_single_run(learner.algorithm, learner.num_actions)
        strategy = learner.exploration
        epsilon = strategy.epsilon if isinstance(strategy, EpsilonGreedy) else Constant(0.0)
        self.schedules = np.array(
            kernel.schedule_parameters(learner.learning_rate) + kernel.schedule_parameters(epsilon)
        )
        rules = run.rules
        self.stuck_limit = rules.stuck_steps or 0
        self.rules = (  # the kernel's arguments from episode_target to stuck_stops
            -1 if run.episodes_target == math.inf else int(run.episodes_target),
            run.every_episodes, float(rules.tol or 0.0), rules.window, self.stuck_limit,
            rules.on_stuck == "stop",
        )  # fmt: skip
        self.ended_return = np.empty(EPISODE_ROOM)
        self.ended_length = np.empty(EPISODE_ROOM, dtype=np.int64)
        size = learner.num_states if self.stuck_limit else 1
        self.visited, self.visited_list = np.zeros(size, bool), np.zeros(size, np.int64)
        self.total = np.zeros(1)
        self.log_steps, self.log_states, self.log_actions = (
            np.empty(LOG_ROOM, dtype=np.int64) for _ in range(3)
        )
        self.no_greedy = np.zeros(1, dtype=np.int64)
        self.registers = self._registers()
        self.generator: tuple[Any, np.ndarray] | None = None
        self.lookahead = FIRST_LOOKAHEAD

    def _registers(self) -> np.ndarray:
        """The kernel's registers from where the learner and the env stand."""
        kernel, learner, progress = self.kernel, self.learner, self.learner.progress
        registers = np.zeros(len(kernel.REGISTERS), dtype=np.int64)
        state = -1 if progress.observation is None else progress.observation
        pending_state, ahead = progress.pending
        elapsed, limit_elapsed, done = self.env.counts()
        last_action = getattr(self.env.unwrapped, "lastaction", None)
        registers[[kernel.R_STEP, kernel.R_LAST_CHANGE]] = learner.num_timesteps
        registers[kernel.R_STATE] = state
        registers[kernel.R_AHEAD] = ahead if state >= 0 and pending_state == state else -1
        registers[kernel.R_PENDING] = pending_state
        registers[kernel.R_LENGTH] = progress.episode_length
        registers[kernel.R_ENV_STATE] = -1 if state < 0 else self.env.state()
        registers[kernel.R_ENV_ELAPSED], registers[kernel.R_LIMIT_ELAPSED] = elapsed, limit_elapsed
        registers[kernel.R_ENV_DONE] = done
        registers[kernel.R_LAST_ACTION] = -1 if last_action is None else int(last_action)
        registers[kernel.R_FINISHED] = len(learner.episode_returns)
        self.total[0] = progress.episode_return
        if state >= 0 and self.stuck_limit:
            self.visited[state], self.visited_list[0], registers[kernel.R_VISITED] = True, state, 1
        return registers

    def begin_episode(self) -> None:
        """Reset the env through ``env.reset`` (seeded the first time) and set the registers."""
        kernel, registers = self.kernel, self.registers
        state = self.run.reset()
        registers[[kernel.R_STATE, kernel.R_ENV_STATE]] = state
        registers[[kernel.R_AHEAD, kernel.R_PENDING, kernel.R_LAST_ACTION]] = -1
        registers[[kernel.R_LENGTH, kernel.R_ENV_ELAPSED, kernel.R_LIMIT_ELAPSED]] = 0
        registers[[kernel.R_ENV_DONE, kernel.R_SINCE_NEW]] = 0
        self.total[0] = 0.0
        if self.stuck_limit:
            self.visited[self.visited_list[: registers[kernel.R_VISITED]]] = False
            self.visited[state], self.visited_list[0], registers[kernel.R_VISITED] = True, state, 1

    def pointers(self) -> np.ndarray:
        """The env generator's pointers (looked up again when the env has a new generator)."""
        rng = self.env.generator
        if self.generator is None or self.generator[0] is not rng:
            self.generator = (rng, self.kernel.generator_pointers(rng))
        return self.generator[1]

    def chunk(self, stop_step: int) -> int:
        """Run the kernel up to ``stop_step`` (or an earlier point); store; return its flags."""
        kernel, registers, learner = self.kernel, self.registers, self.learner
        if learner.progress.observation is None:
            self.begin_episode()
        stream = learner.explore_stream
        steps = stop_step - int(registers[kernel.R_STEP])
        explore = stream.lookahead(min(2 * steps, self.lookahead) + 2 * kernel.EXPLORE_PER_STEP)
        registers[kernel.R_EXPLORE_AT] = stream.position
        log = learner.greedy_log
        flags = self.step_kernel(
            registers, self.total, stop_step, *self.rules, self.schedules, learner.gamma,
            *self.env.model.arrays(),
            self.env.env_limit, self.env.wrapper_limit, learner.q_values, learner.visits,
            explore, self.pointers(), self.ended_return, self.ended_length, self.visited,
            self.visited_list, log is not None, self.no_greedy if log is None else log.greedy,
            self.log_steps, self.log_states, self.log_actions,
        )  # fmt: skip
        stream.settle(int(registers[kernel.R_EXPLORE_AT]))
        self.store(log)
        return int(flags)

    def store(self, log: GreedyLog | None) -> None:
        """The learner and the env as the reference would have left them (and ``log``)."""
        kernel, registers, learner = self.kernel, self.registers, self.learner
        logged = int(registers[kernel.R_LOGGED])
        if logged and log is not None:
            log.extend(self.log_steps[:logged], self.log_states[:logged],
                       self.log_actions[:logged])  # fmt: skip
        registers[kernel.R_LOGGED] = 0
        ended = int(registers[kernel.R_ENDED])
        if ended:
            learner.episode_returns.extend(self.ended_return[:ended].tolist())
            learner.episode_lengths.extend(self.ended_length[:ended].tolist())
            registers[kernel.R_ENDED] = 0
        learner.num_timesteps = int(registers[kernel.R_STEP])
        progress, state = learner.progress, int(registers[kernel.R_STATE])
        progress.observation = None if state < 0 else state
        progress.episode_return = float(self.total[0])
        progress.episode_length = int(registers[kernel.R_LENGTH])
        ahead = int(registers[kernel.R_AHEAD])
        progress.pending = (int(registers[kernel.R_PENDING]), ahead) if ahead >= 0 else (-1, -1)
        self.run.stuck_episodes = int(registers[kernel.R_CUTS])
        counts = (int(registers[kernel.R_ENV_ELAPSED]), int(registers[kernel.R_LIMIT_ELAPSED]),
                  bool(registers[kernel.R_ENV_DONE]))  # fmt: skip
        self.env.leave(int(registers[kernel.R_ENV_STATE]), counts,
                       int(registers[kernel.R_LAST_ACTION]), int(registers[kernel.R_RESETS]))
        registers[kernel.R_RESETS] = 0

    def loop(self) -> StopReason:
        """Chunks until a rule fires; after each, the rules as the reference checks them."""
        kernel, run = self.kernel, self.run
        reason = None
        while reason is None:
            flags = self.chunk(run.next_point(self.learner.num_timesteps))
            if flags & kernel.NEED_UNIFORMS:  # a long chunk: read further ahead next time
                self.lookahead = min(2 * self.lookahead, MAX_LOOKAHEAD)
            if flags & (kernel.NEED_UNIFORMS | kernel.NEED_ROOM):
                continue  # the next chunk brings more uniforms and room
            stuck = None
            if flags & kernel.STUCK:
                count = int(self.registers[kernel.R_VISITED])
                stuck = tuple(self.visited_list[:count].tolist())
            reason = run.after_step(
                bool(flags & kernel.EPISODE_END), stuck, bool(flags & kernel.CONVERGED)
            )
        return reason
