"""The tabular learning loop: act -> step -> update, until a stopping rule fires.

The loop is the learners' ``act`` and ``update`` inlined over Python lists (a NumPy scalar
operation costs more than the whole update), with the same arithmetic in the same order,
so ``learn(n)`` gives bit for bit the table that n calls of ``act``, ``env.step`` and
``update`` give. Rare work (stopping at the step budget, callbacks, the progress bar) is
gathered behind one comparison per step, ``step >= next_event``.

The loop reaches the learner only through :class:`LoopLearner` (public attributes), and
keeps the episode in progress in the learner's :class:`EpisodeProgress`, so a later
``learn`` call, or a checkpoint, goes on exactly where this one stopped.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from rlcore.budget import CallbackPoints, StoppingRules, StopReason
from rlcore.exploration import EpsilonGreedy, Exploration, choose, greedy_choice
from rlcore.schedules import Constant, Schedule
from rlcore.seeding import env_seed
from rlcore.tabular.simulator import DirectStepper, TabularSimulator, direct_stepper
from rlcore.tabular.streams import UniformStream

__all__ = ["EpisodeProgress", "LoopLearner", "run_loop"]

Callback = Callable[[Any], "bool | None"]


@dataclass
class EpisodeProgress:
    """Where a learner's loop stands between ``learn`` calls (and in its checkpoint)."""

    observation: int | None = None
    """The state of the episode in progress; None between episodes."""
    episode_return: float = 0.0
    """The undiscounted return of the episode in progress so far."""
    episode_length: int = 0
    """Steps into the episode in progress."""
    pending: tuple[int, int] = (-1, -1)
    """SARSA: the (state, action) its last update chose ahead, taken next; (-1, -1): none."""
    env_seeded: bool = False
    """Whether the env had its first reset, the seeded one (:func:`rlcore.seeding.env_seed`)."""


class LoopLearner(Protocol):
    """What :func:`run_loop` needs of a tabular learner."""

    algorithm: ClassVar[str]
    env: gym.Env[Any, Any]
    seed: int
    num_actions: int
    q_values: np.ndarray
    visits: np.ndarray
    num_timesteps: int
    episode_returns: list[float]
    episode_lengths: list[int]
    progress: EpisodeProgress
    explore_stream: UniformStream
    simulator: TabularSimulator | None

    @property
    def exploration(self) -> Exploration:
        """The exploration strategy."""

    @property
    def learning_rate(self) -> Schedule:
        """The learning rate as a schedule."""

    @property
    def gamma(self) -> float:
        """The discount."""

    def bootstrap(self, next_row: list[float], step: int) -> tuple[float, int]:
        """(V(s'), the next action chosen ahead or -1) for a non-terminal s'."""


def _selector(learner: LoopLearner) -> Callable[[list[float], int], int]:
    """``select(row, step) -> action``: :func:`choose` with the learner's stream."""
    strategy, stream = learner.exploration, learner.explore_stream
    if not (isinstance(strategy, EpsilonGreedy) and isinstance(strategy.epsilon, Constant)):
        return lambda row, step: choose(strategy, row, step, *stream.pair())
    epsilon, num_actions, block = strategy.epsilon.value, learner.num_actions, stream.block

    def select(row: list[float], step: int) -> int:  # choose() for a constant epsilon
        position = stream.position
        if position >= block:
            stream.refill()
            position = 0
        stream.position = position + 2
        buffer = stream.buffer
        if buffer[position] < epsilon:
            return int(buffer[position + 1] * num_actions)
        best = max(row)
        if row.count(best) == 1:
            return row.index(best)
        return greedy_choice(row, buffer[position + 1])

    return select


