"""Checkpoints of the deep learners: everything needed to resume exactly, no code.

One safetensors file (written atomically by :mod:`rlcore.saving`) holds the online and
target weights, Adam's moment estimates and step counts, the replay window's filled rows
(with prioritized replay also their priorities p_i^alpha, ``replay/priorities``), the
learning curve and the actions of the episode in progress; its JSON metadata holds the
configuration (``{"seed": seed, **config_to_dict(config)}``), the env's registered id,
counters, every generator's state and, with prioritized replay, the largest priority so far
(:mod:`rlcore.saving`'s one format); the schedules are the configuration's. Loading checks
every array against the network and buffer the configuration builds, rebuilds the agent,
copies the arrays in (the priorities' sum-tree and min-tree are rebuilt from their leaves,
the same trees bit for bit), and rebuilds the episode in progress by retaking its actions
(:func:`rlcore.deep.loop.progress_from_dict`), so that training on continues exactly as a
run that was never stopped (on the CPU with deterministic torch settings and the same
thread count).

A DQN on a vector env saves the same, less its sub-envs' episodes in progress: a vector env
cannot step one sub-env alone to retake its actions, so those episodes (their transitions
are in the replay window) are not rebuilt; the loaded learner starts new ones from
:func:`rlcore.envs.vector.resumed_env_seed` at its next ``learn``. Its state holds a
``vector`` entry (n, the autoreset mode, the vector counters and budget overshoots), and
loading it needs ``env=`` a vector env of n sub-envs.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.configuration import config_from_dict, config_to_dict
from rlcore.deep.config import DQNConfig
from rlcore.deep.loop import VectorProgress, progress_from_dict, progress_to_dict
from rlcore.deep.networks import parameter_count
from rlcore.deep.replay import DEFAULT_MEMORY_LIMIT
from rlcore.envs import env_for_file
from rlcore.envs.vector import vector_env_for_file
from rlcore.saving import SavedFile, load_file, save_file
from rlcore.seeding import generator_from_state, generator_state

if TYPE_CHECKING:
    from rlcore.deep.dqn import DQN

__all__ = ["load_dqn", "load_weights", "save_dqn"]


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
    optimizer: torch.optim.Optimizer, saved: SavedFile, groups: list[Any]
) -> None:
    """Adam's moments and step counts, each checked against the parameter it belongs to."""
    parameters = [p for group in optimizer.param_groups for p in group["params"]]
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in saved.arrays_under("optimizer/").items():
        index_text, _, key = name.partition("/")
        index = int(index_text)
        if not 0 <= index < len(parameters) or key not in ("exp_avg", "exp_avg_sq", "step"):
            raise ValueError(f"unexpected optimizer array {name!r}")
        expected = () if key == "step" else tuple(parameters[index].shape)
        if tuple(value.shape) != expected and not (key == "step" and value.size == 1):
            raise ValueError(
                f"optimizer array {name!r} has shape {value.shape}; expected {expected}"
            )
        state.setdefault(index, {})[key] = torch.from_numpy(value.copy())
    for group in groups:
        group["betas"] = tuple(group["betas"])
    optimizer.load_state_dict({"state": state, "param_groups": groups})


def load_weights(saved: SavedFile, prefix: str, network: torch.nn.Module) -> None:
    """Copy the arrays under ``prefix`` into ``network``, each checked for name and shape."""
    weights = saved.arrays_under(prefix)
    expected = network.state_dict()
    if set(weights) != set(expected):
        raise ValueError(
            f"the weights under {prefix!r} are {sorted(weights)}; the network has "
            f"{sorted(expected)}"
        )
    for name, tensor in expected.items():
        if tuple(weights[name].shape) != tuple(tensor.shape):
            raise ValueError(
                f"weight {prefix}{name} has shape {weights[name].shape}; the network needs "
                f"{tuple(tensor.shape)}"
            )
    network.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in weights.items()})


def save_dqn(agent: DQN, path: str | os.PathLike[str]) -> None:
    """Write ``agent`` (a DQN) to ``path`` atomically."""
    arrays: dict[str, np.ndarray] = {}
    for prefix, network in (("online", agent.q_network), ("target", agent.target_network)):
        for name, tensor in network.state_dict().items():
            arrays[f"{prefix}/{name}"] = tensor.detach().numpy().copy()
    optimizer_arrays, groups = _optimizer_arrays(agent.optimizer)
    arrays.update(optimizer_arrays)
    arrays.update({f"replay/{k}": v for k, v in agent.replay_buffer.state_arrays().items()})
    if agent.vector:
        loop_arrays, episode = _vector_to_dict(agent)
    else:
        actions_dtype = agent.replay_buffer.storage["actions"].dtype
        action_shape = agent.replay_buffer.storage["actions"].shape[1:]
        actions = np.asarray(agent.progress.actions, dtype=actions_dtype).reshape(
            -1, *action_shape
        )
        loop_arrays, episode = progress_to_dict(agent, actions)
    arrays.update(loop_arrays)
    if agent.q_network.cem_generator is not None:
        arrays["rng/cem"] = agent.q_network.cem_generator.get_state().numpy().copy()
    state = {
        "num_timesteps": agent.num_timesteps,
        "num_gradient_steps": agent.num_gradient_steps,
        "optimizer_groups": groups,
        "replay": agent.replay_buffer.state_metadata(),
        "explore_rng": generator_state(agent.explore_rng),
        "episode": episode,
    }
    if agent.vector:
        state["vector"] = state.pop("episode")
    config = {"seed": agent.seed, **config_to_dict(agent.config)}
    save_file(path, arrays, learner=type(agent).__name__, config=config, state=state,
              env=agent.env)


