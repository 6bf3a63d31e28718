import numpy as np
from click.testing import CliRunner
from safetensors.numpy import save_file as plain_save

from rlcore.cli import main


def run(*arguments):
    return CliRunner().invoke(main, list(arguments), catch_exceptions=False)


def test_train_save_then_evaluate_reports_the_same_exact_gap(tmp_path):
    model = str(tmp_path / "q.safetensors")
    trained = run("train", "q-learning", "--env", "rlcore/Hallway-v0", "--episodes", "40",
                  "--gamma", "0.9", "--learning-rate", "1.0", "--epsilon", "0.5",
                  "--save", model, "--no-progress", "--eval-episodes", "2")
    assert trained.exit_code == 0, trained.output
    evaluated = run("evaluate", model, "--env", "rlcore/Hallway-v0", "--episodes", "3")
    assert evaluated.exit_code == 0, evaluated.output
    assert evaluated.output.startswith("QLearning from")
    gap_line = [line for line in trained.output.splitlines() if "exact optimality gap" in line]
    assert gap_line and gap_line[0] in evaluated.output


def test_evaluate_a_model_based_agent(tmp_path):
    model = str(tmp_path / "mb.safetensors")
    assert run("train", "model-based", "--env", "FrozenLake-v1", "--steps", "500",
               "--save", model, "--no-progress", "--eval-episodes", "2").exit_code == 0
    result = run("evaluate", model, "--env", "FrozenLake-v1", "--episodes", "2")
    assert result.exit_code == 0 and "ModelBasedAgent from" in result.output
    assert "exact optimality gap" in result.output


def test_evaluate_refuses_files_that_are_not_learners(tmp_path):
    path = str(tmp_path / "plain.safetensors")
    plain_save({"x": np.zeros(1)}, path)
    result = CliRunner().invoke(main, ["evaluate", path, "--env", "FrozenLake-v1"])
    assert result.exit_code == 1 and "not an rlcore file" in result.output
    assert result.output.count("\n") == 1 and result.output.startswith("Error: ")


def _evaluation(output):
    lines = output.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("greedy evaluation"))
    return lines[start : start + 2]


def test_train_and_evaluate_agree_on_the_evaluation_seeds(tmp_path):
    model = str(tmp_path / "q.safetensors")
    trained = run("train", "q-learning", "--env", "FrozenLake-v1", "--steps", "3000", "--seed",
                  "3", "--save", model, "--no-progress", "--eval-episodes", "30")
    evaluated = run("evaluate", model, "--env", "FrozenLake-v1", "--episodes", "30")
    assert trained.exit_code == 0 and evaluated.exit_code == 0, trained.output + evaluated.output
    assert _evaluation(trained.output) == _evaluation(evaluated.output)  # seed 0 in both
    head, figures = _evaluation(evaluated.output)
    assert head == "greedy evaluation: 30 episodes from evaluation seed 0"
    assert figures.startswith("  undiscounted return: mean ")
    assert "95% bootstrap interval over 30 episodes [" in figures
    other = run("train", "q-learning", "--env", "FrozenLake-v1", "--steps", "3000", "--seed", "3",
                "--no-progress", "--eval-episodes", "30", "--eval-seed", "7")
    again = run("evaluate", model, "--env", "FrozenLake-v1", "--episodes", "30", "--seed", "7")
    assert _evaluation(other.output) == _evaluation(again.output)
    assert _evaluation(again.output)[0].endswith("from evaluation seed 7")
    assert "  exact discounted values: V^pi(s0) = " in evaluated.output
    assert "V*(s0) = 0.542" in evaluated.output
