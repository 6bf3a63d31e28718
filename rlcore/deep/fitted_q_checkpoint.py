"""Checkpoints of FittedQ: the data set D, the fitted MLP and every generator, no code.

Only the default :class:`~rlcore.deep.regressors.MLPRegressor` can be saved (a custom
regressor could only be stored by pickling it, which rlcore never does). As for DQN, the
episode in progress is rebuilt on load by replaying its actions from its seed.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.deep.checkpoint import env_description, make_env
from rlcore.deep.loop import loop_state, restore_loop_state
from rlcore.deep.regressors import MLPRegressor
from rlcore.saving import load_file, save_file
from rlcore.tabular.schedules import schedule_from_dict, schedule_to_dict

__all__ = ["load_fitted_q", "save_fitted_q"]


def save_fitted_q(agent: Any, path: str | os.PathLike[str]) -> None:
    """Write ``agent`` (a FittedQ with the default regressor) to ``path`` atomically."""
    regressor = agent.regressor
    if not isinstance(regressor, MLPRegressor):
        raise ValueError(
            "only FittedQ with the default MLPRegressor can be saved; "
            f"got {type(regressor).__name__}"
        )
    arrays: dict[str, np.ndarray] = {
        "data/observations": np.asarray(agent._observations),
        "data/actions": np.asarray(agent._actions, dtype=np.int64),
        "data/rewards": np.asarray(agent.dataset_rewards, dtype=np.float64),
        "data/next_observations": np.asarray(agent._next_observations),
        "data/terminated": np.asarray(agent._terminated, dtype=np.float64),
    }
    loop_arrays, loop_metadata = loop_state(
        agent, np.asarray(agent._episode_actions, dtype=np.int64)
    )
    arrays.update(loop_arrays)
    if regressor.network is not None:
        for name, tensor in regressor.network.state_dict().items():
            arrays[f"regressor/{name}"] = tensor.detach().numpy().copy()
    metadata = {
        "class": type(agent).__name__,
        "seed": agent.seed,
        "gamma": agent.gamma,
        "points_per_iteration": agent.points_per_iteration,
        "epsilon": schedule_to_dict(agent.epsilon),
        "regressor": {
            "hidden": list(regressor.hidden),
            "learning_rate": regressor.learning_rate,
            "batch_size": regressor.batch_size,
            "epochs": regressor.epochs,
            "min_steps": regressor.min_steps,
            "seed": regressor.seed,
            "fits": regressor.fits,
            "scale": list(regressor.scale),
        },
        "env": env_description(agent.env),
        "rounds": agent.rounds,
        "num_timesteps": agent.num_timesteps,
        **loop_metadata,
    }
    save_file(path, arrays, metadata)


def load_fitted_q(cls: Any, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None) -> Any:
    """Rebuild the FittedQ saved at ``path``; runs no code from the file."""
    arrays, metadata = load_file(path, holds=cls.__name__)
    settings = metadata["regressor"]
    regressor = MLPRegressor(
        settings["hidden"],
        learning_rate=settings["learning_rate"],
        batch_size=settings["batch_size"],
        epochs=settings["epochs"],
        min_steps=settings["min_steps"],
        seed=settings["seed"],
    )
    agent = cls(
        make_env(metadata["env"], env),
        points_per_iteration=metadata["points_per_iteration"],
        gamma=metadata["gamma"],
        epsilon=schedule_from_dict(metadata["epsilon"]),
        regressor=regressor,
        seed=metadata["seed"],
    )
    weights = {k[len("regressor/") :]: v for k, v in arrays.items() if k.startswith("regressor/")}
    if weights:
        network = regressor.build(int(weights["0.weight"].shape[1]))
        network.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in weights.items()})
        regressor.network = network
    regressor.fits, regressor.scale = int(settings["fits"]), tuple(settings["scale"])
    agent._observations = list(arrays["data/observations"])
    agent._actions = [int(a) for a in arrays["data/actions"]]
    agent.dataset_rewards = [float(r) for r in arrays["data/rewards"]]
    agent._next_observations = list(arrays["data/next_observations"])
    agent._terminated = [float(t) for t in arrays["data/terminated"]]
    agent.rounds, agent.num_timesteps = int(metadata["rounds"]), int(metadata["num_timesteps"])
    restore_loop_state(agent, arrays, metadata)
    return agent
