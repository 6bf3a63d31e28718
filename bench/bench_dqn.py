"""DQN on CartPole-v1: rlcore against Stable-Baselines3, side by side in one run.

Three rows per seed, one torch thread each: SB3's DQN at rl-zoo's tuned CartPole settings,
rlcore's DQN at the same settings (same names; Huber loss as SB3 uses), and rlcore's DQN
with its own defaults. Every ``--eval-every`` steps a 10-episode greedy evaluation runs
(its time is not training time); the table reports environment steps per second of
training, the first step (and training wall time) at which an evaluation reaches 475, the
share of later evaluations at 475 or more, and a final 20-episode greedy evaluation.

    .venv/bin/python bench/bench_dqn.py            # 50,000 steps, 5 seeds (about 15 min quiet)
    .venv/bin/python bench/bench_dqn.py --quick    # 10,000 steps, 2 seeds, smoke run
    .venv/bin/python bench/bench_dqn.py --seeds 3 --only rlcore-defaults
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table

from rlcore.deep.config import ZOO_CARTPOLE

# rl-zoo's CartPole-v1 settings: the library's one copy, split into SB3's keywords.
ZOO = {k: v for k, v in ZOO_CARTPOLE.items() if k not in ("net_arch", "learning_rate_final")}
ZOO_NET_ARCH = tuple(ZOO_CARTPOLE["net_arch"])
SOLVED = 475.0
ENV_ID = "CartPole-v1"


@dataclass
class Run:
    """One training run's measurements."""

    steps: int = 0
    train_seconds: float = 0.0
    evaluations: list[tuple[int, float, float]] = field(default_factory=list)  # step, t, mean
    final: float = float("nan")

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.train_seconds

    def first_solved(self) -> tuple[int, float] | None:
        for step, seconds, mean in self.evaluations:
            if mean >= SOLVED:
                return step, seconds
        return None

    def stay_share(self) -> float | None:
        first = self.first_solved()
        if first is None:
            return None
        later = [mean for step, _, mean in self.evaluations if step > first[0]]
        return sum(mean >= SOLVED for mean in later) / len(later) if later else None


def evaluate(predict: Any, episodes: int, seed: int) -> float:
    """Mean undiscounted return of ``episodes`` greedy episodes on a fresh env."""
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


