"""Experiment runner benchmark: store overhead per logged metric, and process-backend speed-up.

    python bench/bench_experiments.py            # the full run (about a minute)
    python bench/bench_experiments.py --quick    # a smoke run (seconds)

1. Rows per second logged through :class:`rlcore.experiments.store.MetricWriter` (SQLite in
   WAL mode, one transaction per batch) for several batch sizes, against a plain
   ``csv.writer`` writing the same rows to a file, and against one SQLite transaction per row.
2. Wall time of a grid of 20 tabular runs (Q-learning on FrozenLake) on the serial and the
   process backend (one worker per core), every seed alone (``batch=False``), and the
   speed-up.
3. Seeds in batches: an experiment of 1,000 seeds of Q-learning on FrozenLake 4x4 (20,000
   steps each, exact gaps every 2,000 steps, no Monte Carlo evaluation), run by the runner
   with its batches (the default) and seed by seed (``batch=False``, ``--no-batch``), both
   on the process backend, end to end (workers' start included); the ratio (target: at
   least 30x), and a check that every run's rows and result are identical (wall-clock
   times aside).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import print_table

from rlcore.experiments.experiment_file import parse_experiment
from rlcore.experiments.runner import run_experiment
from rlcore.experiments.runs import EPISODE_TIME
from rlcore.experiments.store import ResultsStore

GRID = """
[experiment]
name = "bench"
seeds = {seeds}

[[grid]]
name = "lake"
env = {{ id = "FrozenLake-v1" }}
budget = {{ steps = {steps} }}
measure = {{ eval_every = {every}, eval_episodes = 10 }}
[[grid.learner]]
name = "q-learning"
learning_rate = [0.1, 0.5]
"""


def sqlite_rate(folder: Path, rows: int, batch_size: int) -> float:
    """Rows per second through MetricWriter with ``batch_size`` rows per transaction."""
    store = ResultsStore(folder / f"batch{batch_size}.sqlite")
    experiment = store.add_experiment("bench", "")
    run = store.add_runs(experiment, [("r", "q-learning", "env", 0, "{}")])["r"]
    writer = store.writer(run, batch_size=batch_size)
    start = time.perf_counter()
    for index in range(rows):
        writer.log("eval/gap", 0.5, step=index, episode=index)
    writer.finish()
    elapsed = time.perf_counter() - start
    store.close()
    return rows / elapsed


def csv_rate(folder: Path, rows: int) -> float:
    """Rows per second of a plain csv.writer (flushed and closed at the end)."""
    start = time.perf_counter()
    with open(folder / "metrics.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        for index in range(rows):
            writer.writerow((1, index, index, "eval/gap", 0.5))
    return rows / (time.perf_counter() - start)


def store_table(rows: int) -> None:
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        baseline = csv_rate(folder, rows)
        table = [("csv.writer", rows, baseline, 1.0)]
        for batch in (1, 100, 1000, 10_000):
            count = min(rows, 2000) if batch == 1 else rows
            rate = sqlite_rate(folder, count, batch)
            table.append((f"SQLite, batch {batch}", count, rate, rate / baseline))
    print("\nStore overhead per logged metric")
    print_table(["writer", "rows", "rows/s", "vs csv"], table)
    per_row = 1e6 / table[3][2]
    print(f"(batch 1000: {per_row:.2f} microseconds per logged metric)")


def backend_table(steps: int, every: int) -> None:
    experiment = parse_experiment(GRID.format(seeds=10, steps=steps, every=every))
    times = {}
    with tempfile.TemporaryDirectory() as name:
        for backend in ("serial", "process"):
            result = run_experiment(experiment, Path(name) / backend, backend=backend,
                                    progress=False, batch=False)
            assert result.complete, result
            times[backend] = result.seconds
    cores = os.cpu_count() or 1
    print(f"\n20 tabular runs (Q-learning, FrozenLake, {steps} steps each), {cores} cores")
    print_table(["backend", "seconds", "speed-up"],
                [("serial", times["serial"], 1.0),
                 (f"process ({cores} workers)", times["process"],
                  times["serial"] / times["process"])])


SEEDS = """
[experiment]
name = "seeds"
seeds = {seeds}

[[grid]]
name = "lake"
env = {{ id = "FrozenLake-v1" }}
budget = {{ steps = {steps} }}
measure = {{ eval_every = {every}, eval_episodes = 0 }}
[[grid.learner]]
name = "q-learning"
"""


def store_record(folder: Path) -> dict[str, object]:
    """Every run's status, result, rows and series (wall-clock times aside), by key."""
    record: dict[str, object] = {}
    with ResultsStore(folder / "results.sqlite") as store:
        for run in store.runs():
            names = [name for name in store.metric_names(run["id"]) if name != EPISODE_TIME]
            rows = {}
            for name in names:
                series = store.series(run["id"], name)
                rows[name] = ([tuple(a.tobytes() for a in arrays) for arrays in series]
                              if series else store.metric_rows(run["id"], name))
            record[run["key"]] = (run["status"], json.dumps(run["result"], sort_keys=True), rows)
    return record


def batch_table(seeds: int, steps: int, every: int) -> None:
    experiment = parse_experiment(SEEDS.format(seeds=seeds, steps=steps, every=every))
    times = {}
    with tempfile.TemporaryDirectory() as name:
        for batch in (True, False):
            folder = Path(name) / ("batched" if batch else "alone")
            result = run_experiment(experiment, folder, progress=False, batch=batch)
            assert result.complete, result
            times[batch] = result.seconds
        same = store_record(Path(name) / "batched") == store_record(Path(name) / "alone")
    cores = os.cpu_count() or 1
    print(f"\n{seeds} seeds of Q-learning on FrozenLake 4x4, {steps} steps each, exact gaps "
          f"every {every} steps; process backend, {cores} workers, end to end")
    print_table(["runner", "seconds", "runs/s", "speed-up"],
                [("seed by seed (--no-batch)", times[False], seeds / times[False], 1.0),
                 ("batched (default)", times[True], seeds / times[True],
                  times[False] / times[True])])
    print(f"every run's rows and result identical (wall-clock times aside): {same}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--only", choices=["store", "backends", "batches"], default=None)
    args = parser.parse_args()
    if args.only in (None, "store"):
        store_table(20_000 if args.quick else 200_000)
    if args.only in (None, "backends"):
        if args.quick:
            backend_table(steps=2_000, every=500)
        else:
            backend_table(steps=20_000, every=1_000)
    if args.only in (None, "batches"):
        if args.quick:
            batch_table(seeds=100, steps=2_000, every=200)
        else:
            batch_table(seeds=1_000, steps=20_000, every=2_000)


if __name__ == "__main__":
    main()
