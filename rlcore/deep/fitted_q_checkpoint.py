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

from rlcore.deep.checkpoint import load_weights
from rlcore.deep.loop import loop_state, restore_loop_state
from rlcore.deep.networks import _mlp_parameters
from rlcore.deep.regressors import MLPRegressor
from rlcore.envs import env_for_file
from rlcore.saving import load_file, save_file
from rlcore.schedules import schedule_from_dict, schedule_to_dict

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
    config = {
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
        },
    }
    state = {
        "regressor": {"fits": regressor.fits, "scale": list(regressor.scale)},
        "rounds": agent.rounds,
        "num_timesteps": agent.num_timesteps,
        **loop_metadata,
    }
    save_file(path, arrays, learner=type(agent).__name__, config=config, state=state,
              env=agent.env)


def load_fitted_q(cls: Any, path: str | os.PathLike[str], env: gym.Env[Any, Any] | None) -> Any:
    """Rebuild the FittedQ saved at ``path``; runs no code from the file."""
    saved = load_file(path, learner=cls.__name__)
    env = env_for_file(saved, env)
    with saved.reading():
        config = dict(saved.config)
        regressor = MLPRegressor(**config.pop("regressor"))
        config["epsilon"] = schedule_from_dict(config["epsilon"])
        agent = cls(env, regressor=regressor, **config)
        weights = saved.arrays_under("regressor/")
        if weights:
            features = int(saved.array("regressor/0.weight").shape[1])
            needed = _mlp_parameters([features, *regressor.hidden, 1])
            held = sum(v.size for v in weights.values())
            if held != needed:
                raise ValueError(f"its regressor needs {needed} weights; the file holds {held}")
            regressor.network = regressor.build(features)
            load_weights(saved, "regressor/", regressor.network)
        fitted = saved.state["regressor"]
        regressor.fits, regressor.scale = int(fitted["fits"]), tuple(fitted["scale"])
        data = saved.arrays_under("data/")
        count = len(data["actions"])
        if any(len(values) != count for values in data.values()):
            raise ValueError("the data set's arrays have different lengths")
        agent._observations = list(data["observations"])
        agent._actions = [int(a) for a in data["actions"]]
        agent.dataset_rewards = [float(r) for r in data["rewards"]]
        agent._next_observations = list(data["next_observations"])
        agent._terminated = [float(t) for t in data["terminated"]]
        agent.rounds = int(saved.state["rounds"])
        agent.num_timesteps = int(saved.state["num_timesteps"])
        restore_loop_state(agent, saved.arrays, saved.state)
    return agent
