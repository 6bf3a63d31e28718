"""Deep Q-learning: Q-networks in the chapter's layouts, replay, DQN and fitted Q-learning.

The only package of rlcore that imports torch (install the extra ``rlcore[deep]``). Names
are loaded on first use, so ``import rlcore.deep.config`` (the hyperparameter dataclasses,
for experiment files and registries) works without torch.

>>> from rlcore.envs import ChainEnv
>>> agent = DQN(ChainEnv(4), architecture="per_action", net_arch=(8,), seed=0)
>>> agent.predict(0) in (0, 1)
True
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rlcore.deep.batched import BatchedDQN
    from rlcore.deep.cem import cem_argmax
    from rlcore.deep.config import ARCHITECTURES, ZOO_CARTPOLE, DQNConfig, FittedQConfig
    from rlcore.deep.dqn import DQN
    from rlcore.deep.fitted_q import FittedQ
    from rlcore.deep.losses import LOSSES, huber, squared_error, td_targets
    from rlcore.deep.networks import (
        PerActionQNetwork,
        PerStateQNetwork,
        QNetwork,
        SharedQNetwork,
        StateActionQNetwork,
        build_q_network,
    )
    from rlcore.deep.regressors import MLPRegressor
    from rlcore.deep.replay import ReplayBatch, ReplayBuffer

#: public name -> the module that defines it.
_MODULES = {
    "ARCHITECTURES": "config",
    "ZOO_CARTPOLE": "config",
    "DQNConfig": "config",
    "FittedQConfig": "config",
    "BatchedDQN": "batched",
    "DQN": "dqn",
    "FittedQ": "fitted_q",
    "LOSSES": "losses",
    "huber": "losses",
    "squared_error": "losses",
    "td_targets": "losses",
    "PerActionQNetwork": "networks",
    "PerStateQNetwork": "networks",
    "QNetwork": "networks",
    "SharedQNetwork": "networks",
    "StateActionQNetwork": "networks",
    "build_q_network": "networks",
    "cem_argmax": "cem",
    "MLPRegressor": "regressors",
    "ReplayBatch": "replay",
    "ReplayBuffer": "replay",
}

__all__ = [
    "ARCHITECTURES",
    "DQN",
    "LOSSES",
    "ZOO_CARTPOLE",
    "BatchedDQN",
    "DQNConfig",
    "FittedQ",
    "FittedQConfig",
    "MLPRegressor",
    "PerActionQNetwork",
    "PerStateQNetwork",
    "QNetwork",
    "ReplayBatch",
    "ReplayBuffer",
    "SharedQNetwork",
    "StateActionQNetwork",
    "build_q_network",
    "cem_argmax",
    "huber",
    "squared_error",
    "td_targets",
]


def __getattr__(name: str) -> Any:
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module 'rlcore.deep' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"rlcore.deep.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_MODULES])
