"""The tabular learning loop: act -> step -> update, until a stopping rule fires.

The loop is the learners' ``act`` and ``update`` inlined over Python lists (a NumPy scalar
operation costs more than the whole update), with the same arithmetic in the same order,
so ``learn(n)`` gives bit for bit the table that n calls of ``act``, ``env.step`` and
``update`` give. Rare work (stopping at the step budget, callbacks, the progress bar) is
gathered behind one comparison per step, ``step >= next_event``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from rlcore.budget import StoppingRules, StopReason
from rlcore.exploration import EpsilonGreedy, choose, greedy_choice
from rlcore.schedules import Constant
from rlcore.tabular.simulator import direct_step

if TYPE_CHECKING:
    from rlcore.tabular.learners import TabularLearner

__all__ = ["run_loop"]

Callback = Callable[[Any], "bool | None"]


def _selector(learner: TabularLearner) -> Callable[[list[float], int], int]:
    """``select(row, step) -> action``: :func:`choose` with the learner's stream."""
    strategy, stream = learner.exploration, learner._stream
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
        learner: TabularLearner,
        rules: StoppingRules,
        callback: Callback | None,
        progress: bool,
    ) -> None:
        self.learner, self.rules, self.callback = learner, rules, callback
        self.start = start = learner.num_timesteps
        self.stop_step = start + rules.total_steps if rules.total_steps is not None else math.inf
        finished = len(learner.episode_returns)
        self.episodes_target = finished + rules.episodes if rules.episodes is not None else math.inf
        self.every = int(getattr(callback, "every", 1)) if callback is not None else 0
        if callback is not None and self.every < 1:
            raise ValueError(f"callback.every must be a positive integer; got {self.every!r}")
        self.bar = tqdm(total=rules.total_steps, unit="step", disable=not progress)
        self.progress_every = max((rules.total_steps or 0) // 100, 10_000) if progress else 0
        self.stuck_episodes = 0

    def reset(self) -> int:
        """Begin an episode: the env's reset, seeded from the learner's seed the first time."""
        learner = self.learner
        seed = None if learner._env_seeded else learner._env_seed
        learner._env_seeded = True
        if learner._simulator is not None:
            return learner._simulator.reset(seed)
        observation, _ = learner.env.reset(seed=seed)
        return int(observation)

    def next_event(self, step: int) -> float:
        """The next step at which :meth:`on_event` must run."""
        event = self.stop_step
        if self.every:
            event = min(event, (step // self.every + 1) * self.every)
        if self.progress_every:
            event = min(event, (step // self.progress_every + 1) * self.progress_every)
        return event

    def on_event(self, step: int, first: bool = False) -> StopReason | None:
        """Callbacks, progress and the step budget, with the learner's state stored."""
        if self.progress_every and not first:
            self.bar.update(step - self.start - self.bar.n)
        if self.every and step % self.every == 0 and self.callback is not None:
            if self.callback(self.learner) is False:
                return self.stop("callback", step, "the callback returned False")
        if step >= self.stop_step:
            return self.stop("total_steps", step, f"ran {self.rules.total_steps} steps")
        return None

    def stop(self, rule: Any, step: int, message: str, states: tuple[int, ...] = ()) -> StopReason:
        """The report of the rule that fired."""
        episodes = len(self.learner.episode_returns)
        return StopReason(rule, step, episodes, message, states, self.stuck_episodes)

    def close(self, step: int) -> None:
        """Bring the progress bar to the last step and close it."""
        if self.progress_every:
            self.bar.update(step - self.start - self.bar.n)
        self.bar.close()


def _store(learner: TabularLearner, q: list[list[float]], visits: list[list[int]], step: int,
           state: int | None, episode: tuple[float, int], pending: tuple[int, int]) -> None:
    """Write the loop's state back into the learner (before callbacks and at the end)."""
    learner.q_values[...] = q
    learner.visits[...] = visits
    learner.num_timesteps = step
    learner._observation = state
    learner._episode_return, learner._episode_length = episode
    learner._pending = pending


def run_loop(
    learner: TabularLearner, rules: StoppingRules, callback: Callback | None, progress: bool
) -> StopReason:
    """Run ``learner`` against its env until one of ``rules`` fires; return why it stopped."""
    run = _Run(learner, rules, callback, progress)
    step = learner.num_timesteps
    try:
        reason = run.on_event(step, first=True) if run.every else None
        if reason is None and step >= run.stop_step:
            reason = run.stop("total_steps", step, "a budget of 0 steps")
        if reason is None:
            reason = _loop(learner, run)
    finally:
        run.close(learner.num_timesteps)
    return reason


def _loop(learner: TabularLearner, run: _Run) -> StopReason:  # noqa: C901 - the hot loop, inlined
    q: list[list[float]] = learner.q_values.tolist()
    visits: list[list[int]] = learner.visits.tolist()
    sim = learner._simulator
    step_env: Callable[[int], tuple[Any, Any, bool, bool, Any]] = (
        sim.step if sim is not None else direct_step(learner.env) or learner.env.step
    )
    select, bootstrap, reset = _selector(learner), learner._bootstrap, run.reset
    strategy, stream = learner.exploration, learner._stream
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
    rules = run.rules
    tol, window, stuck_limit = rules.tol, rules.window, rules.stuck_steps
    step, state = learner.num_timesteps, learner._observation
    ep_return, ep_length = learner._episode_return, learner._episode_length
    pending_state, pending_action = learner._pending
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
            returns.append(ep_return)
            lengths.append(ep_length)
            state = None
            if len(returns) >= run.episodes_target:
                reason = run.stop("episodes", step, f"finished {rules.episodes} episodes")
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
                            break
                        returns.append(ep_return)
                        lengths.append(ep_length)
                        state, run.stuck_episodes = None, run.stuck_episodes + 1
        if tol is not None and step - last_change >= window and reason is None:
            reason = run.stop("converged", step, f"no Q-value moved by {tol:g} in {window} steps")
        if step >= next_event and reason is None:
            _store(learner, q, visits, step, state, (ep_return, ep_length),
                   (pending_state, pending_action))
            reason = run.on_event(step)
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
