"""Regenerate the bandit pages' figures: ``python docs/make_bandit_figures.py``.

Writes docs/figures/bandits-regret.png, bandits-concept-62.png and bandits-concept-63.png
from seeded simulations, so the committed PNGs are reproducible.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIGURES = Path(__file__).resolve().parent / "figures"


def make_figures(folder: Path = FIGURES) -> list[Path]:
    """Run the simulations behind the bandit pages and write their figures into ``folder``."""
    from rlcore.bandits import KLUCB, UCB1, EpsilonGreedy, ThompsonSampling, run_bandit_batch
    from rlcore.bandits.chapter import (
        exploration_sweep,
        luck_study,
        plot_exploration_sweep,
        plot_luck_study,
    )
    from rlcore.bandits.plots import plot_regret
    from rlcore.envs.bandits import BernoulliBandit

    folder.mkdir(parents=True, exist_ok=True)
    means = np.linspace(0.1, 0.9, 10)
    env = BernoulliBandit(means)
    agents = {"epsilon-greedy 0.1": EpsilonGreedy(10, 0.1), "UCB1": UCB1(10),
              "KL-UCB": KLUCB(10), "Thompson": ThompsonSampling(10)}
    results = {label: run_bandit_batch(env, agent, 10_000, num_seeds=100, seed=0)
               for label, agent in agents.items()}
    paths = [folder / "bandits-regret.png", folder / "bandits-concept-62.png",
             folder / "bandits-concept-63.png"]
    plot_regret(results, means, paths[0])
    plot_exploration_sweep(exploration_sweep(), paths[1])
    plot_luck_study(luck_study(), paths[2])
    return paths


if __name__ == "__main__":
    for path in make_figures():
        print(f"wrote {path}")
