"""Environments: TabularEnv over a TabularMDP, the hallway, chains, grid worlds, bandits.

Importing this package registers them under ``rlcore/`` (``gymnasium.make("rlcore/Hallway-v0")``).
"""

from rlcore.envs.bandits import (
    Bandit,
    BanditEnv,
    BernoulliBandit,
    ContextualBandit,
    GaussianBandit,
    LinearContextualBandit,
)
from rlcore.envs.generators import ChainEnv, RandomMDPEnv, chain_mdp, random_mdp
from rlcore.envs.grid_world import ARROWS, GridWorldEnv, grid_world_mdp, open_grid_layout
from rlcore.envs.hallway import HallwayEnv, hallway_mdp
from rlcore.envs.registration import (
    ENVIRONMENTS,
    check_env_kwargs,
    env_for_file,
    make_registered,
    make_registered_vector,
    register_envs,
    registered_spec,
)
from rlcore.envs.tabular import TabularEnv, check_discrete_action
from rlcore.envs.toy_text import action_arrows, grid_shape, mdp_from_gymnasium
from rlcore.envs.wrappers import RandomStartWrapper

register_envs()

__all__ = [
    "ARROWS",
    "ENVIRONMENTS",
    "Bandit",
    "BanditEnv",
    "BernoulliBandit",
    "ChainEnv",
    "ContextualBandit",
    "GaussianBandit",
    "GridWorldEnv",
    "HallwayEnv",
    "LinearContextualBandit",
    "RandomMDPEnv",
    "RandomStartWrapper",
    "TabularEnv",
    "action_arrows",
    "chain_mdp",
    "check_discrete_action",
    "check_env_kwargs",
    "env_for_file",
    "grid_shape",
    "grid_world_mdp",
    "hallway_mdp",
    "make_registered",
    "make_registered_vector",
    "mdp_from_gymnasium",
    "open_grid_layout",
    "random_mdp",
    "register_envs",
    "registered_spec",
]
