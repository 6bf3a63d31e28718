"""The chapter's bandit examples as code: Concept 62 (the horizon) and Concept 63 (luck).

Concept 62: how long to explore depends on the horizon. Exploring 3 turns finds an arm
paying 10 a turn; exploring 10 turns finds one paying 15; exploration itself pays 0.

>>> chapter_horizon_example()
{(15, 3): 120.0, (15, 10): 75.0, (100, 3): 970.0, (100, 10): 1350.0}

Concept 63: early bad luck with the best arm is never corrected by a greedy agent (it stops
pulling the arm, so it never learns better), while early good luck with a worse arm is
corrected (it keeps pulling the arm, so its estimate falls back to the truth).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from rlcore.bandits.action_values import ExploreThenCommit
from rlcore.bandits.plots import save_figure
from rlcore.bandits.runner import run_bandit_batch
from rlcore.envs.bandits import GaussianBandit
from rlcore.seeding import make_rng, spawn_seeds

__all__ = [
    "CHAPTER_REWARD_AFTER_EXPLORING",
    "ExplorationSweep",
    "LuckStudy",
    "chapter_horizon_example",
    "exploration_sweep",
    "explore_then_exploit_total",
    "luck_study",
    "plot_exploration_sweep",
    "plot_luck_study",
]

CHAPTER_REWARD_AFTER_EXPLORING: dict[int, float] = {3: 10.0, 10: 15.0}
"""Concept 62's numbers: the per-turn reward of the best arm found after exploring n turns.

Reconstructed from the chapter's totals: 3 x 0 + 12 x 10 = 120 and 10 x 0 + 5 x 15 = 75 at
horizon 15; 3 x 0 + 97 x 10 = 970 and 10 x 0 + 90 x 15 = 1350 at horizon 100."""


def explore_then_exploit_total(
    horizon: int, explore_turns: int, reward_after_exploring: float,
    reward_while_exploring: float = 0.0,
) -> float:
    """Return the total reward of exploring ``explore_turns`` turns, then exploiting.

    ``explore_turns * reward_while_exploring + (horizon - explore_turns) * reward_after_exploring``.
    """
    if not 0 <= explore_turns <= horizon:
        raise ValueError(f"explore_turns must be in [0, horizon={horizon}]; got {explore_turns}")
    exploit_turns = horizon - explore_turns
    return float(explore_turns * reward_while_exploring + exploit_turns * reward_after_exploring)


def chapter_horizon_example(horizons: Sequence[int] = (15, 100)) -> dict[tuple[int, int], float]:
    """Return Concept 62's totals, keyed by (horizon, explore turns)."""
    return {
        (horizon, turns): explore_then_exploit_total(horizon, turns, reward)
        for horizon in horizons
        for turns, reward in CHAPTER_REWARD_AFTER_EXPLORING.items()
    }


@dataclass(frozen=True, eq=False)
class ExplorationSweep:
    """Mean total reward of explore-then-commit for each horizon and exploration length."""

    horizons: np.ndarray
    """Horizons, shape (H,)."""
    explore_steps: np.ndarray
    """Exploration lengths (turns), shape (E,)."""
    mean_total_reward: np.ndarray
    """Mean over seeds of the total reward, shape (H, E)."""

    def best_explore_steps(self) -> dict[int, int]:
        """Return the exploration length with the highest mean total reward, per horizon."""
        best = self.explore_steps[np.nanargmax(self.mean_total_reward, axis=1)]
        return {int(h): int(e) for h, e in zip(self.horizons, best, strict=False)}


def exploration_sweep(
    means: Sequence[float] = tuple(np.linspace(0.0, 15.0, 10)),
    *,
    horizons: Sequence[int] = (15, 100),
    explore_steps: Sequence[int] = tuple(range(0, 41, 2)),
    reward_std: float = 5.0,
    num_seeds: int = 2000,
    seed: int = 0,
) -> ExplorationSweep:
    """Simulate Concept 62 with real arms: explore-then-commit on Gaussian arms, swept.

    Exploration here pays what the explored arms pay; lengths beyond a horizon are skipped
    (reported as NaN). Each cell plays ``num_seeds`` batched seeds.
    """
    bandit = GaussianBandit(means, reward_std)
    table = np.full((len(horizons), len(explore_steps)), np.nan)
    seeds = spawn_seeds(seed, table.size)
    for row, horizon in enumerate(horizons):
        for column, steps in enumerate(explore_steps):
            if steps > horizon:
                continue
            agent = ExploreThenCommit(bandit.num_arms, int(steps))
            child = seeds[row * len(explore_steps) + column]
            result = run_bandit_batch(bandit, agent, int(horizon), num_seeds=num_seeds, seed=child)
            table[row, column] = result.total_rewards.mean()
    return ExplorationSweep(np.asarray(horizons), np.asarray(explore_steps), table)


