"""The envs of a :class:`~rlcore.deep.BatchedDQN`'s K seeds: acting, stepping, booking.

Each seed learns from its own env as ``DQN(env, seed=s)`` learns from it: one
``gymnasium.Env`` per seed (:class:`SingleSeeds`, as :func:`rlcore.deep.loop.run_loop` runs
one), or one vector env of n sub-envs per seed (:class:`VectorSeeds`, as
:func:`rlcore.deep.loop.run_vector_loop` runs one; docs/deep.md, "Vectorized environments").
Both draw each seed's epsilon-greedy actions from its own generator in the single learner's
order, take its greedy actions from the products the single learner acts with, and book its
finished episodes in its own ``progress``; CartPole envs are stepped as one compiled
computation (:class:`rlcore.envs.cartpoles.CartPoles`), other envs one by one.

For the K seeds on vector envs to step in lockstep every sub-env must make a transition at
every vector step, so the envs must reset ended sub-envs within the step
(``AutoresetMode.SAME_STEP``) or leave it to the loop (``DISABLED``); with NEXT_STEP
(Gymnasium's default) a sub-env's reset step is no transition, and the seeds' step counts
(and with them their schedules) would part. A ``SyncVectorEnv`` of ``gym.make(
"CartPole-v1")`` sub-envs in SAME_STEP mode (:func:`vector_env`, what ``BatchedDQN(...,
num_envs=n)`` makes) is stepped as one compiled computation over all K x n cart-poles, each
sub-env reset with its own ``reset()`` as ``SyncVectorEnv.step`` resets it; the vector env's
buffers of its last step (``env.step``'s return values) are not rewritten, its sub-envs are
left as its steps leave them.

Shapes: K seeds, n sub-envs, D the observation size.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from rlcore.deep.loop import begin_episode, begin_vector
from rlcore.envs.cartpoles import CartPoles, cartpoles_refusal, vector_cartpoles
from rlcore.envs.registration import make_registered_vector
from rlcore.envs.vector import step_vector_env

__all__ = [
    "LOCKSTEP_MODES",
    "SingleSeeds",
    "VectorSeeds",
    "greedy_actions",
    "lockstep_refusal",
    "vector_env",
]

#: Autoreset modes in which every sub-env makes a transition at every vector step.
LOCKSTEP_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


def vector_env(env_id: str, num_envs: int) -> gym.vector.VectorEnv[Any, Any, Any]:
    """The vector env of ``BatchedDQN(env_id, seeds, num_envs=n)``'s seeds.

    Sub-envs ``gymnasium.make(env_id)`` in a SyncVectorEnv that resets an ended sub-env
    within the step (SAME_STEP), so every sub-env makes a transition at every vector step:
    :func:`rlcore.envs.make_registered_vector`, which also makes ``num_envs`` of experiment
    files and ``rlcore train --num-envs``.
    """
    return make_registered_vector(env_id, num_envs)


def lockstep_refusal(learners: list[Any]) -> str | None:
    """Why DQN learners on vector envs cannot step as one batch (None: they can).

    Their autoreset mode must be one of :data:`LOCKSTEP_MODES`, and their last ``learn``
    calls must have run equally far past their budgets (which the next call counts).
    """
    mode = learners[0].autoreset_mode
    if mode not in LOCKSTEP_MODES:
        return (
            f"vector envs in autoreset mode {mode.value} (a reset step is no transition, so "
            "the seeds' step counts would part; make them with vector_kwargs={'autoreset_mode'"
            ": gymnasium.vector.AutoresetMode.SAME_STEP})"
        )
    overshoots = {(lr.progress.overshoot, lr.progress.episode_overshoot) for lr in learners}
    if len(overshoots) > 1:
        return "learners whose last learn calls ran past their budgets by different steps"
    return None


class SingleSeeds:
    """The envs of K lockstep DQN learners with one env each, stepped as ``run_loop`` steps one.

    K CartPole envs (``gym.make("CartPole-v1")``) are stepped as one compiled computation
    (:class:`~rlcore.envs.cartpoles.CartPoles`), other envs one by one; each episode begins
    with :func:`rlcore.deep.loop.begin_episode` and is booked in its learner's ``progress``.
    """

    def __init__(self, learners: list[Any]) -> None:
        self.learners = learners
        self._generators = [learner.explore_rng for learner in learners]
        self._counts = [int(learner.action_space.n) for learner in learners]
        envs = [learner.env for learner in learners]
        self.cartpoles = (
            CartPoles(envs) if all(cartpoles_refusal(env) is None for env in envs) else None
        )
        """The K envs as one compiled CartPole computation, or None (one by one)."""
        if self.cartpoles is not None:
            for k, learner in enumerate(learners):
                if learner.progress.observation is not None:  # an episode in progress
                    self.cartpoles.started(k)

    def observations(self) -> list[Any]:
        """Each seed's current observation, beginning an episode where none is in progress."""
        return [
            learner.progress.observation
            if learner.progress.observation is not None
            else self._begin(k, learner)
            for k, learner in enumerate(self.learners)
        ]

    def _begin(self, k: int, learner: Any) -> Any:
        observation = begin_episode(learner)
        if self.cartpoles is not None:
            self.cartpoles.started(k)
        return observation

    def actions(
        self, observations: list[Any], q_values: Callable[[np.ndarray], np.ndarray], step: int
    ) -> list[int]:
        """Each seed's ``DQN.act`` at ``step``, from its own generator; greedy by ``q_values``."""
        generators, counts = self._generators, self._counts
        first = self.learners[0]
        if step < first.config.learning_starts:
            return [int(rng.integers(n)) for rng, n in zip(generators, counts, strict=True)]
        epsilon = first.exploration(step)
        explore = [rng.random() < epsilon for rng in generators]
        if all(explore):
            return [int(rng.integers(n)) for rng, n in zip(generators, counts, strict=True)]
        greedy = q_values(np.stack(observations)).argmax(axis=1).tolist()  # first max
        return [
            int(generators[k].integers(counts[k])) if explore[k] else greedy[k]
            for k in range(len(generators))
        ]

    def step(
        self, actions: list[int], after: int
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
        """Every env's step ``after + 1``: next observations, rewards, terminated, truncated."""
        if self.cartpoles is not None:
            return self.cartpoles.step(np.asarray(actions, dtype=np.int64))
        count = len(self.learners)
        observations: list[Any] = []
        rewards = np.zeros(count)
        terminated, truncated = np.zeros(count, bool), np.zeros(count, bool)
        for k, learner in enumerate(self.learners):
            observation, reward, terminated[k], truncated[k], _ = learner.env.step(actions[k])
            observations.append(observation)
            rewards[k] = float(reward)
            if not math.isfinite(rewards[k]):
                raise ValueError(
                    f"reward {float(rewards[k])!r} of seed {learner.seed} at step {after + 1} "
                    "is not finite"
                )
        return observations, rewards, terminated, truncated

    def book(
        self, actions: list[int], rewards: np.ndarray, ended: np.ndarray, next_observations: Any
    ) -> None:
        """Add a step to each seed's episode; record the episodes that ended."""
        finished, gains = ended.tolist(), rewards.tolist()
        for k, learner in enumerate(self.learners):
            progress = learner.progress
            progress.actions.append(actions[k])
            progress.episode_return += gains[k]
            if finished[k]:
                progress.returns.append(progress.episode_return)
                progress.lengths.append(len(progress.actions))
                progress.observation = None
            else:
                progress.observation = next_observations[k]

    def write_back(self) -> None:
        """Leave each env as its own ``step`` calls would have left it."""
        if self.cartpoles is not None:
            self.cartpoles.write_back()


class VectorSeeds:
    """The vector envs of K lockstep DQN learners, stepped and booked as each learner would."""

    def __init__(self, learners: list[Any]) -> None:
        self.learners = learners
        self.num_envs = int(learners[0].num_envs)
        self.mode = learners[0].autoreset_mode
        self._generators = [learner.explore_rng for learner in learners]
        self._counts = [int(learner.action_space.n) for learner in learners]
        self.cartpoles = vector_cartpoles([learner.env for learner in learners])
        """All K x n sub-envs as one compiled CartPole computation, or None (one by one)."""
        self.subenvs: list[Any] = (
            [sub for learner in learners for sub in learner.env.envs]
            if self.cartpoles is not None
            else []
        )
        self._now: np.ndarray | None = None  # (K, n, D): where each sub-env stands
        self._returns = np.stack([learner.progress.episode_returns for learner in learners])
        self._lengths = np.stack([learner.progress.episode_lengths for learner in learners])
        if all(learner.progress.observations is not None for learner in learners):
            self._now = np.stack([learner.progress.observations for learner in learners])
            if self.cartpoles is not None:
                for index in range(len(self.subenvs)):
                    self.cartpoles.started(index)

    def observations(self) -> np.ndarray:
        """(K, n, D): each sub-env's current observation, resetting the vector envs not begun."""
        if self._now is None:
            for k, learner in enumerate(self.learners):
                if learner.progress.observations is None:
                    begin_vector(learner)
                    self._returns[k] = 0.0
                    self._lengths[k] = 0
            self._now = np.stack([learner.progress.observations for learner in self.learners])
            if self.cartpoles is not None:
                for index in range(len(self.subenvs)):
                    self.cartpoles.started(index)
        return self._now

    def actions(
        self, observations: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]], step: int
    ) -> np.ndarray:
        """(K, n): each seed's ``DQN.act_batch`` at ``step``, drawn from its own generator.

        ``layers`` are the K seeds' stacked (W, b), as :func:`greedy_actions` takes them.
        """
        first, generators, counts = self.learners[0], self._generators, self._counts
        actions = np.zeros((len(generators), self.num_envs), dtype=np.int64)
        if step < first.config.learning_starts:
            for k, rng in enumerate(generators):
                actions[k] = [rng.integers(counts[k]) for _ in range(self.num_envs)]
            return actions
        epsilon = first.exploration(step)
        explore = np.stack([rng.random(self.num_envs) < epsilon for rng in generators])
        for k, row in zip(*np.nonzero(explore), strict=True):  # seed by seed, in row order
            actions[k, row] = generators[k].integers(counts[k])
        if not explore.all():
            greedy = greedy_actions(layers, observations, ~explore)
            actions[~explore] = greedy[~explore]
        return actions

    def step(
        self, actions: np.ndarray, after: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step every sub-env after ``after`` steps: s' (K, n, D), rewards, terminated, ended.

        s' is the true last observation where an episode ended; the sub-envs' new episodes
        begin (:meth:`observations` then gives their first observations).
        """
        if self.cartpoles is not None:
            return self._step_cartpoles(actions)
        steps, resetting = [], np.zeros(self.num_envs, bool)  # no reset steps in these modes
        for k, learner in enumerate(self.learners):
            step = step_vector_env(learner.env, self.mode, resetting, actions[k])
            bad = np.flatnonzero(~np.isfinite(step.rewards))
            if bad.size:
                raise ValueError(
                    f"reward {float(step.rewards[bad[0]])!r} of seed {learner.seed}'s sub-env "
                    f"{int(bad[0])} after step {after} is not finite"
                )
            steps.append(step)
        self._now = np.stack([step.observations for step in steps])
        return (
            np.stack([step.next_observations for step in steps]),
            np.stack([step.rewards for step in steps]),
            np.stack([step.terminated for step in steps]),
            np.stack([step.ended for step in steps]),
        )

    def _step_cartpoles(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        assert self.cartpoles is not None
        count, n = len(self.learners), self.num_envs
        observations, rewards, terminated, truncated = self.cartpoles.step(actions.reshape(-1))
        ended = terminated | truncated
        now = observations
        if ended.any():
            now = observations.copy()
            for index in np.flatnonzero(ended).tolist():
                now[index], _ = self.subenvs[index].reset()  # as SyncVectorEnv.step resets it
                self.cartpoles.started(index)
        self._now = now.reshape(count, n, -1)
        return (
            observations.reshape(count, n, -1),
            rewards.reshape(count, n),
            terminated.reshape(count, n),
            ended.reshape(count, n),
        )

    def book(self, rewards: np.ndarray, ended: np.ndarray) -> None:
        """Add a vector step's rewards; each ended episode to its learner, in sub-env order."""
        self._returns += rewards
        self._lengths += 1
        if ended.any():
            for k, i in zip(*np.nonzero(ended), strict=True):
                progress = self.learners[k].progress
                progress.returns.append(float(self._returns[k, i]))
                progress.lengths.append(int(self._lengths[k, i]))
            self._returns[ended] = 0.0
            self._lengths[ended] = 0

    def write_back(self) -> None:
        """Leave each learner's progress and sub-envs as its own loop would have left them."""
        if self.cartpoles is not None:
            self.cartpoles.write_back()
        if self._now is None:
            return
        for k, learner in enumerate(self.learners):
            progress = learner.progress
            progress.observations = self._now[k].copy()
            progress.resetting[:] = False
            progress.episode_returns[:] = self._returns[k]
            progress.episode_lengths[:] = self._lengths[k]


def greedy_actions(
    layers: list[tuple[np.ndarray, np.ndarray]], observations: np.ndarray, greedy: np.ndarray
) -> np.ndarray:
    """Arg max_a Q(s, a) of every seed's ``greedy`` rows, with the products ``DQN`` acts with.

    ``layers`` are the K seeds' (W (K, out, in), b (K, 1, out)); ``observations`` (K, n, D);
    ``greedy`` (K, n) bool. Returns (K, n) (0 where not greedy). Seed k's m greedy rows get
    what ``DQN.act_batch`` computes for them: for one row ``W @ x + b`` (``predict``), for
    more ``X @ W^T + b`` (``_greedy_actions``), whose floats depend on m (BLAS picks its
    kernels by shape). So seeds with as many greedy rows go through one stacked product,
    which is that product slice by slice.
    """
    count, n = greedy.shape
    actions = np.zeros((count, n), dtype=np.int64)
    sizes = greedy.sum(axis=1)
    for size in np.unique(sizes[sizes > 0]).tolist():
        group = np.flatnonzero(sizes == size)
        if size == n and n > 1:  # all rows greedy: every seed's product, no copied weights
            q = _stacked_q(layers, observations.reshape(count, n, -1))[group]
        elif group.size == count:
            q = _stacked_q(layers, observations[greedy].reshape(count, size, -1))
        else:
            x = observations[group][greedy[group]].reshape(group.size, size, -1)
            q = _stacked_q([(w[group], b[group]) for w, b in layers], x)
        chosen = actions[group]
        chosen[greedy[group]] = np.argmax(q, axis=2).reshape(-1)
        actions[group] = chosen
    return actions


def _stacked_q(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """Q of (G, m, D) rows through G seeds' layers (W (G, out, in), b (G, 1, out)): (G, m, A).

    One row: ``W @ x + b`` slice by slice (a matrix-vector product); more: ``X @ W^T + b``.
    """
    rows, last = x.shape[1], len(layers) - 1
    for index, (weight, bias) in enumerate(layers):
        if rows == 1:  # (G, out, in) @ (G, in, 1)
            x = np.matmul(weight, x.reshape(len(x), -1, 1)) + bias.transpose(0, 2, 1)
        else:
            x = np.matmul(x, weight.transpose(0, 2, 1)) + bias
        if index < last:
            x = np.maximum(x, 0.0)
    return x.reshape(len(x), rows, -1)
