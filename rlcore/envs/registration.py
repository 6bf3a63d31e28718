"""rlcore's environments registered with Gymnasium under the ``rlcore/`` namespace."""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENVIRONMENTS", "register_envs"]

#: (id, entry point, default kwargs): one row per environment.
ENVIRONMENTS: tuple[tuple[str, str, dict[str, object]], ...] = (
    ("rlcore/Hallway-v0", "rlcore.envs.hallway:HallwayEnv", {}),
    ("rlcore/Chain-v0", "rlcore.envs.generators:ChainEnv", {}),
    ("rlcore/RandomMDP-v0", "rlcore.envs.generators:RandomMDPEnv", {}),
    ("rlcore/GridWorld-v0", "rlcore.envs.grid_world:GridWorldEnv", {}),
)


def register_envs() -> None:
    """Register every row of :data:`ENVIRONMENTS` (idempotent)."""
    for env_id, entry_point, kwargs in ENVIRONMENTS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, kwargs=dict(kwargs))
