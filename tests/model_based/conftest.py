"""Helpers for the model-based tests: environments by name, and resuming in a fresh process."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv
from rlcore.saving import load_file

#: Environments the tests rebuild in a child process, by name (source code for the child).
ENV_SOURCES = {
    "hallway": "HallwayEnv(max_episode_steps=25)",
    "frozen_lake": "gym.make('FrozenLake-v1')",
}


def _make_env(name: str) -> Any:
    # Test-only: the fixed source strings above, shared with the child process.
    return eval(ENV_SOURCES[name], {"HallwayEnv": HallwayEnv, "gym": gym})


def _assert_same_checkpoint(first: Path, second: Path) -> None:
    a, b = load_file(first), load_file(second)
    assert a.arrays.keys() == b.arrays.keys()
    for name in a.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=name)
    assert (a.learner, a.config, a.state, a.env, a.spaces) == (
        b.learner, b.config, b.state, b.env, b.spaces
    )


@pytest.fixture
def make_env():  # type: ignore[no-untyped-def]
    """make_env(name) -> a fresh environment of ENV_SOURCES."""
    return _make_env


@pytest.fixture
def assert_same_checkpoint():  # type: ignore[no-untyped-def]
    """assert_same_checkpoint(first, second): equal arrays and metadata."""
    return _assert_same_checkpoint


@pytest.fixture
def resume_in_fresh_process(tmp_path: Path):  # type: ignore[no-untyped-def]
    """resume(class_name, env_name, path, steps) -> path of the checkpoint after ``steps`` more."""

    def resume(class_name: str, env_name: str, path: Path, steps: int) -> Path:
        out = tmp_path / "resumed.safetensors"
        code = textwrap.dedent(
            f"""
            import gymnasium as gym
            from rlcore.envs import HallwayEnv
            from rlcore.model_based import {class_name}
            env = {ENV_SOURCES[env_name]}
            learner = {class_name}.load({str(path)!r}, env=env)
            learner.learn({steps})
            learner.save({str(out)!r})
            """
        )
        subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[2])
        return out

    return resume
