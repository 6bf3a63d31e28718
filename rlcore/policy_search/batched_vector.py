"""K seeds of REINFORCE on vector envs, stepped together as each would step alone.

:class:`~rlcore.policy_search.BatchedReinforce` of learners on vector envs (one vector env
of n sub-envs per seed) runs :func:`learn_vector_seeds`: every seed takes the vector steps
:func:`~rlcore.policy_search.loop.run_vector_episodes` takes for it alone (its own
``update_batch``, its own stopping rule and callback points), in lockstep with the others.
What is shared: the K seeds' action distributions of a step, one stacked product given by
the batch (:func:`batch_actions` draws from them what each ``act_batch`` draws), and the env
stepping: the K x n cart-poles of SAME_STEP
SyncVectorEnvs of ``gym.make("CartPole-v1")`` (what :func:`rlcore.envs.make_registered_vector`
makes) are stepped as one compiled computation (:func:`rlcore.envs.cartpoles.vector_cartpoles`),
each ended sub-env reset with its own ``reset()`` as ``SyncVectorEnv.step`` resets it; other
vector envs are stepped one by one through :func:`rlcore.envs.vector.step_vector_env`. So
each seed is its run alone, bit for bit; the vector env's buffers of its last ``step`` are
not rewritten (its sub-envs are left as its steps leave them, and the learner's
``progress`` holds where each stands).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

from rlcore.budget import Budget
from rlcore.envs.cartpoles import CartPoles, vector_cartpoles
from rlcore.envs.vector import step_vector_env
from rlcore.policy_search.loop import VectorRun, begin_vector

__all__ = ["batch_actions", "learn_vector_seeds"]


def learn_vector_seeds(
    learners: list[Any],
    total_steps: int,
    callback: Callable[[Any], bool | None] | None,
    show_progress: bool,
    probabilities: Callable[[list[int], np.ndarray], np.ndarray] | None = None,
) -> None:
    """Each learner's ``run_vector_episodes(learner, Budget(total_steps), callback)``, together.

    Each seed's goals, stopping rule and callback points are its own
    :class:`~rlcore.policy_search.loop.VectorRun`, as in its run alone.

    ``probabilities(rows, observations)`` gives the seeds ``rows``' action distributions
    (G, n, A) of their observations (G, n, O), each slice the floats of that seed's
    ``act_batch``: with it, a vector step's actions of seeds on n > 1 sub-envs none of which
    is resetting are drawn as :func:`batch_actions` draws them, not seed by seed.
    """
    runs = [VectorRun(learner, Budget.of(total_steps, None), callback) for learner in learners]
    stepper = _Stepper(learners)
    with tqdm(total=total_steps * len(learners), unit="step", disable=not show_progress) as bar:
        try:
            while rows := [k for k, run in enumerate(runs) if run.going_on()]:
                begun = [stepper.begin(k) for k in rows]
                actions = _actions(learners, rows, begun, stepper.num_envs, probabilities)
                steps = stepper.step(rows, [learners[k].env_actions(a) for k, a in
                                            zip(rows, actions, strict=True)])  # fmt: skip
                for k, (observations, _), taken, step in zip(rows, begun, actions, steps,
                                                              strict=True):  # fmt: skip
                    progress = learners[k].progress
                    old_steps, old_episodes = progress.steps, progress.episodes
                    learners[k].update_batch(observations, taken, step.rewards, step.ended,
                                             step.terminated, step.stepped)  # fmt: skip
                    progress.observations, progress.resetting = step.observations, step.resetting
                    bar.update(progress.steps - old_steps)
                    runs[k].stepped(old_steps, old_episodes)
        finally:
            stepper.write_back()
    for run in runs:
        run.finish()


def _actions(
    learners: list[Any],
    rows: list[int],
    begun: list[tuple[np.ndarray, np.ndarray]],
    num_envs: int,
    probabilities: Callable[[list[int], np.ndarray], np.ndarray] | None,
) -> list[np.ndarray]:
    """The actions of seeds ``rows`` at this vector step, each as its ``act_batch`` gives them."""
    if probabilities is not None and num_envs > 1 and not any(r.any() for _, r in begun):
        stacked = np.stack([observations for observations, _ in begun])
        return batch_actions([learners[k] for k in rows], probabilities(rows, stacked))
    return [learners[k].act_batch(observations, ~resetting)
            for k, (observations, resetting) in zip(rows, begun, strict=True)]  # fmt: skip


def batch_actions(learners: list[Any], probabilities: np.ndarray) -> list[np.ndarray]:
    """Each learner's ``act_batch`` of all its n rows, from their distributions (G, n, A).

    Seed by seed, n uniforms of its ``action_rng`` scaled by each row's total invert the
    row's cumulative distribution (the count of its entries at or below the draw is
    ``searchsorted(..., side="right")``), as ``Reinforce.act_batch`` draws them.
    """
    cumulative = np.cumsum(probabilities, axis=2)
    uniforms = np.stack([learner.action_rng.random(probabilities.shape[1]) for learner in learners])
    draws = uniforms * cumulative[:, :, -1]
    chosen = (cumulative <= draws[:, :, None]).sum(axis=2)
    return list(np.minimum(chosen, probabilities.shape[2] - 1).astype(np.int64))


class _Stepped:
    """The part of :class:`rlcore.envs.vector.VectorTransitions` the loop reads."""

    def __init__(self, rewards: np.ndarray, ended: np.ndarray, terminated: np.ndarray,
                 observations: np.ndarray) -> None:  # fmt: skip
        self.rewards, self.ended, self.terminated = rewards, ended, terminated
        self.stepped = np.ones(ended.size, dtype=bool)  # SAME_STEP: every sub-env steps
        self.observations = observations
        self.resetting = np.zeros(ended.size, dtype=bool)


class _Stepper:
    """The K vector envs: one compiled CartPole computation where it can be, else one by one."""

    def __init__(self, learners: list[Any]) -> None:
        self.learners = learners
        self.num_envs = int(learners[0].num_envs)
        self.cartpoles: CartPoles | None = vector_cartpoles([lr.env for lr in learners])
        self.subenvs = (
            [sub for lr in learners for sub in lr.env.envs] if self.cartpoles is not None else []
        )
        if self.cartpoles is not None:
            for k, learner in enumerate(learners):
                if learner.progress.observations is not None:  # episodes in progress
                    self._started(k)

    def _started(self, k: int) -> None:
        assert self.cartpoles is not None
        for index in range(k * self.num_envs, (k + 1) * self.num_envs):
            self.cartpoles.started(index)

    def begin(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Seed k's observations and resetting flags, resetting its vector env if not begun."""
        progress = self.learners[k].progress
        if progress.observations is None or progress.resetting is None:
            begin_vector(self.learners[k])
            if self.cartpoles is not None:
                self._started(k)
        return progress.observations, progress.resetting

    def step(self, rows: list[int], actions: list[np.ndarray]) -> list[Any]:
        """One vector step of each seed in ``rows`` (with its env actions)."""
        if self.cartpoles is None:
            return [step_vector_env(self.learners[k].env, self.learners[k].autoreset_mode,
                                    self.learners[k].progress.resetting, taken)
                    for k, taken in zip(rows, actions, strict=True)]  # fmt: skip
        n = self.num_envs
        indices = np.concatenate([np.arange(k * n, (k + 1) * n) for k in rows])
        observations, rewards, terminated, truncated = self.cartpoles.step(
            np.concatenate(actions), indices
        )
        ended = terminated | truncated
        for j in np.flatnonzero(ended).tolist():
            index = int(indices[j])
            observations[j], _ = self.subenvs[index].reset()  # as SyncVectorEnv.step resets
            self.cartpoles.started(index)
        return [
            _Stepped(rewards[i * n:(i + 1) * n], ended[i * n:(i + 1) * n],
                     terminated[i * n:(i + 1) * n], observations[i * n:(i + 1) * n].copy())
            for i in range(len(rows))
        ]  # fmt: skip

    def write_back(self) -> None:
        """Leave every sub-env as its own ``step`` calls would have left it."""
        if self.cartpoles is not None:
            self.cartpoles.write_back()

