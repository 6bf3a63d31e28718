"""Catastrophic forgetting, shown (section 13.2.10-11): online updates, replay, small windows.

:class:`PhasedEnv` is visited in phases: during phase 0 every episode starts in the left
half of the state space [-1, 0], during phase 1 in the right half [0, 1]. Each episode is
one step, paying r(s, a) = sin(pi s) for action 0 and cos(pi s) for action 1, so Q(s, a) =
r(s, a) exactly (any gamma) and the error of a Q-network is measurable everywhere.
:func:`forgetting_experiment` trains the same network through both phases three ways:
online (each gradient step on the latest experience only: no replay), with a replay
window that holds both phases, and with a window too small to hold phase 0 at the end,
then measures the error on the phase-0 states after each phase. Shapes: observations (1,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.deep.config import DQNConfig
from rlcore.deep.dqn import DQN

__all__ = [
    "ForgettingRow",
    "PhasedEnv",
    "forgetting_experiment",
    "forgetting_table",
    "true_q_values",
]


def true_q_values(states: np.ndarray) -> np.ndarray:
    """Q(s, .) = (sin(pi s), cos(pi s)) for states (N,): (N, 2)."""
    return np.stack([np.sin(math.pi * states), np.cos(math.pi * states)], axis=1)


class PhasedEnv(gym.Env[np.ndarray, Any]):
    """One-step episodes whose start states come from the half of [-1, 1] of the phase.

    ## Description
    A regression problem in RL clothing: the state is a point s, the reward of each of two
    actions a smooth function of s, and the episode ends after one step.

    ## Action Space
    ``Discrete(2)``.

    ## Observation Space
    ``Box(-1, 1, (1,))``.

    ## Starting State
    Uniform on [-1, 0] in phase 0 and on [0, 1] in phase 1 (set ``env.phase``).

    ## Rewards
    sin(pi s) for action 0, cos(pi s) for action 1.

    ## Episode End
    Terminated after every step.

    ## Arguments
    None; the attribute ``phase`` (0 or 1) selects the half.
    """

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space: Any = gym.spaces.Discrete(2)
        self.phase = 0
        self._state = np.zeros(1, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Draw s uniformly from the current phase's half."""
        super().reset(seed=seed)
        low = -1.0 if self.phase == 0 else 0.0
        self._state = np.array([low + self.np_random.random()], dtype=np.float32)
        return self._state.copy(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Pay r(s, a) and end the episode."""
        reward = float(true_q_values(self._state.astype(np.float64))[0, int(action)])
        return self._state.copy(), reward, True, False, {}


@dataclass(frozen=True)
class ForgettingRow:
    """Errors on the phase-0 states [-1, 0] of one way of training."""

    setting: str
    """``online``, ``replay`` or ``small window``."""
    error_after_phase_0: float
    """Root mean squared error of Q on [-1, 0] after phase 0."""
    error_after_phase_1: float
    """The same after phase 1 (which never visits [-1, 0])."""
    policy_after_phase_1: float
    """Share of phase-0 states where the greedy action is the optimal one, after phase 1."""


def _measure(agent: DQN, states: np.ndarray) -> tuple[float, float]:
    with torch.inference_mode():
        q = agent.q_network(torch.as_tensor(states, dtype=torch.float32)[:, None]).numpy()
    truth = true_q_values(states)
    rmse = float(np.sqrt(np.mean((q - truth) ** 2)))
    return rmse, float(np.mean(q.argmax(axis=1) == truth.argmax(axis=1)))


def forgetting_experiment(steps_per_phase: int = 3000, *, seed: int = 0) -> list[ForgettingRow]:
    """Train one network through phase 0 then phase 1, three ways; errors on phase 0's states.

    Every setting takes one gradient step per environment step with the same network
    (64-64), optimiser and step size; they differ only in what each step learns from:
    ``online`` the latest experience (a window of 1, batch of 1), ``replay`` a batch of 32
    from a window holding both phases, ``small window`` a batch of 32 from a window of a
    fifth of a phase, which holds only phase-1 experience by the end.
    """
    settings: dict[str, dict[str, Any]] = {
        "online": {"buffer_size": 1, "batch_size": 1},
        "replay": {"buffer_size": 2 * steps_per_phase, "batch_size": 32},
        "small window": {"buffer_size": max(1, steps_per_phase // 5), "batch_size": 32},
    }
    states = np.linspace(-1.0, 0.0, 201)
    rows = []
    for name, extra in settings.items():
        env = PhasedEnv()
        config = DQNConfig(
            gamma=0.0,
            learning_rate=1e-3,
            learning_starts=0,
            train_freq=1,
            gradient_steps=1,
            learning_rate_final=None,
            exploration_initial_eps=1.0,
            exploration_final_eps=1.0,
            net_arch=(64, 64),
            **extra,
        )
        agent = DQN(env, seed=seed, config=config)
        agent.learn(steps_per_phase)
        after_phase_0, _ = _measure(agent, states)
        env.phase = 1
        agent.learn(steps_per_phase)
        after_phase_1, policy = _measure(agent, states)
        rows.append(ForgettingRow(name, after_phase_0, after_phase_1, policy))
    return rows


def forgetting_table(steps_per_phase: int = 3000, *, seeds: int = 3) -> str:
    """The docs page's table: the mean over ``seeds`` seeds of each row, as Markdown."""
    runs = [forgetting_experiment(steps_per_phase, seed=seed) for seed in range(seeds)]
    lines = [
        "| training | RMSE on [-1, 0] after phase 0 | after phase 1 "
        "| greedy correct after phase 1 |",
        "| --- | --- | --- | --- |",
    ]
    for index, row in enumerate(runs[0]):
        same = [run[index] for run in runs]
        lines.append(
            f"| {row.setting} | {np.mean([r.error_after_phase_0 for r in same]):.3f} "
            f"| {np.mean([r.error_after_phase_1 for r in same]):.3f} "
            f"| {np.mean([r.policy_after_phase_1 for r in same]):.0%} |"
        )
    return "\n".join(lines)
