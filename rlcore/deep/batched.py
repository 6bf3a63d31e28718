"""Many seeds of DQN in one process: K independent runs stepped together (:class:`BatchedDQN`).

On a CPU a small network's gradient step is nearly all overhead (a 128x128 MLP on a batch
of 64 is microseconds of arithmetic inside a millisecond step), so K seeds trained one after
another cost K times one seed. :class:`BatchedDQN` keeps K ordinary :class:`~rlcore.deep.DQN`
learners (each with its own network initialisation, env, replay window, exploration and
replay generators) and steps them in lockstep: the K Q-networks as stacked parameters,
weights (K, out, in), evaluated with batched matrix products and a backward pass written
out in kept buffers (:mod:`rlcore.deep.stacked`); one Adam over the stacked parameters
(Adam is elementwise, so it is K independent Adams); the gradient clipped per seed; the K
greedy actions of a step in one batched NumPy product; K CartPole envs stepped as one
compiled computation, other envs one by one (:mod:`rlcore.deep.batched_envs`).

Each seed is a real independent run, and the same run as ``DQN(env, seed=s).learn(n)``: a
slice of a batched product is, float for float, the product of one network (forward and
backward; the few shapes where torch's bmm is not mm run seed by seed); a parameter whose
per-seed size is not a whole number of 16-float blocks is kept as K tensors, so that
torch's vectorized kernels (fused Adam, lerp) treat each seed's numbers exactly as they
treat one network's; reductions run per seed in the single learner's order; every
generator is consumed as the single learner consumes it; and each env is stepped exactly
as :func:`rlcore.deep.loop.run_loop` steps it. So seed k of a batch
is bit-identical to seed k run alone: weights, optimizer state, replay window, learning
curve and the env left behind (tests/deep/test_batched_dqn.py compares saved files). The
envs are not one Gymnasium vector env: its numpy-vectorized CartPole draws every sub-env's
resets from one generator (a seed's episodes would depend on its batch-mates), and an
autoresetting vector env resets inside ``step``, before the env generator's state can be
noted for an exact checkpoint.

``learners`` hands back the K seeds as ordinary DQN learners, brought up to date (weights,
target, optimizer state, replay rows, counters): each can be saved, loaded and trained
further on its own, and :meth:`BatchedDQN.from_learners` batches saved or loaded learners
again, so a batch resumes exactly.

What it batches: the ``shared`` layout on a Box observation space with Discrete actions (the
DQN of Mnih et al., and CartPole's), uniform replay, a step budget. Anything else is refused
with the reason, and runs seed by seed. Each seed may instead learn from its own vector env
(``num_envs=n``; SAME_STEP or DISABLED autoresets), as ``DQN`` learns from one:
:mod:`rlcore.deep.batched_envs`.

Shapes: K seeds, B a batch, D the observation size, A the number of actions; the stacked
weights (K, out, in), biases (K, 1, out), replay storage (K, capacity, ...).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from rlcore.budget import Budget, CallbackPoints
from rlcore.deep.adam import KeptAdam
from rlcore.deep.batched_envs import SingleSeeds, VectorSeeds, lockstep_refusal, vector_env
from rlcore.deep.config import DQNConfig, batch_refusal, step_schedule, vector_schedule
from rlcore.deep.dqn import DQN
from rlcore.deep.heap import keep_freed_heap
from rlcore.deep.losses import mean_loss_and_gradient, td_targets
from rlcore.deep.networks import SharedQNetwork
from rlcore.deep.replay import DEFAULT_MEMORY_LIMIT, FIELDS
from rlcore.deep.stacked import StackedMLP
from rlcore.envs.registration import seed_env_factory
from rlcore.validation import check_integer

__all__ = ["BatchedDQN", "batch_refusal", "vector_env"]


#: Rows of a round's targets computed at once per seed: the products are row by row, so the
#: chunks give the floats of one pass, in activations that stay in the cache (K x 256 rows
#: x 128 floats is 2 MB).
_TARGET_ROWS = 256


def _envs(learner: DQN) -> str:
    return f"{learner.num_envs} envs of a vector env" if learner.vector else "1 env"


def _check_lockstep(learners: list[DQN]) -> None:
    """Raise, naming the learner, unless ``learners`` can step in lockstep as one batch."""
    if not learners:
        raise ValueError("a batch needs at least one learner; got none")
    first = learners[0]
    for index, learner in enumerate(learners):
        if not isinstance(learner, DQN):
            raise ValueError(f"learner {index} is {type(learner).__name__}, not a DQN")
        if (learner.vector, learner.num_envs) != (first.vector, first.num_envs):
            raise ValueError(
                f"learner {index} steps {_envs(learner)}, learner 0 {_envs(first)}"
            )
        for name in ("config", "num_timesteps", "num_gradient_steps", "num_vector_steps",
                     "round_start", "autoreset_mode"):  # fmt: skip
            if getattr(learner, name, None) != getattr(first, name, None):
                raise ValueError(
                    f"learner {index}'s {name} ({getattr(learner, name)!r}) differs from "
                    f"learner 0's ({getattr(first, name)!r}); a batch steps in lockstep"
                )
        for name in ("observation_space", "action_space"):
            if getattr(learner, name) != getattr(first, name):
                raise ValueError(f"learner {index}'s env has another {name}")
    if len({id(learner.env.unwrapped) for learner in learners}) < len(learners):
        raise ValueError("every learner of a batch needs its own env; two share one")
    reason = batch_refusal(first.config, first.observation_space, first.action_space)
    if reason is None and first.vector:
        reason = lockstep_refusal(learners)
    if reason is not None:
        raise ValueError(f"BatchedDQN cannot batch {reason}; run these seeds one by one")


class BatchedDQN:
    """K seeds of :class:`~rlcore.deep.DQN` trained together, each the run it is alone.

    Args:
        make_env: a registered env id, or a function returning a fresh env (one per seed): a
            ``gymnasium.Env``, or a vector env whose autoreset mode is SAME_STEP or DISABLED.
        seeds: the K seeds (each fixes its run, as ``DQN(seed=...)`` does).
        num_envs: with an env id, each seed learns from a vector env of this many sub-envs,
            ``gymnasium.make_vec(id, num_envs, vectorization_mode="sync", vector_kwargs=
            {"autoreset_mode": SAME_STEP})`` (:func:`vector_env`); None: one env per seed.
        config: a :class:`~rlcore.deep.config.DQNConfig` (None: its defaults), shared by all.
        memory_limit: bytes each seed's replay storage may take.
        **settings: DQNConfig fields overriding ``config``'s.

    >>> batch = BatchedDQN("CartPole-v1", [0, 1], learning_starts=50, train_freq=16,
    ...                    gradient_steps=2, net_arch=(16,), buffer_size=500)
    >>> len(batch.learn(100).learners), batch.num_timesteps
    (2, 100)
    >>> BatchedDQN("CartPole-v1", [0, 1], num_envs=4, net_arch=(16,)).learn(100).num_timesteps
    100

    """

    def __init__(
        self,
        make_env: str | Callable[[], gym.Env[Any, Any]],
        seeds: Iterable[int],
        *,
        num_envs: int | None = None,
        config: DQNConfig | None = None,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
        **settings: Any,
    ) -> None:
        factory = seed_env_factory(make_env, num_envs)
        learners = [
            DQN(factory(), seed=seed, config=config, memory_limit=memory_limit, **settings)
            for seed in seeds
        ]
        self._adopt(learners)

    @classmethod
    def from_learners(cls, learners: Sequence[DQN]) -> BatchedDQN:
        """Batch existing learners (e.g. loaded ones) at the point where each stands.

        They must share the configuration, the spaces and their step and gradient-step
        counts, and each must have its own env.
        """
        batch = cls.__new__(cls)
        batch._adopt(list(learners))  # noqa: SLF001 - its own class's set-up
        return batch

    # -- construction ---------------------------------------------------------------------
    def _adopt(self, learners: list[DQN]) -> None:
        _check_lockstep(learners)
        keep_freed_heap()
        first = learners[0]
        self.learners_: list[DQN] = learners
        self.config: DQNConfig = first.config
        self.num_timesteps = first.num_timesteps
        self.num_gradient_steps = first.num_gradient_steps
        self.vector = first.vector
        """Whether each seed learns from a vector env (:mod:`rlcore.deep.batched_envs`)."""
        self._stack_networks(learners)
        self._stack_replay(learners)
        self.num_envs = first.num_envs
        self.num_vector_steps = first.num_vector_steps
        self.round_start = first.round_start
        self.envs: SingleSeeds | VectorSeeds = (
            VectorSeeds(learners) if self.vector else SingleSeeds(learners)
        )
        """The K seeds' envs (:mod:`rlcore.deep.batched_envs`)."""

    def _linear_layers(self, network: torch.nn.Module) -> list[torch.nn.Linear]:
        if not isinstance(network, SharedQNetwork):  # pragma: no cover - batch_refusal's job
            raise ValueError("only the shared layout is batched")
        return [layer for layer in network.body if isinstance(layer, torch.nn.Linear)]

    def _stacked(self, networks: list[torch.nn.Module], trained: bool) -> StackedMLP:
        return StackedMLP([self._linear_layers(network) for network in networks], trained)

    def _stack_networks(self, learners: list[DQN]) -> None:
        self.online = self._stacked([learner.q_network for learner in learners], trained=True)
        self.target = self._stacked([lr.target_network for lr in learners], trained=False)
        self.parameters = self.online.leaves
        group = learners[0].optimizer.param_groups[0]
        self.optimizer = torch.optim.Adam(self.parameters, lr=group["lr"], fused=True)
        self._adam = KeptAdam(self.optimizer)
        self.online.stack_adam_state(self.optimizer, [
            [learner.optimizer.state.get(p) for p in self._seed_parameters(learner)]
            for learner in learners
        ])  # fmt: skip
        self._refresh_numpy()
        self._synced_at = -1  # the first target update copies (a no-op when equal)

    def _refresh_numpy(self) -> None:
        """The acting loop's NumPy weights: (K, out, in) and (K, out, 1), views where stacked."""
        values = [slot.value().detach().contiguous().numpy() for slot in self.online.slots]
        self._numpy_layers = [
            (values[i], values[i + 1].transpose(0, 2, 1)) for i in range(0, len(values), 2)
        ]
        # (W (K, out, in), b (K, 1, out)): the seeds' greedy actions on their vector envs
        self._stacked_layers = [(values[i], values[i + 1]) for i in range(0, len(values), 2)]

    def _seed_parameters(self, learner: DQN) -> list[torch.Tensor]:
        """One learner's online parameters in the order of ``self.online``."""
        layers = self._linear_layers(learner.q_network)
        return [tensor for layer in layers for tensor in (layer.weight, layer.bias)]

    def _stack_replay(self, learners: list[DQN]) -> None:
        buffers = [learner.replay_buffer for learner in learners]
        first = buffers[0]
        for index, buffer in enumerate(buffers):
            if (buffer.size, buffer.position) != (first.size, first.position):
                raise ValueError(f"learner {index}'s replay window stands elsewhere")
        size = first.size
        self.storage: dict[str, np.ndarray] = {}
        for name in FIELDS:
            template = first.storage[name]
            stacked = np.zeros((len(buffers), *template.shape), dtype=template.dtype)
            for k, buffer in enumerate(buffers):
                stacked[k, :size] = buffer.storage[name][:size]
            self.storage[name] = stacked
        self._tensors = {name: torch.from_numpy(array) for name, array in self.storage.items()}

    # -- the K seeds as ordinary learners -------------------------------------------------
    @property
    def learners(self) -> list[DQN]:
        """The K seeds as ordinary DQN learners, brought up to date with the batch."""
        self.sync()
        return list(self.learners_)

    @property
    def seeds(self) -> list[int]:
        """The K seeds, in order."""
        return [learner.seed for learner in self.learners_]

    def sync(self) -> None:
        """Write the batch's state into its K learners (weights, Adam, replay, envs, counts)."""
        self.envs.write_back()
        with torch.no_grad():
            for k, learner in enumerate(self.learners_):
                self.online.write_seed(k, self._linear_layers(learner.q_network))
                self.target.write_seed(k, self._linear_layers(learner.target_network))
                self._sync_optimizer(k, learner)
                buffer = learner.replay_buffer
                for name in FIELDS:
                    buffer.storage[name][: buffer.size] = self.storage[name][k, : buffer.size]
                learner.num_timesteps = self.num_timesteps
                learner.num_gradient_steps = self.num_gradient_steps
                learner.num_vector_steps = self.num_vector_steps
                learner.round_start = self.round_start

    def _sync_optimizer(self, k: int, learner: DQN) -> None:
        lr = self.optimizer.param_groups[0]["lr"]
        for group in learner.optimizer.param_groups:
            group["lr"] = lr
        learner.optimizer.state.update(
            self.online.seed_adam_state(self.optimizer, k, self._seed_parameters(learner))
        )

    # -- acting ---------------------------------------------------------------------------
    def q_values(self, observations: np.ndarray) -> np.ndarray:
        """Q(s_k, .) of every seed's observation: (K, D) -> (K, A), float32, as DQN computes it."""
        x = np.asarray(observations, dtype=np.float32).reshape(len(self.learners_), -1, 1)
        last = len(self._numpy_layers) - 1
        for index, (weight, bias) in enumerate(self._numpy_layers):
            x = np.matmul(weight, x) + bias
            if index < last:
                x = np.maximum(x, 0.0)
        return x[:, :, 0]

    # -- learning -------------------------------------------------------------------------
    def _next_values(self, next_observations: torch.Tensor) -> torch.Tensor:
        """V(s') per seed: (K, B)."""
        target = self.target.forward(next_observations)
        if not self.config.double:
            return target.max(dim=2).values
        actions = self.online.forward(next_observations).max(dim=2).indices
        return target.gather(2, actions.unsqueeze(2)).squeeze(2)

    def _targets(self, data: dict[str, torch.Tensor], part: slice) -> torch.Tensor:
        with torch.no_grad():
            next_values = self._next_values(data["next_observations"][:, part])
            return td_targets(
                data["rewards"][:, part], data["terminated"][:, part], next_values,
                self.config.gamma,
            )

    def _gradient_step(
        self, observations: torch.Tensor, actions: torch.Tensor, targets: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One Adam step of every seed on its batch; (losses, mean Q) per seed.

        The loss's gradient goes into the taken action's column (gather's backward), then
        back through the K networks, as autograd takes it through the single learner's.
        """
        out = self.online.train_forward(observations)  # (K, B, A)
        index = actions.reshape(*actions.shape[:2], 1).long()
        q = out.gather(2, index).squeeze(2)  # (K, B)
        with torch.no_grad():
            losses, dq = mean_loss_and_gradient(self.config.loss, q, targets)
            grad = torch.zeros_like(out).scatter_add_(2, index, dq.unsqueeze(2))  # gather's
        self.online.backward(grad)
        if self.config.max_grad_norm is not None:
            self.online.clip_grad_norms(self.config.max_grad_norm)
        self._adam.step()  # then the subnormal moments flushed, as in DQN
        self.online.changed()
        return losses, q.mean(dim=1)

    def _train(self, gradient_steps: int) -> None:
        batch, learners = self.config.batch_size, self.learners_
        rows = np.stack(
            [learner.replay_buffer.sample_indices(gradient_steps * batch) for learner in learners]
        )
        capacity = learners[0].replay_buffer.capacity
        flat = torch.from_numpy((rows + capacity * np.arange(len(learners))[:, None]).reshape(-1))
        data = {  # seed k's rows of its own window: (K, steps x batch, ...)
            name: tensor.reshape(-1, *tensor.shape[2:]).index_select(0, flat).reshape(
                *rows.shape, *tensor.shape[2:]
            )
            for name, tensor in self._tensors.items()
        }
        schedule = learners[0].learning_rate_schedule
        if schedule is not None:
            for group in self.optimizer.param_groups:
                group["lr"] = schedule(self.num_timesteps)
        targets = None
        if not self.config.double:  # the whole round's targets, in chunks of a few MB
            total = gradient_steps * batch
            chunk = batch * max(1, _TARGET_ROWS // batch)
            targets = torch.cat([self._targets(data, slice(start, start + chunk))
                                 for start in range(0, total, chunk)], dim=1)  # fmt: skip
        if targets is not None:
            self._check("target", targets, per=batch)
        losses = torch.empty(len(learners), gradient_steps)
        q_means = torch.empty(len(learners), gradient_steps)
        for step in range(gradient_steps):
            part = slice(step * batch, (step + 1) * batch)
            y = self._targets(data, part) if targets is None else targets[:, part]
            if targets is None:
                self._check("target", y, per=batch, offset=step)
            losses[:, step], q_means[:, step] = self._gradient_step(
                data["observations"][:, part], data["actions"][:, part], y
            )
        self._check("Q-value", q_means)
        self._check("loss", losses)
        self.num_gradient_steps += gradient_steps
        self._refresh_numpy()

    def _check(self, what: str, values: torch.Tensor, *, per: int = 1, offset: int = 0) -> None:
        """Raise, naming the seed and the steps, if ``values`` (K, ...) are not finite."""
        if not self.config.check_finite:
            return
        finite = torch.isfinite(values)
        if bool(finite.all()):
            return
        bad = (~finite.reshape(len(self.learners_), -1)).nonzero()[0]
        seed_index, first = int(bad[0]), int(bad[1])
        step = self.num_gradient_steps + offset + first // per + 1
        raise FloatingPointError(
            f"non-finite {what} ({values[seed_index].reshape(-1)[first].item()}) in seed "
            f"{self.learners_[seed_index].seed} at environment step {self.num_timesteps}, "
            f"gradient step {step}; lower learning_rate, clip gradients (max_grad_norm) or "
            "check the rewards"
        )

    def _update_target(self) -> None:
        tau = self.config.tau
        if tau == 1.0 and self._synced_at == self.num_gradient_steps:
            return
        with torch.no_grad():
            for target_slot, online_slot in zip(self.target.slots, self.online.slots, strict=True):
                for target, online in zip(target_slot.leaves, online_slot.leaves, strict=True):
                    if tau == 1.0:
                        target.copy_(online)
                    else:
                        target.lerp_(online, tau)
        self.target.changed()
        self._synced_at = self.num_gradient_steps

    def _step(self) -> None:
        """One environment step of every seed, then training and target sync when due."""
        assert isinstance(self.envs, SingleSeeds)
        learners, storage = self.learners_, self.storage
        observations = self.envs.observations()
        actions = self.envs.actions(observations, self.q_values, self.num_timesteps)
        next_observations, rewards, terminated, truncated = self.envs.step(
            actions, self.num_timesteps
        )
        row = learners[0].replay_buffer.position
        storage["observations"][:, row] = np.asarray(observations).reshape(
            storage["observations"][:, row].shape
        )
        storage["actions"][:, row] = actions
        storage["rewards"][:, row] = rewards
        storage["next_observations"][:, row] = np.asarray(next_observations).reshape(
            storage["next_observations"][:, row].shape
        )
        storage["terminated"][:, row] = terminated
        self.envs.book(actions, rewards, terminated | truncated, next_observations)
        capacity = learners[0].replay_buffer.capacity  # the same window in every seed
        position, size = (row + 1) % capacity, min(learners[0].replay_buffer.size + 1, capacity)
        for learner in learners:
            learner.replay_buffer.position, learner.replay_buffer.size = position, size
        self.num_timesteps += 1
        self._due(*step_schedule(self.config, self.num_timesteps))

    def _vector_step(self) -> None:
        """One vector step of every seed (n environment steps each), as ``DQN.update_batch``."""
        assert isinstance(self.envs, VectorSeeds)
        learners, storage, n = self.learners_, self.storage, self.num_envs
        observations = self.envs.observations()
        actions = self.envs.actions(observations, self._stacked_layers, self.num_timesteps)
        next_observations, rewards, terminated, ended = self.envs.step(
            actions, self.num_timesteps
        )
        buffer = learners[0].replay_buffer
        start = buffer.position  # the rows of this vector step, in sub-env order
        rows: slice | np.ndarray = (
            slice(start, start + n)
            if start + n <= buffer.capacity
            else (start + np.arange(n)) % buffer.capacity
        )
        step = {"observations": observations, "actions": actions, "rewards": rewards,
                "next_observations": next_observations, "terminated": terminated}  # fmt: skip
        for name, values in step.items():
            column = storage[name]
            column[:, rows] = values.reshape(len(learners), n, *column.shape[2:])
        self.envs.book(rewards, ended)
        position = (buffer.position + n) % buffer.capacity
        size = min(buffer.size + n, buffer.capacity)
        for learner in learners:
            learner.replay_buffer.position, learner.replay_buffer.size = position, size
        self.num_timesteps += n
        self.num_vector_steps += 1
        sync, steps, self.round_start = vector_schedule(
            self.config, n, self.num_vector_steps, self.num_timesteps, self.round_start
        )
        self._due(sync, steps)

    def _due(self, sync: bool, steps: int | None) -> None:
        """Sync the target and/or train, as the schedule says is due (as DQN does)."""
        if sync:
            self._update_target()
        if steps is not None:
            self._train(steps)

    def learn(
        self,
        total_steps: int,
        *,
        callback: Callable[[BatchedDQN], bool | None] | None = None,
        progress: bool = False,
    ) -> BatchedDQN:
        """Run every seed ``total_steps`` more environment steps, as ``DQN.learn`` runs one.

        ``callback(batch)`` runs before the first step and at the step points of
        :class:`rlcore.budget.CallbackPoints` (``batch.learners`` are then up to date);
        returning False stops every seed there. ``learn(a); learn(b)`` equals ``learn(a + b)``.
        """
        budget = Budget.of(check_integer(total_steps, "total_steps", minimum=0), None)
        overshoot = self.learners_[0].progress.overshoot if self.vector else 0
        goal = self.num_timesteps - overshoot + int(budget.total_steps or 0)
        points = None if callback is None else CallbackPoints(callback)
        if callback is not None and callback(self) is False:
            return self
        step = self._vector_step if self.vector else self._step
        bar = tqdm(total=max(goal - self.num_timesteps, 0), unit="step", disable=not progress)
        try:
            while self.num_timesteps < goal:
                old = self.num_timesteps
                step()
                bar.update(self.num_timesteps - old)
                if (
                    points is not None
                    and points.crossed(old, self.num_timesteps)
                    and callback(self) is False  # type: ignore[misc]
                ):
                    break
        finally:
            bar.close()
            self.envs.write_back()
            if self.vector:
                for learner in self.learners_:
                    learner.progress.overshoot = max(0, self.num_timesteps - goal)
                    learner.progress.episode_overshoot = 0
        return self

    def __repr__(self) -> str:
        return f"BatchedDQN(seeds={self.seeds}, num_timesteps={self.num_timesteps})"
