"""DQN at PureJaxRL's settings: rlcore against PureJaxRL's vmapped JAX, one seed and 16 seeds.

PureJaxRL's own purejaxrl/dqn.py (CartPole-v1, 10 envs, 500,000 steps, one gradient step
of batch 128 every 10 env steps, a 120-84 MLP, target synced every 500 steps, epsilon 1 to
0.05 over 250,000 steps, Adam 2.5e-4, squared error) runs in its own JAX environment
through ``purejaxrl_driver.py``: one seed, then 16 seeds vmapped in one jit. rlcore's DQN
runs the same settings in this process: one seed as a user runs it, ``DQN`` on
``gymnasium.make_vec("CartPole-v1", 10)`` (the NumPy-vectorized CartPole), and the 16 seeds
as one ``BatchedDQN(..., num_envs=10)`` (each seed on its own SyncVectorEnv of 10 CartPoles,
reset within the step as gymnax resets), with one torch thread and again with two (JAX uses
both cores). The table gives wall times (JAX's with and without its compile) and the final
returns: for PureJaxRL its own metric (each env's last finished episode, averaged over the
10 envs, at the last step), for rlcore the same (its last 10 training episodes) and a
20-episode greedy evaluation.

Targets (the issue): rlcore at least as fast for one seed, at least 1.5x faster for 16
seeds, with as many seeds reaching 500.

JAX, flax, optax, gymnax, flashbax and chex belong to the benchmark's own environment
(``bench/requirements-jax.txt``), never to rlcore's; PureJaxRL is not on PyPI, so its file
is given by path:

    python -m venv /tmp/jax && /tmp/jax/bin/pip install -r bench/requirements-jax.txt
    git clone https://github.com/luchris429/purejaxrl /tmp/purejaxrl
    .venv/bin/python bench/bench_purejaxrl.py --jax-python /tmp/jax/bin/python \\
        --purejaxrl /tmp/purejaxrl/purejaxrl/dqn.py          # about 14 minutes quiet
    ... --quick                                              # 50,000 steps, 2 seeds
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dqn import ENV_ID, evaluate
from common import print_table

from rlcore.deep import DQN, BatchedDQN

NUM_ENVS = 10
#: PureJaxRL's dqn.py settings in rlcore's names (a vector env's train_freq and
#: target_update_interval count as SB3's: docs/deep.md, "Vectorized environments").
PUREJAXRL = {
    "learning_rate": 2.5e-4,
    "learning_rate_final": None,
    "buffer_size": 10_000,
    "learning_starts": 10_000,
    "batch_size": 128,
    "tau": 1.0,
    "gamma": 0.99,
    "train_freq": 1,  # one gradient step per vector step of 10 env steps
    "gradient_steps": 1,
    "target_update_interval": 500,  # every 50 vector steps
    "exploration_fraction": 0.5,  # 250,000 of 500,000 steps
    "exploration_initial_eps": 1.0,
    "exploration_final_eps": 0.05,
    "max_grad_norm": None,
    "net_arch": (120, 84),
    "loss": "squared",
}


def run_purejaxrl(python: str, dqn: str, seeds: int, steps: int) -> dict[str, Any]:
    """PureJaxRL's DQN through the driver, in the JAX environment's interpreter."""
    driver = Path(__file__).resolve().parent / "purejaxrl_driver.py"
    command = [python, str(driver), dqn, "--seeds", str(seeds), "--steps", str(steps)]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"PureJaxRL failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_rlcore(seed: int, steps: int) -> dict[str, Any]:
    """One seed of rlcore's DQN at PureJaxRL's settings on 10 vectorized envs."""
    envs = gym.make_vec(ENV_ID, num_envs=NUM_ENVS)
    start = time.perf_counter()
    agent = DQN(envs, seed=seed, horizon=steps, **PUREJAXRL).learn(steps)
    wall = time.perf_counter() - start
    last = agent.episode_returns[-NUM_ENVS:]
    return {
        "wall_s": wall,
        "final_return": statistics.fmean(last) if last else 0.0,
        "greedy": evaluate(agent.predict, 20, 20_000),
    }


def run_rlcore_batched(seeds: int, steps: int, threads: int) -> list[dict[str, Any]]:
    """``seeds`` seeds of rlcore's DQN as one BatchedDQN, each on its own vector env of 10."""
    torch.set_num_threads(threads)
    start = time.perf_counter()
    batch = BatchedDQN(ENV_ID, list(range(seeds)), num_envs=NUM_ENVS, horizon=steps,
                       **PUREJAXRL).learn(steps)  # fmt: skip
    wall = time.perf_counter() - start
    torch.set_num_threads(1)
    results = []
    for learner in batch.learners:
        last = learner.episode_returns[-NUM_ENVS:]
        results.append({
            "wall_s": wall,
            "final_return": statistics.fmean(last) if last else 0.0,
            "greedy": evaluate(learner.predict, 20, 20_000),
        })  # fmt: skip
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jax-python", required=True, help="the JAX environment's python")
    parser.add_argument("--purejaxrl", required=True, help="path of purejaxrl/dqn.py")
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--quick", action="store_true", help="50,000 steps, 2 seeds")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                        help="torch threads of the batched runs (default: 1, then 2)")
    args = parser.parse_args()
    seeds, steps = (2, 50_000) if args.quick else (args.seeds, args.steps)
    torch.set_num_threads(1)
    jax_one = run_purejaxrl(args.jax_python, args.purejaxrl, 1, steps)
    print(f"# PureJaxRL, 1 seed: {jax_one['compile_s']:.1f} s compile, {jax_one['run_s']:.1f} s")
    jax_many = run_purejaxrl(args.jax_python, args.purejaxrl, seeds, steps)
    print(f"# PureJaxRL, {seeds} seeds: {jax_many['compile_s']:.1f} s compile, "
          f"{jax_many['run_s']:.1f} s")  # fmt: skip
    one_seed = run_rlcore(0, steps)
    print(f"# rlcore seed 0: {one_seed['wall_s']:.1f} s, final {one_seed['final_return']:.0f}")
    batched = {}
    for threads in args.threads:
        batched[threads] = run_rlcore_batched(seeds, steps, threads)
        print(f"# rlcore {seeds} seeds batched, {threads} torch thread(s): "
              f"{batched[threads][0]['wall_s']:.1f} s")  # fmt: skip
    rows = []
    for name, result in (("PureJaxRL, 1 seed", jax_one), (f"PureJaxRL, {seeds} seeds vmapped",
                                                          jax_many)):  # fmt: skip
        total = result["compile_s"] + result["run_s"]
        finals = result["final_returns"]
        rows.append([name, result["seeds"], total, result["run_s"],
                     sum(f >= 500 for f in finals), statistics.median(finals), "-"])  # fmt: skip
    runs = [("rlcore DQN, 1 seed, 1 torch thread", [one_seed], one_seed["wall_s"])]
    runs += [(f"rlcore BatchedDQN, {seeds} seeds, {threads} torch thread(s)", part,
              part[0]["wall_s"]) for threads, part in batched.items()]  # fmt: skip
    for name, part, wall in runs:
        finals = [r["final_return"] for r in part]
        rows.append([name, len(part), wall, "-", sum(f >= 500 for f in finals),
                     statistics.median(finals), sum(r["greedy"] >= 475 for r in part)])  # fmt: skip
    print(f"\nCartPole-v1 at PureJaxRL's DQN settings, {NUM_ENVS} envs, {steps} steps per seed; "
          f"JAX {jax_one['jax']} on {jax_one['devices']}\n")  # fmt: skip
    print_table(["run", "seeds", "wall s", "wall s without compile", "final 500",
                 "median final", "greedy >= 475"], rows)  # fmt: skip
    jax_one_total = jax_one["compile_s"] + jax_one["run_s"]
    jax_many_total = jax_many["compile_s"] + jax_many["run_s"]
    one = one_seed["wall_s"]
    print(f"\none seed: rlcore {one:.1f} s, PureJaxRL {jax_one_total:.1f} s: rlcore is "
          f"{jax_one_total / one:.2f}x PureJaxRL's speed (target >= 1)")
    for threads, part in batched.items():
        many = part[0]["wall_s"]
        print(f"{seeds} seeds, {threads} torch thread(s): rlcore {many:.1f} s, PureJaxRL "
              f"{jax_many_total:.1f} s: rlcore is {jax_many_total / many:.2f}x PureJaxRL's "
              "speed (target >= 1.5)")


if __name__ == "__main__":
    main()
