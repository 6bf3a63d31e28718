"""Many seeds in one process: 16 seeds as one batch against one seed alone (DQN, REINFORCE).

Every row runs in this process with one torch thread, side by side, on CartPole-v1 with
rlcore's defaults: one seed alone (``DQN(...).learn(steps)``, the seed-by-seed unit), then
the 16 seeds as one :class:`rlcore.deep.BatchedDQN` (each bit-identical to its seed alone),
then the seed alone again (the faster of its two runs is the unit);
the same for REINFORCE (MLP softmax, 100,000 steps) and
:class:`rlcore.policy_search.BatchedReinforce`, and (``--only reinforce-vector``) for
REINFORCE seeds each on its own vector env of 4 CartPoles. The table gives each row's wall time, the
batch's time as a multiple of one seed's (target: at most 4x, that is at least 4x the
seeds per second), and the final 20-episode greedy evaluations (target: at least 14 of 16
at 475 or more). Seed 0 of each batch is checked bit for bit against the seed alone;
``--check`` checks every seed (16x one seed's time more).

    .venv/bin/python bench/bench_seeds.py              # 16 seeds (about 6 minutes quiet)
    .venv/bin/python bench/bench_seeds.py --quick      # 4 seeds, short budgets, smoke run
    .venv/bin/python bench/bench_seeds.py --only dqn   # or --only reinforce, --only runner

The ``runner`` rows run the 16 DQN seeds as a user does, through the experiment runner
(``rlcore experiment``'s path: the process backend, one worker per core, one torch thread
per worker, each worker a batch of the cell's seeds), against one seed through the same
runner; their final evaluations are the runner's own (20 greedy episodes at the end).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dqn import evaluate as dqn_evaluate
from common import print_table

from rlcore.deep import DQN, BatchedDQN
from rlcore.envs import make_registered_vector
from rlcore.policy_search import BatchedReinforce, Reinforce

ENV_ID = "CartPole-v1"
SOLVED = 475.0
VECTOR_ENVS = 4  # the reinforce-vector rows: each seed on its own vector env of 4 CartPoles


def evaluate(predict: Any) -> float:
    """The final evaluation of bench_dqn.py: 20 greedy episodes, seeds 20,000 on."""
    return dqn_evaluate(predict, 20, 20_000)


def same_dqn(first: DQN, second: DQN) -> bool:
    """Equal weights, target, replay rows and learning curve."""
    pairs = [(first.q_network, second.q_network), (first.target_network, second.target_network)]
    for a, b in pairs:
        if not all(torch.equal(x, y) for x, y in zip(a.state_dict().values(),
                                                     b.state_dict().values(), strict=True)):
            return False
    storage = first.replay_buffer.storage
    return first.episode_returns == second.episode_returns and all(
        np.array_equal(storage[name], second.replay_buffer.storage[name]) for name in storage
    )


def same_reinforce(first: Reinforce, second: Reinforce) -> bool:
    """Equal parameters and learning curve."""
    return first.episode_returns == second.episode_returns and bool(
        np.array_equal(first.policy.parameters, second.policy.parameters)
    )


def compare(label: str, alone: Any, batched: Any, seeds: list[int], steps: int,
            check: bool) -> list[list[Any]]:
    """Rows for one learner: one seed alone against the seeds batched.

    The seed alone runs before and after the batch, and the faster of the two is the unit:
    on a shared machine a slow spell during one short run would flatter the ratio.
    """
    start = time.perf_counter()
    one = alone(0).learn(steps)
    before = time.perf_counter() - start
    print(f"# {label}, one seed: {before:.1f} s", flush=True)
    start = time.perf_counter()
    batch = batched(seeds).learn(steps)
    batch_seconds = time.perf_counter() - start
    print(f"# {label}, {len(seeds)} seeds batched: {batch_seconds:.1f} s", flush=True)
    start = time.perf_counter()
    alone(0).learn(steps)
    after = time.perf_counter() - start
    one_seconds = min(before, after)
    print(f"# {label}, one seed again: {after:.1f} s (the unit: {one_seconds:.1f} s)", flush=True)
    learners = batch.learners
    equal = same_dqn if label == "DQN" else same_reinforce
    identical = equal(learners[0], one)
    if check:
        identical = identical and all(equal(lr, alone(lr.seed).learn(steps)) for lr in learners[1:])
    finals = [evaluate(learner.predict) for learner in learners]
    one_final = evaluate(one.predict)
    count = len(seeds)
    print(f"{label} final 20-episode greedy evaluation per seed: "
          + ", ".join(f"{seed}: {final:.0f}" for seed, final in zip(seeds, finals, strict=True)))
    print(f"{label}: batch / one seed {batch_seconds / one_seconds:.2f}x (target <= 4x); "
          f"bit-identical to the seed alone ({'every seed' if check else 'seed 0'}): "
          f"{identical}", flush=True)
    if not identical:
        raise SystemExit(f"{label}: a batched seed differs from the seed alone")
    return [
        [f"{label}, one seed alone", 1, steps, one_seconds, 1.0,
         f"{int(one_final >= SOLVED)}/1", one_final],
        [f"{label}, {count} seeds batched", count, steps, batch_seconds,
         batch_seconds / one_seconds, f"{sum(f >= SOLVED for f in finals)}/{count}",
         statistics.median(finals)],
    ]  # fmt: skip


RUNNER_TOML = """
[experiment]
name = "bench-seeds"
seeds = {seeds}

