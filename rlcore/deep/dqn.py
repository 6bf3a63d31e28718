"""DQN: deep Q-learning with experience replay and a target network.

Each environment step stores (s, a, r, s', terminated) in the replay window; every
``train_freq`` steps (after ``learning_starts``) it takes ``gradient_steps`` steps of Adam
on the loss of a fresh batch of n experiences (uniform, or with ``prioritized_replay`` drawn
by priority and weighted, Schaul et al. 2016: :mod:`rlcore.deep.replay`) against the TD
targets

    y_i = r_i + gamma (1 - terminated_i) max_a' Q(s'_i, a'; theta_target)

(double DQN: y_i = r_i + gamma (1 - terminated_i) Q(s'_i, arg max_a' Q(s'_i, a'; theta);
theta_target)), and every ``target_update_interval`` steps sets theta_target <- tau theta +
(1 - tau) theta_target. Truncation (a time limit) bootstraps; termination does not.
Reference: Mnih et al. (2015), "Human-level control through deep reinforcement learning";
van Hasselt, Guez and Silver (2016) for double DQN; the chapter's Definitions 36 and 41.

Shapes: ``q_values(observation)`` (A,); batches (n, *observation_shape).

Randomness: ``seed`` is split by :func:`rlcore.seeding.spawn_seeds` into the network
initialisation (child 0), the exploration generator ``explore_rng`` (child 2) and the replay
sampler ``replay_rng`` (child 3); child 1 seeds the env's first reset
(:func:`rlcore.seeding.env_seed`), and every later reset continues the env's generator. A
run is a function of ``seed`` alone.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.budget import Budget, RecordsEpisodes
from rlcore.configuration import build_config
from rlcore.deep.adam import KeptAdam, clip_grad_norm
from rlcore.deep.config import DQNConfig, step_schedule, vector_schedule
from rlcore.deep.heap import keep_freed_heap
from rlcore.deep.loop import (
    EpisodeProgress,
    VectorProgress,
    autoreset_mode,
    greedy_policy,
    run_loop,
    run_vector_loop,
)
from rlcore.deep.losses import LOSSES, td_targets
from rlcore.deep.networks import QNetwork, SharedQNetwork, build_q_network
from rlcore.deep.replay import DEFAULT_MEMORY_LIMIT, ReplayBuffer
from rlcore.schedules import Linear
from rlcore.seeding import make_rng, spawn_seeds
from rlcore.validation import check_discrete, check_env, check_seed

__all__ = ["DQN"]


def _prioritization(config: DQNConfig) -> dict[str, Any]:
    """The replay buffer's keywords for prioritized replay, from the configuration."""
    return {
        "prioritized": config.prioritized_replay,
        "alpha": config.prioritized_replay_alpha,
        "eps": config.prioritized_replay_eps,
    }


