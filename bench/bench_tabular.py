"""Tabular Q-learning speed, side by side in one run (ratios matter; absolute numbers drift).

    .venv/bin/python bench/bench_tabular.py                 # full run (about 3 minutes quiet)
    .venv/bin/python bench/bench_tabular.py --quick         # smoke run (seconds)
    .venv/bin/python bench/bench_tabular.py --only single --steps 30000

Needs only the core install (no peer library). Progress goes to stderr, tables to stdout.

1. Single run, Q-learning, 300,000 steps (``--steps``), on ``gym.make("FrozenLake-v1",
   map_name="8x8")`` and ``gym.make("Taxi-v4")`` (Gymnasium's default wrapper chain) and on
   an rlcore TabularEnv of FrozenLake 8x8's model (time limit 200). Rows, in steps per
   second, best of 3 (``--repeats``), each as a ratio to the argmax loop and to the env
   alone:

   - the env stepped alone with pre-drawn random actions (through ``env.step``: the bound
     for any learner that calls it);
   - the plain Python Q-learning loop a user would write (epsilon 0.1, alpha 0.1, gamma
     0.99, a NumPy table, ``np.argmax`` ties, through ``env.step``);
   - the same loop with greedy ties broken at random (``rng.choice`` of the maxima), as
     rlcore breaks them;
   - rlcore's ``QLearning(...).learn`` with ``fast=False``: the reference path, through
     ``env.step``;
   - rlcore's ``QLearning(...).learn``: the compiled kernel, which reads the env's model in
     place of ``env.step``. The one-off Numba compile (or its load from the disk cache) is
     excluded: every env's kernel is warmed up first, and the warm-up time is printed;
   - the kernel again, with ``QLearning(env)`` (which reads the env's model once) inside
     the timing.

   After the timings, a line per env says whether the kernel's learner is bit-identical to
   the fast=False one (same seed, same env made the same way): the Q-table's bytes, the
   visit counts, the episode returns and lengths, the step count, the episode in progress,
   the exploration stream, and the env left behind (the state of every wrapper and of the
   env itself, e.g. ``s``, ``lastaction``, TimeLimit's elapsed steps; and the env
   generator's state). The benchmark exits with status 1 if any differs.

2. The batched mode: N seeds as arrays against the single run (both compiled).

3. Steps to a policy within 0.05 of V*(s0) on FrozenLake 8x8, per learner over seeds
   (exact gaps, batched).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import rlcore.envs  # noqa: F401
from rlcore.envs import TabularEnv, mdp_from_gymnasium
from rlcore.tabular import ExpectedSarsa, Linear, QLearning, Sarsa, run_batched

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table

EPSILON, ALPHA, GAMMA = 0.1, 0.1, 0.99
EnvMaker = Callable[[], gym.Env[Any, Any]]


def frozen_lake_8x8() -> gym.Env[Any, Any]:
    return gym.make("FrozenLake-v1", map_name="8x8")


def taxi() -> gym.Env[Any, Any]:
    return gym.make("Taxi-v4")


def tabular_frozen_lake_8x8() -> gym.Env[Any, Any]:
    return TabularEnv(mdp_from_gymnasium(frozen_lake_8x8()), max_episode_steps=200)


SINGLE_RUN_ENVS: tuple[tuple[str, EnvMaker], ...] = (
    ('gym.make("FrozenLake-v1", map_name="8x8")', frozen_lake_8x8),
    ('gym.make("Taxi-v4")', taxi),
    ("TabularEnv(FrozenLake 8x8's model, max_episode_steps=200)", tabular_frozen_lake_8x8),
)


def significant(value: float, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits: 169,000; 1.59; 0.0123; 213."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    exponent = math.floor(math.log10(abs(value)))
    if exponent >= digits - 1:
        return f"{round(value, digits - 1 - exponent):,.0f}"
    return f"{value:.{digits - 1 - exponent}f}"


def progress(message: str) -> None:
    print(f"\r  {message:<78}", end="", file=sys.stderr, flush=True)


def done_progress() -> None:
    print("\r" + " " * 80 + "\r", end="", file=sys.stderr, flush=True)


# -- what is timed: each returns (seconds, what it leaves behind) -------------------------
def env_alone(make: EnvMaker, steps: int) -> tuple[float, Any]:
    """The env stepped with pre-drawn random actions, resetting at every episode's end."""
    env = make()
    actions = np.random.default_rng(0).integers(env.action_space.n, size=steps).tolist()
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - start, None


