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
