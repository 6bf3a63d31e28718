"""Policy search on CartPole-v1: finite differences and REINFORCE beside SB3's PPO, one run.

For each method and seed: the environment steps, episodes and training wall time (greedy
evaluations excluded) until a 10-episode greedy evaluation, run every 5,000 steps, first
reaches 475, within a budget of 100,000 steps. rlcore runs with its defaults: finite
differences with the linear softmax policy, REINFORCE with the MLP policy. PPO runs with
rl-zoo's CartPole-v1 settings (8 envs, n_steps 32, batch_size 256, gae_lambda 0.8,
gamma 0.98, n_epochs 20, ent_coef 0, learning_rate and clip_range linear from 1e-3 and 0.2).
rlcore's learners then go on to the end of the budget, and a last table gives each one's
final policy: a 20-episode greedy evaluation after the 100,000 steps (``rlcore.evaluation``'s
``evaluate`` on a fresh env, first reset seeded with 20,000), and how many seeds end at 475
or more (PPO stops at its first 475, as before). A second table shows how the cost of finite
differences grows with the number of parameters: the linear policy (P = 10) against small
MLPs.

Usage: ``python bench/bench_policy_search.py [--seeds 5] [--quick]`` (one torch thread).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rlcore.evaluation import evaluate
from rlcore.policy_search import FiniteDifference, MLPSoftmaxPolicy, Reinforce

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table

TARGET, EVERY, EPISODES = 475.0, 5_000, 10
FINAL_EPISODES, FINAL_SEED = 20, 20_000
Solved = tuple[int, int, float] | None


def greedy_return(predict: Callable[[Any], Any], env: gym.Env[Any, Any]) -> float:
    totals = []
    for index in range(EPISODES):
        observation, _ = env.reset(seed=1_000_000 + index)
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(predict(observation))
            total += float(reward)
            done = terminated or truncated
        totals.append(total)
    return float(np.mean(totals))


class Clock:
    """Training time with the evaluations cut out; records the first evaluation >= 475.

    ``check`` returns False once solved (PPO stops there); ``run_rlcore`` keeps learning to
    the end of the budget instead, without further evaluations.
    """

    def __init__(self) -> None:
        self.env = gym.make("CartPole-v1")
        self.next, self.training = EVERY, 0.0
        self.solved: tuple[int, int, float] | None = None
        self.started = time.perf_counter()

    def check(self, steps: int, episodes: int, predict: Callable[[Any], Any]) -> bool:
        """Evaluate when a multiple of 5,000 steps is passed; False once solved."""
        if self.solved is not None:
            return False
        if steps < self.next:
            return True
        self.training += time.perf_counter() - self.started
        while self.next <= steps:
            self.next += EVERY
        if greedy_return(predict, self.env) >= TARGET:
            self.solved = (steps, episodes, self.training)
            return False
        self.started = time.perf_counter()
        return True


def run_rlcore(learner: Any, budget: int) -> tuple[Solved, float]:
    """(the first 475, as PPO's) and the final 20-episode greedy evaluation after ``budget``."""
    clock = Clock()

    def callback(current: Any) -> bool:
        clock.check(current.num_timesteps, len(current.episode_returns), current.predict)
        return True  # on to the end of the budget, to judge the final policy

    learner.learn(budget, callback=callback)
    final = evaluate(learner, gym.make("CartPole-v1"), episodes=FINAL_EPISODES, seed=FINAL_SEED)
    return clock.solved, final.mean_return


def run_ppo(seed: int, budget: int) -> tuple[Solved, float | None]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    def linear(start: float) -> Callable[[float], float]:
        return lambda progress: progress * start

    clock = Clock()

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            episodes = sum(int(done) for done in self.locals["dones"]) + self.episodes
            self.episodes = episodes
            return clock.check(
                self.num_timesteps, episodes,
                lambda obs: int(self.model.predict(obs, deterministic=True)[0]),
            )

        episodes = 0

    env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    model = PPO(
        "MlpPolicy", env, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20,
        ent_coef=0.0, learning_rate=linear(1e-3), clip_range=linear(0.2), seed=seed,
        device="cpu", verbose=0,
    )
    clock.started = time.perf_counter()
    model.learn(budget, callback=Evaluate())
    return clock.solved, None


def methods(budget: int) -> dict[str, Callable[[int], tuple[Solved, float | None]]]:
    return {
        "finite differences (linear softmax)": lambda seed: run_rlcore(
            FiniteDifference(gym.make("CartPole-v1"), "linear_softmax", seed=seed), budget
        ),
        "REINFORCE (MLP softmax)": lambda seed: run_rlcore(
            Reinforce(gym.make("CartPole-v1"), "mlp_softmax", seed=seed), budget
        ),
        "SB3 PPO (rl-zoo)": lambda seed: run_ppo(seed, budget),
    }


def summary_row(name: str, results: list[Solved]) -> list[Any]:
    solved = [r for r in results if r is not None]
    row: list[Any] = [name, f"{len(solved)}/{len(results)}"]
    if not solved:
        return [*row, "-", "-", "-"]
    return [
        *row,
        int(statistics.median(r[0] for r in solved)),
        int(statistics.median(r[1] for r in solved)),
        round(statistics.median(r[2] for r in solved), 2),
    ]


def scaling_rows(seeds: list[int], budget: int) -> list[list[Any]]:
    env = gym.make("CartPole-v1")
    policies: dict[str, Callable[[int], Any]] = {
        "linear softmax": lambda seed: "linear_softmax",
        "MLP (4)": lambda seed: MLPSoftmaxPolicy(4, 2, hidden_sizes=(4,), output_scale=1.0,
                                                 seed=seed),
        "MLP (16)": lambda seed: MLPSoftmaxPolicy(4, 2, hidden_sizes=(16,), output_scale=1.0,
                                                  seed=seed),
    }
    rows = []
    for name, make in policies.items():
        results = []
        for seed in seeds:
            learner = FiniteDifference(gym.make("CartPole-v1"), make(seed), seed=seed)
            results.append(run_rlcore(learner, budget)[0])
        probe = FiniteDifference(env, make(0))
        row = summary_row(name, results)
        rows.append([row[0], probe.policy.num_parameters, probe.episodes_per_gradient, *row[1:]])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0 .. n-1 (default 5)")
    parser.add_argument("--quick", action="store_true", help="1 seed, 30,000-step budget")
    arguments = parser.parse_args()
    torch.set_num_threads(1)
    seeds = list(range(1 if arguments.quick else arguments.seeds))
    budget = 30_000 if arguments.quick else 100_000
    rows, summaries, finals = [], [], []
    for name, run in methods(budget).items():
        runs = [run(seed) for seed in seeds]
        results = [solved for solved, _ in runs]
        for seed, result in zip(seeds, results, strict=True):
            rows.append([name, seed, *(result if result else ("-", "-", "-"))])
        summaries.append(summary_row(name, results))
        if all(final is not None for _, final in runs):
            values = [float(final) for _, final in runs if final is not None]
            finals.append([name, " / ".join(f"{value:g}" for value in values),
                           f"{sum(value >= TARGET for value in values)}/{len(values)}"])
    print(f"CartPole-v1: first 10-episode greedy evaluation >= {TARGET:g} (every {EVERY} "
          f"steps, budget {budget} steps); training seconds exclude evaluations")
    print_table(["method", "seed", "steps", "episodes", "train s"], rows)
    print()
    print_table(["method", "solved", "median steps", "median episodes", "median train s"],
                summaries)
    print()
    which = f"seeds {seeds[0]} to {seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
    print(f"the final policy: {FINAL_EPISODES}-episode greedy evaluation after the {budget}-step "
          f"budget ({which}; PPO stops at its first {TARGET:g})")
    print_table(["method", "final per seed", f"final >= {TARGET:g}"], finals)
    print()
    print("finite differences: cost against the number of parameters P "
          "(forward differences, m = 2: (P + 1) * 2 episodes per gradient)")
    print_table(["policy", "P", "episodes/gradient", "solved", "median steps",
                 "median episodes", "median train s"], scaling_rows(seeds, budget))


if __name__ == "__main__":
    main()
