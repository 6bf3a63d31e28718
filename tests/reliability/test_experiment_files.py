"""Experiment files checked whole before anything runs: one ``Error:`` line, nothing written.

Every bad file, backend or folder is refused by ``rlcore experiment`` with a non-zero exit,
exactly one output line ``Error: ...`` naming the bad value, no traceback, and no experiment
folder (so no results.sqlite) left behind. The library path is
``rlcore.experiments.preflight.check_experiment``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import stat
import tracemalloc
from pathlib import Path

import pytest
from click.testing import CliRunner, Result

from rlcore.cli import main
from rlcore.experiments.experiment_file import load_experiment, parse_experiment
from rlcore.experiments.preflight import MAX_RUNS, check_experiment, count_runs
from rlcore.experiments.registry import LEARNERS, LearnerSpec
from rlcore.experiments.spec import ExperimentError

GOOD = """
[experiment]
name = "preflight"
seeds = 2

[[grid]]
name = "lake"
env = { id = "FrozenLake-v1", kwargs = { is_slippery = false } }
budget = { steps = 40 }
measure = { eval_every = 20, eval_episodes = 1, eval_max_steps = 20, exact = false }

[[grid.learner]]
name = "q-learning"
"""

HALLWAY = """
[experiment]
name = "hall"
seeds = 2

[[grid]]
name = "g"
env = { id = "rlcore/Hallway-v0", label = "hallway" }
budget = { episodes = 2 }
measure = { eval_every = 1, eval_episodes = 1, eval_max_steps = 20, exact = false }

