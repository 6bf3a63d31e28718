"""The K seeds of a :class:`~rlcore.deep.BatchedDQN` on vector envs: acting, stepping, booking.

Each seed learns from its own Gymnasium vector env of n sub-envs, as ``DQN(vector_env,
seed=s)`` learns (docs/deep.md, "Vectorized environments"). For the K seeds to step in
lockstep every sub-env must make a transition at every vector step, so the envs must reset
ended sub-envs within the step (``AutoresetMode.SAME_STEP``) or leave it to the loop
(``DISABLED``); with NEXT_STEP (Gymnasium's default) a sub-env's reset step is no transition,
and the seeds' step counts (and with them their schedules) would part.

:class:`VectorSeeds` does for the K seeds what :func:`rlcore.deep.loop.run_vector_loop` and
``DQN.act_batch`` do for one: each seed's epsilon-greedy actions drawn from its own generator
in the same order, its greedy actions by the same NumPy products, its vector env stepped and
sorted out by :func:`rlcore.envs.vector.step_vector_env`, its finished episodes booked in its
own ``progress``. A ``SyncVectorEnv`` of ``gym.make("CartPole-v1")`` sub-envs in SAME_STEP
mode (what ``BatchedDQN(..., num_envs=n)`` makes) is stepped as one compiled computation over
all K x n cart-poles (:class:`rlcore.envs.cartpoles.CartPoles`), each sub-env reset with its
own ``reset()`` as ``SyncVectorEnv.step`` resets it; the vector env's buffers of its last step
(``env.step``'s return values) are not rewritten, its sub-envs are left as its steps leave them.

Shapes: K seeds, n sub-envs, D the observation size.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from rlcore.deep.loop import begin_vector
from rlcore.envs.cartpoles import CartPoles, cartpoles_refusal
from rlcore.envs.vector import step_vector_env

__all__ = ["LOCKSTEP_MODES", "VectorSeeds", "lockstep_refusal"]

#: Autoreset modes in which every sub-env makes a transition at every vector step.
LOCKSTEP_MODES = (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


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


def _compiled_cartpoles(envs: list[Any]) -> CartPoles | None:
    """One :class:`CartPoles` over all sub-envs if each env is a SAME_STEP SyncVectorEnv of them."""
    subenvs = []
    for env in envs:
        if type(env) is not gym.vector.SyncVectorEnv:
            return None
        if AutoresetMode(env.metadata["autoreset_mode"]) != AutoresetMode.SAME_STEP:
            return None
        subenvs.extend(env.envs)
    if any(cartpoles_refusal(sub) is not None for sub in subenvs):
        return None
    return CartPoles(subenvs)


class VectorSeeds:
    """The vector envs of K lockstep DQN learners, stepped and booked as each learner would."""

    def __init__(self, learners: list[Any]) -> None:
        self.learners = learners
        self.num_envs = int(learners[0].num_envs)
        self.mode = learners[0].autoreset_mode
        self.cartpoles = _compiled_cartpoles([learner.env for learner in learners])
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
        first = self.learners[0]
        generators = [learner.explore_rng for learner in self.learners]
        counts = [int(learner.action_space.n) for learner in self.learners]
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

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step every sub-env; (s' (K, n, D), rewards (K, n), terminated (K, n), ended (K, n)).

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
                    f"{int(bad[0])} after step {learner.num_timesteps} is not finite"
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
    last = len(layers) - 1
    for size in np.unique(sizes[sizes > 0]).tolist():
        group = np.flatnonzero(sizes == size)
        whole = group.size == count
        x = observations[group][greedy[group]].reshape(group.size, size, -1)
        for index, (weight, bias) in enumerate(layers):
            w, b = (weight, bias) if whole else (weight[group], bias[group])
            if size == 1:  # (G, out, in) @ (G, in, 1): W @ x slice by slice
                x = np.matmul(w, x.reshape(group.size, -1, 1)) + b.transpose(0, 2, 1)
            else:
                x = np.matmul(x, w.transpose(0, 2, 1)) + b
            if index < last:
                x = np.maximum(x, 0.0)
        chosen = actions[group]
        chosen[greedy[group]] = np.argmax(x.reshape(group.size, size, -1), axis=2).reshape(-1)
        actions[group] = chosen
    return actions
