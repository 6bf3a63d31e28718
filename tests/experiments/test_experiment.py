"""Experiment files: parsing, the grid's expansion, seeds, and every validation error."""

from __future__ import annotations

import dataclasses
import json

import pytest

from rlcore.bandits.config import (
    EpsilonGreedyConfig,
    ExploreThenCommitConfig,
    KLUCBConfig,
    ThompsonSamplingConfig,
)
from rlcore.configuration import config_from_dict
from rlcore.experiments.experiment_file import (
    builtin_suite,
    builtin_suite_text,
    load_experiment,
    parse_experiment,
)
from rlcore.experiments.registry import LEARNERS, SolverConfig
from rlcore.experiments.spec import (
    ExperimentError,
    RunSpec,
    expand_runs,
    identity_changes,
    run_identity,
)
from rlcore.model_based.config import DynaQConfig, ModelBasedConfig, PrioritizedSweepingConfig
from rlcore.policy_search.config import FiniteDifferenceConfig, ReinforceConfig
from rlcore.schedules import VisitCount
from rlcore.seeding import spawn_seeds
from rlcore.tabular.config import TabularConfig

GRID = """
[experiment]
name = "demo"
seed = 3
seeds = 2

[[grid]]
name = "hall"
env = [{ id = "rlcore/Hallway-v0", label = "hallway" },
       { id = "FrozenLake-v1", kwargs = { is_slippery = false } }]
budget = { steps = 100 }
measure = { eval_every = 50, eval_episodes = 2 }
[[grid.learner]]
name = "q-learning"
learning_rate = [0.5, 1.0]
epsilon = [0.1, 0.2]
[[grid.learner]]
name = "model-based"
label = "mb"

[[grid]]
name = "arms"
env = { bandit = "bernoulli", means = [0.2, 0.8] }
budget = { rounds = 50 }
[[grid.learner]]
name = "thompson"
"""


def test_file_round_trip(tmp_path):
    path = tmp_path / "demo.toml"
    path.write_text(GRID)
    experiment = load_experiment(path)
    assert experiment.name == "demo" and experiment.seed == 3
    hall, arms = experiment.grids
    assert [env.label for env in hall.envs] == ["hallway", "FrozenLake-v1"]
    assert hall.envs[1].kwargs == {"is_slippery": False}
    assert [entry.label for entry in hall.learners] == [
        "q-learning[learning_rate=0.5,epsilon=0.1]",
        "q-learning[learning_rate=0.5,epsilon=0.2]",
        "q-learning[learning_rate=1.0,epsilon=0.1]",
        "q-learning[learning_rate=1.0,epsilon=0.2]",
        "mb",
    ]
    assert hall.learners[0].config == TabularConfig(learning_rate=0.5, epsilon=0.1)
    assert arms.budget is not None and arms.budget.unit == "rounds"
    assert arms.measure.eval_every == 2  # default: budget / 20
    runs = expand_runs(experiment)
    assert len(runs) == 2 * 5 * 2 + 1 * 2
    for run in runs:  # every run survives its JSON (what the store and the workers see)
        assert RunSpec.from_json(run.to_json()) == run
    assert parse_experiment(GRID, source=str(path)) == experiment


def test_num_envs_labels_the_env_survives_json_and_changes_only_its_runs_identity():
    text = GRID.replace('{ id = "rlcore/Hallway-v0", label = "hallway" }',
                        '{ id = "rlcore/Hallway-v0", label = "hallway" },\n'
                        '       { id = "rlcore/Hallway-v0", num_envs = 4 }')  # fmt: skip
    hall = parse_experiment(text).grids[0]
    assert [(env.label, env.num_envs) for env in hall.envs] == [
        ("hallway", None), ("rlcore-Hallway-v0[num_envs=4]", 4), ("FrozenLake-v1", None)
    ]
    runs = expand_runs(parse_experiment(text))
    for run in runs:
        assert RunSpec.from_json(run.to_json()) == run
    one, four = (next(r for r in runs if r.env.label == label and r.learner == "model-based")
                 for label in ("hallway", "rlcore-Hallway-v0[num_envs=4]"))  # fmt: skip
    assert "num_envs" not in json.loads(one.to_json())["env"]  # stored identities unchanged
    assert "num_envs" not in run_identity(one, 3)["env"]
    assert identity_changes(run_identity(one, 3), run_identity(four, 3)) == [
        "env num_envs none -> 4"
    ]


