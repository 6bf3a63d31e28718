import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv
from rlcore.saving import FileFormatError
from rlcore.tabular import ExpectedSarsa, Linear, QLearning, Sarsa, VisitCount

KWARGS = {"learning_rate": VisitCount(0.8), "epsilon": Linear(1.0, 0.1, 3000), "seed": 3}

RESUME = """
import sys, numpy as np, gymnasium as gym
import rlcore.envs
from rlcore.tabular import {cls}
agent = {cls}.load(sys.argv[1])
agent.learn(int(sys.argv[2]))
np.save(sys.argv[3], agent.q_values)
print(len(agent.episode_returns))
"""


@pytest.mark.parametrize("cls", [QLearning, Sarsa, ExpectedSarsa])
@pytest.mark.parametrize("env_id", ["FrozenLake-v1", "rlcore/GridWorld-v0"])
def test_resume_in_a_fresh_process_equals_an_unbroken_run(
    cls: type, env_id: str, tmp_path: Path
) -> None:
    whole = cls(gym.make(env_id), **KWARGS).learn(5003)
    part = cls(gym.make(env_id), **KWARGS).learn(2001)  # stops mid-episode
    path = tmp_path / "agent.safetensors"
    part.save(path)
    out = tmp_path / "q.npy"
    script = RESUME.format(cls=cls.__name__)
    done = subprocess.run([sys.executable, "-c", script, str(path), "3002", str(out)],
                          capture_output=True, text=True, check=True)
    assert np.array_equal(np.load(out), whole.q_values)
    assert int(done.stdout) == len(whole.episode_returns)


def test_load_in_process_restores_everything(tmp_path: Path) -> None:
    agent = Sarsa(HallwayEnv(), learning_rate=1.0, gamma=0.9, epsilon=0.5).learn(333)
    agent.save(tmp_path / "s.safetensors")
    loaded = Sarsa.load(tmp_path / "s.safetensors", env=HallwayEnv())
    assert np.array_equal(loaded.q_values, agent.q_values)
    assert np.array_equal(loaded.visits, agent.visits)
    assert loaded.num_timesteps == 333 and loaded.episode_returns == agent.episode_returns
    assert loaded.gamma == 0.9 and loaded.config == agent.config and loaded.seed == agent.seed
    assert np.array_equal(loaded.learn(100).q_values, agent.learn(100).q_values)


def test_load_checks_the_class_and_the_env(tmp_path: Path) -> None:
    QLearning(HallwayEnv()).save(tmp_path / "q.safetensors")
    with pytest.raises(ValueError, match="holds a QLearning, not a Sarsa"):
        Sarsa.load(tmp_path / "q.safetensors", env=HallwayEnv())
    with pytest.raises(ValueError, match="pass env="):
        QLearning.load(tmp_path / "q.safetensors")
    with pytest.raises(FileFormatError, match=r"observations Discrete\(5\), actions Discrete\(2\)"):
        QLearning.load(tmp_path / "q.safetensors", env=HallwayEnv(6))


def test_the_file_holds_no_code(tmp_path: Path) -> None:
    QLearning(gym.make("FrozenLake-v1")).learn(100).save(tmp_path / "q.safetensors")
    data = (tmp_path / "q.safetensors").read_bytes()
    header = json.loads(data[8 : 8 + int.from_bytes(data[:8], "little")])
    metadata = json.loads(header["__metadata__"]["rlcore"])
    assert metadata["class"] == "QLearning" and metadata["env"]["id"] == "FrozenLake-v1"
    assert b"pickle" not in data and not list(tmp_path.glob(".*.tmp"))
