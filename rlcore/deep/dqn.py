"""DQN: deep Q-learning with experience replay and a target network.

Each environment step stores (s, a, r, s', terminated) in the replay window; every
``train_freq`` steps (after ``learning_starts``) it takes ``gradient_steps`` steps of Adam
on the loss of a fresh uniform batch of n experiences against the TD targets

    y_i = r_i + gamma (1 - terminated_i) max_a' Q(s'_i, a'; theta_target)

(double DQN: y_i = r_i + gamma (1 - terminated_i) Q(s'_i, arg max_a' Q(s'_i, a'; theta);
theta_target)), and every ``target_update_interval`` steps sets theta_target <- tau theta +
(1 - tau) theta_target. Truncation (a time limit) bootstraps; termination does not.
Reference: Mnih et al. (2015), "Human-level control through deep reinforcement learning";
van Hasselt, Guez and Silver (2016) for double DQN; the chapter's Definitions 36 and 41.

Shapes: ``q_values(observation)`` (A,); batches (n, *observation_shape).

Randomness: ``seed`` is split into the network initialisation, the exploration generator
(``explore_rng``), the replay sampler (``replay_rng``) and the episode seeds
(``env_rng``: every episode's ``env.reset(seed=...)``), so that a run is a function of
``seed`` alone and a checkpoint can rebuild an episode in progress by replaying its actions.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.budget import check_budget
from rlcore.deep.config import DQNConfig
from rlcore.deep.losses import LOSSES, td_targets
from rlcore.deep.networks import QNetwork, SharedQNetwork, build_q_network
from rlcore.deep.replay import DEFAULT_MEMORY_LIMIT, ReplayBuffer
from rlcore.envs import check_discrete_action
from rlcore.schedules import Linear
from rlcore.seeding import make_rng, spawn_seeds
from rlcore.validation import check_env

__all__ = ["DQN"]


def _greedy_policy(learner: Any, space: Any) -> np.ndarray:
    """[predict(s) for every state s of a Discrete space], (S,)."""
    if not isinstance(space, gym.spaces.Discrete):
        raise ValueError(f"policy() needs a Discrete observation space; got {space}")
    start = int(space.start)
    return np.array([learner.predict(start + s) for s in range(int(space.n))], dtype=np.int64)


class DQN:
    """Deep Q-learning (Mnih et al., 2015) in any of the chapter's network layouts.

    Minimises (1 / n) sum_i (y_i - Q(s_i, a_i; theta))^2 over replayed batches, with
    y_i = r_i + gamma (1 - terminated_i) max_a' Q(s'_i, a'; theta_target) (Definitions 36
    and 41; see the module docstring for double DQN and the target updates). Shapes:
    ``q_values(s)`` (A,); ``policy()`` (S,) for Discrete observations; the replay arrays
    (buffer_size, *observation_shape).

    Args:
        env: a Gymnasium env (Discrete or Box observations; Discrete actions, or Box
            actions with ``architecture="state_action"`` or ``"per_state"``).
        seed: fixes the whole run.
        memory_limit: bytes the replay storage may take (refused above).
        **hyperparameters: the fields of :class:`~rlcore.deep.config.DQNConfig`, with
            Stable-Baselines3's names (``learning_rate``, ``buffer_size``, ...).

    >>> from rlcore.envs import ChainEnv
    >>> agent = DQN(ChainEnv(4), learning_starts=10, net_arch=(8,), seed=0)
    >>> agent.q_values(0).shape
    (2,)

    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        seed: int = 0,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
        **hyperparameters: Any,
    ) -> None:
        check_env(env, "DQN")
        self.config = DQNConfig(**hyperparameters)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
        self.env, self.seed = env, int(seed)
        network_seed, explore_seed, replay_seed, env_seed = spawn_seeds(self.seed, 4)
        config = self.config
        self.q_network = self._network(network_seed)
        self.target_network = self._network(network_seed)
        self.target_network.load_state_dict(self.q_network.state_dict())
        self.target_network.requires_grad_(False)
        self.target_network.cem_generator = self.q_network.cem_generator
        self._parameters: list[torch.Tensor] = list(self.q_network.parameters())
        self.optimizer = torch.optim.Adam(
            self.q_network.parameters(), lr=config.learning_rate, fused=True
        )
        self.loss_function = LOSSES[config.loss]
        self.replay_buffer = ReplayBuffer.for_spaces(
            config.buffer_size,
            env.observation_space,
            env.action_space,
            seed=replay_seed,
            memory_limit=memory_limit,
        )
        self._tensors = {
            name: torch.from_numpy(array) for name, array in self.replay_buffer.storage.items()
        }
        self.explore_rng = make_rng(explore_seed)
        self.env_rng = make_rng(env_seed)
        self.exploration: Linear | None = None
        self.learning_rate_schedule: Linear | None = None
        if config.exploration_steps is not None:
            self.exploration = self._epsilon_schedule(config.exploration_steps)
        self.num_timesteps = 0
        self.num_gradient_steps = 0
        self.episode_returns: list[float] = []
        self.episode_lengths: list[int] = []
        self._synced_at = 0  # gradient steps taken when the target was last synced
        self._observation: Any = None  # the observation of the episode in progress, if any
        self._episode_seed = 0
        self._episode_actions: list[Any] = []
        self._episode_return = 0.0
        self._last_metrics: dict[str, float] = {}
        self._fast_q = (
            isinstance(self.q_network, SharedQNetwork) and not self.q_network.discrete_observations
        )

    # -- construction ---------------------------------------------------------------------
    def _network(self, seed: int) -> QNetwork:
        return build_q_network(
            self.config.architecture,
            self.env.observation_space,
            self.env.action_space,
            net_arch=self.config.net_arch,
            seed=seed,
        )

    def _epsilon_schedule(self, steps: int) -> Linear:
        config = self.config
        return Linear(
            config.exploration_initial_eps, config.exploration_final_eps, max(1, int(steps))
        )

    def _fix_schedules(self, total_steps: int | None) -> None:
        """At the first learn call: epsilon (and step-size) decay lengths from its budget."""
        config, budget = self.config, total_steps if total_steps is not None else 10_000
        if self.exploration is None:
            self.exploration = self._epsilon_schedule(round(config.exploration_fraction * budget))
        if config.learning_rate_final is not None and self.learning_rate_schedule is None:
            self.learning_rate_schedule = Linear(
                config.learning_rate, config.learning_rate_final, max(1, budget)
            )

    # -- acting ---------------------------------------------------------------------------
    def _as_batch(self, observation: Any) -> torch.Tensor:
        space = self.env.observation_space
        if self.q_network.discrete_observations and not space.contains(observation):
            raise ValueError(
                f"observation {observation!r} is outside the observation space {space}"
            )
        array = np.asarray(observation, dtype=self.replay_buffer.storage["observations"].dtype)
        return torch.from_numpy(array.reshape(1, *array.shape))

    def q_values(self, observation: Any) -> np.ndarray:
        """Q(s, .) of one observation, (A,) (Discrete action spaces)."""
        if not self.q_network.discrete_actions:
            raise ValueError(
                f"q_values needs a Discrete action space; got {self.env.action_space} "
                "(use q_network.evaluate for given actions)"
            )
        if self._fast_q:
            return self.q_network.numpy_q_values(observation)  # type: ignore[operator]
        with torch.inference_mode():
            return self.q_network(self._as_batch(observation))[0].numpy()

    def predict(self, observation: Any) -> Any:
        """The greedy action arg max_a Q(s, a) (ties toward the lowest; CEM for Box actions)."""
        if self.q_network.discrete_actions:
            return int(np.argmax(self.q_values(observation)))
        with torch.inference_mode():
            actions, _ = self.q_network.greedy(self._as_batch(observation))
        return actions[0].numpy().reshape(self.env.action_space.shape)

    @property
    def gamma(self) -> float:
        """The learner's discount (``config.gamma``)."""
        return self.config.gamma

    def policy(self) -> np.ndarray:
        """The greedy action of every state, (S,) (Discrete observation spaces only)."""
        return _greedy_policy(self, self.env.observation_space)

    def _random_action(self) -> Any:
        space = self.env.action_space
        if isinstance(space, gym.spaces.Discrete):
            return int(space.start) + int(self.explore_rng.integers(int(space.n)))
        box: Any = space
        return self.explore_rng.uniform(box.low, box.high).astype(box.dtype)

    @property
    def exploration_rate(self) -> float:
        """Epsilon at the current step (1 before the schedule is fixed)."""
        if self.exploration is None:
            return self.config.exploration_initial_eps
        return self.exploration(self.num_timesteps)

    def act(self, observation: Any) -> Any:
        """Epsilon-greedy: uniform random before ``learning_starts`` and w.p. epsilon."""
        if self.num_timesteps < self.config.learning_starts:
            return self._random_action()
        if self.explore_rng.random() < self.exploration_rate:
            return self._random_action()
        return self.predict(observation)

    # -- learning -------------------------------------------------------------------------
    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Store one experience, then train and sync the target when their intervals say.

        Returns ``loss`` and ``q_mean`` when a training round ran at this step, else {}.
        """
        space = self.env.action_space
        if isinstance(space, gym.spaces.Discrete):
            action = check_discrete_action(action, space)
        elif not space.contains(np.asarray(action, dtype=space.dtype)):
            raise ValueError(f"action {action!r} is outside the action space {space}")
        if self.exploration is None:
            self._fix_schedules(None)
        return self._record(observation, action, reward, next_observation, terminated)

    def _record(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        if not math.isfinite(reward):
            raise ValueError(f"reward {reward!r} at step {self.num_timesteps + 1} is not finite")
        self.replay_buffer.add(observation, action, reward, next_observation, terminated)
        self.num_timesteps += 1
        config, step = self.config, self.num_timesteps
        if step % config.target_update_interval == 0:
            self._update_target()
        if step > config.learning_starts and step % config.train_freq == 0:
            steps = config.train_freq if config.gradient_steps == -1 else config.gradient_steps
            return self._train(steps)
        return {}

    def _update_target(self) -> None:
        """theta_target <- tau theta + (1 - tau) theta_target (a copy when tau = 1)."""
        tau = self.config.tau
        if tau == 1.0 and self._synced_at == self.num_gradient_steps:
            return  # nothing changed since the last copy
        targets: list[torch.Tensor] = list(self.target_network.parameters())
        online: list[torch.Tensor] = [p.detach() for p in self.q_network.parameters()]
        with torch.no_grad():
            if tau == 1.0:
                torch._foreach_copy_(targets, online)
            else:
                torch._foreach_lerp_(targets, online, tau)
        self._synced_at = self.num_gradient_steps

    def _next_values(self, next_observations: torch.Tensor) -> torch.Tensor:
        """V(s') for the targets: max of the target net, or double DQN's evaluation."""
        if not self.config.double:
            return self.target_network.greedy(next_observations)[1]
        actions, _ = self.q_network.greedy(next_observations)
        return self.target_network.evaluate(next_observations, actions)

    def _targets(self, data: dict[str, torch.Tensor], part: slice) -> torch.Tensor:
        """The TD targets y = r + gamma (1 - terminated) V(s') of the rows ``part``."""
        with torch.no_grad():
            next_values = self._next_values(data["next_observations"][part])
            return td_targets(
                data["rewards"][part], data["terminated"][part], next_values, self.config.gamma
            )

    def _gradient_step(
        self, observations: torch.Tensor, actions: torch.Tensor, targets: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One Adam step on the loss of Q(s, a; theta) against y; (loss, mean Q), detached."""
        q = self.q_network.evaluate(observations, actions)
        loss = self.loss_function(q, targets)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(
                self._parameters, self.config.max_grad_norm, foreach=True
            )
        self.optimizer.step()
        return loss.detach(), q.detach().mean()

    def _train(self, gradient_steps: int) -> dict[str, float]:
        """``gradient_steps`` steps of Adam on fresh uniform batches; returns mean loss.

        The target network cannot change during a round (it syncs between environment
        steps), so all the round's batches are drawn in one call and, without double DQN,
        all its targets computed in one pass; each step then costs one forward and
        backward pass.
        """
        batch = self.config.batch_size
        rows = torch.from_numpy(self.replay_buffer.sample_indices(gradient_steps * batch))
        data = {name: tensor.index_select(0, rows) for name, tensor in self._tensors.items()}
        if self.learning_rate_schedule is not None:
            for group in self.optimizer.param_groups:
                group["lr"] = self.learning_rate_schedule(self.num_timesteps)
        targets = None if self.config.double else self._targets(data, slice(None))
        if targets is not None:
            self._check("target", targets, per=batch)
        losses, q_means = torch.empty(gradient_steps), torch.empty(gradient_steps)
        for index in range(gradient_steps):
            part = slice(index * batch, (index + 1) * batch)
            y = self._targets(data, part) if targets is None else targets[part]
            if targets is None:
                self._check("target", y, per=batch, offset=index)
            observations, actions = data["observations"][part], data["actions"][part]
            losses[index], q_means[index] = self._gradient_step(observations, actions, y)
        self._check("Q-value", q_means)
        self._check("loss", losses)
        self.num_gradient_steps += gradient_steps
        self._last_metrics = {"loss": float(losses.mean()), "q_mean": float(q_means.mean())}
        return dict(self._last_metrics)

    def _check(self, what: str, values: torch.Tensor, *, per: int = 1, offset: int = 0) -> None:
        """Raise, naming the environment and gradient step, if ``values`` are not finite."""
        if not self.config.check_finite:
            return
        finite = torch.isfinite(values)
        if bool(finite.all()):
            return
        first = int((~finite).nonzero()[0, 0])
        step = self.num_gradient_steps + offset + first // per + 1
        raise FloatingPointError(
            f"non-finite {what} ({values.reshape(-1)[first].item()}) at environment step "
            f"{self.num_timesteps}, gradient step {step}; lower learning_rate, clip "
            "gradients (max_grad_norm) or check the rewards"
        )

    # -- the loop -------------------------------------------------------------------------
    def learn(
        self,
        total_steps: int | None = None,
        *,
        episodes: int | None = None,
        callback: Callable[[Any], bool | None] | None = None,
        progress: bool = False,
    ) -> DQN:
        """Run act -> step -> store -> train -> sync for a step and/or episode budget.

        ``callback(agent)`` runs before the first step and then whenever ``num_timesteps``
        is a multiple of ``callback.every`` (attribute, default 1); False stops learning.
        """
        from rlcore.deep.loop import run_loop

        check_budget(total_steps, episodes)
        self._fix_schedules(total_steps)
        run_loop(self, total_steps, episodes, callback, progress)
        return self

    # -- saving ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> None:
        """Save everything needed to resume exactly (atomic safetensors + JSON, no code)."""
        from rlcore.deep.checkpoint import save_dqn

        save_dqn(self, path)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        env: gym.Env[Any, Any] | None = None,
        *,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
    ) -> DQN:
        """Load a saved agent; without ``env``, the file's registered env id is made.

        ``memory_limit`` (the caller's, never the file's) bounds the replay window: a file
        asking for more is refused before anything is allocated.
        """
        from rlcore.deep.checkpoint import load_dqn

        return load_dqn(cls, path, env, memory_limit)

    def __repr__(self) -> str:
        env = self.env.spec.id if self.env.spec else type(self.env).__name__
        return (
            f"DQN(env={env!r}, architecture={self.config.architecture!r}, "
            f"seed={self.seed}, num_timesteps={self.num_timesteps})"
        )
