"""Checkpoints of the deep learners: everything needed to resume exactly, no code.

One safetensors file (written atomically by :mod:`rlcore.saving`) holds the online and
target weights, Adam's moment estimates and step counts, the replay window's filled rows,
the learning curve and the actions of the episode in progress; its JSON metadata holds the
hyperparameters, the env id, counters, schedules and every generator's state. Loading
rebuilds the agent from the hyperparameters, copies the arrays in, and replays the
episode in progress from its seed, so that training on continues exactly as a run that was
never stopped (on the CPU with deterministic torch settings and the same thread count).
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.deep.config import config_from_dict
from rlcore.deep.loop import loop_state, restore_loop_state
from rlcore.saving import load_file, save_file
from rlcore.tabular.schedules import Linear, schedule_from_dict, schedule_to_dict

__all__ = ["env_description", "load_dqn", "make_env", "save_dqn"]


def env_description(env: gym.Env[Any, Any]) -> dict[str, Any] | None:
    """``{"id": ..., "kwargs": ...}`` of a registered env (for ``load(path)``), else None."""
    spec = env.spec
    if spec is None:
        return None
    kwargs = {k: v for k, v in spec.kwargs.items() if isinstance(v, (int, float, str, bool))}
    return {"id": spec.id, "kwargs": kwargs, "max_episode_steps": spec.max_episode_steps}


def make_env(
    description: dict[str, Any] | None, env: gym.Env[Any, Any] | None
) -> gym.Env[Any, Any]:
    """``env`` if given, else ``gymnasium.make`` of the saved description; or raise."""
    if env is not None:
        return env
    if description is None:
        raise ValueError("the saved agent's env was not registered: pass env= to load")
    import rlcore.envs  # noqa: F401  (registers the rlcore/ ids)

    return gym.make(
        description["id"],
        max_episode_steps=description.get("max_episode_steps"),
        **description["kwargs"],
    )


def _optimizer_arrays(optimizer: torch.optim.Optimizer) -> tuple[dict[str, np.ndarray], list[Any]]:
    state = optimizer.state_dict()
    arrays = {
        f"optimizer/{index}/{key}": value.detach().numpy().copy()
        for index, entry in state["state"].items()
        for key, value in entry.items()
    }
    groups = [
        {k: (list(v) if isinstance(v, tuple) else v) for k, v in group.items()}
        for group in state["param_groups"]
    ]
    return arrays, groups


def _load_optimizer(
    optimizer: torch.optim.Optimizer, arrays: dict[str, np.ndarray], groups: list[Any]
) -> None:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in arrays.items():
        if name.startswith("optimizer/"):
            _, index, key = name.split("/")
            state.setdefault(int(index), {})[key] = torch.from_numpy(value.copy())
    for group in groups:
        group["betas"] = tuple(group["betas"])
    optimizer.load_state_dict({"state": state, "param_groups": groups})


def save_dqn(agent: Any, path: str | os.PathLike[str]) -> None:
    """Write ``agent`` (a DQN) to ``path`` atomically."""
    arrays: dict[str, np.ndarray] = {}
    for prefix, network in (("online", agent.q_network), ("target", agent.target_network)):
        for name, tensor in network.state_dict().items():
            arrays[f"{prefix}/{name}"] = tensor.detach().numpy().copy()
    optimizer_arrays, groups = _optimizer_arrays(agent.optimizer)
    arrays.update(optimizer_arrays)
    arrays.update({f"replay/{k}": v for k, v in agent.replay_buffer.state_arrays().items()})
    actions_dtype = agent.replay_buffer.storage["actions"].dtype
    action_shape = agent.replay_buffer.storage["actions"].shape[1:]
    actions = np.asarray(agent._episode_actions, dtype=actions_dtype).reshape(-1, *action_shape)
    loop_arrays, loop_metadata = loop_state(agent, actions)
    arrays.update(loop_arrays)
    if agent.q_network.cem_generator is not None:
        arrays["rng/cem"] = agent.q_network.cem_generator.get_state().numpy().copy()
    schedules = {
        name: None if schedule is None else schedule_to_dict(schedule)
        for name, schedule in (
            ("exploration", agent.exploration),
            ("learning_rate", agent.learning_rate_schedule),
        )
    }
    metadata = {
        "class": type(agent).__name__,
        "config": agent.config.to_dict(),
        "seed": agent.seed,
        "memory_limit": agent.replay_buffer.memory_limit,
        "env": env_description(agent.env),
        "num_timesteps": agent.num_timesteps,
        "num_gradient_steps": agent.num_gradient_steps,
        "synced_at": agent._synced_at,
        "schedules": schedules,
        "optimizer_groups": groups,
        "replay": agent.replay_buffer.state_metadata(),
        **loop_metadata,
    }
    save_file(path, arrays, metadata)


def load_dqn(cls: Any, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None) -> Any:
    """Rebuild the DQN saved at ``path`` (see :func:`save_dqn`); runs no code from the file."""
    arrays, metadata = load_file(path, holds=cls.__name__)
    config = config_from_dict(metadata["config"])
    agent = cls(
        make_env(metadata["env"], env),
        seed=metadata["seed"],
        memory_limit=metadata["memory_limit"],
        **{k: v for k, v in config.to_dict().items()},
    )
    for prefix, network in (("online", agent.q_network), ("target", agent.target_network)):
        state = {
            name[len(prefix) + 1 :]: torch.from_numpy(value.copy())
            for name, value in arrays.items()
            if name.startswith(prefix + "/")
        }
        network.load_state_dict(state)
    _load_optimizer(agent.optimizer, arrays, metadata["optimizer_groups"])
    replay = {name[len("replay/") :]: v for name, v in arrays.items() if name.startswith("replay/")}
    agent.replay_buffer.restore(replay, metadata["replay"])
    if "rng/cem" in arrays:
        agent.q_network.cem_generator.set_state(torch.from_numpy(arrays["rng/cem"].copy()))
    schedules = metadata["schedules"]
    agent.exploration = _schedule(schedules["exploration"])
    agent.learning_rate_schedule = _schedule(schedules["learning_rate"])
    agent.num_timesteps = int(metadata["num_timesteps"])
    agent.num_gradient_steps = int(metadata["num_gradient_steps"])
    agent._synced_at = int(metadata["synced_at"])
    restore_loop_state(agent, arrays, metadata)
    return agent


def _schedule(description: dict[str, Any] | None) -> Linear | None:
    if description is None:
        return None
    schedule = schedule_from_dict(description)
    if not isinstance(schedule, Linear):
        raise ValueError(f"expected a linear schedule; got {description!r}")
    return schedule
