"""DQN on 4 vectorized CartPole-v1 envs: against one env, and against Stable-Baselines3.

Rows per seed, one torch thread each, interleaved so that drifting machine load hits every
row: rlcore's DQN at rl-zoo's CartPole settings (Huber loss, as SB3) with one env and with
4 envs (``gymnasium.make_vec(..., vectorization_mode="sync")``, as SB3's DummyVecEnv
steps its envs), rlcore's defaults with one env and with 4 (and with 4 and ``train_freq``
divided by 4, for the single env's gradient steps per env step), and SB3's DQN at the zoo
settings with ``n_envs=4``. Every run counts steps as SB3 does (environment steps over all
sub-envs) and trains for the same budget; with n envs, ``train_freq`` and
``target_update_interval`` take SB3's meanings (docs/deep.md, "Vectorized environments").
The table reports environment steps per second of training and a final 20-episode greedy
evaluation on a fresh single env; the ratios compare medians over seeds.

    .venv/bin/python bench/bench_dqn_vector.py            # 50,000 steps, 5 seeds
    .venv/bin/python bench/bench_dqn_vector.py --quick    # 10,000 steps, 1 seed, smoke run
    .venv/bin/python bench/bench_dqn_vector.py --vectorization vector_entry_point
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dqn import ENV_ID, SOLVED, ZOO, ZOO_NET_ARCH, evaluate
from common import print_table

from rlcore.deep.config import ZOO_CARTPOLE

NUM_ENVS = 4


def run_rlcore(seed: int, steps: int, num_envs: int, settings: dict[str, Any],
               vectorization: str) -> tuple[int, float, float]:
    """(steps taken, training seconds, final evaluation) of one rlcore run."""
    from rlcore.deep import DQN

    env: Any = (
        gym.make(ENV_ID) if num_envs == 1
        else gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=vectorization)
    )
    agent = DQN(env, seed=seed, horizon=steps, **settings)
    start = time.perf_counter()
    agent.learn(steps)
    seconds = time.perf_counter() - start
    return agent.num_timesteps, seconds, evaluate(agent.predict, 20, 20_000)


def run_sb3(seed: int, steps: int, num_envs: int) -> tuple[int, float, float]:
    """(steps taken, training seconds, final evaluation) of SB3's DQN with ``num_envs`` envs."""
    from stable_baselines3 import DQN as SB3DQN
    from stable_baselines3.common.env_util import make_vec_env

    model = SB3DQN(
        "MlpPolicy",
        make_vec_env(ENV_ID, n_envs=num_envs, seed=seed),
        policy_kwargs={"net_arch": list(ZOO_NET_ARCH)},
        seed=seed,
        verbose=0,
        device="cpu",
        **ZOO,
    )
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start

    def predict(observation: Any) -> int:
        return int(model.predict(observation, deterministic=True)[0])

    return model.num_timesteps, seconds, evaluate(predict, 20, 20_000)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10,000 steps, 1 seed")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5)")
    parser.add_argument("--steps", type=int, default=None, help="steps per run (default 50,000)")
    parser.add_argument("--vectorization", choices=["sync", "vector_entry_point"],
                        default="sync", help="how rlcore's 4 envs are vectorized")
    args = parser.parse_args()
    torch.set_num_threads(1)
    steps = args.steps or (10_000 if args.quick else 50_000)
    seeds = args.seeds or (1 if args.quick else 5)
    zoo = {**ZOO_CARTPOLE, "loss": "huber"}
    runners = {
        "rlcore zoo, 1 env": lambda seed: run_rlcore(seed, steps, 1, zoo, args.vectorization),
        "rlcore zoo, 4 envs": lambda seed: run_rlcore(
            seed, steps, NUM_ENVS, zoo, args.vectorization),
        "SB3 zoo, 4 envs": lambda seed: run_sb3(seed, steps, NUM_ENVS),
        "rlcore defaults, 1 env": lambda seed: run_rlcore(seed, steps, 1, {}, args.vectorization),
        "rlcore defaults, 4 envs": lambda seed: run_rlcore(
            seed, steps, NUM_ENVS, {}, args.vectorization),
        # train_freq / n: as many gradient steps per env step as the single env's defaults
        "rlcore defaults tf=16, 4 envs": lambda seed: run_rlcore(
            seed, steps, NUM_ENVS, {"train_freq": 16}, args.vectorization),
    }
    results: dict[str, list[tuple[int, float, float]]] = {label: [] for label in runners}
    for seed in range(seeds):
        for label, runner in runners.items():
            results[label].append(runner(seed))
            taken, seconds, final = results[label][-1]
            print(f"# {label} seed {seed}: {taken} steps in {seconds:.1f} s, final {final:.0f}",
                  flush=True)
    print(f"\nCartPole-v1, {steps} steps per run, {seeds} seed(s), one torch thread; rlcore's "
          f"4 envs: make_vec(vectorization_mode={args.vectorization!r})\n")
    rows, medians = [], {}
    for label, runs in results.items():
        rates = [taken / seconds for taken, seconds, _ in runs]
        medians[label] = statistics.median(rates)
        rows.append([
            label, round(medians[label]), round(statistics.median(s for _, s, _ in runs), 1),
            f"{sum(final >= SOLVED for _, _, final in runs)}/{len(runs)}",
            " ".join(str(round(final)) for _, _, final in runs),
        ])
    print_table(["run", "median steps/s", "median train s", "final >= 475", "finals"], rows)
    print()
    for four, one in (("rlcore zoo, 4 envs", "rlcore zoo, 1 env"),
                      ("rlcore defaults, 4 envs", "rlcore defaults, 1 env"),
                      ("rlcore defaults tf=16, 4 envs", "rlcore defaults, 1 env"),
                      ("rlcore zoo, 4 envs", "SB3 zoo, 4 envs")):
        print(f"steps/s, {four} / {one}: {medians[four] / medians[one]:.2f}x")


if __name__ == "__main__":
    main()
