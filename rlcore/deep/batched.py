"""Many seeds of DQN in one process: K independent runs stepped together (:class:`BatchedDQN`).

On a CPU a small network's gradient step is nearly all overhead (a 128x128 MLP on a batch
of 64 is microseconds of arithmetic inside a millisecond step), so K seeds trained one after
another cost K times one seed. :class:`BatchedDQN` keeps K ordinary :class:`~rlcore.deep.DQN`
learners (each with its own network initialisation, env, replay window, exploration and
replay generators) and steps them in lockstep: the K Q-networks as stacked parameters,
weights (K, out, in), evaluated with batched matrix products; one Adam over the stacked
parameters (Adam is elementwise, so it is K independent Adams); the gradient clipped per
seed; the K greedy actions of a step in one batched NumPy product.

Each seed is a real independent run, and the same run as ``DQN(env, seed=s).learn(n)``: the
K batched products give, slice by slice, exactly the floats of one network's products
(checked by tests/deep/test_batched.py on every layer of the forward and backward pass),
every generator is consumed as the single learner consumes it, and the K envs are stepped
side by side, each exactly as :func:`rlcore.deep.loop.run_loop` steps its env. So seed k of
a batch is bit-identical to seed k run alone: weights, optimizer state, replay window,
learning curve and the env left behind. The envs are not one Gymnasium vector env: the
numpy-vectorized CartPole draws every sub-env's resets from one generator (a seed's episodes
would depend on its batch-mates), and an autoresetting vector env resets inside ``step``,
before the env generator's state can be noted for an exact checkpoint.

``learners`` hands back the K seeds as ordinary DQN learners, brought up to date (weights,
target, optimizer state, replay rows, counters): each can be saved, loaded and trained
further on its own, and :meth:`BatchedDQN.from_learners` batches saved or loaded learners
again, so a batch resumes exactly.

What it batches: the ``shared`` layout on a Box observation space with Discrete actions (the
DQN of Mnih et al., and CartPole's), uniform replay, a step budget. Anything else is refused
with the reason, and runs seed by seed.

Shapes: K seeds, B a batch, D the observation size, A the number of actions; the stacked
weights (K, out, in), biases (K, 1, out), replay storage (K, capacity, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from rlcore.budget import Budget, CallbackPoints
from rlcore.deep.config import DQNConfig, batch_refusal
from rlcore.deep.dqn import DQN
from rlcore.deep.loop import begin_episode
from rlcore.deep.losses import td_targets
from rlcore.deep.networks import SharedQNetwork
from rlcore.deep.replay import DEFAULT_MEMORY_LIMIT, FIELDS
from rlcore.validation import check_integer

__all__ = ["BatchedDQN", "batch_refusal"]


def _stack(tensors: Iterable[torch.Tensor]) -> torch.Tensor:
    return torch.stack([tensor.detach() for tensor in tensors]).clone()


class BatchedDQN:
    """K seeds of :class:`~rlcore.deep.DQN` trained together, each the run it is alone.

    Args:
        make_env: a registered env id, or a function returning a fresh env (one per seed).
        seeds: the K seeds (each fixes its run, as ``DQN(seed=...)`` does).
        config: a :class:`~rlcore.deep.config.DQNConfig` (None: its defaults), shared by all.
        memory_limit: bytes each seed's replay storage may take.
        **settings: DQNConfig fields overriding ``config``'s.

    >>> batch = BatchedDQN("CartPole-v1", [0, 1], learning_starts=50, train_freq=16,
    ...                    gradient_steps=2, net_arch=(16,), buffer_size=500)
    >>> len(batch.learn(100).learners), batch.num_timesteps
    (2, 100)

    """

    def __init__(
        self,
        make_env: str | Callable[[], gym.Env[Any, Any]],
        seeds: Iterable[int],
        *,
        config: DQNConfig | None = None,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
        **settings: Any,
    ) -> None:
        factory = (lambda: gym.make(make_env)) if isinstance(make_env, str) else make_env
        if not callable(factory):
            raise ValueError(f"make_env must be an env id or a function; got {make_env!r}")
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
        if not learners:
            raise ValueError("a batch needs at least one learner; got none")
        first = learners[0]
        for index, learner in enumerate(learners):
            if not isinstance(learner, DQN):
                raise ValueError(f"learner {index} is {type(learner).__name__}, not a DQN")
            for name in ("config", "num_timesteps", "num_gradient_steps"):
                if getattr(learner, name) != getattr(first, name):
                    raise ValueError(
                        f"learner {index}'s {name} ({getattr(learner, name)!r}) differs from "
                        f"learner 0's ({getattr(first, name)!r}); a batch steps in lockstep"
                    )
            for name in ("observation_space", "action_space"):
                if getattr(learner.env, name) != getattr(first.env, name):
                    raise ValueError(f"learner {index}'s env has another {name}")
        if len({id(learner.env.unwrapped) for learner in learners}) < len(learners):
            raise ValueError("every learner of a batch needs its own env; two share one")
        reason = batch_refusal(first.config, first.env.observation_space, first.env.action_space)
        if reason is not None:
            raise ValueError(f"BatchedDQN cannot batch {reason}; run these seeds one by one")
        self.learners_: list[DQN] = learners
        self.config: DQNConfig = first.config
        self.num_timesteps = first.num_timesteps
        self.num_gradient_steps = first.num_gradient_steps
        self._stack_networks(learners)
        self._stack_replay(learners)

    def _linear_layers(self, network: torch.nn.Module) -> list[torch.nn.Linear]:
        if not isinstance(network, SharedQNetwork):  # pragma: no cover - batch_refusal's job
            raise ValueError("only the shared layout is batched")
        return [layer for layer in network.body if isinstance(layer, torch.nn.Linear)]

    def _stack_networks(self, learners: list[DQN]) -> None:
        online = [self._linear_layers(learner.q_network) for learner in learners]
        target = [self._linear_layers(learner.target_network) for learner in learners]
        count = len(online[0])
        self.weights = [_stack(net[i].weight for net in online) for i in range(count)]
        self.biases = [_stack(net[i].bias.unsqueeze(0) for net in online) for i in range(count)]
        self.target_weights = [_stack(net[i].weight for net in target) for i in range(count)]
        self.target_biases = [
            _stack(net[i].bias.unsqueeze(0) for net in target) for i in range(count)
        ]
        self.parameters: list[torch.Tensor] = []
        for weight, bias in zip(self.weights, self.biases, strict=True):
            self.parameters += [weight.requires_grad_(), bias.requires_grad_()]
        self.target_parameters: list[torch.Tensor] = []
        for weight, bias in zip(self.target_weights, self.target_biases, strict=True):
            self.target_parameters += [weight, bias]
        group = learners[0].optimizer.param_groups[0]
        self.optimizer = torch.optim.Adam(self.parameters, lr=group["lr"], fused=True)
        self._stack_optimizer_state(learners)
        # The acting loop's NumPy views of the live weights: (K, out, in) and (K, out, 1).
        self._numpy_layers = [
            (weight.detach().numpy(), bias.detach().numpy().transpose(0, 2, 1))
            for weight, bias in zip(self.weights, self.biases, strict=True)
        ]
        self._synced_at = -1  # the first target update copies (a no-op when equal)

    def _seed_parameters(self, learner: DQN) -> list[torch.Tensor]:
        """One learner's online parameters in the order of ``self.parameters``."""
        layers = self._linear_layers(learner.q_network)
        return [tensor for layer in layers for tensor in (layer.weight, layer.bias)]

    def _stack_optimizer_state(self, learners: list[DQN]) -> None:
        states = [
            [learner.optimizer.state.get(p) for p in self._seed_parameters(learner)]
            for learner in learners
        ]
        if all(not state for seed in states for state in seed):
            return
        for index, parameter in enumerate(self.parameters):
            entries: list[Any] = [seed[index] for seed in states]
            if any(not entry for entry in entries):
                raise ValueError("some learners have optimizer state and others none")
            self.optimizer.state[parameter] = {
                "step": entries[0]["step"].clone(),
                "exp_avg": _stack(e["exp_avg"].reshape(parameter.shape[1:]) for e in entries),
                "exp_avg_sq": _stack(
                    e["exp_avg_sq"].reshape(parameter.shape[1:]) for e in entries
                ),
            }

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
        """Write the batch's state into its K learners: weights, target, Adam, replay, counts."""
        with torch.no_grad():
            for k, learner in enumerate(self.learners_):
                pairs = (
                    (self._linear_layers(learner.q_network), self.weights, self.biases),
                    (
                        self._linear_layers(learner.target_network),
                        self.target_weights,
                        self.target_biases,
                    ),
                )
                for layers, weights, biases in pairs:
                    for layer, weight, bias in zip(layers, weights, biases, strict=True):
                        layer.weight.copy_(weight[k])
                        layer.bias.copy_(bias[k, 0])
                self._sync_optimizer(k, learner)
                buffer = learner.replay_buffer
                for name in FIELDS:
                    buffer.storage[name][: buffer.size] = self.storage[name][k, : buffer.size]
                learner.num_timesteps = self.num_timesteps
                learner.num_gradient_steps = self.num_gradient_steps

    def _sync_optimizer(self, k: int, learner: DQN) -> None:
        lr = self.optimizer.param_groups[0]["lr"]
        for group in learner.optimizer.param_groups:
            group["lr"] = lr
        for stacked, own in zip(self.parameters, self._seed_parameters(learner), strict=True):
            state = self.optimizer.state.get(stacked)
            if not state:
                continue
            learner.optimizer.state[own] = {
                "step": state["step"].clone(),
                "exp_avg": state["exp_avg"][k].reshape(own.shape).clone(),
                "exp_avg_sq": state["exp_avg_sq"][k].reshape(own.shape).clone(),
            }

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

    def _actions(self, observations: list[Any]) -> list[int]:
        """Each seed's epsilon-greedy action, drawing from its own generator as DQN.act does."""
        config, learners = self.config, self.learners_
        count = [int(learner.env.action_space.n) for learner in learners]  # type: ignore[attr-defined]
        if self.num_timesteps < config.learning_starts:
            return [int(lr.explore_rng.integers(n)) for lr, n in zip(learners, count, strict=True)]
        epsilon = learners[0].exploration(self.num_timesteps)
        explore = [learner.explore_rng.random() < epsilon for learner in learners]
        greedy = None if all(explore) else self.q_values(np.stack(observations))
        actions = []
        for k, learner in enumerate(learners):
            if explore[k]:
                actions.append(int(learner.explore_rng.integers(count[k])))
            else:
                actions.append(int(np.argmax(greedy[k])))  # type: ignore[index]
        return actions

    # -- learning -------------------------------------------------------------------------
    def _forward(
        self, x: torch.Tensor, weights: list[torch.Tensor], biases: list[torch.Tensor]
    ) -> torch.Tensor:
        """Q(s, .) of every seed's batch: (K, B, D) -> (K, B, A)."""
        last = len(weights) - 1
        for index, (weight, bias) in enumerate(zip(weights, biases, strict=True)):
            x = torch.baddbmm(bias, x, weight.transpose(1, 2))
            if index < last:
                x = torch.relu(x)
        return x

    def _next_values(self, next_observations: torch.Tensor) -> torch.Tensor:
        """V(s') per seed: (K, B)."""
        target = self._forward(next_observations, self.target_weights, self.target_biases)
        if not self.config.double:
            return target.max(dim=2).values
        actions = self._forward(next_observations, self.weights, self.biases).max(dim=2).indices
        return target.gather(2, actions.unsqueeze(2)).squeeze(2)

    def _targets(self, data: dict[str, torch.Tensor], part: slice) -> torch.Tensor:
        with torch.no_grad():
            next_values = self._next_values(data["next_observations"][:, part])
            return td_targets(
                data["rewards"][:, part], data["terminated"][:, part], next_values,
                self.config.gamma,
            )

    def _clip(self) -> None:
        """Each seed's gradient to global L2 norm max_grad_norm, as clip_grad_norm_ does it."""
        max_norm = self.config.max_grad_norm
        if max_norm is None:
            return
        count = len(self.learners_)
        grads = [p.grad for p in self.parameters if p.grad is not None]
        norms = [torch.linalg.vector_norm(g.reshape(count, -1), dim=1) for g in grads]
        total = torch.linalg.vector_norm(torch.stack(norms, dim=1), dim=1)  # (K, L) -> (K,)
        coefficient = torch.clamp(max_norm / (total + 1e-6), max=1.0)
        for grad in grads:
            grad.mul_(coefficient.reshape(count, *([1] * (grad.dim() - 1))))

    def _gradient_step(
        self, observations: torch.Tensor, actions: torch.Tensor, targets: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        q = self._forward(observations, self.weights, self.biases)
        q = q.gather(2, actions.reshape(*actions.shape[:2], 1).long()).squeeze(2)  # (K, B)
        if self.config.loss == "squared":
            losses = torch.square(targets - q).mean(dim=1)
        else:
            losses = torch.nn.functional.smooth_l1_loss(q, targets, reduction="none").mean(dim=1)
        self.optimizer.zero_grad(set_to_none=True)
        losses.sum().backward()
        self._clip()
        self.optimizer.step()
        return losses.detach(), q.detach().mean(dim=1)

    def _train(self, gradient_steps: int) -> None:
        batch, learners = self.config.batch_size, self.learners_
        rows = np.stack(
            [learner.replay_buffer.sample_indices(gradient_steps * batch) for learner in learners]
        )
        index = torch.from_numpy(rows)
        seeds = torch.arange(len(learners)).unsqueeze(1)
        data = {name: tensor[seeds, index] for name, tensor in self._tensors.items()}
        schedule = learners[0].learning_rate_schedule
        if schedule is not None:
            for group in self.optimizer.param_groups:
                group["lr"] = schedule(self.num_timesteps)
        targets = None if self.config.double else self._targets(data, slice(None))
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
            for target, online in zip(self.target_parameters, self.parameters, strict=True):
                if tau == 1.0:
                    target.copy_(online)
                else:
                    target.lerp_(online, tau)
        self._synced_at = self.num_gradient_steps

    def _step(self) -> None:
        """One environment step of every seed, then training and target sync when due."""
        learners, storage = self.learners_, self.storage
        observations = [
            learner.progress.observation
            if learner.progress.observation is not None
            else begin_episode(learner)
            for learner in learners
        ]
        actions = self._actions(observations)
        row = learners[0].replay_buffer.position
        for k, learner in enumerate(learners):
            action, progress = actions[k], learner.progress
            next_observation, env_reward, terminated, truncated, _ = learner.env.step(action)
            reward = float(env_reward)
            if not math.isfinite(reward):
                raise ValueError(
                    f"reward {reward!r} of seed {learner.seed} at step {self.num_timesteps + 1} "
                    "is not finite"
                )
            storage["observations"][k, row] = observations[k]
            storage["actions"][k, row] = action
            storage["rewards"][k, row] = reward
            storage["next_observations"][k, row] = next_observation
            storage["terminated"][k, row] = terminated
            progress.actions.append(action)
            progress.episode_return += reward
            if terminated or truncated:
                progress.returns.append(progress.episode_return)
                progress.lengths.append(len(progress.actions))
                progress.observation = None
            else:
                progress.observation = next_observation
            buffer = learner.replay_buffer
            buffer.position = (row + 1) % buffer.capacity
            buffer.size = min(buffer.size + 1, buffer.capacity)
        self.num_timesteps += 1
        config, step = self.config, self.num_timesteps
        if step % config.target_update_interval == 0:
            self._update_target()
        if step > config.learning_starts and step % config.train_freq == 0:
            self._train(config.train_freq if config.gradient_steps == -1 else config.gradient_steps)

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
        goal = self.num_timesteps + int(budget.total_steps or 0)
        points = None if callback is None else CallbackPoints(callback)
        if callback is not None and callback(self) is False:
            return self
        bar = tqdm(total=goal - self.num_timesteps, unit="step", disable=not progress)
        try:
            while self.num_timesteps < goal:
                self._step()
                bar.update(1)
                if (
                    points is not None
                    and points.at_step(self.num_timesteps)
                    and callback(self) is False  # type: ignore[misc]
                ):
                    break
        finally:
            bar.close()
        return self

    def __repr__(self) -> str:
        return f"BatchedDQN(seeds={self.seeds}, num_timesteps={self.num_timesteps})"