class _Run:
    """One call of ``learn``: the env functions, the rare events and the progress bar."""

    def __init__(
        self,
        learner: LoopLearner,
        rules: StoppingRules,
        callback: Callback | None,
        show_progress: bool,
    ) -> None:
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
        self.direct: DirectStepper | None = None
        if learner.simulator is None:
            self.direct = direct_stepper(learner.env, learner.progress.episode_length)

    def step_function(self) -> Callable[[int], tuple[Any, Any, bool, bool, Any]]:
        """The env's step as the loop calls it: the fast path's, the direct one or env.step."""
        if self.learner.simulator is not None:
            return self.learner.simulator.step
        return self.direct.step if self.direct is not None else self.learner.env.step

    def reset(self) -> int:
        """Begin an episode: the env's reset, seeded by ``env_seed(seed)`` the first time."""
        learner, progress = self.learner, self.learner.progress
        seed = None if progress.env_seeded else env_seed(learner.seed)
        progress.env_seeded = True
        if learner.simulator is not None:
            return learner.simulator.reset(seed)
        if self.direct is not None:
            return self.direct.reset(seed)
        observation, _ = learner.env.reset(seed=seed)
        return int(observation)

    def next_event(self, step: int) -> float:
        """The next step at which :meth:`on_event` must run (an episode's end may add one)."""
        event = self.stop_step
        if self.every:
            event = min(event, (step // self.every + 1) * self.every)
        if self.progress_every:
            event = min(event, (step // self.progress_every + 1) * self.progress_every)
        return event

    def start_call(self) -> StopReason | None:
        """Before the first step: the callback, and budgets of nothing."""
        learner, step = self.learner, self.learner.num_timesteps
        if self.callback is not None and self.callback(learner) is False:
            return self.stop("callback", step, "the callback returned False")
        if step >= self.stop_step:
            return self.stop("total_steps", step, "a budget of 0 steps")
        if len(learner.episode_returns) >= self.episodes_target:
            return self.stop("episodes", step, "a budget of 0 episodes")
        return None

    def on_event(
        self, step: int, episode_ended: bool, reason: StopReason | None
    ) -> StopReason | None:
        """Progress, the callback when due, then the step budget (the learner's state stored)."""
        if self.progress_every:
            self.bar.update(step - self.start - self.bar.n)
        points = self.points
        if points is not None and self.callback is not None and (
            points.at_step(step)
            or (episode_ended and points.at_episode(len(self.learner.episode_returns)))
        ):
            if self.callback(self.learner) is False and reason is None:
                reason = self.stop("callback", step, "the callback returned False")
        if step >= self.stop_step and reason is None:
            reason = self.stop("total_steps", step, f"ran {self.rules.total_steps} steps")
        return reason

    def stop(self, rule: Any, step: int, message: str, states: tuple[int, ...] = ()) -> StopReason:
        """The report of the rule that fired."""
        episodes = len(self.learner.episode_returns)
        return StopReason(rule, step, episodes, message, states, self.stuck_episodes)

    def close(self, step: int) -> None:
        """Bring the progress bar to the last step and close it."""
        if self.progress_every:
            self.bar.update(step - self.start - self.bar.n)
        self.bar.close()


def _store(learner: LoopLearner, q: list[list[float]], visits: list[list[int]], step: int,
           state: int | None, episode: tuple[float, int], pending: tuple[int, int]) -> None:
    """Write the loop's state back into the learner (before callbacks and at the end)."""
    learner.q_values[...] = q
    learner.visits[...] = visits
    learner.num_timesteps = step
    progress = learner.progress
    progress.observation = state
    progress.episode_return, progress.episode_length = episode
    progress.pending = pending


def run_loop(
    learner: LoopLearner, rules: StoppingRules, callback: Callback | None, show_progress: bool
) -> StopReason:
    """Run ``learner`` against its env until one of ``rules`` fires; return why it stopped.

    ``callback(learner)`` is called at :class:`rlcore.budget.CallbackPoints`: before the
    first step, after every step that brings ``num_timesteps`` to a multiple of
    ``callback.every``, and at the end of every episode that brings the finished episodes
    to a multiple of ``callback.every_episodes``; returning False stops the loop there.
    """
    run = _Run(learner, rules, callback, show_progress)
    try:
        reason = run.start_call()
        if reason is None:
            reason = _loop(learner, run)
    finally:
        run.close(learner.num_timesteps)
    return reason


def _loop(learner: LoopLearner, run: _Run) -> StopReason:  # noqa: C901 - the hot loop, inlined
    q: list[list[float]] = learner.q_values.tolist()
    visits: list[list[int]] = learner.visits.tolist()
    sim = learner.simulator
    step_env = run.step_function()
    select, bootstrap, reset = _selector(learner), learner.bootstrap, run.reset
    strategy, stream = learner.exploration, learner.explore_stream
    block, num_actions = stream.block, learner.num_actions
    epsilon = (
        strategy.epsilon.value
        if isinstance(strategy, EpsilonGreedy) and isinstance(strategy.epsilon, Constant)
        else None
    )
    greedy_target = learner.algorithm == "q_learning"
    schedule, gamma = learner.learning_rate, learner.gamma
    constant = schedule.value if isinstance(schedule, Constant) else None
    returns, lengths = learner.episode_returns, learner.episode_lengths
    rules, every_episodes = run.rules, run.every_episodes
    tol, window, stuck_limit = rules.tol, rules.window, rules.stuck_steps
    progress = learner.progress
    step, state = learner.num_timesteps, progress.observation
    ep_return, ep_length = progress.episode_return, progress.episode_length
    pending_state, pending_action = progress.pending
    last_change, since_new, visited = step, 0, set() if state is None else {state}
    next_event, reason = run.next_event(step), None
    while reason is None:
        if state is None:
            state, ep_return, ep_length, pending_action = reset(), 0.0, 0, -1
            visited, since_new = {state}, 0
            if sim is not None:
                step_env = sim.step  # rebuilt when the first reset seeds the env
        row = q[state]
        if pending_action >= 0 and pending_state == state:
            action = pending_action
        elif epsilon is None:
            action = select(row, step)
        else:  # select() inlined for a constant epsilon
            position = stream.position
            if position >= block:
                stream.refill()
                position = 0
            stream.position = position + 2
            buffer = stream.buffer
            if buffer[position] < epsilon:
                action = int(buffer[position + 1] * num_actions)
            else:
                best = max(row)
                if row.count(best) == 1:
                    action = row.index(best)
                else:
                    action = greedy_choice(row, buffer[position + 1])
        next_state, reward, terminated, truncated, _ = step_env(action)
        reward = float(reward)
        visit_row = visits[state]
        count = visit_row[action] + 1
        visit_row[action] = count
        alpha = constant if constant is not None else schedule(step, count)
        step += 1
        if terminated:
            td_target, pending_action = reward + 0.0, -1
        elif greedy_target:
            td_target = reward + gamma * max(q[next_state])
        else:
            value, pending_action = bootstrap(q[next_state], step)
            pending_state, td_target = next_state, reward + gamma * value
        old = row[action]
        new = (1.0 - alpha) * old + alpha * td_target
        row[action] = new
        ep_return += reward
        ep_length += 1
        if tol is not None and abs(new - old) >= tol:
            last_change = step
        if terminated or truncated:
            state = None
        else:
            state = next_state
            if stuck_limit is not None:
                if next_state not in visited:
                    visited.add(next_state)
                    since_new = 0
                else:
                    since_new += 1
                    if since_new >= stuck_limit:
                        if rules.on_stuck == "stop":
                            reason = _stuck(run, step, visited, stuck_limit)
                        else:  # cut the episode short: it ends here like any other
                            state, run.stuck_episodes = None, run.stuck_episodes + 1
        if state is None:  # the episode ended at this step
            returns.append(ep_return)
            lengths.append(ep_length)
            if len(returns) >= run.episodes_target and reason is None:
                reason = run.stop("episodes", step, f"finished {rules.episodes} episodes")
            if every_episodes and len(returns) % every_episodes == 0:
                next_event = step  # the callback is due at this episode's end
        if tol is not None and step - last_change >= window and reason is None:
            reason = run.stop("converged", step, f"no Q-value moved by {tol:g} in {window} steps")
        if step >= next_event:
            _store(learner, q, visits, step, state, (ep_return, ep_length),
                   (pending_state, pending_action))
            reason = run.on_event(step, state is None, reason)
            next_event = run.next_event(step)
    _store(learner, q, visits, step, state, (ep_return, ep_length), (pending_state, pending_action))
    return reason


def _stuck(run: _Run, step: int, visited: set[int], limit: int) -> StopReason:
    states = tuple(sorted(visited))
    shown = ", ".join(map(str, states[:20])) + (", ..." if len(states) > 20 else "")
    message = (
        f"stuck: {limit} steps without a new state; the episode keeps to the states {shown}"
    )
    return run.stop("stuck", step, message, states)