class DQN(RecordsEpisodes):
    """Deep Q-learning (Mnih et al., 2015) in any of the chapter's network layouts.

    Minimises (1 / n) sum_i (y_i - Q(s_i, a_i; theta))^2 over replayed batches, with
    y_i = r_i + gamma (1 - terminated_i) max_a' Q(s'_i, a'; theta_target) (Definitions 36
    and 41; see the module docstring for double DQN and the target updates). Shapes:
    ``q_values(s)`` (A,); ``policy()`` (S,) for Discrete observations; the replay arrays
    (buffer_size, *observation_shape).

    Args:
        env: a Gymnasium env (Discrete or Box observations; Discrete actions, or Box
            actions with ``architecture="state_action"`` or ``"per_state"``), or a
            ``gymnasium.vector.VectorEnv`` of n such envs (see "Vectorized environments" in
            docs/deep.md: steps count over all sub-envs, as in Stable-Baselines3).
        seed: fixes the whole run.
        config: a :class:`~rlcore.deep.config.DQNConfig` (None: its defaults).
        memory_limit: bytes the replay storage may take (refused above).
        **settings: fields of :class:`~rlcore.deep.config.DQNConfig` overriding ``config``'s,
            with Stable-Baselines3's names (``learning_rate``, ``buffer_size``, ...).

    >>> from rlcore.envs import ChainEnv
    >>> agent = DQN(ChainEnv(4), learning_starts=10, net_arch=(8,), seed=0)
    >>> agent.q_values(0).shape
    (2,)

    """

    progress: Any
    """Where the loop stands (public; the checkpoint saves it): an
    :class:`~rlcore.deep.loop.EpisodeProgress`, or a :class:`~rlcore.deep.loop.VectorProgress`
    on a vector env."""

    def __init__(
        self,
        env: gym.Env[Any, Any] | gym.vector.VectorEnv[Any, Any, Any],
        *,
        seed: int = 0,
        config: DQNConfig | None = None,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
        **settings: Any,
    ) -> None:
        self.vector = isinstance(env, gym.vector.VectorEnv)
        """Whether ``env`` is a vector env (then ``num_envs`` sub-envs step at once)."""
        self.observation_space: Any
        """The observation space of one env (a vector env's single_observation_space)."""
        self.action_space: Any
        """The action space of one env (a vector env's single_action_space)."""
        if isinstance(env, gym.vector.VectorEnv):
            self.autoreset_mode = autoreset_mode(env, "DQN")
            self.num_envs = int(env.num_envs)
            self.observation_space = env.single_observation_space
            self.action_space = env.single_action_space
        else:
            check_env(env, "DQN")
            self.num_envs = 1
            self.observation_space, self.action_space = env.observation_space, env.action_space
        self.config: DQNConfig = build_config(DQNConfig, config, settings, "DQN")
        self.env: Any = env
        self.seed = check_seed(seed)
        network_seed, _, explore_seed, replay_seed = spawn_seeds(self.seed, 4)  # 1: the env's
        config = self.config
        self.q_network = self._network(network_seed)
        self.target_network = self._network(network_seed)
        self.target_network.load_state_dict(self.q_network.state_dict())
        self.target_network.requires_grad_(False)
        self.target_network.cem_generator = self.q_network.cem_generator
        self._parameters: list[torch.Tensor] = list(self.q_network.parameters())
        self._target_parameters: list[torch.Tensor] = list(self.target_network.parameters())
        self.optimizer = torch.optim.Adam(
            self.q_network.parameters(), lr=config.learning_rate, fused=True
        )
        self._adam = KeptAdam(self.optimizer)
        self.loss_function = LOSSES[config.loss]
        self.replay_buffer = ReplayBuffer.for_spaces(
            config.buffer_size,
            self.observation_space,
            self.action_space,
            seed=replay_seed,
            memory_limit=memory_limit,
            **_prioritization(config),
        )
        self._tensors = {
            name: torch.from_numpy(array) for name, array in self.replay_buffer.storage.items()
        }
        self.explore_rng = make_rng(explore_seed)
        # Both schedules come from the configuration alone, never from a learn call's budget.
        self.exploration = Linear(
            config.exploration_initial_eps,
            config.exploration_final_eps,
            max(1, round(config.exploration_fraction * config.horizon)),
        )
        self.learning_rate_schedule = (
            None
            if config.learning_rate_final is None
            else Linear(config.learning_rate, config.learning_rate_final, config.horizon)
        )
        self.num_timesteps = 0
        self.num_gradient_steps = 0
        self.progress = VectorProgress(num_envs=self.num_envs) if self.vector else EpisodeProgress()
        self.num_vector_steps = 0
        """Vector steps that moved at least one sub-env (a vector env's train_freq counts them)."""
        self.round_start = 0
        """``num_timesteps`` when the vector loop's current training round began."""
        self._synced_at = 0  # gradient steps taken when the target was last a copy
        self._fast_q = (
            isinstance(self.q_network, SharedQNetwork) and not self.q_network.discrete_observations
        )
        # NumPy views of the live weights of a shared network's layers (batched acting).
        body: Any = self.q_network.body if self._fast_q else []
        self._numpy_layers = [
            (layer.weight.detach().numpy(), layer.bias.detach().numpy())
            for layer in body
            if isinstance(layer, torch.nn.Linear)
        ]

    # -- construction ---------------------------------------------------------------------
    def _network(self, seed: int) -> QNetwork:
        return build_q_network(
            self.config.architecture,
            self.observation_space,
            self.action_space,
            net_arch=self.config.net_arch,
            seed=seed,
        )

    # -- acting ---------------------------------------------------------------------------
    def _as_batch(self, observation: Any) -> torch.Tensor:
        space = self.observation_space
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
                f"q_values needs a Discrete action space; got {self.action_space} "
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
        return actions[0].numpy().reshape(self.action_space.shape)

    @property
    def gamma(self) -> float:
        """The learner's discount (``config.gamma``)."""
        return self.config.gamma

    def policy(self) -> np.ndarray:
        """The greedy action of every state, (S,) (Discrete observation spaces only)."""
        return greedy_policy(self, self.observation_space)

    def _random_action(self) -> Any:
        space = self.action_space
        if isinstance(space, gym.spaces.Discrete):
            return int(space.start) + int(self.explore_rng.integers(int(space.n)))
        box: Any = space
        return self.explore_rng.uniform(box.low, box.high).astype(box.dtype)

    @property
    def exploration_rate(self) -> float:
        """Epsilon at the current step."""
        return self.exploration(self.num_timesteps)

    def act(self, observation: Any) -> Any:
        """Epsilon-greedy: uniform random before ``learning_starts`` and w.p. epsilon."""
        if self.num_timesteps < self.config.learning_starts:
            return self._random_action()
        if self.explore_rng.random() < self.exploration_rate:
            return self._random_action()
        return self.predict(observation)

    def act_batch(self, observations: np.ndarray, live: np.ndarray) -> np.ndarray:
        """:meth:`act` for the ``live`` rows of a vector env's observations, (n, *action_shape).

        Epsilon-greedy for each sub-env on its own: one uniform per live sub-env (in sub-env
        order), then a random action for each that explores; the greedy actions of the rest
        in one batched forward pass. Rows not ``live`` (sub-envs the env is resetting) get
        the space's first action and draw nothing. With one sub-env this draws exactly what
        :meth:`act` draws.
        """
        space = self.action_space
        shape, dtype = self.replay_buffer.storage["actions"].shape[1:], space.dtype
        first = space.start if isinstance(space, gym.spaces.Discrete) else np.clip(
            0, space.low, space.high
        )
        actions = np.empty((len(live), *shape), dtype=dtype)
        actions[...] = first
        rows = np.flatnonzero(live)
        if self.num_timesteps < self.config.learning_starts:
            explore = np.ones(rows.size, dtype=bool)
        else:
            explore = self.explore_rng.random(rows.size) < self.exploration_rate
        for row in rows[explore]:
            actions[row] = self._random_action()
        greedy = rows[~explore]
        if greedy.size == 1:
            actions[greedy[0]] = self.predict(observations[greedy[0]])
        elif greedy.size:
            actions[greedy] = self._greedy_actions(observations[greedy])
        return actions

    def _greedy_actions(self, observations: np.ndarray) -> np.ndarray:
        """Arg max_a Q(s, a) of a batch of observations in one forward pass, (k, *action_shape).

        A shared network on Box observations runs in NumPy on views of its live weights (the
        arithmetic of its forward pass, without torch's per-call overhead), as acting on one
        env does.
        """
        if self._numpy_layers:
            hidden = np.asarray(observations, dtype=np.float32).reshape(len(observations), -1)
            for index, (weight, bias) in enumerate(self._numpy_layers):
                hidden = hidden @ weight.T + bias
                if index < len(self._numpy_layers) - 1:
                    hidden = np.maximum(hidden, 0.0)
            return np.argmax(hidden, axis=1) + int(self.action_space.start)
        space = self.observation_space
        if self.q_network.discrete_observations:
            for observation in observations:
                if not space.contains(observation):
                    raise ValueError(
                        f"observation {observation!r} is outside the observation space {space}"
                    )
        dtype = self.replay_buffer.storage["observations"].dtype
        batch = torch.from_numpy(np.ascontiguousarray(observations, dtype=dtype))
        with torch.inference_mode():
            if self.q_network.discrete_actions:
                return (self.q_network(batch).argmax(dim=1) + int(self.action_space.start)).numpy()
            actions, _ = self.q_network.greedy(batch)
        return actions.numpy().reshape(len(observations), *self.action_space.shape)

    # -- learning -------------------------------------------------------------------------
    def update(
        self, observation: Any, action: Any, reward: float, next_observation: Any, terminated: bool
    ) -> dict[str, float]:
        """Store one experience, then train and sync the target when their intervals say.

        Returns ``loss`` and ``q_mean`` when a training round ran at this step, else {}.
        A DQN on a vector env learns from whole vector steps (:meth:`update_batch`).
        """
        if self.vector:
            raise ValueError(
                "this DQN learns from a vector env: give it whole vector steps (update_batch)"
            )
        action = self._checked_action(action)
        if not math.isfinite(reward):
            raise ValueError(f"reward {reward!r} at step {self.num_timesteps + 1} is not finite")
        self.replay_buffer.add(observation, action, reward, next_observation, terminated)
        self.num_timesteps += 1
        sync, steps = step_schedule(self.config, self.num_timesteps)
        if sync:
            self._update_target()
        return {} if steps is None else self._train(steps)

    def _checked_action(self, action: Any) -> Any:
        space = self.action_space
        if isinstance(space, gym.spaces.Discrete):
            return check_discrete(action, space, "action")
        if not space.contains(np.asarray(action, dtype=space.dtype)):
            raise ValueError(f"action {action!r} is outside the action space {space}")
        return action

    def update_batch(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_observations: np.ndarray,
        terminated: np.ndarray,
        stepped: np.ndarray,
    ) -> dict[str, float]:
        """Store one vector step's transitions (the rows ``stepped``), then sync and train.

        With Stable-Baselines3's meanings for n sub-envs (docs/deep.md, "Vectorized
        environments"): each stored transition counts one step of ``num_timesteps``; a
        vector step that moved at least one sub-env counts one of ``num_vector_steps``; the
        target is updated every ``max(target_update_interval // n, 1)`` vector steps; a
        training round runs every ``train_freq`` vector steps once ``num_timesteps >
        learning_starts``, of ``gradient_steps`` gradient steps (-1: as many as the round's
        environment steps). With n = 1 this is :meth:`update` step for step.
        """
        rows = np.flatnonzero(stepped)
        checked = [self._checked_action(actions[row]) for row in rows]
        for row in rows:
            if not math.isfinite(float(rewards[row])):
                raise ValueError(
                    f"reward {rewards[row]!r} of sub-env {row} after step {self.num_timesteps} "
                    "is not finite"
                )
        for row, action in zip(rows, checked, strict=True):
            self.replay_buffer.add(observations[row], action, float(rewards[row]),
                                   next_observations[row], bool(terminated[row]))
        if not rows.size:
            return {}  # every sub-env was resetting: no step
        self.num_timesteps += int(rows.size)
        self.num_vector_steps += 1
        sync, steps, self.round_start = vector_schedule(
            self.config, self.num_envs, self.num_vector_steps, self.num_timesteps, self.round_start
        )
        if sync:
            self._update_target()
        return {} if steps is None else self._train(steps)

    def _update_target(self) -> None:
        """theta_target <- tau theta + (1 - tau) theta_target (a copy when tau = 1)."""
        tau = self.config.tau
        if tau == 1.0 and self._synced_at == self.num_gradient_steps:
            return  # nothing changed since the last copy
        with torch.no_grad():
            for target, online in zip(self._target_parameters, self._parameters, strict=True):
                if tau == 1.0:
                    target.copy_(online)
                else:
                    target.lerp_(online, tau)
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
        self,
        observations: torch.Tensor,
        actions: torch.Tensor,
        targets: torch.Tensor,
        weights: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One Adam step on the loss of Q(s, a; theta) against y; (loss, Q(s, a)), detached.

        With importance-sampling ``weights`` the loss is the mean of w_i loss_i; the Q-values
        returned are those before the step.
        """
        q = self.q_network.evaluate(observations, actions)
        loss = self.loss_function(q, targets, weights)
        for parameter in self._parameters:  # optimizer.zero_grad(set_to_none=True)
            parameter.grad = None
        loss.backward()
        if self.config.max_grad_norm is not None:
            clip_grad_norm(self._parameters, self.config.max_grad_norm)
        self._adam.step()  # optimizer.step(), then the subnormal moments flushed
        return loss.detach(), q.detach()

    def _train(self, gradient_steps: int) -> dict[str, float]:
        """``gradient_steps`` steps of Adam on fresh batches; returns mean loss and Q.

        The target network cannot change during a round (it syncs between environment
        steps), so all the round's batches are drawn in one call and, without double DQN,
        all its targets computed in one pass; each step then costs one forward and
        backward pass. Prioritized replay draws each step's batch from the priorities as the
        previous step left them (:meth:`_train_prioritized`).
        """
        if self.learning_rate_schedule is not None:
            for group in self.optimizer.param_groups:
                group["lr"] = self.learning_rate_schedule(self.num_timesteps)
        if self.config.prioritized_replay:
            return self._train_prioritized(gradient_steps)
        batch = self.config.batch_size
        rows = torch.from_numpy(self.replay_buffer.sample_indices(gradient_steps * batch))
        data = {name: tensor.index_select(0, rows) for name, tensor in self._tensors.items()}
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
            losses[index], q = self._gradient_step(observations, actions, y)
            q_means[index] = q.mean()
        self._check("Q-value", q_means)
        self._check("loss", losses)
        self.num_gradient_steps += gradient_steps
        return {"loss": float(losses.mean()), "q_mean": float(q_means.mean())}

    @property
    def prioritized_replay_beta(self) -> float:
        """Prioritized replay's beta now: beta0 to 1, linearly over ``horizon`` steps."""
        config = self.config
        return Linear(config.prioritized_replay_beta0, 1.0, config.horizon)(self.num_timesteps)

    def _train_prioritized(self, gradient_steps: int) -> dict[str, float]:
        """Gradient steps of Algorithm 1 of Schaul et al. (2016), one batch drawn per step.

        Each step draws n rows by priority, steps on the loss weighted by w_i, then sets
        p_i = |delta_i| + eps from that step's TD errors delta_i = y_i - Q(s_i, a_i) (before
        its update), so the next step draws from the priorities as they now stand.
        """
        buffer, batch = self.replay_buffer, self.config.batch_size
        beta = self.prioritized_replay_beta
        losses, q_means = torch.empty(gradient_steps), torch.empty(gradient_steps)
        for index in range(gradient_steps):
            rows = buffer.sample_indices(batch)
            weights = torch.from_numpy(buffer.importance_weights(rows, beta))
            selected = torch.from_numpy(rows)
            data = {name: array.index_select(0, selected) for name, array in self._tensors.items()}
            y = self._targets(data, slice(None))
            self._check("target", y, per=batch, offset=index)
            losses[index], q = self._gradient_step(
                data["observations"], data["actions"], y, weights
            )
            self._check("Q-value", q, per=batch, offset=index)
            q_means[index] = q.mean()
            buffer.update_priorities(rows, (y - q).numpy())
        self._check("loss", losses)
        self.num_gradient_steps += gradient_steps
        return {"loss": float(losses.mean()), "q_mean": float(q_means.mean())}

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
        """Run act -> step -> store -> train -> sync for ``total_steps`` and/or ``episodes``.

        Stops after exactly ``total_steps`` more environment steps or at the end of the
        ``episodes``-th episode finished in this call, whichever comes first; an episode the
        step budget cuts goes on in the next call, and every interval and schedule counts
        the learner's whole step count, so ``learn(a); learn(b)`` equals ``learn(a + b)``.
        ``callback(agent)`` runs before the first step and at the points of
        :class:`rlcore.budget.CallbackPoints`; returning False stops learning there.
        """
        budget = Budget.of(total_steps, episodes)
        keep_freed_heap()
        if self.vector:
            run_vector_loop(self, budget, callback, progress)
        else:
            run_loop(self, budget, callback, progress)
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
        env: gym.Env[Any, Any] | gym.vector.VectorEnv[Any, Any, Any] | None = None,
        *,
        memory_limit: int = DEFAULT_MEMORY_LIMIT,
    ) -> DQN:
        """Load a saved agent; without ``env``, the file's registered env id is made.

        An agent saved on a vector env needs ``env=`` a vector env of as many sub-envs
        (docs/deep.md says what resumes exactly then).

        ``memory_limit`` (the caller's, never the file's) bounds the replay window: a file
        asking for more is refused before anything is allocated.
        """
        from rlcore.deep.checkpoint import load_dqn

        return load_dqn(cls, path, env, memory_limit)

    def __repr__(self) -> str:
        env = self.env.spec.id if self.env.spec else type(self.env).__name__
        envs = f", num_envs={self.num_envs}" if self.vector else ""
        return (
            f"DQN(env={env!r}{envs}, architecture={self.config.architecture!r}, "
            f"seed={self.seed}, num_timesteps={self.num_timesteps})"
        )
