"""Playing bandits: one run round by round, or many seeds at once as arrays.

Regret is the cumulative *expected* regret computed from the arms' true means,
``regret[t] = sum_{s <= t} (mu* - mu_{a_s})`` (per context: ``mu*(c_s) - mu_{a_s}(c_s)``), so
the curve carries no reward noise.

>>> from rlcore.bandits.ucb import UCB1
>>> from rlcore.envs.bandits import BernoulliBandit
>>> result = run_bandit(BernoulliBandit([0.2, 0.5, 0.8]), UCB1(3), horizon=1000, seed=0)
>>> result.arms.shape, bool(result.regret[-1] < 0.6 * 1000 * 0.3)
((1000,), True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

import numpy as np

from rlcore.protocols import BanditAgent
from rlcore.seeding import make_rng, spawn_seeds
from rlcore.validation import check_integer

__all__ = [
    "BanditResult",
    "BatchedBanditResult",
    "check_same_arms",
    "regret_interval",
    "run_bandit",
    "run_bandit_batch",
]


@dataclass(frozen=True, eq=False)
class BanditResult:
    """One run: what was pulled, what it paid, and the regret after each round."""

    arms: np.ndarray
    """Arm pulled in each round, shape (T,), int64."""
    rewards: np.ndarray
    """Reward received in each round, shape (T,)."""
    regret: np.ndarray
    """Cumulative expected regret after each round, shape (T,)."""

    @property
    def final_regret(self) -> float:
        """The cumulative expected regret after the last round."""
        return float(self.regret[-1]) if self.regret.size else 0.0


@dataclass(frozen=True, eq=False)
class BatchedBanditResult:
    """Many seeds of one configuration: regret curves sampled at ``rounds``."""

    rounds: np.ndarray
    """Rounds (1-based counts of pulls) at which regret was recorded, shape (R,)."""
    regret: np.ndarray
    """Cumulative expected regret of each seed at each recorded round, shape (N, R)."""
    total_rewards: np.ndarray
    """Sum of the rewards each seed received, shape (N,)."""

    @property
    def final_regret(self) -> np.ndarray:
        """Each seed's regret after the last round, shape (N,)."""
        return self.regret[:, -1]

    @property
    def mean_regret(self) -> np.ndarray:
        """The regret curve averaged over seeds, shape (R,)."""
        return self.regret.mean(axis=0)


def check_same_arms(env: Any, agent: Any) -> None:
    """Refuse an agent that plays another number of arms than the bandit has."""
    agent_arms, env_arms = getattr(agent, "num_arms", None), getattr(env, "num_arms", None)
    if agent_arms is not None and env_arms is not None and int(agent_arms) != int(env_arms):
        raise ValueError(
            f"the agent {type(agent).__name__} plays {agent_arms} arms; the bandit has "
            f"{env_arms}: build the agent with num_arms={env_arms}"
        )


def run_bandit(env: Any, agent: BanditAgent, horizon: int, *, seed: int = 0) -> BanditResult:
    """Play ``agent`` against ``env`` for ``horizon`` rounds: select, pull, update.

    ``seed`` restarts the environment's reward (and context) stream, so the run is
    reproducible whatever was pulled before; the agent's own randomness comes from the seed
    it was built with. Contextual environments (those with ``draw_context``) pass each
    round's context to ``select`` and ``update``.
    """
    horizon = check_integer(horizon, "horizon", minimum=0)
    check_same_arms(env, agent)
    env.reseed(seed)
    if hasattr(env, "draw_context"):
        return _run_contextual(env, agent, horizon)
    select, update, pull = agent.select, agent.update, env.pull
    arms: list[int] = [0] * horizon
    rewards: list[float] = [0.0] * horizon
    for turn in range(horizon):
        arm = select()
        reward = pull(arm)
        update(arm, reward)
        arms[turn] = arm
        rewards[turn] = reward
    arm_array = np.array(arms, dtype=np.int64)
    gaps = env.optimal_mean - np.asarray(env.means, dtype=float)
    return BanditResult(arm_array, np.array(rewards, dtype=float), np.cumsum(gaps[arm_array]))


def _run_contextual(env: Any, agent: BanditAgent, horizon: int) -> BanditResult:
    arms = np.zeros(horizon, dtype=np.int64)
    rewards = np.zeros(horizon)
    gaps = np.zeros(horizon)
    for turn in range(horizon):
        context = env.draw_context()
        arm = agent.select(context)
        reward = env.pull(arm, context)
        agent.update(arm, reward, context)
        means = env.context_means(context)
        arms[turn], rewards[turn], gaps[turn] = arm, reward, means.max() - means[arm]
    return BanditResult(arms, rewards, np.cumsum(gaps))


