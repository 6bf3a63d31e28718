"""Model-based benchmarks: re-planning cost per step, warm versus cold; sample efficiency.

    python bench/bench_model_based.py            # full: 100, 10^3, 10^4 states; 20-seed table
    python bench/bench_model_based.py --quick    # smoke run: small sizes, 2 seeds, short budgets

Re-planning: an estimated model of a random MDP (4 actions, 5 successors per pair) is
built from 5 observed transitions per pair, solved once from V = 0 (cold), then, for each
of a few further steps, one more transition is observed, the model rebuilt
(``TransitionCounts.to_mdp``, maximum likelihood) and re-solved by value iteration
warm-started from the previous values, as ModelBasedAgent does (planning_tol 1e-6).
Times are medians; the machine may be shared, so compare the ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from rlcore.envs import random_mdp
from rlcore.experiments.model_based_comparison import sample_efficiency_table
from rlcore.mdp import TabularMDP, value_iteration
from rlcore.model_based import TransitionCounts

TOL = 1e-6
GAMMA = 0.95


def _sample(mdp: TabularMDP, row: int, rng: np.random.Generator) -> int:
    matrix = mdp.transition_matrix
    start, end = matrix.indptr[row], matrix.indptr[row + 1]
    probabilities = matrix.data[start:end]
    index = int(np.searchsorted(np.cumsum(probabilities), rng.random() * probabilities.sum()))
    return int(matrix.indices[start + min(index, end - start - 1)])


def _observe(counts: TransitionCounts, mdp: TabularMDP, row: int, rng: np.random.Generator) -> None:
    state, action = divmod(row, mdp.num_actions)
    counts.observe(state, action, float(mdp.rewards[state, action]), _sample(mdp, row, rng))


def replanning(num_states: int, steps: int) -> dict[str, float]:
    truth = random_mdp(num_states, 4, gamma=GAMMA, branching=5, seed=0)
    rng = np.random.default_rng(0)
    counts = TransitionCounts(num_states, 4)
    for row in range(num_states * 4):
        for _ in range(5):
            _observe(counts, truth, row, rng)
    values = value_iteration(counts.to_mdp(GAMMA, smoothing=0.0), tol=TOL).values
    builds, warm_times, cold_times, warm_sweeps, cold_sweeps = [], [], [], [], []
    for _ in range(steps):
        _observe(counts, truth, int(rng.integers(num_states * 4)), rng)
        start = time.perf_counter()
        model = counts.to_mdp(GAMMA, smoothing=0.0)
        builds.append(time.perf_counter() - start)
        start = time.perf_counter()
        cold = value_iteration(model, tol=TOL)
        cold_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        warm = value_iteration(model, tol=TOL, initial_values=values)
        warm_times.append(time.perf_counter() - start)
        values = warm.values
        cold_sweeps.append(cold.iterations)
        warm_sweeps.append(warm.iterations)
    build, warm_time, cold_time = (statistics.median(x) for x in (builds, warm_times, cold_times))
    return {
        "states": num_states,
        "build ms": 1e3 * build,
        "cold solve ms": 1e3 * cold_time,
        "cold sweeps": statistics.median(cold_sweeps),
        "warm solve ms": 1e3 * warm_time,
        "warm sweeps": statistics.median(warm_sweeps),
        "re-plan ms (build + warm)": 1e3 * (build + warm_time),
        "cold / warm solve": cold_time / warm_time,
        "cold / warm re-plan": (build + cold_time) / (build + warm_time),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--workers", type=int, default=1, help="processes for the table")
    parser.add_argument("--skip-table", action="store_true", help="only the re-planning cost")
    arguments = parser.parse_args()
    sizes = (100, 1000) if arguments.quick else (100, 1000, 10_000)
    rows = [replanning(size, 5 if arguments.quick else 30) for size in sizes]
    names = list(rows[0])
    print("Re-planning cost per step (value iteration, tol 1e-6, gamma 0.95)")
    print(" | ".join(names))
    for row in rows:
        print(" | ".join(f"{row[name]:.3g}" for name in names))
    if arguments.skip_table:
        return
    print()
    if arguments.quick:
        problems = ("hallway-4", "hallway-10, step -1")
        table = sample_efficiency_table(
            seeds=2, scale=0.05, problems=problems, workers=arguments.workers
        )
    else:
        table = sample_efficiency_table(seeds=20, workers=arguments.workers)
    print(f"Sample efficiency ({table.seeds} seeds)")
    print(table.to_markdown())


if __name__ == "__main__":
    main()
