import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from rlcore.deep import DQN  # noqa: E402
from rlcore.envs import ChainEnv  # noqa: E402
from rlcore.saving import FileFormatError, load_file  # noqa: E402

SETTINGS = {
    "learning_starts": 100,
    "train_freq": 4,
    "gradient_steps": 2,
    "batch_size": 16,
    "net_arch": (16, 16),
    "target_update_interval": 50,
    "horizon": 600,
    "exploration_fraction": 0.5,
    "buffer_size": 250,
    "learning_rate_final": None,
}

RESUME = textwrap.dedent(
    """
    import sys, torch
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    from rlcore.deep import DQN
    agent = DQN.load(sys.argv[1])  # env=None: gymnasium.make of the saved id
    agent.learn(int(sys.argv[2]))
    agent.save(sys.argv[1])
    """
)


def deterministic(function):
    torch.use_deterministic_algorithms(True)
    try:
        return function()
    finally:
        torch.use_deterministic_algorithms(False)


def test_resume_in_a_fresh_process_equals_an_unbroken_run(tmp_path):
    def make():
        return DQN(gym.make("CartPole-v1"), seed=7, **SETTINGS)

    unbroken = deterministic(lambda: make().learn(600))
    path = tmp_path / "dqn.safetensors"
    deterministic(lambda: make().learn(333)).save(path)  # mid-episode, mid-schedule
    episode = load_file(path).state["episode"]
    assert episode["in_progress"] and episode["start_rng"] is not None  # not the first episode
    result = subprocess.run(
        [sys.executable, "-c", RESUME, str(path), "267"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    resumed = DQN.load(path)
    assert (
        resumed.num_timesteps == 600 and resumed.num_gradient_steps == unbroken.num_gradient_steps
    )
    for name, tensor in unbroken.q_network.state_dict().items():
        assert torch.equal(tensor, resumed.q_network.state_dict()[name]), name
    for name, tensor in unbroken.target_network.state_dict().items():
        assert torch.equal(tensor, resumed.target_network.state_dict()[name]), name
    assert resumed.episode_returns == unbroken.episode_returns
    np.testing.assert_array_equal(
        resumed.replay_buffer.storage["observations"],
        unbroken.replay_buffer.storage["observations"],
    )
    assert resumed.replay_buffer.position == unbroken.replay_buffer.position
    assert resumed.exploration_rate == unbroken.exploration_rate
    np.testing.assert_array_equal(resumed.progress.observation, unbroken.progress.observation)


def test_save_and_load_keep_everything(tmp_path):
    env = ChainEnv(5, gamma=0.9)
    agent = DQN(env, seed=0, **{**SETTINGS, "learning_rate_final": 1e-4}).learn(230)
    path = tmp_path / "chain.safetensors"
    agent.save(path)
    loaded = DQN.load(path, env=ChainEnv(5, gamma=0.9))
    assert loaded.config == agent.config
    for s in range(5):
        np.testing.assert_array_equal(loaded.q_values(s), agent.q_values(s))
    assert (
        loaded.optimizer.state_dict()["state"][0]["step"]
        == agent.optimizer.state_dict()["state"][0]["step"]
    )
    assert loaded.learning_rate_schedule == agent.learning_rate_schedule
    # both continue identically
    agent.learn(100)
    loaded.learn(100)
    for a, b in zip(agent.q_network.parameters(), loaded.q_network.parameters(), strict=False):
        assert torch.equal(a, b)


def test_pendulum_checkpoint_keeps_the_cem_generator(tmp_path):
    env = gym.make("Pendulum-v1")
    settings = {
        "architecture": "state_action",
        "learning_starts": 20,
        "train_freq": 10,
        "gradient_steps": 1,
        "batch_size": 8,
        "net_arch": (8,),
        "horizon": 200,
        "exploration_fraction": 0.25,
    }
    agent = DQN(env, seed=0, **settings).learn(70)
    path = tmp_path / "pendulum.safetensors"
    agent.save(path)
    loaded = DQN.load(path)
    agent.learn(40)
    loaded.learn(40)
    for a, b in zip(agent.q_network.parameters(), loaded.q_network.parameters(), strict=False):
        assert torch.equal(a, b)


def test_a_checkpoint_inside_the_first_episode_resumes_exactly(tmp_path, assert_same_learner):
    def make():
        return DQN(gym.make("CartPole-v1"), seed=3, **SETTINGS)

    unbroken = make().learn(130)
    path = tmp_path / "first.safetensors"
    make().learn(6).save(path)
    episode = load_file(path).state["episode"]
    assert episode["in_progress"] and episode["start_rng"] is None  # reset with env_seed(3)
    assert_same_learner(unbroken, DQN.load(path).learn(124))


def test_a_checkpoint_between_episodes_continues_the_env_generator(tmp_path, assert_same_learner):
    def make():
        return DQN(gym.make("CartPole-v1"), seed=4, **SETTINGS)

    first = make().learn(episodes=3)
    assert first.progress.observation is None
    path = tmp_path / "between.safetensors"
    first.save(path)
    assert_same_learner(make().learn(episodes=5), DQN.load(path).learn(episodes=2))


def test_a_saved_action_outside_the_space_is_refused():
    from rlcore.deep.loop import progress_from_dict, progress_to_dict

    agent = DQN(gym.make("CartPole-v1"), seed=0, **SETTINGS).learn(10)
    arrays, metadata = progress_to_dict(agent, np.array([0, 1, 7]))
    with pytest.raises(ValueError, match=r"saved action 7 is outside the space Discrete\(2\)"):
        progress_from_dict(agent, arrays, metadata)


def test_unregistered_env_needs_env_argument(tmp_path):
    path = tmp_path / "chain.safetensors"
    DQN(ChainEnv(4), seed=0).save(path)
    with pytest.raises(ValueError, match="pass env="):
        DQN.load(path)


def test_loading_the_wrong_kind_of_file_is_refused(tmp_path):
    from rlcore.saving import save_file

    path = tmp_path / "other.safetensors"
    save_file(path, {"x": np.zeros(1)}, learner="QLearning", config={})
    with pytest.raises(FileFormatError, match="holds a QLearning, not a DQN"):
        DQN.load(path, env=ChainEnv(4))
