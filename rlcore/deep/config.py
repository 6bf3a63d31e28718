"""DQNConfig: DQN's hyperparameters as one frozen dataclass, with Stable-Baselines3's names.

Names and meanings follow SB3's ``DQN`` wherever the concept is the same, so rl-zoo
settings carry over unchanged (``DQNConfig(**zoo_settings)``); in particular
``target_update_interval`` counts environment steps, as in SB3. The defaults are rlcore's
own, chosen (bench/bench_dqn.py) so that CartPole-v1 is solved within 50,000 steps and
stays solved, with a quarter of the zoo settings' arithmetic: a 128-128 network (a
quarter of the zoo's 256-256 multiply-adds) trained in short rounds (32 gradient steps
every 64 environment steps, the target synced before each round, so each round is one
fitted-Q backup), with the step size decaying linearly to 0 over the first budget so that
a solved policy stays solved.

>>> DQNConfig(learning_rate=2.3e-3, net_arch=(256, 256)).net_arch
(256, 256)

This module imports no torch (``import rlcore.deep.config`` loads only it), so that
experiment files and registries can describe deep learners without torch installed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = [
    "ARCHITECTURES",
    "LOSS_NAMES",
    "ZOO_CARTPOLE",
    "DQNConfig",
    "FittedQConfig",
    "config_from_dict",
]

#: The network layouts (rows of :data:`rlcore.deep.networks.NETWORKS`).
ARCHITECTURES = ("shared", "per_action", "per_state", "state_action")
#: The losses (rows of :data:`rlcore.deep.losses.LOSSES`).
LOSS_NAMES = ("squared", "huber")


def _positive_int(name: str, value: Any, *, allow: tuple[int, ...] = ()) -> None:
    if value in allow and not isinstance(value, bool):
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer; got {value!r}")


def _in_range(name: str, value: Any, low: float, high: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or not low <= value <= high
    ):
        raise ValueError(f"{name} must be a number in [{low:g}, {high:g}]; got {value!r}")


@dataclass(frozen=True)
class DQNConfig:
    """DQN's hyperparameters (validated on construction; errors quote the bad value)."""

    architecture: str = "shared"
    """Network layout: ``shared``, ``per_action``, ``per_state`` or ``state_action``."""
    learning_rate: float = 1e-3
    """Adam's step size (SB3: 1e-4; the zoo's CartPole: 2.3e-3)."""
    buffer_size: int = 100_000
    """k, the replay window (SB3: 1,000,000; the zoo's CartPole: 100,000)."""
    learning_starts: int = 1_000
    """Steps of uniformly random actions before the first gradient step (SB3: 100)."""
    batch_size: int = 64
    """n, experiences per gradient step (SB3: 32; zoo: 64)."""
    tau: float = 1.0
    """Target update theta' <- tau theta + (1 - tau) theta'; 1 is a hard copy (SB3: 1)."""
    gamma: float = 0.99
    """The discount (API.md)."""
    train_freq: int = 64
    """Train every this many environment steps (SB3: 4; zoo: 256)."""
    gradient_steps: int = 32
    """Gradient steps per training round; -1 means train_freq of them (SB3: 1; zoo: 128)."""
    target_update_interval: int = 64
    """Environment steps between target updates (SB3: 10,000; zoo: 10)."""
    exploration_fraction: float = 0.16
    """Share of the first learn call's steps over which epsilon decays (SB3: 0.1; zoo: 0.16)."""
    exploration_initial_eps: float = 1.0
    """Epsilon at step 0 (SB3: 1.0)."""
    exploration_final_eps: float = 0.04
    """Epsilon after the decay (SB3: 0.05; zoo: 0.04)."""
    max_grad_norm: float | None = 10.0
    """Clip the gradient's global L2 norm to this; None turns clipping off (SB3: 10)."""
    net_arch: tuple[int, ...] = field(default=(128, 128))
    """Hidden layer sizes of each network (SB3: [64, 64]; zoo: [256, 256])."""
    double: bool = False
    """Double DQN: a* = arg max Q_online(s'), bootstrap on Q_target(s', a*) (API.md)."""
    loss: str = "squared"
    """``squared`` (Definition 36, API.md's default) or ``huber`` (SB3's)."""
    exploration_steps: int | None = None
    """Fix the decay's length in steps instead of exploration_fraction x the first budget."""
    learning_rate_final: float | None = 0.0
    """The step size decays linearly to this over the first learn call's budget (None: off)."""
    check_finite: bool = True
    """Raise, naming the step, when a loss, Q-value or target is NaN or infinite."""

    def __post_init__(self) -> None:
        if self.architecture not in ARCHITECTURES:
            raise ValueError(
                f"architecture must be one of {', '.join(ARCHITECTURES)}; got {self.architecture!r}"
            )
        if self.loss not in LOSS_NAMES:
            raise ValueError(f"loss must be one of {', '.join(LOSS_NAMES)}; got {self.loss!r}")
        _in_range("learning_rate", self.learning_rate, 0.0, math.inf)
        if self.learning_rate_final is not None:
            _in_range("learning_rate_final", self.learning_rate_final, 0.0, math.inf)
        for name in ("buffer_size", "learning_starts", "batch_size", "train_freq"):
            _positive_int(
                name, getattr(self, name), allow=(0,) if name == "learning_starts" else ()
            )
        _positive_int("gradient_steps", self.gradient_steps, allow=(-1,))
        _positive_int("target_update_interval", self.target_update_interval)
        if self.exploration_steps is not None:
            _positive_int("exploration_steps", self.exploration_steps)
        _in_range("tau", self.tau, 0.0, 1.0)
        _in_range("gamma", self.gamma, 0.0, 1.0)
        for name in ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps"):
            _in_range(name, getattr(self, name), 0.0, 1.0)
        if self.max_grad_norm is not None:
            _in_range("max_grad_norm", self.max_grad_norm, 0.0, math.inf)
        sizes = tuple(self.net_arch)
        if not sizes or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in sizes):
            raise ValueError(f"net_arch must list positive layer sizes; got {self.net_arch!r}")
        object.__setattr__(self, "net_arch", sizes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields."""
        data = asdict(self)
        data["net_arch"] = list(self.net_arch)
        return data


def config_from_dict(data: dict[str, Any]) -> DQNConfig:
    """Rebuild a :class:`DQNConfig` from :meth:`DQNConfig.to_dict`."""
    values = dict(data)
    values["net_arch"] = tuple(values.get("net_arch", (64, 64)))
    return DQNConfig(**values)


#: rl-zoo's tuned CartPole-v1 settings (rl-baselines3-zoo, hyperparams/dqn.yml), which
#: carry over unchanged; with ``loss="huber"`` they are SB3's DQN exactly.
ZOO_CARTPOLE: dict[str, Any] = {
    "learning_rate": 2.3e-3,
    "batch_size": 64,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "gamma": 0.99,
    "target_update_interval": 10,
    "train_freq": 256,
    "gradient_steps": 128,
    "exploration_fraction": 0.16,
    "exploration_final_eps": 0.04,
    "net_arch": (256, 256),
    "learning_rate_final": None,
}


@dataclass(frozen=True)
class FittedQConfig:
    """FittedQ's hyperparameters (the default MLP regressor; API.md's names)."""

    points_per_iteration: int = 1000
    """m, the experiences gathered with Q_old per round."""
    gamma: float = 0.99
    """The discount."""
    epsilon: float = 0.1
    """Epsilon-greedy's rate while gathering."""

    def __post_init__(self) -> None:
        _positive_int("points_per_iteration", self.points_per_iteration)
        _in_range("gamma", self.gamma, 0.0, 1.0)
        _in_range("epsilon", self.epsilon, 0.0, 1.0)