[[grid]]
name = "pole"
env = {{ id = "CartPole-v1", label = "pole" }}
budget = {{ steps = {steps} }}
measure = {{ eval_every = {steps}, eval_episodes = 20, eval_max_steps = 500 }}
[[grid.learner]]
name = "dqn"
"""


def through_runner(seeds: int, steps: int) -> list[list[Any]]:
    """One DQN seed and ``seeds`` seeds through the experiment runner (process backend)."""
    import tempfile

    from rlcore.experiments import ResultsStore, run_experiment
    from rlcore.experiments.experiment_file import parse_experiment

    rows = []
    for count in (1, seeds):
        with tempfile.TemporaryDirectory() as folder:
            experiment = parse_experiment(RUNNER_TOML.format(seeds=count, steps=steps))
            start = time.perf_counter()
            result = run_experiment(experiment, folder, backend="process", progress=False)
            seconds = time.perf_counter() - start
            if not result.complete:
                raise SystemExit(f"the runner left {result.failed} runs failed")
            with ResultsStore(Path(folder) / "results.sqlite") as store:
                finals = [store.metric_rows(run["id"], "eval/greedy_return")[-1][2]
                          for run in store.runs()]  # fmt: skip
        print(f"# DQN through the runner, {count} seeds: {seconds:.1f} s", flush=True)
        rows.append([seconds, finals])
    (one, one_finals), (many, finals) = rows
    return [
        ["DQN, runner, one seed", 1, steps, one, 1.0, f"{int(one_finals[0] >= SOLVED)}/1",
         one_finals[0]],
        [f"DQN, runner, {seeds} seeds", seeds, steps, many, many / one,
         f"{sum(f >= SOLVED for f in finals)}/{seeds}", statistics.median(finals)],
    ]  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="4 seeds, short budgets")
    parser.add_argument("--seeds", type=int, default=None, help="seeds in a batch (16)")
    parser.add_argument("--dqn-steps", type=int, default=None, help="DQN steps (50,000)")
    parser.add_argument("--reinforce-steps", type=int, default=None,
                        help="REINFORCE steps (100,000)")  # fmt: skip
    parser.add_argument("--only", choices=["dqn", "reinforce", "reinforce-vector", "runner"],
                        action="append")  # fmt: skip
    parser.add_argument("--check", action="store_true", help="check every seed alone too")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = list(range(args.seeds or (4 if args.quick else 16)))
    dqn_steps = args.dqn_steps or (3_000 if args.quick else 50_000)
    reinforce_steps = args.reinforce_steps or (5_000 if args.quick else 100_000)
    chosen = args.only or ["dqn", "reinforce", "reinforce-vector", "runner"]
    rows: list[list[Any]] = []
    if "dqn" in chosen:
        rows += compare(
            "DQN",
            lambda seed: DQN(gym.make(ENV_ID), seed=seed, horizon=dqn_steps),
            lambda seeds: BatchedDQN(ENV_ID, seeds, horizon=dqn_steps),
            seeds, dqn_steps, args.check,
        )  # fmt: skip
    if "reinforce" in chosen:
        rows += compare(
            "REINFORCE",
            lambda seed: Reinforce(gym.make(ENV_ID), seed=seed),
            lambda seeds: BatchedReinforce(ENV_ID, seeds),
            seeds, reinforce_steps, args.check,
        )  # fmt: skip
    if "reinforce-vector" in chosen:
        rows += compare(
            f"REINFORCE, {VECTOR_ENVS} envs",
            lambda seed: Reinforce(make_registered_vector(ENV_ID, VECTOR_ENVS), seed=seed),
            lambda seeds: BatchedReinforce(ENV_ID, seeds, num_envs=VECTOR_ENVS),
            seeds, reinforce_steps, args.check,
        )  # fmt: skip
    if "runner" in chosen:
        rows += through_runner(len(seeds), dqn_steps)
    print(f"\n{ENV_ID}, rlcore defaults, one torch thread, final = 20-episode greedy evaluation\n")
    print_table(["run", "seeds", "steps", "wall s", "x one seed", "final >= 475",
                 "median final"], rows)  # fmt: skip


if __name__ == "__main__":
    main()