def plot_exploration_sweep(sweep: ExplorationSweep, path: str | os.PathLike[str]) -> None:
    """Plot mean total reward per turn against the exploration length, one line per horizon."""
    figure = Figure(figsize=(6.4, 4.0))
    axes = figure.add_subplot()
    for horizon, row in zip(sweep.horizons, sweep.mean_total_reward, strict=False):
        axes.plot(sweep.explore_steps, row / horizon, marker="o", label=f"horizon {horizon}")
    axes.set_xlabel("exploration turns before committing")
    axes.set_ylabel("mean reward per turn")
    axes.legend()
    save_figure(figure, path)


@dataclass(frozen=True, eq=False)
class LuckStudy:
    """How often early luck misleads a greedy and an explore-then-commit agent (2 arms)."""

    exploration_pulls: np.ndarray
    """Pulls of each arm before acting on the estimates, shape (M,)."""
    greedy_bad_luck: np.ndarray
    """Fraction of runs where the best arm had bad luck and the greedy agent ended on the worse
    arm."""
    greedy_good_luck: np.ndarray
    """Fraction of runs where, without bad luck of the best arm, the worse arm looked better
    after exploring (its good luck) and the greedy agent ended on it."""
    commit_bad_luck: np.ndarray
    """As ``greedy_bad_luck``, for explore-then-commit (which never revisits its choice)."""
    commit_good_luck: np.ndarray
    """As ``greedy_good_luck``, for explore-then-commit."""


def _greedy_final_arm(
    estimates: np.ndarray, counts: np.ndarray, means: np.ndarray, rounds: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Play greedy on sample averages for ``rounds`` rounds (ties at random); return last arms."""
    runs = np.arange(estimates.shape[0])
    arms = np.zeros(estimates.shape[0], dtype=np.intp)
    for _ in range(rounds):
        noise = rng.random(estimates.shape) * 1e-9  # breaks exact ties uniformly at random
        tied = estimates == estimates.max(axis=1, keepdims=True)
        arms = (estimates + noise * tied).argmax(axis=1)
        rewards = (rng.random(arms.size) < means[arms]).astype(float)
        counts[runs, arms] += 1.0
        estimates[runs, arms] += (rewards - estimates[runs, arms]) / counts[runs, arms]
    return arms


def luck_study(
    means: tuple[float, float] = (0.6, 0.4),
    *,
    exploration_pulls: Sequence[int] = tuple(range(1, 16)),
    horizon: int = 500,
    num_runs: int = 2000,
    seed: int = 0,
) -> LuckStudy:
    """Measure Concept 63: bad luck with the best arm versus good luck with a worse arm.

    Arm 0 (mean ``means[0]``) is the best. Each agent first pulls each arm ``m`` times; the
    arm with the higher average (ties at random) is preferred. A run that prefers the worse
    arm was misled either by *bad luck*: the best arm's average fell to or below the worse arm's
    true mean, or else by *good luck*: the worse arm's average rose above the best arm's.
    The greedy agent then keeps pulling the arm with the higher average (and updating it)
    until ``horizon``; explore-then-commit commits to its preference for good. Returned:
    the fraction of runs that end on the worse arm, split by cause.
    """
    true_means = np.asarray(means, dtype=float)
    if true_means.shape != (2,) or not true_means[0] > true_means[1]:
        raise ValueError(f"means must be (best, worse) with best > worse; got {means}")
    columns: list[list[float]] = [[], [], [], []]
    children = spawn_seeds(seed, len(exploration_pulls))
    for pulls, child in zip(exploration_pulls, children, strict=True):
        rng = make_rng(child)
        estimates = rng.binomial(pulls, true_means, size=(num_runs, 2)) / pulls
        bad_luck = estimates[:, 0] <= true_means[1]
        tie = estimates[:, 1] == estimates[:, 0]
        prefers_worse = (estimates[:, 1] > estimates[:, 0]) | (tie & (rng.random(num_runs) < 0.5))
        counts = np.full((num_runs, 2), float(pulls))
        final = _greedy_final_arm(estimates, counts, true_means, horizon - 2 * pulls, rng)
        greedy_worse = final == 1
        outcomes = (greedy_worse & bad_luck, greedy_worse & ~bad_luck,
                    prefers_worse & bad_luck, prefers_worse & ~bad_luck)
        for column, values in zip(columns, outcomes, strict=False):
            column.append(float(values.mean()))
    return LuckStudy(np.asarray(exploration_pulls), *(np.asarray(column) for column in columns))


def plot_luck_study(study: LuckStudy, path: str | os.PathLike[str]) -> None:
    """Plot the four luck rates against the number of exploration pulls per arm."""
    figure = Figure(figsize=(6.4, 4.0))
    axes = figure.add_subplot()
    pulls = study.exploration_pulls
    axes.plot(pulls, study.greedy_bad_luck, "o-", label="greedy: best arm's bad luck, never undone")
    axes.plot(pulls, study.greedy_good_luck, "s-", label="greedy: worse arm's good luck, undone")
    axes.plot(pulls, study.commit_bad_luck, "o--", label="commit: best arm's bad luck")
    axes.plot(pulls, study.commit_good_luck, "s--", label="commit: worse arm's good luck")
    axes.set_xlabel("exploration pulls per arm")
    axes.set_ylabel("fraction of runs ending on the worse arm")
    axes.legend(fontsize=8)
    save_figure(figure, path)
