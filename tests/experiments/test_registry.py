"""Every row of the registry: one configuration, one learn contract, one result wherever it runs.

- The defaults agree everywhere: the learner built with no settings, the registry's
  configuration class, the ``rlcore train NAME`` options, an experiment file naming only
  the learner, and the configuration in the learner's saved file.
- ``learn(a); learn(b)`` gives the same learner as ``learn(a + b)`` (its saved file, arrays
  and state, compared entry by entry), with the split falling inside an episode.
- A run inside an experiment learns what the same configuration learns alone with the same
  seed (its episode returns and lengths, step for step, and its final measurements).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from rlcore.cli.settings import config_from_options
from rlcore.cli.train import train
from rlcore.configuration import config_to_dict, describe
from rlcore.experiments import parse_experiment, run_experiment
from rlcore.experiments.registry import LEARNERS
from rlcore.experiments.store import ResultsStore
from rlcore.saving import load_file
from rlcore.seeding import spawn_seeds

HAS_TORCH = importlib.util.find_spec("torch") is not None

#: learner -> (env id, env kwargs, settings that keep the test small, steps a, steps b)
CASES: dict[str, tuple[str, dict[str, Any], dict[str, Any], int, int]] = {
    "q-learning": ("FrozenLake-v1", {}, {}, 137, 263),
    "sarsa": ("FrozenLake-v1", {}, {}, 137, 263),
    "expected-sarsa": ("FrozenLake-v1", {}, {}, 137, 263),
    "model-based": ("FrozenLake-v1", {}, {}, 77, 123),
    "dyna-q": ("FrozenLake-v1", {}, {"planning_steps": 3}, 77, 123),
    "prioritized-sweeping": ("FrozenLake-v1", {}, {"planning_steps": 3}, 77, 123),
    "dqn": ("CartPole-v1", {}, {"learning_starts": 50, "train_freq": 8, "gradient_steps": 2,
                               "batch_size": 16, "net_arch": (16,), "buffer_size": 1000,
                               "horizon": 600}, 213, 387),
    "fitted-q": ("CartPole-v1", {}, {"points_per_iteration": 50, "net_arch": (8,), "epochs": 2,
                                    "min_steps": 10}, 113, 187),
    "finite-difference": ("CartPole-v1", {}, {"policy": "linear_softmax"}, 213, 387),
    "reinforce": ("CartPole-v1", {}, {"policy": "linear_softmax"}, 213, 387),
}
DEEP = {name for name, row in LEARNERS.items() if row.extra == "deep"}
MDP_LEARNERS = [
    name for name, row in LEARNERS.items() if row.kind == "mdp" and (HAS_TORCH or name not in DEEP)
]
BANDITS = [name for name, row in LEARNERS.items() if row.kind == "bandit"]


def test_every_mdp_learner_has_a_case() -> None:
    assert set(MDP_LEARNERS) <= set(CASES)


@pytest.mark.parametrize("name", MDP_LEARNERS)
def test_the_vector_column_says_which_learners_build_on_a_vector_env(name: str) -> None:
    from rlcore.envs import make_registered_vector

    _deterministic(name)
    env_id, kwargs, settings, _, _ = CASES[name]
    row = LEARNERS[name]
    envs = make_registered_vector(env_id, 2, kwargs)
    if row.vector:
        learner = row.learner_class(envs, seed=0, **settings)
        assert learner.vector and learner.num_envs == 2
    else:
        with pytest.raises(ValueError, match=r"needs a gymnasium\.Env|not a vector env"):
            row.learner_class(envs, seed=0, **settings)


def _deterministic(name: str) -> None:
    if name in DEEP:
        import torch

        torch.use_deterministic_algorithms(True)
        torch.set_num_threads(1)


def _env(name: str) -> gym.Env[Any, Any]:
    env_id, kwargs, _, _, _ = CASES[name]
    return gym.make(env_id, **kwargs)


def _cli_defaults(name: str) -> Any:
    """The configuration ``rlcore train NAME`` builds when no setting is given."""
    command = train.commands[name]
    context = command.make_context(name, ["--env", "FrozenLake-v1", "--steps", "1"])
    with context:
        return config_from_options(LEARNERS[name].config_type, context.params)


@pytest.mark.parametrize("name", MDP_LEARNERS)
def test_the_defaults_agree_everywhere(name: str, tmp_path: Path) -> None:
    row = LEARNERS[name]
    default = row.config_type()
    learner = row.learner_class(_env(name))
    assert learner.config == default  # the constructor with no settings
    assert row.factory(_env(name), default, 0).config == default  # the registry's way
    assert _cli_defaults(name) == default  # the command line (no --steps horizon here: 1)
    for info in describe(row.config_type):  # every field documented for --help
        assert info.doc, f"{row.config_type.__name__}.{info.name} has no docstring"
    text = f'[[grid]]\nenv = {{ id = "{CASES[name][0]}" }}\nbudget = {{ episodes = 3 }}\n' \
           f'[[grid.learner]]\nname = "{name}"\n'
    (entry,) = parse_experiment(text).grids[0].learners
    assert entry.config == default  # an experiment file naming only the learner
    learner.save(tmp_path / "saved.safetensors")
    saved = load_file(tmp_path / "saved.safetensors")
    assert {k: v for k, v in saved.config.items() if k != "seed"} == config_to_dict(default)
    assert row.class_name == saved.learner


@pytest.mark.parametrize("name", BANDITS)
def test_bandit_defaults_agree(name: str, tmp_path: Path) -> None:
    row = LEARNERS[name]
    default = row.config_type()
    from rlcore.envs import BernoulliBandit

    agent = row.factory(BernoulliBandit([0.2, 0.8]), default, 0)
    assert agent.config == default == row.learner_class(2).config
    agent.save(tmp_path / "agent.safetensors")
    saved = load_file(tmp_path / "agent.safetensors").config
    assert {k: v for k, v in saved.items() if k not in ("seed", "num_arms")} == config_to_dict(
        default
    )


def _trained(name: str, budgets: list[int], path: Path) -> Any:
    _deterministic(name)
    row = LEARNERS[name]
    config = dataclasses.replace(row.config_type(), **CASES[name][2])
    learner = row.factory(_env(name), config, 7)
    for steps in budgets:
        learner.learn(steps)
    learner.save(path)
    return load_file(path)


@pytest.mark.parametrize("name", MDP_LEARNERS)
def test_learn_split_equals_learn_whole(name: str, tmp_path: Path) -> None:
    _, _, _, a, b = CASES[name]
    split = _trained(name, [a, b], tmp_path / "split.safetensors")
    whole = _trained(name, [a + b], tmp_path / "whole.safetensors")
    assert split.arrays.keys() == whole.arrays.keys()
    for key in split.arrays:
        np.testing.assert_array_equal(split.arrays[key], whole.arrays[key], err_msg=key)
    assert json.dumps(split.state, sort_keys=True) == json.dumps(whole.state, sort_keys=True)
    assert split.config == whole.config


def _experiment(name: str, steps: int) -> str:
    env_id = CASES[name][0]
    settings = "".join(
        f"{key} = {json.dumps(list(value) if isinstance(value, tuple) else value)}\n"
        for key, value in CASES[name][2].items()
        if key != "horizon"
    )
    return (
        '[experiment]\nname = "alone"\nseed = 3\nseeds = 1\n'
        f'[[grid]]\nname = "g"\nenv = {{ id = "{env_id}" }}\nbudget = {{ steps = {steps} }}\n'
        "measure = { eval_every = 100, eval_episodes = 2 }\n"
        f'[[grid.learner]]\nname = "{name}"\n{settings}'
    )


@pytest.mark.parametrize("name", MDP_LEARNERS)
def test_a_run_learns_what_the_learner_learns_alone(name: str, tmp_path: Path) -> None:
    _, _, _, a, b = CASES[name]
    experiment = parse_experiment(_experiment(name, a + b))
    _deterministic(name)
    run_experiment(experiment, tmp_path / "run", backend="serial", progress=False)
    with ResultsStore(tmp_path / "run" / "results.sqlite") as store:
        (run,) = store.runs()
        returns = [v for _, _, v in store.metric_rows(run["id"], "rollout/episode_return")]
        lengths = [v for _, _, v in store.metric_rows(run["id"], "rollout/episode_length")]
    (entry,) = experiment.grids[0].learners
    learner_seed = spawn_seeds(run["seed"], 2)[0]
    _deterministic(name)
    alone = LEARNERS[name].factory(_env(name), entry.config, learner_seed).learn(a + b)
    assert returns == alone.episode_returns
    assert lengths == [float(n) for n in alone.episode_lengths]
    assert alone.num_timesteps >= a + b


DQN_EXPERIMENT = """
[experiment]
name = "dqn-cartpole"
seed = 0
seeds = 2
[[grid]]
name = "cartpole"
env = { id = "CartPole-v1" }
budget = { steps = 50000 }
measure = { eval_every = 2000, eval_episodes = 10, eval_max_steps = 500 }
[[grid.learner]]
name = "dqn"
"""


@pytest.mark.slow
@pytest.mark.skipif(not HAS_TORCH, reason="needs torch")
def test_dqn_in_an_experiment_ends_where_dqn_alone_ends(tmp_path: Path) -> None:
    """DQN's defaults on CartPole, 50,000 steps measured every 2,000, as an experiment and alone.

    The runner once called learn per measurement chunk and DQN fixed its decays over the
    first chunk: the experiment then measured an untrained network. Now both must end with
    the same final greedy return, seed by seed.
    """
    from rlcore.evaluation import evaluate

    experiment = parse_experiment(DQN_EXPERIMENT)
    _deterministic("dqn")
    run_experiment(experiment, tmp_path / "run", backend="serial", progress=False)
    with ResultsStore(tmp_path / "run" / "results.sqlite") as store:
        runs = sorted(store.runs(), key=lambda run: run["key"])
        finals = [store.metric_rows(run["id"], "eval/greedy_return")[-1] for run in runs]
    (entry,) = experiment.grids[0].learners
    assert entry.config.horizon == 50_000  # the run's whole budget
    for run, (step, _, final) in zip(runs, finals, strict=True):
        learner_seed, eval_seed = spawn_seeds(run["seed"], 2)
        _deterministic("dqn")
        alone = LEARNERS["dqn"].factory(gym.make("CartPole-v1"), entry.config, learner_seed)
        alone.learn(50_000)
        result = evaluate(alone, gym.make("CartPole-v1"), episodes=10, seed=eval_seed,
                          max_episode_steps=500)
        assert step == 50_000 and final == result.mean_return
