"""Tabular Q-learning speed, side by side in one run (ratios matter; absolute numbers drift).

    .venv/bin/python bench/bench_tabular.py            # full run (several minutes)
    .venv/bin/python bench/bench_tabular.py --quick    # smoke run (seconds)

Rows: the env stepped alone with pre-drawn random actions (the bound for any learner that
goes through the Gymnasium API), a straightforward Python epsilon-greedy Q-learning loop
over the same env, rlcore's QLearning.learn over the Gymnasium env, and over an rlcore
TabularEnv of the same model (the documented fast path); then the batched mode with N
seeds against N single runs (one core each: N single runs in a row have the steps per
second of one); then steps to a policy within 0.05 of V*(s0) on FrozenLake
8x8 for each learner over seeds (exact gaps, batched).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np

import rlcore.envs  # noqa: F401
from rlcore.envs import TabularEnv, mdp_from_gymnasium
from rlcore.tabular import ExpectedSarsa, Linear, QLearning, Sarsa, run_batched


def env_alone(env: gym.Env[Any, Any], steps: int) -> float:
    actions = np.random.default_rng(0).integers(env.action_space.n, size=steps).tolist()
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def plain_loop(env: gym.Env[Any, Any], steps: int, epsilon: float = 0.1) -> float:
    """The straightforward loop: a NumPy table, NumPy's generator, one update per step."""
    rng = np.random.default_rng(0)
    q = np.zeros((env.observation_space.n, env.action_space.n))
    state, _ = env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        if rng.random() < epsilon:
            action = int(rng.integers(q.shape[1]))
        else:
            row = q[state]
            action = int(rng.choice(np.flatnonzero(row == row.max())))
        next_state, reward, terminated, truncated, _ = env.step(action)
        target = reward + (0.0 if terminated else 0.99 * q[next_state].max())
        q[state, action] += 0.1 * (target - q[state, action])
        state = env.reset()[0] if terminated or truncated else next_state
    return steps / (time.perf_counter() - start)


def rlcore_loop(env: gym.Env[Any, Any], steps: int) -> float:
    agent = QLearning(env, seed=0)
    start = time.perf_counter()
    agent.learn(steps)
    return steps / (time.perf_counter() - start)


def single_loop_section(steps: int) -> None:
    print(f"\n== single-run loop, steps/s ({steps} steps each) ==")
    print(f"{'env':<18}{'env alone':>12}{'plain loop':>12}{'rlcore':>12}{'rlcore fast':>13}"
          f"{'plain/Tab':>11}{'x plain':>9}{'x bound':>9}{'fast x plain':>14}")
    for env_id, limit in (("FrozenLake8x8-v1", 200), ("Taxi-v4", 200)):
        alone = env_alone(gym.make(env_id), steps)
        plain = plain_loop(gym.make(env_id), steps)
        ours = rlcore_loop(gym.make(env_id), steps)
        model = TabularEnv(mdp_from_gymnasium(gym.make(env_id)), max_episode_steps=limit)
        plain_tabular = plain_loop(model, steps)
        fast = rlcore_loop(model, steps)
        print(f"{env_id:<18}{alone:>12,.0f}{plain:>12,.0f}{ours:>12,.0f}{fast:>13,.0f}"
              f"{plain_tabular:>11,.0f}{ours / plain:>9.2f}{ours / alone:>9.2f}"
              f"{fast / plain_tabular:>8.2f} (Tab){fast / plain:>6.2f} (gym)")


def batched_section(num_seeds: int, steps: tuple[int, ...], single_steps: int) -> None:
    print(f"\n== batched mode: {num_seeds} seeds vs single runs (fast path), steps/s, "
          "best of 3 ==")
    env = TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake8x8-v1")), max_episode_steps=200)
    start = time.perf_counter()
    run_batched(env, seeds=2, total_steps=10)  # compiles the kernel, or loads it from disk
    print(f"first call (compile or load the kernel): {time.perf_counter() - start:.2f} s")
    single = max(rlcore_loop(env, single_steps) for _ in range(3))
    print(f"{'steps a seed':>13}{'single run':>13}{'batched total':>15}{'ratio':>8}")
    for per_seed in steps:
        seconds = []
        for _ in range(3):  # the seeding of N generators is included
            start = time.perf_counter()
            run_batched(env, seeds=num_seeds, total_steps=per_seed)
            seconds.append(time.perf_counter() - start)
        batched = num_seeds * per_seed / min(seconds)
        print(f"{per_seed:>13,}{single:>13,.0f}{batched:>15,.0f}{batched / single:>7.1f}x")


def steps_to_near_optimal(num_seeds: int, steps: int, every: int) -> None:
    print(f"\n== steps to a policy within 0.05 of V*(s0), FrozenLake8x8 slippery, "
          f"{num_seeds} seeds, budget {steps}, checked every {every} ==")
    env = TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake8x8-v1")), max_episode_steps=200)
    for cls in (QLearning, Sarsa, ExpectedSarsa):
        result = run_batched(env, seeds=num_seeds, total_steps=steps, learner=cls,
                             learning_rate=Linear(0.1, 0.01, steps), epsilon=0.5,
                             eval_every=every, epsilon_optimal=0.05)
        first = result.first_epsilon_optimal_step
        reached = first[first >= 0]
        median = f"{np.median(reached):,.0f}" if reached.size else "-"
        print(f"{cls.__name__:<14} reached by {reached.size}/{num_seeds} seeds; median step "
              f"{median}; final median gap {np.median(result.gaps[-1]):.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    quick = parser.parse_args().quick
    single_loop_section(20_000 if quick else 300_000)
    batched_section(100 if quick else 1000, (200,) if quick else (2_000, 5_000, 20_000, 100_000),
                    20_000 if quick else 300_000)
    steps_to_near_optimal(4 if quick else 20, 20_000 if quick else 1_000_000,
                          5_000 if quick else 10_000)


if __name__ == "__main__":
    main()
