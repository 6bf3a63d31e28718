"""rlcore: reinforcement learning from exact MDP solvers to bandits, with exact diagnostics.

>>> import rlcore
>>> env = rlcore.HallwayEnv()
>>> solution = rlcore.value_iteration(env.mdp)
>>> solution.policy[:4].tolist()  # right, right, right, right
[1, 1, 1, 1]
"""

from rlcore.envs import (
    ChainEnv,
    GridWorldEnv,
    HallwayEnv,
    RandomMDPEnv,
    TabularEnv,
    chain_mdp,
    grid_world_mdp,
    hallway_mdp,
    mdp_from_gymnasium,
    random_mdp,
)
from rlcore.mdp import (
    FiniteHorizonSolution,
    Solution,
    TabularMDP,
    backward_induction,
    greedy_policy,
    policy_evaluation,
    policy_iteration,
    q_from_values,
    value_iteration,
)
from rlcore.seeding import make_rng, spawn_seeds
from rlcore.version import __version__

__all__ = [
    "ChainEnv",
    "FiniteHorizonSolution",
    "GridWorldEnv",
    "HallwayEnv",
    "RandomMDPEnv",
    "Solution",
    "TabularEnv",
    "TabularMDP",
    "__version__",
    "backward_induction",
    "chain_mdp",
    "greedy_policy",
    "grid_world_mdp",
    "hallway_mdp",
    "make_rng",
    "mdp_from_gymnasium",
    "policy_evaluation",
    "policy_iteration",
    "q_from_values",
    "random_mdp",
    "spawn_seeds",
    "value_iteration",
]
