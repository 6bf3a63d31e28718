"""How the tabular loop steps its env: a fast sampler of a TabularEnv, or a direct ``step``.

:class:`TabularSimulator` steps a :class:`~rlcore.envs.TabularEnv` without going through
``env.step``: it reads the model once into Python lists and samples next states with the
env's own generator (``env.np_random``) by the same inversion ``TabularEnv.step`` uses
(one uniform per stochastic row, none for deterministic rows; ``bisect`` within the row's
cumulative probabilities). So the fast path gives exactly the trajectory that ``env.step``
would give: it skips only the per-step action check and the Gymnasium call overhead.
Episodes still begin with the env's real ``reset``.

Other envs are stepped by a :class:`DirectStepper`: their own ``step`` without the call
frames of the wrappers ``gymnasium.make`` adds, where that changes nothing but the speed.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from rlcore.envs import TabularEnv
from rlcore.seeding import generator_from_state, generator_state

__all__ = ["DirectStepper", "TabularSimulator", "direct_stepper", "fast_path_env"]

_TRANSPARENT_WRAPPERS = (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)


def fast_path_env(env: gym.Env[Any, Any]) -> TabularEnv | None:
    """The TabularEnv under ``env`` when only order/checker wrappers lie between, else None.

    ``gymnasium.make("rlcore/Hallway-v0")`` qualifies; a time limit or any other wrapper
    (which may change observations, rewards or resets) sends the loop through ``env.step``.
    """
    current: Any = env
    while isinstance(current, _TRANSPARENT_WRAPPERS):
        current = current.env
    return current if isinstance(current, TabularEnv) else None


class DirectStepper:
    """A Gymnasium env's ``step`` without the call frames of ``gymnasium.make``'s wrappers.

    ``step`` returns the same 5-tuple ``env.step`` returns; ``reset(seed)`` is the env's own
    ``reset`` (through every wrapper). A ``TimeLimit`` on the outside is counted here
    (``elapsed``, the steps into the episode, truncating at ``max_episode_steps`` as the
    wrapper does) rather than on the wrapper, whose own count is not advanced: while
    ``learn`` runs the loop owns the episode, and the learner's episode length is the count
    it resumes from.
    """

    def __init__(
        self, env: gym.Env[Any, Any], inner: Any, max_episode_steps: int | None, elapsed: int
    ) -> None:
        self.env = env
        self.max_episode_steps = max_episode_steps
        self.elapsed = elapsed
        self.step: Callable[[Any], Any] = inner.step
        if max_episode_steps is None:
            return
        inner_step, limit, stepper = inner.step, max_episode_steps, self

        def step(action: Any) -> Any:
            observation, reward, terminated, truncated, info = inner_step(action)
            stepper.elapsed += 1
            if stepper.elapsed >= limit:
                truncated = True
            return observation, reward, terminated, truncated, info

        self.step = step

    def reset(self, seed: int | None = None) -> int:
        """Start an episode with the env's own ``reset``; the time limit's count restarts."""
        observation, _ = self.env.reset(seed=seed)
        self.elapsed = 0
        return int(observation)


def direct_stepper(env: gym.Env[Any, Any], elapsed: int = 0) -> DirectStepper | None:
    """A :class:`DirectStepper` for ``env``, ``elapsed`` steps into an episode; or None.

    For the chain TimeLimit(OrderEnforcing(PassiveEnvChecker(inner))), or any part of it,
    the stepper calls ``inner.step`` and counts the time limit (read from the wrapper's
    ``spec``). The order check is kept by the loop's own resets; the passive checker's
    first-step check is skipped. Any other wrapper may change what a step returns, and a
    time limit whose env has no spec does not say its limit: then None (use ``env.step``).
    """
    limit: Any = env if isinstance(env, gym.wrappers.TimeLimit) else None
    current: Any = limit.env if limit is not None else env
    while isinstance(current, _TRANSPARENT_WRAPPERS):
        current = current.env
    if isinstance(current, gym.Wrapper):
        return None
    maximum = None
    if limit is not None:
        if limit.spec is None or limit.spec.max_episode_steps is None:
            return None
        maximum = int(limit.spec.max_episode_steps)
    return DirectStepper(env, current, maximum, elapsed)


def _row_cumulative(matrix: sp.csr_matrix) -> np.ndarray:
    """Cumulative probabilities within each CSR row, computed as TabularEnv computes them."""
    data = matrix.data.astype(np.float64)
    running = np.cumsum(data)
    starts = matrix.indptr[:-1]
    offsets = np.zeros(matrix.shape[0])
    nonempty = matrix.indptr[1:] > starts
    offsets[nonempty] = (running - data)[starts[nonempty]]
    return running - np.repeat(offsets, np.diff(matrix.indptr))


class TabularSimulator:
    """Samples ``env.mdp`` like ``env.step``; ``step`` returns the same 5-tuple (info None)."""

    def __init__(self, env: TabularEnv) -> None:
        mdp = env.mdp
        matrix = sp.csr_matrix(mdp.transition_matrix)
        matrix.eliminate_zeros()
        self.env = env
        self.num_actions = mdp.num_actions
        self.indptr: list[int] = matrix.indptr.tolist()
        self.next_states: list[int] = matrix.indices.tolist()
        self.cumulative: list[float] = _row_cumulative(matrix).tolist()
        rows = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
        states, actions = np.divmod(rows, mdp.num_actions)
        if mdp.transition_rewards is None:
            entry_rewards = mdp.rewards[states, actions]
        else:
            entry_rewards = mdp.transition_rewards[states, actions, matrix.indices]
        self.entry_rewards: list[float] = entry_rewards.astype(np.float64).tolist()
        self.terminal: list[bool] = mdp.terminal.tolist()
        self.max_episode_steps = env.max_episode_steps
        self.rng = env.np_random
        self.state = 0
        self.elapsed = 0
        self.step: Callable[[int], tuple[int, float, bool, bool, None]]
        self._bind()

    def reset(self, seed: int | None = None) -> int:
        """Start an episode with the env's own ``reset`` (so its initial-state draw is kept)."""
        state, _ = self.env.reset(seed=seed)
        if self.env.np_random is not self.rng:
            self.rng = self.env.np_random
            self._bind()
        self.state, self.elapsed = int(state), 0
        return self.state

    def _bind(self) -> None:
        """Build :attr:`step` as a closure over locals (cheaper to call than a method)."""
        indptr, next_states, cumulative = self.indptr, self.next_states, self.cumulative
        entry_rewards, terminal, num_actions = self.entry_rewards, self.terminal, self.num_actions
        limit, random = self.max_episode_steps, self.rng.random
        simulator = self

        def step(action: int) -> tuple[int, float, bool, bool, None]:
            """One transition: (next_state, reward, terminated, truncated, None)."""
            row = simulator.state * num_actions + action
            low = indptr[row]
            high = indptr[row + 1]
            if high - low == 1:
                position = low
            else:
                u = random() * cumulative[high - 1]
                position = min(bisect_right(cumulative, u, low, high), high - 1)
            next_state = next_states[position]
            terminated = terminal[next_state]
            simulator.elapsed += 1
            truncated = not terminated and limit is not None and simulator.elapsed >= limit
            simulator.state = next_state
            return next_state, entry_rewards[position], terminated, truncated, None

        self.step = step

    def snapshot(self) -> dict[str, Any]:
        """JSON-able state: the generator, the current state and the steps into the episode."""
        return {"rng": generator_state(self.rng), "state": self.state, "elapsed": self.elapsed}

    def restore(self, snapshot: dict[str, Any], in_episode: bool) -> None:
        """Continue from :meth:`snapshot`; the env gets the same generator and state."""
        self.rng = generator_from_state(snapshot["rng"])
        self._bind()
        if in_episode:
            self.env.reset(options={"state": int(snapshot["state"])})  # draws nothing
        self.env.np_random = self.rng
        self.state, self.elapsed = int(snapshot["state"]), int(snapshot["elapsed"])
