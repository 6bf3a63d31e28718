from pathlib import Path

from click.testing import CliRunner

from rlcore.cli import main
from rlcore.cli.train import train
from rlcore.experiments.registry import LEARNERS
from rlcore.tabular import QLearning


def test_one_subcommand_per_learner_of_the_registry() -> None:
    mdp = {name for name, row in LEARNERS.items() if row.kind == "mdp"}
    assert set(train.commands) == mdp and {"q-learning", "sarsa", "expected-sarsa"} <= mdp


def test_every_setting_is_an_option_with_its_docstring_as_help() -> None:
    options = {p.name: p for p in train.commands["dqn"].params}
    for name in ("learning_rate", "buffer_size", "net_arch", "target_update_interval",
                 "exploration_fraction", "double", "loss", "horizon"):
        assert name in options and options[name].help, name
    result = CliRunner().invoke(main, ["train", "dqn", "--help"])
    assert "--net-arch" in result.output and "``" not in result.output


def test_train_q_learning_on_frozen_lake_and_save(tmp_path: Path) -> None:
    path = tmp_path / "agent.safetensors"
    result = CliRunner().invoke(main, [
        "train", "q-learning", "--env", "FrozenLake-v1", "--steps", "3000", "--seed", "1",
        "--learning-rate", "linear:0.5,0.05,3000", "--epsilon", "0.3", "--save", str(path),
        "--eval-episodes", "10", "--no-progress",
    ])
    assert result.exit_code == 0, result.output
    assert "return while learning" in result.output and "greedy evaluation" in result.output
    assert "exact optimality gap" in result.output and "H" in result.output  # arrows grid
    assert QLearning.load(path).num_timesteps == 3000


def test_train_sarsa_on_the_hallway() -> None:
    result = CliRunner().invoke(main, [
        "train", "sarsa", "--env", "rlcore/Hallway-v0", "--steps", "2000", "--gamma", "0.9",
        "--learning-rate", "1", "--epsilon", "0.5", "--no-progress", "--eval-episodes", "2",
    ])
    assert result.exit_code == 0, result.output
    assert "s0: right" in result.output and "V^pi(s0): 0 " in result.output


def test_bad_options_give_clear_errors() -> None:
    runner = CliRunner()
    bad = runner.invoke(main, ["train", "q-learning", "--env", "FrozenLake-v1", "--steps", "10",
                               "--learning-rate", "cosine:1"])
    assert bad.exit_code != 0 and "unknown schedule 'cosine'" in bad.output
    bad = runner.invoke(main, ["train", "q-learning", "--env", "CartPole-v1", "--steps", "10"])
    assert bad.exit_code != 0 and "Discrete observation space" in bad.output
    bad = runner.invoke(main, ["train", "q-learning", "--env", "FrozenLake-v1"])
    assert bad.exit_code != 0 and "--steps or --episodes" in bad.output


def test_train_model_based_with_rmax_finds_the_far_reward():
    result = CliRunner().invoke(
        main,
        ["train", "model-based", "--env", "rlcore/Hallway-v0", "--gamma", "0.9", "--episodes",
         "30", "--exploration", "rmax", "--known-threshold", "1", "--no-progress",
         "--eval-episodes", "1"],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    assert "exact optimality gap V*(s0) - V^pi(s0): 0 " in result.output


def test_train_dyna_q_takes_its_planning_steps():
    result = CliRunner().invoke(
        main,
        ["train", "dyna-q", "--env", "FrozenLake-v1", "--steps", "300", "--planning-steps", "2",
         "--no-progress", "--eval-episodes", "1"],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    assert "steps: 300" in result.output