def load_dqn(
    cls: type[DQN],
    path: str | os.PathLike[str],
    env: Any,
    memory_limit: int = DEFAULT_MEMORY_LIMIT,
) -> DQN:
    """Rebuild the DQN saved at ``path`` (see :func:`save_dqn`); runs no code from the file.

    Sizes come from the caller: the replay window must fit ``memory_limit`` (checked before
    it is allocated), and the networks the configuration asks for must be exactly the
    weights the file holds (counted before they are built).
    """
    saved = load_file(path, learner=cls.__name__)
    env = vector_env_for_file(saved, env) if "vector" in saved.state or isinstance(
        env, gym.vector.VectorEnv
    ) else env_for_file(saved, env)
    with saved.reading():
        settings = dict(saved.config)
        seed = settings.pop("seed")
        config = config_from_dict(DQNConfig, settings, owner=cls.__name__)
        vector = isinstance(env, gym.vector.VectorEnv)
        needed = parameter_count(
            config.architecture,
            env.single_observation_space if vector else env.observation_space,
            env.single_action_space if vector else env.action_space,
            config.net_arch,
        )
        held = sum(v.size for v in saved.arrays_under("online/").values())
        if held != needed:
            raise ValueError(
                f"its configuration asks for networks of {needed} weights; it holds {held}"
            )
        agent = cls(env, seed=seed, config=config, memory_limit=memory_limit)
        _restore(agent, saved)
    return agent


def _restore(agent: DQN, saved: SavedFile) -> None:
    state = saved.state
    load_weights(saved, "online/", agent.q_network)
    load_weights(saved, "target/", agent.target_network)
    _load_optimizer(agent.optimizer, saved, state["optimizer_groups"])
    agent.replay_buffer.restore(saved.arrays_under("replay/"), state["replay"])
    if agent.q_network.cem_generator is not None:
        cem_state = saved.array("rng/cem", kind="u")
        agent.q_network.cem_generator.set_state(torch.from_numpy(cem_state.copy()))
    agent.num_timesteps = int(state["num_timesteps"])
    agent.num_gradient_steps = int(state["num_gradient_steps"])
    agent.explore_rng = generator_from_state(state["explore_rng"])
    if agent.vector:
        _vector_from_dict(agent, saved.arrays, state["vector"])
    else:
        agent.progress = progress_from_dict(agent, saved.arrays, state["episode"])


def _vector_to_dict(agent: DQN) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The vector loop's part of a checkpoint: the learning curve and the counters."""
    progress = agent.progress
    arrays = {
        "history/returns": np.asarray(progress.returns, dtype=np.float64),
        "history/lengths": np.asarray(progress.lengths, dtype=np.int64),
    }
    metadata = {
        "num_envs": agent.num_envs,
        "autoreset_mode": agent.autoreset_mode.value,
        "env_seeded": progress.env_seeded,
        "overshoot": progress.overshoot,
        "episode_overshoot": progress.episode_overshoot,
        "num_vector_steps": agent.num_vector_steps,
        "round_start": agent.round_start,
    }
    return arrays, metadata


def _vector_from_dict(agent: DQN, arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> None:
    returns = [float(x) for x in arrays["history/returns"]]
    lengths = [int(x) for x in arrays["history/lengths"]]
    if len(returns) != len(lengths):
        raise ValueError("the saved learning curve's returns and lengths differ in length")
    if metadata["autoreset_mode"] != agent.autoreset_mode.value:
        raise ValueError(
            f"it was saved with a vector env in autoreset mode {metadata['autoreset_mode']}; "
            f"the given one is {agent.autoreset_mode.value}"
        )
    counters = {}
    for name in ("overshoot", "episode_overshoot", "num_vector_steps", "round_start"):
        value = metadata[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"the saved {name} must be a non-negative int; got {value!r}")
        counters[name] = value
    if not isinstance(metadata["env_seeded"], bool):
        raise ValueError(
            f"the saved env_seeded must be True or False; got {metadata['env_seeded']!r}"
        )
    agent.progress = VectorProgress(
        num_envs=agent.num_envs,
        returns=returns,
        lengths=lengths,
        env_seeded=metadata["env_seeded"],
        overshoot=counters["overshoot"],
        episode_overshoot=counters["episode_overshoot"],
    )
    agent.num_vector_steps = counters["num_vector_steps"]
    agent.round_start = counters["round_start"]