def test_seeds_are_spawned_from_the_root_seed_independently_of_order():
    runs = expand_runs(parse_experiment(GRID))
    children = spawn_seeds(3, 2)
    assert {run.seed for run in runs} == set(children)
    assert all(run.seed == children[run.seed_index] for run in runs)
    reordered = GRID.replace('name = "model-based"\nlabel = "mb"', 'name = "sarsa"')
    assert {r.seed for r in expand_runs(parse_experiment(reordered))} == set(children)


def test_builtin_suite_parses_and_uses_registered_learners():
    suite = builtin_suite()
    assert "[experiment]" in builtin_suite_text()
    names = {entry.name for grid in suite.grids for entry in grid.learners}
    assert names <= set(LEARNERS)
    assert {"q-learning", "model-based", "dyna-q", "value-iteration", "thompson"} <= names
    assert {grid.name for grid in suite.grids} == {"exact", "hallway", "frozenlake", "bandits"}


def test_registry_rows_build_their_configs():
    for name, row in LEARNERS.items():
        assert row.kind in ("mdp", "bandit", "solver"), name
        config = row.config_type()
        assert dataclasses.is_dataclass(config)
        with pytest.raises(dataclasses.FrozenInstanceError):
            for field in dataclasses.fields(config):
                setattr(config, field.name, None)
            raise dataclasses.FrozenInstanceError  # configs without fields


MINIMAL = """
[[grid]]
env = { id = "rlcore/Hallway-v0" }
budget = { episodes = 3 }
[[grid.learner]]
name = "q-learning"
"""

