"""Checkpoints of FittedQ: the data set D, the fitted MLP and every generator, no code.

Only the default :class:`~rlcore.deep.regressors.MLPRegressor` can be saved (a custom
regressor could only be stored by pickling it, which rlcore never does). The file's
configuration is ``{"seed": seed, **config_to_dict(config)}``; its state holds the
regressor's own settings and seed (an MLPRegressor passed in may differ from the
configuration's), its fit count and target scale. As for DQN, the episode in progress is
rebuilt on load by retaking its actions (:func:`rlcore.deep.loop.progress_from_dict`).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from rlcore.configuration import config_from_dict, config_to_dict
from rlcore.deep.checkpoint import load_weights
from rlcore.deep.config import FittedQConfig
from rlcore.deep.loop import progress_from_dict, progress_to_dict
from rlcore.deep.networks import mlp_parameter_count
from rlcore.deep.regressors import MLPRegressor
from rlcore.envs import env_for_file
from rlcore.saving import SavedFile, load_file, save_file
from rlcore.seeding import generator_from_state, generator_state

if TYPE_CHECKING:
    from rlcore.deep.fitted_q import FittedQ

__all__ = ["load_fitted_q", "save_fitted_q"]


def _regressor_settings(regressor: MLPRegressor) -> dict[str, Any]:
    """The keyword arguments that rebuild ``regressor`` (unfitted)."""
    return {
        "hidden": list(regressor.hidden),
        "learning_rate": regressor.learning_rate,
        "batch_size": regressor.batch_size,
        "epochs": regressor.epochs,
        "min_steps": regressor.min_steps,
        "seed": regressor.seed,
    }


def save_fitted_q(agent: FittedQ, path: str | os.PathLike[str]) -> None:
    """Write ``agent`` (a FittedQ with the default regressor) to ``path`` atomically."""
    regressor = agent.regressor
    if not isinstance(regressor, MLPRegressor):
        raise ValueError(
            "only FittedQ with the default MLPRegressor can be saved; "
            f"got {type(regressor).__name__}"
        )
    arrays: dict[str, np.ndarray] = {
        "data/observations": np.asarray(agent.dataset_observations),
        "data/actions": np.asarray(agent.dataset_actions, dtype=np.int64),
        "data/rewards": np.asarray(agent.dataset_rewards, dtype=np.float64),
        "data/next_observations": np.asarray(agent.dataset_next_observations),
        "data/terminated": np.asarray(agent.dataset_terminated, dtype=np.float64),
    }
    loop_arrays, episode = progress_to_dict(
        agent, np.asarray(agent.progress.actions, dtype=np.int64)
    )
    arrays.update(loop_arrays)
    if regressor.network is not None:
        for name, tensor in regressor.network.state_dict().items():
            arrays[f"regressor/{name}"] = tensor.detach().numpy().copy()
    config = {"seed": agent.seed, **config_to_dict(agent.config)}
    state = {
        "regressor": {
            "settings": _regressor_settings(regressor),
            "fits": regressor.fits,
            "scale": list(regressor.scale),
        },
        "rounds": agent.rounds,
        "num_timesteps": agent.num_timesteps,
        "explore_rng": generator_state(agent.explore_rng),
        "episode": episode,
    }
    save_file(path, arrays, learner=type(agent).__name__, config=config, state=state,
              env=agent.env)


def _load_regressor(saved: SavedFile, regressor: MLPRegressor) -> None:
    """The fitted network and its target scale, the weights counted before they are built."""
    weights = saved.arrays_under("regressor/")
    if weights:
        features = int(saved.array("regressor/0.weight").shape[1])
        needed = mlp_parameter_count([features, *regressor.hidden, 1])
        held = sum(v.size for v in weights.values())
        if held != needed:
            raise ValueError(f"its regressor needs {needed} weights; the file holds {held}")
        regressor.network = regressor.build(features)
        load_weights(saved, "regressor/", regressor.network)
    fitted = saved.state["regressor"]
    mean, std = (float(value) for value in fitted["scale"])
    regressor.fits, regressor.scale = int(fitted["fits"]), (mean, std)


def load_fitted_q(
    cls: type[FittedQ], path: str | os.PathLike[str], env: gym.Env[Any, Any] | None
) -> FittedQ:
    """Rebuild the FittedQ saved at ``path``; runs no code from the file."""
    saved = load_file(path, learner=cls.__name__)
    env = env_for_file(saved, env)
    with saved.reading():
        settings = dict(saved.config)
        seed = settings.pop("seed")
        regressor = MLPRegressor(**saved.state["regressor"]["settings"])
        config = config_from_dict(FittedQConfig, settings, owner=cls.__name__)
        agent = cls(env, seed=seed, config=config, regressor=regressor)
        _load_regressor(saved, regressor)
        data = saved.arrays_under("data/")
        count = len(data["actions"])
        if any(len(values) != count for values in data.values()):
            raise ValueError("the data set's arrays have different lengths")
        agent.dataset_observations = list(data["observations"])
        agent.dataset_actions = [int(a) for a in data["actions"]]
        agent.dataset_rewards = [float(r) for r in data["rewards"]]
        agent.dataset_next_observations = list(data["next_observations"])
        agent.dataset_terminated = [float(t) for t in data["terminated"]]
        agent.rounds = int(saved.state["rounds"])
        agent.num_timesteps = int(saved.state["num_timesteps"])
        agent.explore_rng = generator_from_state(saved.state["explore_rng"])
        agent.progress = progress_from_dict(agent, saved.arrays, saved.state["episode"])
    return agent
