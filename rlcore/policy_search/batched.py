"""Many seeds of REINFORCE in one process: K independent runs stepped together.

:class:`BatchedReinforce` keeps K ordinary :class:`~rlcore.policy_search.Reinforce` learners
with MLP softmax policies and steps their envs in lockstep: the K policies' weights live in
stacked arrays (K, out, in), so the K action distributions of a step are one batched NumPy
product; each seed samples its action with its own generator (one uniform, inverted as
:func:`~rlcore.policy_search.policies.sample_categorical` inverts it); CartPole envs are
stepped as one array computation (:class:`rlcore.envs.cartpoles.CartPoles`), other envs one
by one. When a seed's episode ends, that seed learns from it exactly as alone (its own
``update``), before its next episode starts.

Each seed is the run ``Reinforce(env, seed=s).learn(n)`` gives, bit for bit (a row of the
batched product is the single product's floats; tests/policy_search/test_batched_reinforce.py checks
policies, optimizer, learning curves and envs): same seed, same result, whatever its
batch-mates. A seed's learner is an ordinary Reinforce at every moment (it can be saved,
loaded and trained on alone), and :meth:`BatchedReinforce.from_learners` batches loaded
learners again.

Seeds on vector envs (``num_envs=n``, or learners on vector envs) are stepped by
:mod:`rlcore.policy_search.batched_vector`, each as ``Reinforce(vector_env, seed=s)`` steps.

Budgets are per seed, as ``Reinforce.learn`` counts them: each seed runs whole episodes
until the first episode end at or after ``total_steps`` more of its steps, so seeds finish
at different lockstep steps. ``callback(learner)`` is called for each seed with that seed's
learner, at the points ``Reinforce.learn`` would call it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from tqdm import tqdm

from rlcore.budget import CallbackPoints
from rlcore.envs.cartpoles import CartPoles, cartpoles_refusal
from rlcore.envs.registration import seed_env_factory
from rlcore.policy_search.batched_vector import learn_vector_seeds
from rlcore.policy_search.config import ReinforceConfig
from rlcore.policy_search.policies import softmax
from rlcore.policy_search.reinforce import Episode, Reinforce
from rlcore.validation import check_integer

__all__ = ["BatchedReinforce", "reinforce_batch_refusal"]


def reinforce_batch_refusal(learner: Any) -> str | None:
    """Why ``learner`` cannot be a seed of a :class:`BatchedReinforce` (None: it can)."""
    from rlcore.policy_search.mlp import MLPSoftmaxPolicy

    if not isinstance(learner, Reinforce):
        return f"{type(learner).__name__} is not Reinforce"
    if not isinstance(learner.policy, MLPSoftmaxPolicy):
        return f"policy {type(learner.policy).__name__} (only the MLP softmax is batched)"
    return None


class BatchedReinforce:
    """K seeds of :class:`~rlcore.policy_search.Reinforce` (MLP softmax) trained together.

    Args:
        make_env: a registered env id, or a function returning a fresh env (one per seed),
            a gymnasium env or a vector env.
        seeds: the K seeds.
        num_envs: with an env id, each seed learns from its own vector env of ``num_envs``
            sub-envs (:func:`rlcore.envs.make_registered_vector`), as
            ``Reinforce(vector_env, seed=s)`` learns from it.
        config: a :class:`~rlcore.policy_search.ReinforceConfig` shared by all (None: its
            defaults); ``settings`` override its fields.

    >>> batch = BatchedReinforce("CartPole-v1", [0, 1]).learn(300)
    >>> [learner.num_timesteps >= 300 for learner in batch.learners]
    [True, True]

    """

    def __init__(
        self,
        make_env: str | Callable[[], gym.Env[Any, Any]],
        seeds: Iterable[int],
        *,
        num_envs: int | None = None,
        config: ReinforceConfig | None = None,
        **settings: Any,
    ) -> None:
        factory = seed_env_factory(make_env, num_envs)
        self._adopt([Reinforce(factory(), seed=s, config=config, **settings) for s in seeds])

    @classmethod
    def from_learners(cls, learners: Sequence[Reinforce]) -> BatchedReinforce:
        """Batch existing learners (e.g. loaded ones) where each stands (between episodes)."""
        batch = cls.__new__(cls)
        batch._adopt(list(learners))  # noqa: SLF001 - its own class's set-up
        return batch

    def _adopt(self, learners: list[Reinforce]) -> None:
        if not learners:
            raise ValueError("a batch needs at least one learner; got none")
        for index, learner in enumerate(learners):
            reason = reinforce_batch_refusal(learner)
            if reason is not None:
                raise ValueError(f"BatchedReinforce cannot batch learner {index}: {reason}")
        shapes = [array.shape for array in learners[0].policy.layers]
        for index, learner in enumerate(learners):
            if [array.shape for array in learner.policy.layers] != shapes:
                raise ValueError(f"learner {index}'s policy has other layer sizes than learner 0's")
        if len({id(learner.env.unwrapped) for learner in learners}) < len(learners):
            raise ValueError("every learner of a batch needs its own env; two share one")
        sizes = {learner.num_envs if learner.vector else None for learner in learners}
        if len(sizes) > 1:
            raise ValueError("a batch's learners all learn from one env, or all from vector envs "
                             f"of as many sub-envs; got {sorted(sizes, key=str)}")
        self.vector = learners[0].vector
        """Whether the seeds learn from vector envs (:mod:`rlcore.policy_search.batched_vector`)."""
        self.learners: list[Reinforce] = learners
        """The K seeds: ordinary Reinforce learners, always up to date."""
        # The K policies' weights, stacked: (K, out, in) and (K, out, 1); each policy keeps
        # its own weights in its slice, so its updates write the stack.
        self.layers = [
            np.stack([learner.policy.layers[i] for learner in learners])
            for i in range(len(shapes))
        ]
        for k, learner in enumerate(learners):
            learner.policy.keep_weights_in([layer[k] for layer in self.layers])
        self._weights = self.layers[0::2]
        self._biases = [bias[:, :, None] for bias in self.layers[1::2]]
        envs = [learner.env for learner in learners]
        self.cartpoles = (
            CartPoles(envs)
            if not self.vector and all(cartpoles_refusal(env) is None for env in envs)
            else None
        )

    @property
    def seeds(self) -> list[int]:
        """The K seeds, in order."""
        return [learner.seed for learner in self.learners]

    def probabilities(self, observations: np.ndarray) -> np.ndarray:
        """P(. | s_k; theta_k) of every seed: (K, O) -> (K, A), as each policy computes it."""
        hidden = np.asarray(observations, dtype=np.float64).reshape(len(self.learners), -1, 1)
        last = len(self._weights) - 1
        for index, (weight, bias) in enumerate(zip(self._weights, self._biases, strict=True)):
            hidden = np.matmul(weight, hidden) + bias
            if index < last:
                hidden = np.tanh(hidden)
        return softmax(hidden[:, :, 0])

    def vector_probabilities(self, rows: list[int], observations: np.ndarray) -> np.ndarray:
        """P(. | s; theta_k) of seeds ``rows``' sub-envs: (G, n, O) -> (G, n, A).

        Slice g is what ``Reinforce.act_batch`` computes for seed ``rows[g]``'s n rows
        (``X @ W^T + b``, tanh between layers; a slice of the stacked product is that
        product's floats).
        """
        every = len(rows) == len(self.learners)
        hidden = np.asarray(observations, dtype=np.float64)
        hidden = hidden.reshape(len(rows), observations.shape[1], -1)
        last = len(self._weights) - 1
        for index, (weight, bias) in enumerate(zip(self._weights, self.layers[1::2], strict=True)):
            if not every:
                weight, bias = weight[rows], bias[rows]
            hidden = np.matmul(hidden, weight.transpose(0, 2, 1)) + bias[:, None, :]
            if index < last:
                hidden = np.tanh(hidden)
        return softmax(hidden)

    def _sample(
        self, observations: np.ndarray, rows: np.ndarray, generators: list[np.random.Generator]
    ) -> np.ndarray:
        """Each stepping seed's action from its own generator, as ``policy.sample`` draws it."""
        probabilities = self.probabilities(observations)
        if rows.size < len(generators):
            probabilities = probabilities[rows]
        cumulative = np.cumsum(probabilities, axis=1)
        uniforms = np.array([generators[k].random() for k in rows.tolist()])
        # searchsorted(cumulative, u * total, side="right") of each row
        index = (cumulative <= (uniforms * cumulative[:, -1])[:, None]).sum(axis=1)
        return np.minimum(index, probabilities.shape[1] - 1)

    def learn(
        self,
        total_steps: int,
        *,
        callback: Callable[[Any], bool | None] | None = None,
        progress: bool = False,
    ) -> BatchedReinforce:
        """Run every seed as ``Reinforce.learn(total_steps)`` runs it alone.

        ``callback(learner)`` is called with each seed's learner before its first episode and
        at the ends of its episodes in which one of the callback's points was reached;
        returning False stops that seed.
        """
        check_integer(total_steps, "total_steps", minimum=0)
        if self.vector:
            learn_vector_seeds(self.learners, total_steps, callback, progress,
                               self.vector_probabilities)  # fmt: skip
            return self
        learners, poles = self.learners, self.cartpoles
        count = len(learners)
        goals = [lr.progress.steps - lr.progress.overshoot + total_steps for lr in learners]
        points = None if callback is None else CallbackPoints(callback)
        active = np.array([not (callback is not None and callback(lr) is False)
                           for lr in learners])  # fmt: skip
        episodes = _Episodes(count, learners[0].env.observation_space)
        in_episode = np.zeros(count, dtype=bool)
        generators = [learner.action_rng for learner in learners]  # re-read after callbacks
        bar = tqdm(total=total_steps * count, unit="step", disable=not progress)
        try:
            while True:
                starting = active & ~in_episode
                for k in np.flatnonzero(starting) if starting.any() else ():
                    learner = learners[k]
                    if learner.progress.steps >= goals[k]:
                        active[k] = False
                        continue
                    episodes.start(int(k), learner.reset_env())
                    in_episode[k] = True
                    if poles is not None:
                        poles.started(int(k))
                rows = np.flatnonzero(active)
                if rows.size == 0:
                    break
                actions = self._sample(episodes.current, rows, generators)
                observations: Any
                if poles is not None:
                    observations, rewards, terminated, truncated = poles.step(actions, rows)
                else:
                    observations, rewards, terminated, truncated = _step_each(
                        [learners[k].env for k in rows], actions
                    )
                ended = terminated | truncated
                episodes.record(rows, actions, rewards, observations, ~ended)
                for k in rows[ended]:
                    learner = learners[k]
                    before = learner.progress.steps
                    learner.learn_episode(episodes.finish(k))
                    in_episode[k] = False
                    done = learner.progress
                    bar.update(done.steps - before)
                    if (
                        points is not None
                        and (points.crossed(before, done.steps) or points.at_episode(done.episodes))
                        and callback(learner) is False  # type: ignore[misc]
                    ):
                        active[k] = False
                    generators[k] = learner.action_rng
        finally:
            bar.close()
            if poles is not None:
                poles.write_back()
        for learner, goal in zip(learners, goals, strict=True):
            learner.progress.overshoot = max(0, learner.progress.steps - goal)
        return self

    def __repr__(self) -> str:
        return f"BatchedReinforce(seeds={self.seeds})"


def _step_each(
    envs: list[Any], actions: np.ndarray
) -> tuple[list[Any], np.ndarray, np.ndarray, np.ndarray]:
    """``env.step`` of each env (those :class:`CartPoles` cannot step)."""
    observations, rewards = [], np.zeros(len(envs))
    terminated, truncated = np.zeros(len(envs), bool), np.zeros(len(envs), bool)
    for j, (env, action) in enumerate(zip(envs, actions, strict=True)):
        observation, reward, terminated[j], truncated[j], _ = env.step(int(action))
        observations.append(observation)
        rewards[j] = float(reward)
    return observations, rewards, terminated, truncated


class _Episodes:
    """The K seeds' episodes in progress, in arrays that grow as episodes get longer.

    Row k holds seed k's observations (as the env gives them), actions and rewards so far;
    ``current`` (K, O) float64 is what each seed acts on next.
    """

    def __init__(self, count: int, space: Any) -> None:
        shape = tuple(int(n) for n in space.shape)
        dtype = np.dtype(space.dtype) if space.dtype is not None else np.dtype(np.float64)
        self.observations = np.zeros((count, 64, *shape), dtype=dtype)
        self.actions = np.zeros((count, 64), dtype=np.int64)
        self.rewards = np.zeros((count, 64))
        self.lengths = np.zeros(count, dtype=np.int64)
        self.current = np.zeros((count, int(np.prod(shape))))

    def start(self, k: int, observation: Any) -> None:
        self.lengths[k] = 0
        self.observations[k, 0] = observation
        self.current[k] = np.asarray(observation, dtype=np.float64).reshape(-1)

    def record(
        self,
        rows: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        observations: Any,
        going_on: np.ndarray,
    ) -> None:
        """Book one step of seeds ``rows``; the next observation of those going on."""
        steps = self.lengths[rows]
        if int(steps.max()) + 1 >= self.actions.shape[1]:
            self._grow()
        if isinstance(observations, np.ndarray):  # (n, *shape), from CartPoles
            count, length = self.observations.shape[:2]
            stored = self.observations.reshape(count, length, -1)  # a view: ours, contiguous
            _book(rows, np.asarray(actions, np.int64), np.asarray(rewards, np.float64),
                  observations.reshape(rows.size, -1), going_on, self.lengths, self.actions,
                  self.rewards, stored, self.current)  # fmt: skip
            return
        self.actions[rows, steps] = actions
        self.rewards[rows, steps] = rewards
        self.lengths[rows] = steps + 1
        for j in np.flatnonzero(going_on):
            self.observations[rows[j], steps[j] + 1] = observations[j]
            self.current[rows[j]] = np.asarray(observations[j], np.float64).reshape(-1)

    def _grow(self) -> None:
        for name in ("observations", "actions", "rewards"):
            array = getattr(self, name)
            grown = np.zeros((array.shape[0], 2 * array.shape[1], *array.shape[2:]), array.dtype)
            grown[:, : array.shape[1]] = array
            setattr(self, name, grown)

    def finish(self, k: int) -> Episode:
        """Seed k's finished episode, as Reinforce.update would have built it."""
        length = int(self.lengths[k])
        return Episode(
            list(self.observations[k, :length].copy()),
            self.actions[k, :length].tolist(),
            self.rewards[k, :length].copy(),
        )


@numba.njit(cache=True, nogil=True)
def _book(
    rows: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    observations: np.ndarray,
    going_on: np.ndarray,
    lengths: np.ndarray,
    action_rows: np.ndarray,
    reward_rows: np.ndarray,
    observation_rows: np.ndarray,
    current: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:meth:`_Episodes.record` of an array of observations (n, O), in one pass (copies)."""
    for j in range(rows.size):
        k, step = rows[j], lengths[rows[j]]
        action_rows[k, step] = actions[j]
        reward_rows[k, step] = rewards[j]
        lengths[k] = step + 1
        if going_on[j]:
            for d in range(observations.shape[1]):
                observation_rows[k, step + 1, d] = observations[j, d]
                current[k, d] = observations[j, d]