ERRORS = [
    # (what to replace in MINIMAL, with what, the key and the value the message must name)
    ('name = "q-learning"', 'name = "q-lerning"', "grid[0].learner[0].name", "'q-lerning'"),
    ('name = "q-learning"', 'name = "q-learning"\nlearning_rat = 0.1',
     "grid[0].learner[0].learning_rat", "0.1"),
    ('name = "q-learning"', 'name = "q-learning"\nlearning_rate = "fast"',
     "grid[0].learner[0]", "'fast'"),
    ('name = "q-learning"', 'name = "q-learning"\nlearning_rate = "visit_count:0.8"', None, None),
    ('name = "q-learning"', 'name = "q-learning"\nepsilon = "high"',
     "grid[0].learner[0].epsilon", "'high'"),
    ('name = "q-learning"', 'name = "q-learning"\ngamma = true', "grid[0].learner[0].gamma",
     "True"),
    ('name = "q-learning"', 'name = "q-learning"\nepsilon = []', "grid[0].learner[0].epsilon",
     "[]"),
    ('name = "q-learning"', 'name = "ucb1"', "grid[0].learner[0].name", "'ucb1'"),
    ("budget = { episodes = 3 }", "budget = { episodes = 0 }", "grid[0].budget.episodes", "0"),
    ("budget = { episodes = 3 }", "budget = { episodes = 2.5 }", "grid[0].budget.episodes", "2.5"),
    ("budget = { episodes = 3 }", "budget = { rounds = 3 }", "grid[0].budget.rounds", "3"),
    ("budget = { episodes = 3 }", "budget = { steps = 3, episodes = 3 }", "grid[0].budget",
     "'steps': 3"),
    ("budget = { episodes = 3 }", "budget = { weeks = 3 }", "grid[0].budget.weeks", "3"),
    ("budget = { episodes = 3 }", "", "grid[0].budget", "None"),
    ("budget = { episodes = 3 }", "budget = { episodes = 3 }\nmeasure = { eval_every = -1 }",
     "grid[0].measure.eval_every", "-1"),
    ("budget = { episodes = 3 }", "budget = { episodes = 3 }\nmeasure = { exact = 1 }",
     "grid[0].measure.exact", "1"),
    ("budget = { episodes = 3 }", "budget = { episodes = 3 }\nmeasure = { epsilon = -0.5 }",
     "grid[0].measure.epsilon", "-0.5"),
    ("budget = { episodes = 3 }", "budget = { episodes = 3 }\nmeasure = { every = 2 }",
     "grid[0].measure.every", "2"),
    ('env = { id = "rlcore/Hallway-v0" }', 'env = { name = "hallway" }', "grid[0].env[0]",
     "'name': 'hallway'"),
    ('env = { id = "rlcore/Hallway-v0" }', "env = []", "grid[0].env", "[]"),
    ('env = { id = "rlcore/Hallway-v0" }', 'env = { id = "rlcore/Hallway-v0", kwargs = 3 }',
     "grid[0].env[0].kwargs", "3"),
    ('env = { id = "rlcore/Hallway-v0" }', 'env = { bandit = "poisson", means = [0.1, 0.2] }',
     "grid[0].env[0].bandit", "'poisson'"),
    ('env = { id = "rlcore/Hallway-v0" }', 'env = { bandit = "bernoulli", means = [0.1, 1.5] }',
     "grid[0].env[0].means", "1.5"),
    ('env = { id = "rlcore/Hallway-v0" }', 'env = { bandit = "bernoulli", means = [0.5] }',
     "grid[0].env[0].means", "[0.5]"),
    ('env = { id = "rlcore/Hallway-v0" }',
     'env = { bandit = "bernoulli", means = [0.1, 0.2], std = 1 }',
     "grid[0].env[0].std", "1"),
    ('env = { id = "rlcore/Hallway-v0" }', 'env = { id = "rlcore/Hallway-v0", num_envs = 0 }',
     "grid[0].env[0].num_envs", "must be an integer >= 1; got 0"),
    ('env = { id = "rlcore/Hallway-v0" }',
     'env = { id = "rlcore/Hallway-v0", num_envs = true }', "grid[0].env[0].num_envs", "True"),
    ('env = { id = "rlcore/Hallway-v0" }',
     'env = { bandit = "bernoulli", means = [0.1, 0.2], num_envs = 2 }',
     "grid[0].env[0].num_envs", "unknown key 'num_envs'"),
    ("[[grid]]", "[experiment]\nseeds = 0\n[[grid]]", "experiment.seeds", "0"),
    ("[[grid]]", "[experiment]\nseed = -1\n[[grid]]", "experiment.seed", "-1"),
    ("[[grid]]", "[experiment]\ncolour = 'red'\n[[grid]]", "experiment.colour", "'red'"),
    ("[[grid]]", "runs = 3\n[[grid]]", "runs", "3"),
    ("[[grid]]", "[[grid]]\nseeds = 'two'", "grid[0].seeds", "'two'"),
    ("[[grid.learner]]\nname = \"q-learning\"", "", "grid[0].learner", "None"),
    # ranges, checked by the config dataclasses as the file is read
    ('name = "q-learning"', 'name = "q-learning"\ngamma = 1.5', "grid[0].learner[0].gamma",
     "gamma must be a number in [0, 1]; got 1.5"),
    ('name = "q-learning"', 'name = "q-learning"\nlearning_rate = [0.5, 2]',
     "grid[0].learner[0].learning_rate", "learning_rate must stay in [0, 1]; got 2"),
    ('name = "q-learning"', 'name = "q-learning"\nlearning_rate = "linear:2,0,10"',
     "grid[0].learner[0].learning_rate", "got 'linear:2.0,0.0,10'"),
    ('name = "q-learning"', 'name = "q-learning"\nepsilon = -0.1', "grid[0].learner[0].epsilon",
     "got -0.1"),
    ('name = "q-learning"', 'name = "model-based"\ngamma = 1.0', "grid[0].learner[0].gamma",
     "gamma must be a number in [0, 1); got 1.0"),
    ('name = "q-learning"', 'name = "model-based"\nplanning_interval = 0',
     "grid[0].learner[0].planning_interval", "got 0"),
    ('name = "q-learning"', 'name = "dyna-q"\nplanning_steps = -1',
     "grid[0].learner[0].planning_steps", "got -1"),
    ('name = "q-learning"', 'name = "value-iteration"\ngamma = 2.0',
     "grid[0].learner[0].gamma", "got 2.0"),
    # labels: distinct within a grid, without '/'
    ('name = "q-learning"', 'name = "q-learning"\n[[grid.learner]]\nname = "q-learning"',
     "grid[0].learner[1].label", "share the label 'q-learning'"),
    ('name = "q-learning"', 'name = "q-learning"\nepsilon = [0.2, 0.2]',
     "grid[0].learner[0].label", "'q-learning[epsilon=0.2]'"),
    ('env = { id = "rlcore/Hallway-v0" }',
     'env = [{ id = "rlcore/Hallway-v0" }, { id = "FrozenLake-v1", label = "rlcore-Hallway-v0" }]',
     "grid[0].env[1].label", "share the label 'rlcore-Hallway-v0'"),
    ('name = "q-learning"', 'name = "q-learning"\nlabel = "a/b"', "grid[0].learner[0].label",
     "'a/b'"),
]


