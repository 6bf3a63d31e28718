from click.testing import CliRunner

from rlcore.cli.bandit import bandit


def test_bandit_command_reports_regret_and_bound(tmp_path):
    plot = tmp_path / "regret.png"
    result = CliRunner().invoke(
        bandit,
        ["--agent", "thompson", "--means", "0.1,0.5,0.9", "--horizon", "2000", "--seeds", "20",
         "--plot", str(plot)],
    )
    assert result.exit_code == 0, result.output
    assert "final regret: mean" in result.output
    assert "95% bootstrap interval over 20 seeds [" in result.output
    assert "asymptotic lower bound" in result.output
    assert "Lai-Robbins bound at T=2000: 9.41" in result.output
    assert plot.stat().st_size > 1000


def test_bandit_command_online_mode_and_other_agents():
    for agent in ("ucb1", "epsilon-greedy", "kl-ucb", "explore-then-commit"):
        result = CliRunner().invoke(
            bandit, ["--agent", agent, "--horizon", "300", "--seeds", "3", "--online"]
        )
        assert result.exit_code == 0, result.output


def test_bandit_command_rejects_bad_means():
    result = CliRunner().invoke(bandit, ["--means", "0.1,1.5"])
    assert result.exit_code != 0
    assert "means[1] must be in [0, 1]; got 1.5" in result.output
