"""Run PureJaxRL's DQN (its own purejaxrl/dqn.py) for n seeds vmapped in one jit; print JSON.

Run by ``bench_purejaxrl.py`` with the interpreter of the benchmark's JAX environment
(``bench/requirements-jax.txt``); it imports no rlcore. The file is PureJaxRL's, unchanged,
given by path (a checkout of https://github.com/luchris429/purejaxrl). Three adapters, all
outside the file:

- gymnax 1.1's ``step`` returns (obs, state, reward, terminated, truncated, info); the file
  unpacks gymnax 0.0.x's (obs, state, reward, done, info), so ``LogWrapper.step`` is wrapped
  to return done = terminated or truncated (the meaning the file was written for);
- JAX 0.6 removed ``jax.tree_map``: it is set to ``jax.tree_util.tree_map``;
- the file imports wandb, which it uses only with ``WANDB_MODE="online"``: a stub module.

The settings are those of the file's ``main()``: CartPole-v1, 10 envs, 500,000 steps, one
gradient step of batch 128 every 10 env steps, a 120-84 MLP, target every 500 steps.

    python bench/purejaxrl_driver.py PATH/TO/purejaxrl/dqn.py --seeds 16
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import types

CONFIG = {
    "NUM_ENVS": 10,
    "BUFFER_SIZE": 10000,
    "BUFFER_BATCH_SIZE": 128,
    "TOTAL_TIMESTEPS": 5e5,
    "EPSILON_START": 1.0,
    "EPSILON_FINISH": 0.05,
    "EPSILON_ANNEAL_TIME": 25e4,
    "TARGET_UPDATE_INTERVAL": 500,
    "LR": 2.5e-4,
    "LEARNING_STARTS": 10000,
    "TRAINING_INTERVAL": 10,
    "LR_LINEAR_DECAY": False,
    "GAMMA": 0.99,
    "TAU": 1.0,
    "ENV_NAME": "CartPole-v1",
    "SEED": 0,
    "WANDB_MODE": "disabled",
}


def load(path: str) -> types.ModuleType:
    """PureJaxRL's dqn.py as a module, with the adapters above."""
    import jax
    import jax.numpy as jnp
    from gymnax.wrappers import purerl

    sys.modules.setdefault("wandb", types.ModuleType("wandb"))
    if not hasattr(jax, "tree_map"):
        jax.tree_map = jax.tree_util.tree_map  # type: ignore[attr-defined]
    step = purerl.LogWrapper.step

    def five_values(self, key, state, action, params=None):  # type: ignore[no-untyped-def]
        obs, state, reward, terminated, truncated, info = step(self, key, state, action, params)
        return obs, state, reward, jnp.logical_or(terminated, truncated), info

    purerl.LogWrapper.step = five_values  # type: ignore[method-assign]
    spec = importlib.util.spec_from_file_location("purejaxrl_dqn", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dqn", help="path of PureJaxRL's purejaxrl/dqn.py")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--steps", type=float, default=CONFIG["TOTAL_TIMESTEPS"])
    args = parser.parse_args()
    import jax

    module = load(args.dqn)
    config = {**CONFIG, "NUM_SEEDS": args.seeds, "TOTAL_TIMESTEPS": args.steps}
    rngs = jax.random.split(jax.random.PRNGKey(config["SEED"]), args.seeds)
    start = time.perf_counter()
    train = jax.jit(jax.vmap(module.make_train(config))).lower(rngs).compile()
    compiled = time.perf_counter()
    outs = jax.block_until_ready(train(rngs))
    done = time.perf_counter()
    returns = outs["metrics"]["returns"]  # (seeds, updates): mean over envs of the last return
    print(json.dumps({
        "seeds": args.seeds,
        "compile_s": compiled - start,
        "run_s": done - compiled,
        "final_returns": [float(r) for r in returns[:, -1]],
        "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
    }))  # fmt: skip


if __name__ == "__main__":
    main()