def argmax_loop(make: EnvMaker, steps: int) -> tuple[float, Any]:
    """The loop a user writes: epsilon-greedy over a NumPy table, ``np.argmax`` ties."""
    env = make()
    rng = np.random.default_rng(0)
    q = np.zeros((env.observation_space.n, env.action_space.n))
    state, _ = env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        if rng.random() < EPSILON:
            action = int(rng.integers(q.shape[1]))
        else:
            action = int(np.argmax(q[state]))
        next_state, reward, terminated, truncated, _ = env.step(action)
        target = reward + (0.0 if terminated else GAMMA * q[next_state].max())
        q[state, action] += ALPHA * (target - q[state, action])
        state = env.reset()[0] if terminated or truncated else next_state
    return time.perf_counter() - start, q


def random_ties_loop(make: EnvMaker, steps: int) -> tuple[float, Any]:
    """The same loop, greedy ties broken at random among the maxima (as rlcore does)."""
    env = make()
    rng = np.random.default_rng(0)
    q = np.zeros((env.observation_space.n, env.action_space.n))
    state, _ = env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        if rng.random() < EPSILON:
            action = int(rng.integers(q.shape[1]))
        else:
            row = q[state]
            action = int(rng.choice(np.flatnonzero(row == row.max())))
        next_state, reward, terminated, truncated, _ = env.step(action)
        target = reward + (0.0 if terminated else GAMMA * q[next_state].max())
        q[state, action] += ALPHA * (target - q[state, action])
        state = env.reset()[0] if terminated or truncated else next_state
    return time.perf_counter() - start, q


def q_learning(env: gym.Env[Any, Any], fast: bool) -> QLearning:
    return QLearning(env, learning_rate=ALPHA, gamma=GAMMA, epsilon=EPSILON, fast=fast, seed=0)


def rlcore_learn(make: EnvMaker, steps: int, fast: bool) -> tuple[float, Any]:
    """``QLearning(env).learn(steps)``; only ``learn`` is timed."""
    agent = q_learning(make(), fast)
    start = time.perf_counter()
    agent.learn(steps)
    seconds = time.perf_counter() - start
    expected = "kernel" if fast else "reference"
    if agent.last_path != expected:
        raise RuntimeError(f"learn took the {agent.last_path} path, not the {expected} "
                           f"({agent.reference_reason})")
    return seconds, agent


def rlcore_learn_built(make: EnvMaker, steps: int) -> tuple[float, Any]:
    """The kernel with ``QLearning(env)`` (which reads the env's model) inside the timing."""
    env = make()
    start = time.perf_counter()
    q_learning(env, True).learn(steps)
    return time.perf_counter() - start, None


SINGLE_RUN_ROWS: tuple[tuple[str, Callable[[EnvMaker, int], tuple[float, Any]]], ...] = (
    ("env alone, random actions", env_alone),
    ("argmax loop (np.argmax ties)", argmax_loop),
    ("random-ties loop (as rlcore)", random_ties_loop),
    ("rlcore learn, fast=False (reference)", lambda make, n: rlcore_learn(make, n, False)),
    ("rlcore learn (kernel)", lambda make, n: rlcore_learn(make, n, True)),
    ("rlcore kernel + QLearning(env)", rlcore_learn_built),
)
ARGMAX_ROW, ALONE_ROW, REFERENCE_ROW, KERNEL_ROW = 1, 0, 3, 4


# -- the bit-for-bit check --------------------------------------------------------------
def _env_layers(env: gym.Env[Any, Any]) -> list[Any]:
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    return layers


def _plain_attributes(layer: Any) -> dict[str, tuple[type, Any]]:
    """A layer's attributes that are plain values (its state), with their types."""
    kinds = (bool, int, float, str, np.integer, np.floating, np.bool_, type(None))
    return {key: (type(value), value) for key, value in vars(layer).items()
            if isinstance(value, kinds)}  # fmt: skip