class Clock:
    """Training wall time: total elapsed minus the time spent in evaluations."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self.paused = 0.0

    def training(self) -> float:
        return time.perf_counter() - self.start - self.paused


def run_sb3(seed: int, steps: int, every: int) -> Run:
    from stable_baselines3 import DQN as SB3DQN
    from stable_baselines3.common.callbacks import BaseCallback

    run = Run(steps=steps)
    model = SB3DQN(
        "MlpPolicy",
        gym.make(ENV_ID),
        policy_kwargs={"net_arch": list(ZOO_NET_ARCH)},
        seed=seed,
        verbose=0,
        device="cpu",
        **ZOO,
    )
    clock = Clock()

    def predict(observation: Any) -> int:
        return int(model.predict(observation, deterministic=True)[0])

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % every == 0:
                trained = clock.training()
                paused = time.perf_counter()
                run.evaluations.append((self.num_timesteps, trained, evaluate(predict, 10, 10_000)))
                clock.paused += time.perf_counter() - paused
            return True

    model.learn(steps, callback=Evaluate())
    run.train_seconds = clock.training()
    run.final = evaluate(predict, 20, 20_000)
    return run


def run_rlcore(seed: int, steps: int, every: int, settings: dict[str, Any]) -> Run:
    from rlcore.deep import DQN

    run = Run(steps=steps)
    # The schedules span the run's whole budget, as SB3's exploration_fraction does.
    agent = DQN(gym.make(ENV_ID), seed=seed, horizon=steps, **settings)
    clock = Clock()

    def callback(learner: Any) -> None:
        if learner.num_timesteps and learner.num_timesteps % every == 0:
            trained = clock.training()
            paused = time.perf_counter()
            run.evaluations.append(
                (learner.num_timesteps, trained, evaluate(agent.predict, 10, 10_000))
            )
            clock.paused += time.perf_counter() - paused

    callback.every = every  # type: ignore[attr-defined]
    agent.learn(steps, callback=callback)
    run.train_seconds = clock.training()
    run.final = evaluate(agent.predict, 20, 20_000)
    return run


def rows_of(label: str, runs: list[Run]) -> list[list[Any]]:
    rows: list[list[Any]] = []
    for seed, run in enumerate(runs):
        first = run.first_solved()
        share = run.stay_share()
        rows.append(
            [
                label,
                seed,
                round(run.steps_per_second),
                first[0] if first else "-",
                round(first[1], 1) if first else "-",
                f"{share:.0%}" if share is not None else "-",
                round(run.final, 1),
                round(run.train_seconds, 1),
                " ".join(str(round(mean)) for _, _, mean in run.evaluations),
            ]
        )
    return rows


def summary(label: str, runs: list[Run]) -> list[Any]:
    shares = [s for s in (run.stay_share() for run in runs) if s is not None]
    return [
        label,
        round(statistics.median(run.steps_per_second for run in runs)),
        round(statistics.median(run.train_seconds for run in runs), 1),
        f"{sum(run.final >= SOLVED for run in runs)}/{len(runs)}",
        f"{statistics.mean(shares):.0%}" if shares else "-",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10,000 steps, 2 seeds")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5)")
    parser.add_argument("--steps", type=int, default=None, help="steps per run (default 50,000)")
    parser.add_argument("--eval-every", type=int, default=None, help="steps between evaluations")
    parser.add_argument("--only", choices=["sb3", "rlcore-zoo", "rlcore-defaults"], action="append")
    args = parser.parse_args()
    torch.set_num_threads(1)
    steps = args.steps or (10_000 if args.quick else 50_000)
    seeds = args.seeds or (2 if args.quick else 5)
    every = args.eval_every or (2_500 if args.quick else 5_000)
    rlcore_zoo = {**ZOO_CARTPOLE, "loss": "huber"}
    runners = {
        "sb3": lambda seed: run_sb3(seed, steps, every),
        "rlcore-zoo": lambda seed: run_rlcore(seed, steps, every, rlcore_zoo),
        "rlcore-defaults": lambda seed: run_rlcore(seed, steps, every, {}),
    }
    chosen = args.only or list(runners)
    results: dict[str, list[Run]] = {label: [] for label in chosen}
    for seed in range(seeds):  # interleaved, so that drifting machine load hits every row
        for label in chosen:
            results[label].append(runners[label](seed))
            print(f"# {label} seed {seed}: {results[label][-1].train_seconds:.1f} s", flush=True)
    print(f"\nCartPole-v1, {steps} steps, evaluation every {every} steps, one torch thread\n")
    headers = ["run", "seed", "steps/s", "first 475", "at s", "stay", "final", "train s", "evals"]
    print_table(headers, [row for label in chosen for row in rows_of(label, results[label])])
    print()
    print_table(
        ["run", "median steps/s", "median train s", "final >= 475", "mean stay"],
        [summary(label, results[label]) for label in chosen],
    )
    if "sb3" in results and "rlcore-zoo" in results:
        ratio = summary("", results["rlcore-zoo"])[1] / summary("", results["sb3"])[1]
        print(f"\nsteps/s at zoo settings, rlcore / SB3: {ratio:.2f}x (target >= 1.2x)")
    if "sb3" in results and "rlcore-defaults" in results:
        ratio = summary("", results["rlcore-defaults"])[2] / summary("", results["sb3"])[2]
        print(f"median training time, rlcore defaults / SB3 zoo: {ratio:.2f} (target <= 0.5)")


if __name__ == "__main__":
    main()
