import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from click.testing import CliRunner  # noqa: E402

from rlcore.cli import main  # noqa: E402


@pytest.mark.parametrize(
    "arguments",
    [
        ["dqn", "--env", "rlcore/Hallway-v0", "--architecture", "per_state", "--gamma", "0.9"],
        ["fitted-q", "--env", "rlcore/Hallway-v0", "--points-per-iteration", "100"],
    ],
)
def test_train_command_runs_the_deep_learners(arguments, tmp_path):
    path = tmp_path / "agent.safetensors"
    command = ["train", *arguments, "--steps", "300", "--eval-episodes", "2", "--no-progress"]
    result = CliRunner().invoke(main, [*command, "--save", str(path)])
    assert result.exit_code == 0, result.output
    assert "exact optimality gap" in result.output and path.exists()


def test_train_command_names_a_bad_layout():
    result = CliRunner().invoke(
        main, ["train", "dqn", "--env", "CartPole-v1", "--architecture", "dueling", "--steps", "1"]
    )
    assert result.exit_code != 0 and "dueling" in result.output


SMALL_DQN = ["--learning-starts", "60", "--train-freq", "8", "--gradient-steps", "2",
             "--batch-size", "16", "--net-arch", "16", "--buffer-size", "500"]  # fmt: skip


def test_train_num_envs_is_the_library_run_on_that_vector_env_and_evaluate_loads_it(tmp_path):
    from rlcore.deep import DQN
    from rlcore.envs import make_registered_vector
    from rlcore.saving import load_file

    path = tmp_path / "vector.safetensors"
    command = ["train", "dqn", "--env", "CartPole-v1", "--num-envs", "3", "--steps", "301",
               *SMALL_DQN, "--seed", "2", "--eval-episodes", "2", "--no-progress"]  # fmt: skip
    result = CliRunner().invoke(main, [*command, "--save", str(path)])
    assert result.exit_code == 0, result.output
    assert "steps: 303" in result.output  # 101 vector steps of 3: the first past 301
    alone = DQN(make_registered_vector("CartPole-v1", 3), seed=2, learning_starts=60,
                train_freq=8, gradient_steps=2, batch_size=16, net_arch=(16,),
                buffer_size=500, horizon=301)  # fmt: skip
    alone.learn(301)
    alone.save(tmp_path / "alone.safetensors")
    saved, expected = load_file(path), load_file(tmp_path / "alone.safetensors")
    assert saved.state["vector"] == expected.state["vector"]
    assert saved.state["vector"]["num_envs"] == 3
    assert saved.arrays.keys() == expected.arrays.keys()
    for name, array in expected.arrays.items():
        assert (saved.arrays[name] == array).all(), name
    shown = CliRunner().invoke(main, ["evaluate", str(path), "--env", "CartPole-v1",
                                      "--episodes", "2"])  # fmt: skip
    assert shown.exit_code == 0, shown.output
    def greedy(output: str) -> list[str]:
        return [line for line in output.splitlines() if "undiscounted return: mean" in line]

    assert greedy(shown.output) == greedy(result.output) and greedy(shown.output)


def test_num_envs_is_an_option_of_the_vector_learners_only(tmp_path):
    from rlcore.envs import make_registered_vector
    from rlcore.policy_search import Reinforce
    from rlcore.saving import load_file

    path = tmp_path / "reinforce.safetensors"
    result = CliRunner().invoke(main, ["train", "reinforce", "--env", "CartPole-v1",
                                       "--num-envs", "2", "--steps", "200", "--seed", "3",
                                       "--eval-episodes", "1", "--no-progress",
                                       "--save", str(path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    alone = Reinforce(make_registered_vector("CartPole-v1", 2), seed=3).learn(200)
    alone.save(tmp_path / "alone.safetensors")
    saved, expected = load_file(path), load_file(tmp_path / "alone.safetensors")
    assert saved.state["vector"]["num_envs"] == 2 and saved.state == expected.state
    for name, array in expected.arrays.items():
        assert (saved.arrays[name] == array).all(), name
    refused = CliRunner().invoke(main, ["train", "q-learning", "--env", "FrozenLake-v1",
                                        "--num-envs", "2", "--steps", "10"])  # fmt: skip
    assert refused.exit_code != 0 and "No such option '--num-envs'" in refused.output
    zero = CliRunner().invoke(main, ["train", "dqn", "--env", "CartPole-v1", "--num-envs", "0",
                                     "--steps", "10"])  # fmt: skip
    assert zero.exit_code != 0 and "--num-envs" in zero.output and "0" in zero.output