[[grid.learner]]
name = "q-learning"
"""

ENV = 'env = { id = "FrozenLake-v1", kwargs = { is_slippery = false } }'
LEARNER = 'name = "q-learning"'
BANDIT = """
[[grid]]
name = "arms"
env = { bandit = "gaussian", means = [0.0, 1.0], std = -1.0 }
budget = { rounds = 40 }
[[grid.learner]]
name = "ucb1"
"""
SOLVER = """
[[grid]]
name = "exact"
env = { id = "CartPole-v1" }
[[grid.learner]]
name = "value-iteration"
"""


def _env(table: str) -> str:
    return GOOD.replace(ENV, f"env = {table}", 1)


def _learner(lines: str) -> str:
    return GOOD.replace(LEARNER, lines, 1)


BAD_FILES = {
    # name: (the file's text, what its error line must contain)
    "unknown env id": (_env('{ id = "FrozenLak-v1" }'), "'FrozenLak-v1'"),
    "module:Id env id": (
        _env('{ id = "rlcore_no_such_module:Env-v0" }'),
        "'rlcore_no_such_module:Env-v0'",
    ),
    "kwarg of the wrong name": (
        _env('{ id = "FrozenLake-v1", kwargs = { slippery = 1 } }'),
        "'slippery'",
    ),
    "kwarg of the wrong type": (
        _env('{ id = "FrozenLake-v1", kwargs = { is_slippery = "maybe" } }'),
        "'maybe'",
    ),
    "kwarg the constructor rejects": (
        _env('{ id = "FrozenLake-v1", kwargs = { map_name = "9x9" } }'),
        "'9x9'",
    ),
    "gamma above 1": (
        _learner(f"{LEARNER}\ngamma = 1.5"), "gamma must be a number in [0, 1]; got 1.5"
    ),
    "learning rate above 1": (
        _learner(f"{LEARNER}\nlearning_rate = [0.5, 2]"),
        "learning_rate must stay in [0, 1]; got 2",
    ),
    "model-based gamma of 1": (
        _learner('name = "model-based"\ngamma = 1.0'),
        "gamma must be a number in [0, 1); got 1.0",
    ),
    "tabular learner on a Box env": (_env('{ id = "CartPole-v1" }'), "CartPole-v1"),
    "solver on an env with no model": (SOLVER, "no known model"),
    "bandit the constructor rejects": (BANDIT, "std must be positive and finite; got -1.0"),
    "zero budget": (
        GOOD.replace("steps = 40", "steps = 0"),
        "budget.steps: must be an integer >= 1; got 0",
    ),
    "negative budget": (GOOD.replace("steps = 40", "steps = -5"), "got -5"),
    "two learners with one label": (
        _learner(f'{LEARNER}\n[[grid.learner]]\nname = "sarsa"\nlabel = "q-learning"'),
        "grid[0].learner[1].label",
    ),
    "a sweep giving one label twice": (
        _learner(f"{LEARNER}\nepsilon = [0.1, 0.1]"),
        "'q-learning[epsilon=0.1]'",
    ),
    "two envs with one label": (_env(f"[{ENV[6:]}, {ENV[6:]}]"), "grid[0].env[1].label"),
    "a '/' in a label": (_learner(f'{LEARNER}\nlabel = "q/learning"'), "'q/learning'"),
}


def _file(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _refused(result: Result, *needles: str) -> str:
    """The single ``Error:`` line of a refused command, checked to name each needle."""
    lines = result.output.strip().splitlines()
    assert result.exit_code != 0, result.output
    assert len(lines) == 1, result.output
    assert lines[0].startswith("Error: "), result.output
    assert "Traceback" not in result.output
    assert isinstance(result.exception, SystemExit), result.exception
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _experiment(path: Path, out: Path, *extra: str) -> Result:
    args = ["experiment", str(path), "--out", str(out), "--backend", "serial", "--no-progress"]
    return CliRunner().invoke(main, [*args, *extra])


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_bad_file_is_one_error_line_and_leaves_nothing(tmp_path, case):
    text, needle = BAD_FILES[case]
    path = _file(tmp_path, text)
    out = tmp_path / "out"
    line = _refused(_experiment(path, out), needle, str(path))
    assert not out.exists(), line
    dry = _experiment(path, out, "--dry-run")
    assert _refused(dry) == line
    with pytest.raises(ExperimentError):  # the library refuses it too, before any run
        check_experiment(load_experiment(path))


def test_the_good_file_passes_every_check(tmp_path):
    out = tmp_path / "out"
    assert check_experiment(parse_experiment(GOOD), folder=out) == 2
    result = _experiment(_file(tmp_path, GOOD), out, "--dry-run")
    assert result.exit_code == 0, result.output
    assert result.output.splitlines() == [
        "lake/FrozenLake-v1/q-learning: 2 seeds",
        "2 runs in 1 grids",
    ]
    assert not out.exists()  # a dry run writes nothing


def test_error_lines_name_the_grid_and_the_key(tmp_path):
    path = _file(tmp_path, BAD_FILES["kwarg of the wrong type"][0])
    line = _refused(_experiment(path, tmp_path / "out"))
    assert "grid[0] 'lake': env[0].kwargs.is_slippery: FrozenLake-v1: is_slippery" in line
    path = _file(tmp_path, BAD_FILES["tabular learner on a Box env"][0])
    line = _refused(_experiment(path, tmp_path / "out"))
    assert "grid[0] 'lake': learner 'q-learning' on env 'CartPole-v1'" in line
    assert "Discrete" in line


def test_non_utf8_bytes_are_refused_naming_the_file(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(GOOD.replace("preflight", "pr\xe9flight").encode("latin-1"))
    out = tmp_path / "out"
    _refused(_experiment(path, out), str(path), "is not UTF-8 text")
    assert not out.exists()
    with pytest.raises(ExperimentError, match="is not UTF-8 text"):
        load_experiment(path)


def test_a_folder_as_file_is_refused_in_one_line(tmp_path):
    _refused(_experiment(tmp_path, tmp_path / "out"), str(tmp_path), "cannot read")
    assert not (tmp_path / "out").exists()


def test_too_many_runs_are_refused_unless_confirmed(tmp_path):
    text = GOOD.replace("seeds = 2", f"seeds = {MAX_RUNS + 1}")
    path, out = _file(tmp_path, text), tmp_path / "out"
    _refused(_experiment(path, out), "100,001 runs", "--allow-large", "grid[0] 'lake'")
    assert not out.exists()
    allowed = _experiment(path, out, "--dry-run", "--allow-large")
    assert allowed.exit_code == 0, allowed.output
    assert allowed.output.splitlines()[-1] == "100001 runs in 1 grids"
    experiment = parse_experiment(text)
    with pytest.raises(ExperimentError, match="100,001 runs is more than 100,000"):
        check_experiment(experiment)
    assert check_experiment(experiment, max_runs=None) == MAX_RUNS + 1
    with pytest.raises(ExperimentError, match="more than 10"):
        check_experiment(parse_experiment(GOOD.replace("seeds = 2", "seeds = 11")), max_runs=10)


def test_a_dry_run_of_a_hundred_million_seeds_counts_with_flat_memory(tmp_path):
    path, out = _file(tmp_path, HALLWAY.replace("seeds = 2", "seeds = 100000000")), tmp_path / "o"
    _refused(_experiment(path, out, "--dry-run"), "100,000,000 runs")
    _experiment(_file(tmp_path, HALLWAY, "warm.toml"), out, "--dry-run")  # imports done
    tracemalloc.start()
    try:
        result = _experiment(path, out, "--dry-run", "--allow-large")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert result.exit_code == 0, result.output
    assert result.output.splitlines() == [
        "g/hallway/q-learning: 100000000 seeds",
        "100000000 runs in 1 grids",
    ]
    assert peak < 4 * 2**20, peak  # a list of 10^8 seeds alone would be ~800 MB
    assert count_runs(parse_experiment(path.read_text())) == 100_000_000
    assert not out.exists()


def _hide(monkeypatch: pytest.MonkeyPatch, module: str) -> None:
    real = importlib.util.find_spec

    def find_spec(name: str, *args: object, **kwargs: object) -> object:
        return None if name == module else real(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)


def test_ray_backend_without_ray_is_refused_before_anything_is_written(tmp_path, monkeypatch):
    _hide(monkeypatch, "ray")
    path, out = _file(tmp_path, GOOD), tmp_path / "out"
    result = CliRunner().invoke(
        main, ["experiment", str(path), "--out", str(out), "--backend", "ray", "--no-progress"]
    )
    _refused(result, "pip install 'rlcore[ray]'")
    assert not out.exists()
    with pytest.raises(ExperimentError, match=r"rlcore\[ray\]"):
        check_experiment(parse_experiment(GOOD), backend="ray")


def test_deep_learner_without_torch_names_the_extra(tmp_path, monkeypatch):
    _hide(monkeypatch, "torch")
    text = GOOD.replace(ENV, 'env = { id = "CartPole-v1" }').replace(LEARNER, 'name = "dqn"')
    out = tmp_path / "out"
    _refused(_experiment(_file(tmp_path, text), out), "dqn needs torch", "rlcore[deep]")
    assert not out.exists()


def test_out_that_is_a_file_is_refused(tmp_path):
    out = tmp_path / "taken"
    out.write_text("not a folder")
    _refused(_experiment(_file(tmp_path, GOOD), out), str(out), "not a folder")
    assert out.read_text() == "not a folder"
    below = out / "deeper" / "out"
    _refused(_experiment(_file(tmp_path, GOOD), below), str(below), f"{out} is not a folder")


def test_out_under_a_read_only_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("this user (root?) may write into a read-only folder")
        out = locked / "sub" / "out"
        _refused(_experiment(_file(tmp_path, GOOD), out), str(out), "not writable")
        assert not (locked / "sub").exists()
    finally:
        locked.chmod(stat.S_IRWXU)


def test_out_under_a_folder_denied_to_this_process_is_refused(tmp_path, monkeypatch):
    """The same refusal where the test runs as root: os.access says no for one folder."""
    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access

    def access(path: object, mode: int, **kwargs: object) -> bool:
        if Path(str(path)) == locked and mode & os.W_OK:
            return False
        return real(path, mode, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "access", access)
    out = locked / "sub" / "out"
    _refused(_experiment(_file(tmp_path, GOOD), out), str(out), f"{locked} is not writable")
    _refused(_experiment(_file(tmp_path, GOOD), locked), str(locked), "is not writable")
    assert not (locked / "sub").exists()


def test_experiments_built_in_code_are_checked_too():
    experiment = parse_experiment(GOOD, source="code")
    grid = experiment.grids[0]
    twice = dataclasses.replace(grid, learners=grid.learners * 2)
    with pytest.raises(ExperimentError, match="two learners share the label 'q-learning'"):
        check_experiment(dataclasses.replace(experiment, grids=(twice,)))
    no_budget = dataclasses.replace(grid, budget=None)
    with pytest.raises(ExperimentError, match="code: grid\\[0\\] 'lake': budget: is required"):
        check_experiment(dataclasses.replace(experiment, grids=(no_budget,)))
    no_seeds = dataclasses.replace(grid, seeds=0)
    with pytest.raises(ExperimentError, match="seeds: must be an integer >= 1; got 0"):
        check_experiment(dataclasses.replace(experiment, grids=(no_seeds,)))
    with pytest.raises(ExperimentError, match="backend must be one of"):
        check_experiment(experiment, backend="threads")


def test_a_run_failing_at_run_time_is_reported_with_its_first_line(tmp_path, monkeypatch):
    row = LEARNERS["q-learning"]

    class Broken(LearnerSpec):
        def factory(self, env, config, seed):  # builds fine (the check passes), fails learning
            learner = super().factory(env, config, seed)

            def learn(*args, **budget):
                raise RuntimeError("the learner broke\nand here is the rest of the story")

            learner.learn = learn
            return learner

    monkeypatch.setitem(LEARNERS, "q-learning", Broken(**dataclasses.asdict(row)))
    path, out = _file(tmp_path, HALLWAY), tmp_path / "out"
    result = _experiment(path, out)
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    assert "2 runs failed; the first, g/hallway/q-learning/0: RuntimeError: the learner broke" in (
        result.output
    )
    assert f"rlcore report {out} --errors" in result.output
    errors = CliRunner().invoke(main, ["report", str(out), "--errors"])
    assert errors.exit_code == 0, errors.output
    assert "g/hallway/q-learning/0\n    RuntimeError: the learner broke" in errors.output
    assert "g/hallway/q-learning/1" in errors.output
    assert "and here is the rest of the story" in errors.output
    assert errors.output.splitlines()[-1] == f"2 failed runs in {out}"
    assert not (out / "report.html").exists()
