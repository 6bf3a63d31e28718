"""Many seeds in one process: 16 DQN seeds as one BatchedDQN against one seed alone.

Both rows run in this process with one torch thread, side by side: one seed of DQN with
rlcore's defaults on CartPole-v1 (``DQN(...).learn(steps)``, the seed-by-seed unit), then
the 16 seeds as one :class:`rlcore.deep.BatchedDQN` (each bit-identical to its seed alone).
The table gives each row's wall time, the batch's time as a multiple of one seed's (target:
at most 4x, that is at least 4x the seeds per second), and each seed's final 20-episode
greedy evaluation (target: at least 14 of 16 at 475 or more). ``--check`` also runs the
seeds alone and checks that each equals its batched twin bit for bit (16x one seed's time).

    .venv/bin/python bench/bench_seeds.py              # 16 seeds, 50,000 steps (a few minutes)
    .venv/bin/python bench/bench_seeds.py --quick      # 4 seeds, 5,000 steps, smoke run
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
from common import print_table

from rlcore.deep import DQN, BatchedDQN

ENV_ID = "CartPole-v1"
SOLVED = 475.0


def evaluate(predict: Any, episodes: int = 20, seed: int = 20_000) -> float:
    """Mean return of ``episodes`` greedy episodes on a fresh env (bench_dqn.py's final)."""
    env = gym.make(ENV_ID)
    returns = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        done, total = False, 0.0
        while not done:
            observation, reward, terminated, truncated, _ = env.step(predict(observation))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def same(first: DQN, second: DQN) -> bool:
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="4 seeds, 5,000 steps")
    parser.add_argument("--seeds", type=int, default=None, help="seeds in the batch (16)")
    parser.add_argument("--steps", type=int, default=None, help="steps per seed (50,000)")
    parser.add_argument("--check", action="store_true", help="also run every seed alone")
    args = parser.parse_args()
    torch.set_num_threads(1)
    steps = args.steps or (5_000 if args.quick else 50_000)
    count = args.seeds or (4 if args.quick else 16)
    seeds = list(range(count))

    start = time.perf_counter()
    one = DQN(gym.make(ENV_ID), seed=0, horizon=steps).learn(steps)
    one_seconds = time.perf_counter() - start
    print(f"# one seed: {one_seconds:.1f} s", flush=True)

    start = time.perf_counter()
    batch = BatchedDQN(ENV_ID, seeds, horizon=steps).learn(steps)
    batch_seconds = time.perf_counter() - start
    print(f"# {count} seeds batched: {batch_seconds:.1f} s", flush=True)

    learners = batch.learners
    finals = [evaluate(learner.predict) for learner in learners]
    identical = same(learners[0], one)
    if args.check:
        for learner in learners[1:]:
            alone = DQN(gym.make(ENV_ID), seed=learner.seed, horizon=steps).learn(steps)
            identical = identical and same(learner, alone)

    print(f"\nDQN, rlcore defaults, {ENV_ID}, {steps} steps per seed, one torch thread\n")
    print_table(
        ["run", "seeds", "wall s", "seeds/s", "x one seed", "final >= 475", "median final"],
        [
            ["one seed alone", 1, one_seconds, 1 / one_seconds, 1.0,
             f"{int(evaluate(one.predict) >= SOLVED)}/1", evaluate(one.predict)],
            [f"{count} seeds, BatchedDQN", count, batch_seconds, count / batch_seconds,
             batch_seconds / one_seconds, f"{sum(f >= SOLVED for f in finals)}/{count}",
             statistics.median(finals)],
        ],
    )  # fmt: skip
    print("\nfinal 20-episode greedy evaluation per seed: "
          + ", ".join(f"{seed}: {final:.0f}" for seed, final in zip(seeds, finals, strict=True)))
    checked = "every seed" if args.check else "seed 0"
    print(f"bit-identical to the seed alone ({checked}): {identical}")
    print(f"batch time / one seed: {batch_seconds / one_seconds:.2f}x (target <= 4x); "
          f"seeds per second {count * one_seconds / batch_seconds:.1f}x seed by seed")
    if not identical:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