def differences(kernel: QLearning, reference: QLearning) -> list[str]:
    """What differs between the two learners and the envs they leave (empty: nothing)."""
    found = []
    if kernel.q_values.tobytes() != reference.q_values.tobytes():
        found.append("Q-table")
    if not np.array_equal(kernel.visits, reference.visits):
        found.append("visits")
    for name in ("episode_returns", "episode_lengths", "num_timesteps", "progress"):
        if getattr(kernel, name) != getattr(reference, name):
            found.append(name)
    if kernel.explore_stream.state() != reference.explore_stream.state():
        found.append("exploration stream")
    for ours, theirs in zip(_env_layers(kernel.env), _env_layers(reference.env), strict=True):
        if isinstance(ours, gym.wrappers.PassiveEnvChecker):
            continue  # its one-off check of the first env.step: the kernel calls no env.step
        mine, other = _plain_attributes(ours), _plain_attributes(theirs)
        found.extend(f"{type(ours).__name__}.{key}" for key in sorted(set(mine) | set(other))
                     if mine.get(key) != other.get(key))  # fmt: skip
    generators = (kernel.env.unwrapped.np_random, reference.env.unwrapped.np_random)
    if generators[0].bit_generator.state != generators[1].bit_generator.state:
        found.append("env generator")
    return found


def identity_line(kernel: QLearning, reference: QLearning) -> tuple[str, bool]:
    env = kernel.env.unwrapped
    state = f"s={env.s}, lastaction={env.lastaction}" if hasattr(env, "s") else (
        f"state={env.state}")  # fmt: skip
    limits = [layer for layer in _env_layers(kernel.env)
              if isinstance(layer, gym.wrappers.TimeLimit)]  # fmt: skip
    limit = f", TimeLimit elapsed {limits[0]._elapsed_steps}" if limits else ""
    found = differences(kernel, reference)
    if found:
        return f"bit for bit vs fast=False: DIFFERENT: {', '.join(found)}", False
    episodes = len(kernel.episode_returns)
    return (f"bit for bit vs fast=False: identical (Q-table, visits, {episodes:,} episode returns "
            f"and lengths, exploration stream, env left in {state}{limit}, env generator)",
            True)  # fmt: skip


# -- the sections -----------------------------------------------------------------------
def warm_up(make: EnvMaker) -> tuple[float, float]:
    """(seconds of the first kernel call: compile or load, seconds of QLearning(env))."""
    env = make()
    start = time.perf_counter()
    agent = q_learning(env, True)
    built = time.perf_counter() - start
    start = time.perf_counter()
    agent.learn(100)
    return time.perf_counter() - start, built


def single_run_section(steps: int, repeats: int) -> bool:
    print(f"\n== single run, Q-learning, {steps:,} steps (epsilon {EPSILON}, alpha {ALPHA}, "
          f"gamma {GAMMA}), steps/s, best of {repeats} ==")
    all_identical = True
    for label, make in SINGLE_RUN_ENVS:
        first_call, built = warm_up(make)
        best = [math.inf] * len(SINGLE_RUN_ROWS)
        left: list[Any] = [None] * len(SINGLE_RUN_ROWS)
        for repeat in range(repeats):  # interleaved, so that a busy moment hits every row
            for index, (name, run) in enumerate(SINGLE_RUN_ROWS):
                progress(f"{label[:40]}: repeat {repeat + 1}/{repeats}, {name}")
                seconds, left[index] = run(make, steps)
                best[index] = min(best[index], seconds)
        done_progress()
        rates = [steps / seconds for seconds in best]
        argmax, alone = rates[ARGMAX_ROW], rates[ALONE_ROW]
        print(f"\n{label}")
        print(f"(kernel warmed up first: its first call, the Numba compile or its load from the "
              f"disk cache, took {significant(first_call)} s; QLearning(env) took "
              f"{significant(built * 1e3)} ms)")
        print_table(
            ("", "steps/s", "x argmax loop", "x env alone"),
            [(name, significant(rate), significant(rate / argmax), significant(rate / alone))
             for (name, _), rate in zip(SINGLE_RUN_ROWS, rates, strict=True)],
        )  # fmt: skip
        ratio = rates[KERNEL_ROW] / argmax
        print(f"target: kernel at least 100x the argmax loop: {significant(ratio)}x, "
              f"{'met' if ratio >= 100 else 'NOT MET'}")
        line, identical = identity_line(left[KERNEL_ROW], left[REFERENCE_ROW])
        print(line)
        all_identical = all_identical and identical
    return all_identical


