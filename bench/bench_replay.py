"""Prioritized against uniform replay: rlcore's DQN on CartPole-v1, side by side in one run.

Two rows per seed, one torch thread, rlcore's DQN defaults (50,000 steps): uniform replay,
and the same with ``prioritized_replay=True`` (proportional, alpha 0.6, beta 0.4 -> 1 over
the horizon, eps 1e-6; Schaul et al., 2016). Every ``--eval-every`` steps (2,500) a
10-episode greedy evaluation runs (its time is not training time). The table reports, per
seed, environment steps per second of training, the first step at which an evaluation
reaches 475, and a final 20-episode greedy evaluation; then, per row, the medians, how many
seeds reached 475 and ended at 475 or more, and prioritized replay's steps per second as a
share of uniform replay's. Seeds run interleaved, so that drifting load hits both rows.

    .venv/bin/python bench/bench_replay.py            # 50,000 steps, 5 seeds (about 10 min quiet)
    .venv/bin/python bench/bench_replay.py --quick    # 6,000 steps, 2 seeds, smoke run
    .venv/bin/python bench/bench_replay.py --seeds 3 --only prioritized
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dqn import SOLVED, Run, run_rlcore
from common import print_table

ROWS: dict[str, dict[str, Any]] = {
    "uniform": {},
    "prioritized": {"prioritized_replay": True},
}


def seed_rows(label: str, runs: list[Run]) -> list[list[Any]]:
    rows = []
    for seed, run in enumerate(runs):
        first = run.first_solved()
        rows.append(
            [
                label,
                seed,
                round(run.steps_per_second),
                first[0] if first else "-",
                round(run.final, 1),
                round(run.train_seconds, 1),
                " ".join(str(round(mean)) for _, _, mean in run.evaluations),
            ]
        )
    return rows


def summary(label: str, runs: list[Run]) -> list[Any]:
    firsts = [first[0] for first in (run.first_solved() for run in runs) if first]
    return [
        label,
        round(statistics.median(run.steps_per_second for run in runs)),
        f"{len(firsts)}/{len(runs)}",
        round(statistics.median(firsts)) if firsts else "-",
        f"{sum(run.final >= SOLVED for run in runs)}/{len(runs)}",
        round(statistics.median(run.final for run in runs), 1),
        round(statistics.mean(run.final for run in runs), 1),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="6,000 steps, 2 seeds")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5)")
    parser.add_argument("--steps", type=int, default=None, help="steps per run (default 50,000)")
    parser.add_argument("--eval-every", type=int, default=None, help="steps between evaluations")
    parser.add_argument("--only", choices=list(ROWS), action="append")
    args = parser.parse_args()
    torch.set_num_threads(1)
    steps = args.steps or (6_000 if args.quick else 50_000)
    seeds = args.seeds or (2 if args.quick else 5)
    every = args.eval_every or (2_000 if args.quick else 2_500)
    chosen = args.only or list(ROWS)
    results: dict[str, list[Run]] = {label: [] for label in chosen}
    for seed in range(seeds):
        for label in chosen:
            results[label].append(run_rlcore(seed, steps, every, ROWS[label]))
            print(f"# {label} seed {seed}: {results[label][-1].train_seconds:.1f} s", flush=True)
    print(f"\nCartPole-v1, rlcore DQN defaults, {steps} steps, evaluation every {every} steps, "
          "one torch thread\n")
    headers = ["replay", "seed", "steps/s", "first 475", "final", "train s", "evals"]
    print_table(headers, [row for label in chosen for row in seed_rows(label, results[label])])
    print()
    print_table(
        ["replay", "median steps/s", "reached 475", "median first 475", "final >= 475",
         "median final", "mean final"],
        [summary(label, results[label]) for label in chosen],
    )
    if len(chosen) == 2:
        speeds = [summary(label, results[label])[1] for label in ("prioritized", "uniform")]
        print(f"\nsteps/s, prioritized / uniform: {speeds[0] / speeds[1]:.2f}")


if __name__ == "__main__":
    main()
