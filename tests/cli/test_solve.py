from click.testing import CliRunner

from rlcore.cli import main


def run(*arguments):
    return CliRunner().invoke(main, list(arguments), catch_exceptions=False)


def test_help_lists_commands():
    result = run("--help")
    assert result.exit_code == 0 and "solve" in result.output


def test_solve_frozen_lake_prints_value_and_arrows():
    result = run("solve", "FrozenLake-v1")
    assert result.exit_code == 0
    assert "V*(s0) = 0.542" in result.output
    assert "converged" in result.output
    assert "< H < H" in result.output  # second row of the arrow grid


def test_solve_hallway_with_gamma_and_policy_iteration():
    result = run("solve", "rlcore/Hallway-v0", "--gamma", "0.9", "--method", "policy-iteration")
    assert result.exit_code == 0
    assert "V*(s0) = 729" in result.output and "s0: right" in result.output


def test_solve_errors_are_clear():
    assert "unknown env id 'Nope-v0'" in run("solve", "Nope-v0").output
    assert "has no model" in run("solve", "CartPole-v1").output
    assert "needs gamma < 1" in run("solve", "rlcore/Hallway-v0", "--gamma", "1").output
    assert run("solve", "FrozenLake-v1", "--gamma", "2").exit_code == 2
    result = run("solve", "rlcore/GridWorld-v0", "--env-kwarg", "slip")
    assert "expected KEY=VALUE" in result.output


def test_solve_shows_progress_on_stderr_for_long_solves(monkeypatch):
    from rlcore.mdp import sweeps

    monkeypatch.setattr(sweeps, "PROGRESS_DELAY", 0.0)  # as if the solve took over a second
    result = CliRunner().invoke(main, ["solve", "FrozenLake-v1"], catch_exceptions=False)
    assert result.exit_code == 0
    assert "value iteration" in result.stderr and "sweep" in result.stderr
    assert "V*(s0) = 0.542" in result.stdout and "value iteration" not in result.stdout
