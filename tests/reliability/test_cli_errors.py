"""Every user error on the command line is one ``Error:`` line, a non-zero exit, no traceback."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import pytest
from click.testing import CliRunner

from rlcore.cli import main
from rlcore.tabular import QLearning


def _one_error_line(*args: str) -> str:
    result = CliRunner().invoke(main, list(args))
    assert result.exit_code != 0, result.output
    assert "Traceback" not in result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.output
    return lines[0]


@pytest.fixture(scope="module")
def lake_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("saved") / "q.safetensors"
    QLearning(gym.make("FrozenLake-v1")).learn(200).save(path)
    return path


TRAIN = ("train", "q-learning", "--env", "FrozenLake-v1", "--steps", "10", "--no-progress")


@pytest.mark.parametrize(
    ("extra", "names"),
    [
        (("--env-kwarg", "map_name=9x9"), ["map_name='9x9'", "KeyError"]),
        (("--env-kwarg", "is_slippery=maybe"), ["is_slippery", "'maybe'"]),
        (("--env-kwarg", "size=4"), ["no keyword argument 'size'"]),
        (("--env-kwarg", "slippery"), ["expected KEY=VALUE", "'slippery'"]),
        (("--gamma", "1.5"), ["1.5"]),
        (("--learning-rate", "2"), ["learning_rate", "2"]),
        (("--learning-rate", "linear:1"), ["linear:1"]),
    ],
)
def test_train_refuses_bad_values_in_one_line(extra: tuple[str, ...], names: list[str]) -> None:
    line = _one_error_line(*TRAIN, *extra)
    for name in names:
        assert name in line


def test_train_refuses_unknown_and_module_env_ids() -> None:
    assert "did you mean 'FrozenLake-v1'" in _one_error_line(
        "train", "q-learning", "--env", "FrozenLak-v1", "--steps", "10"
    )
    assert "names a module to import" in _one_error_line(
        "train", "q-learning", "--env", "evilmod:Evil-v0", "--steps", "10"
    )
    assert "tabular learner" in _one_error_line(
        "train", "q-learning", "--env", "CartPole-v1", "--steps", "10"
    )


def test_save_into_a_missing_folder_is_refused_before_training(tmp_path: Path) -> None:
    target = tmp_path / "missing" / "q.safetensors"
    started = time.perf_counter()
    line = _one_error_line(
        "train", "q-learning", "--env", "FrozenLake-v1", "--steps", "50000000", "--save",
        str(target),
    )
    assert "--save" in line and "does not exist" in line and str(target.parent) in line
    assert time.perf_counter() - started < 30  # refused up front, not after 5e7 steps
    assert "is a directory" in _one_error_line(*TRAIN, "--save", str(tmp_path))


def test_evaluate_on_another_env_names_both(lake_file: Path) -> None:
    line = _one_error_line("evaluate", str(lake_file), "--env", "CliffWalking-v1")
    assert str(lake_file) in line and "FrozenLake-v1" in line and "CliffWalking-v1" in line
    assert "Discrete(16)" in line and "Discrete(48)" in line


def test_evaluate_refuses_broken_files_in_one_line(lake_file: Path, tmp_path: Path) -> None:
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(lake_file.read_bytes()[:-10])
    assert "truncated" in _one_error_line("evaluate", str(truncated), "--env", "FrozenLake-v1")
    empty = tmp_path / "empty.safetensors"
    empty.write_bytes(b"")
    assert "empty" in _one_error_line("evaluate", str(empty), "--env", "FrozenLake-v1")
    assert "does not exist" in _one_error_line(
        "evaluate", str(tmp_path / "absent.safetensors"), "--env", "FrozenLake-v1"
    )


@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch")
def test_a_dqn_file_on_another_env_is_one_line(tmp_path: Path) -> None:
    from rlcore.deep import DQN

    path = tmp_path / "dqn.safetensors"
    DQN(gym.make("CartPole-v1"), net_arch=(8,), buffer_size=100).save(path)
    line = _one_error_line("evaluate", str(path), "--env", "Acrobot-v1")
    assert "CartPole-v1" in line and "Acrobot-v1" in line


def test_bandit_refuses_sizes_that_cannot_fit_and_missing_plot_folders(tmp_path: Path) -> None:
    line = _one_error_line("bandit", "--online", "--horizon", "1000000000", "--seeds", "1")
    assert "1000000000" in line and "GiB" in line
    plot = tmp_path / "missing" / "regret.png"
    assert "--plot" in _one_error_line("bandit", "--horizon", "10", "--plot", str(plot))
    assert "means[1]" in _one_error_line("bandit", "--means", "0.1,1.5")
    assert "--horizon" in _one_error_line("bandit", "--horizon", "0")


def test_usage_errors_are_one_line_too() -> None:
    assert "--env" in _one_error_line("train", "q-learning", "--steps", "10")
    assert "give --steps or --episodes" in _one_error_line(
        "train", "q-learning", "--env", "FrozenLake-v1"
    )
    assert "No such command" in _one_error_line("trian")


def test_the_installed_command_prints_one_line(tmp_path: Path) -> None:
    """The real entry point (not CliRunner): stderr holds the line, nothing else."""
    result = subprocess.run(
        [sys.executable, "-m", "rlcore", "solve", "FrozenLake-v1", "--env-kwarg", "map_name=9x9"],
        capture_output=True, text=True, cwd=tmp_path, check=False,
    )
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.startswith("Error: FrozenLake-v1 could not be made with map_name='9x9'")
    assert result.stderr.count("\n") == 1


@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch")
def test_a_vector_dqn_file_on_another_env_is_one_line(tmp_path: Path) -> None:
    from rlcore.deep import DQN
    from rlcore.envs import make_registered_vector

    path = tmp_path / "dqn.safetensors"
    DQN(make_registered_vector("CartPole-v1", 2), net_arch=(8,), buffer_size=100).save(path)
    line = _one_error_line("evaluate", str(path), "--env", "Acrobot-v1")
    assert "CartPole-v1" in line and "Acrobot-v1" in line