@pytest.mark.parametrize(("old", "new", "key", "value"), ERRORS)
def test_validation_errors_name_file_key_and_value(old, new, key, value):
    text = MINIMAL.replace(old, new, 1)
    if key is None:  # a valid schedule string
        parse_experiment(text, source="bad.toml")
        return
    with pytest.raises(ExperimentError) as caught:
        parse_experiment(text, source="bad.toml")
    message = str(caught.value)
    assert message.startswith("bad.toml: "), message
    assert key in message, message
    assert value in message, message


BAD_CONFIGS = [
    # (config dataclass, field, a value out of range): each refused naming field and value
    (TabularConfig, "learning_rate", 1.5),
    (TabularConfig, "learning_rate", "visit_count:0.3"),
    (TabularConfig, "gamma", -0.1),
    (TabularConfig, "epsilon", 2.0),
    (TabularConfig, "q_init", float("nan")),
    (ModelBasedConfig, "gamma", 1.0),
    (ModelBasedConfig, "exploration", "greedy"),
    (ModelBasedConfig, "smoothing", -1.0),
    (ModelBasedConfig, "known_threshold", 0),
    (DynaQConfig, "learning_rate", 2.0),
    (DynaQConfig, "planning_steps", -1),
    (PrioritizedSweepingConfig, "priority_threshold", 0.0),
    (FiniteDifferenceConfig, "step_size", 0.0),
    (FiniteDifferenceConfig, "episodes_per_estimate", 0),
    (ReinforceConfig, "learning_rate", -0.01),
    (ReinforceConfig, "baseline", "median"),
    (SolverConfig, "gamma", 1.5),
    (SolverConfig, "tol", 0.0),
    (EpsilonGreedyConfig, "epsilon", 1.5),
    (ExploreThenCommitConfig, "explore_steps", -1),
    (KLUCBConfig, "exploration", -1.0),
    (ThompsonSamplingConfig, "prior_failures", 0.0),
]


@pytest.mark.parametrize(("config_type", "name", "value"), BAD_CONFIGS)
def test_config_ranges_are_checked_naming_field_and_value(config_type, name, value):
    with pytest.raises(ValueError, match=name) as caught:
        config_type(**{name: value})
    assert repr(value) in str(caught.value)


def test_defaults_pass_their_own_range_checks():
    for name, row in LEARNERS.items():
        assert row.config_type() == row.config_type(), name  # builds, and compares by value
    parsed = config_from_dict(TabularConfig, {"learning_rate": "visit_count:0.8"})
    assert parsed.learning_rate == VisitCount(0.8)
    assert SolverConfig(gamma=None).gamma is None


def test_non_utf8_file_is_refused_naming_it(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(MINIMAL.encode() + b"# caf\xe9\n")
    with pytest.raises(ExperimentError, match=r"latin1.toml: is not UTF-8 text \(byte 0xe9"):
        load_experiment(path)


def test_no_grid_invalid_toml_and_duplicate_grid_names():
    with pytest.raises(ExperimentError, match=r"bad.toml: grid: needs at least one"):
        parse_experiment("[experiment]\nname = 'x'\n", source="bad.toml")
    with pytest.raises(ExperimentError, match=r"bad.toml: not valid TOML"):
        parse_experiment("[[grid]\n", source="bad.toml")
    twice = MINIMAL.replace("[[grid]]", "[[grid]]\nname = 'a'") * 2
    with pytest.raises(ExperimentError, match=r"grid.name: grid names must be unique; got 'a'"):
        parse_experiment(twice, source="bad.toml")
    with pytest.raises(ExperimentError, match="cannot read"):
        load_experiment("/nonexistent/file.toml")