def kernel_learn(env: gym.Env[Any, Any], steps: int) -> float:
    agent = QLearning(env, seed=0)
    start = time.perf_counter()
    agent.learn(steps)
    return steps / (time.perf_counter() - start)


def batched_section(num_seeds: int, steps: tuple[int, ...], single_steps: int) -> None:
    print(f"\n== batched mode: {num_seeds} seeds vs one single run (both compiled), "
          "FrozenLake 8x8 TabularEnv, steps/s, best of 3 ==")
    env = TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake8x8-v1")), max_episode_steps=200)
    start = time.perf_counter()
    run_batched(env, seeds=2, total_steps=10)  # compiles the kernel, or loads it from disk
    print(f"first call (compile or load the batched kernel): "
          f"{significant(time.perf_counter() - start)} s")
    kernel_learn(env, 100)  # the single run's kernel, warmed up
    single = max(kernel_learn(env, single_steps) for _ in range(3))
    rows = []
    for per_seed in steps:
        seconds = []
        for repeat in range(3):  # the seeding of N generators is included
            progress(f"batched: {per_seed:,} steps a seed, repeat {repeat + 1}/3")
            start = time.perf_counter()
            run_batched(env, seeds=num_seeds, total_steps=per_seed)
            seconds.append(time.perf_counter() - start)
        batched = num_seeds * per_seed / min(seconds)
        rows.append((f"{per_seed:,}", significant(single), significant(batched),
                     significant(batched / single)))  # fmt: skip
    done_progress()
    print_table(("steps a seed", "single run", "batched total", "x single"), rows)


def steps_to_near_optimal(num_seeds: int, steps: int, every: int) -> None:
    print(f"\n== steps to a policy within 0.05 of V*(s0), FrozenLake8x8 slippery, "
          f"{num_seeds} seeds, budget {steps:,}, checked every {every:,} ==")
    env = TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake8x8-v1")), max_episode_steps=200)
    rows = []
    for cls in (QLearning, Sarsa, ExpectedSarsa):
        progress(f"steps to near-optimal: {cls.__name__}")
        result = run_batched(env, seeds=num_seeds, total_steps=steps, learner=cls,
                             learning_rate=Linear(0.1, 0.01, steps), epsilon=0.5,
                             eval_every=every, epsilon_optimal=0.05)  # fmt: skip
        first = result.first_epsilon_optimal_step
        reached = first[first >= 0]
        median = significant(float(np.median(reached))) if reached.size else "-"
        rows.append((cls.__name__, f"{reached.size}/{num_seeds}", median,
                     significant(float(np.median(result.gaps[-1])))))  # fmt: skip
    done_progress()
    print_table(("learner", "seeds reached", "median step", "final median gap"), rows)


SECTIONS = ("single", "batched", "near-optimal")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    parser.add_argument("--steps", type=int, default=None,
                        help="steps of the single-run section (default 300,000; quick 20,000)")
    parser.add_argument("--repeats", type=int, default=3, help="timings kept: the best of")
    parser.add_argument("--only", choices=SECTIONS, action="append",
                        help="run only this section (may be repeated)")  # fmt: skip
    arguments = parser.parse_args()
    quick, sections = arguments.quick, arguments.only or SECTIONS
    steps = arguments.steps or (20_000 if quick else 300_000)
    identical = True
    if "single" in sections:
        identical = single_run_section(steps, arguments.repeats)
    if "batched" in sections:
        batched_section(100 if quick else 1000,
                        (200,) if quick else (2_000, 5_000, 20_000, 100_000),
                        20_000 if quick else 300_000)  # fmt: skip
    if "near-optimal" in sections:
        steps_to_near_optimal(4 if quick else 20, 20_000 if quick else 1_000_000,
                              5_000 if quick else 10_000)  # fmt: skip
    if not identical:
        sys.exit(1)


if __name__ == "__main__":
    main()