def _record_rounds(horizon: int, record_every: int | None) -> np.ndarray:
    every = record_every if record_every is not None else max(1, horizon // 1000)
    every = check_integer(every, "record_every", minimum=1)
    return np.unique(np.append(np.arange(every, horizon + 1, every), horizon)).astype(np.int64)


def _play_block(
    env: Any, agent: Any, horizon: int, num_seeds: int, seed: int, rounds: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Play one block of seeds with one generator; return (regret history, total rewards)."""
    rng = make_rng(seed)
    policy = agent.batched(num_seeds, rng)
    gaps = env.optimal_mean - np.asarray(env.means, dtype=float)
    regret, totals = np.zeros(num_seeds), np.zeros(num_seeds)
    history = np.empty((num_seeds, rounds.size))
    record_at = {int(turn) - 1: index for index, turn in enumerate(rounds)}
    select, update, sample = policy.select, policy.update, env.sample_rewards
    for turn in range(horizon):
        arms = select(turn)
        rewards = sample(arms, rng)
        update(rewards)
        regret += gaps[arms]
        totals += rewards
        index = record_at.get(turn)
        if index is not None:
            history[:, index] = regret
    return history, totals


def run_bandit_batch(
    env: Any,
    agent: Any,
    horizon: int,
    *,
    num_seeds: int,
    seed: int = 0,
    record_every: int | None = None,
    block_size: int = 1000,
    workers: int = 1,
) -> BatchedBanditResult:
    """Play ``num_seeds`` independent copies of ``agent`` against ``env`` at once, as arrays.

    ``agent`` is a configured online agent offering ``batched`` (EpsilonGreedy,
    ExploreThenCommit, UCB1, KLUCB, ThompsonSampling); its hyperparameters are used, its
    learned state is not. Each copy follows the online agent's rules, so the results are
    identical in distribution to ``num_seeds`` calls of :func:`run_bandit`. Seeds are played
    in blocks of ``block_size``, block ``b`` drawing from ``spawn_seeds(seed, B)[b]``; the
    blocks run in ``workers`` processes. Results depend on ``seed`` and ``block_size`` only,
    never on ``workers``. Regret is recorded every ``record_every`` rounds (default:
    ``horizon // 1000``) and after the last.
    """
    horizon = check_integer(horizon, "horizon", minimum=1)
    num_seeds = check_integer(num_seeds, "num_seeds", minimum=1)
    block_size = check_integer(block_size, "block_size", minimum=1)
    workers = check_integer(workers, "workers", minimum=1)
    check_same_arms(env, agent)
    if not hasattr(agent, "batched"):
        raise TypeError(f"{type(agent).__name__} has no batched form; use run_bandit per seed")
    if not hasattr(env, "sample_rewards"):
        raise TypeError(f"{type(env).__name__} cannot be played batched (no sample_rewards)")
    rounds = _record_rounds(horizon, record_every)
    sizes = [min(block_size, num_seeds - start) for start in range(0, num_seeds, block_size)]
    seeds = spawn_seeds(seed, len(sizes))
    arguments = [
        (env, agent, horizon, size, child, rounds)
        for size, child in zip(sizes, seeds, strict=True)
    ]
    blocks = _run_blocks(arguments, workers)
    history = np.concatenate([block[0] for block in blocks])
    totals = np.concatenate([block[1] for block in blocks])
    return BatchedBanditResult(rounds, history, totals)


def _run_blocks(
    arguments: Sequence[tuple[Any, ...]], workers: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    if workers == 1 or len(arguments) == 1:
        return [_play_block(*item) for item in arguments]
    with ProcessPoolExecutor(min(workers, len(arguments)), mp_context=get_context("spawn")) as pool:
        return list(pool.map(_play_block, *zip(*arguments, strict=False)))


def regret_interval(final_regret: np.ndarray, *, z: float = 1.96) -> tuple[float, float, float]:
    """Return (mean, low, high): the mean over seeds and its normal-approximation interval."""
    values = np.asarray(final_regret, dtype=float)
    mean = float(values.mean())
    if values.size < 2:
        return mean, mean, mean
    half_width = z * float(values.std(ddof=1)) / math.sqrt(values.size)
    return mean, mean - half_width, mean + half_width
