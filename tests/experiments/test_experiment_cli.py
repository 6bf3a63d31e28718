"""The ``experiment`` and ``report`` commands end to end on a tiny grid."""

from __future__ import annotations

from click.testing import CliRunner

from rlcore.cli.experiment import experiment
from rlcore.cli.report import report

TINY = """
[experiment]
name = "cli"
seeds = 2

[[grid]]
name = "hallway"
env = { id = "rlcore/Hallway-v0" }
budget = { episodes = 6 }
measure = { eval_every = 2, eval_episodes = 1, eval_max_steps = 20 }
[[grid.learner]]
name = "q-learning"
learning_rate = 1.0

[[grid]]
name = "arms"
env = { bandit = "bernoulli", means = [0.4, 0.6] }
budget = { rounds = 100 }
[[grid.learner]]
name = "kl-ucb"
"""


def test_experiment_then_resume_then_report(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "run"
    runner = CliRunner()
    args = [str(path), "--out", str(out), "--backend", "serial", "--no-progress"]
    first = runner.invoke(experiment, args)
    assert first.exit_code == 0, first.output
    assert "4 runs: 0 already finished, 4 finished now, 0 failed" in first.output
    assert f"results store: {out / 'results.sqlite'}" in first.output
    assert f"report: {out / 'report.html'}" in first.output
    assert (out / "report.html").exists() and (out / "arms--bernoulli--regret.png").exists()
    second = runner.invoke(experiment, [*args, "--no-report"])
    assert second.exit_code == 0, second.output
    assert "4 already finished, 0 finished now" in second.output
    written = runner.invoke(report, [str(out), "--out", str(tmp_path / "html"), "--csv"])
    assert written.exit_code == 0, written.output
    assert (tmp_path / "html" / "report.html").exists()
    assert (tmp_path / "html" / "csv" / "metrics.csv").exists()
    assert len(list((tmp_path / "html" / "csv" / "monitor").glob("*.monitor.csv"))) == 4
    errors = runner.invoke(report, [str(out), "--errors"])
    assert errors.exit_code == 0 and errors.output == f"0 failed runs in {out}\n"
    mixed = runner.invoke(report, [str(out), "--errors", "--csv"])
    assert mixed.exit_code != 0 and mixed.output.startswith("Error: --errors writes nothing")


def test_builtin_suite_dry_run_and_learner_list(tmp_path):
    runner = CliRunner()
    listed = runner.invoke(experiment, ["--dry-run", "--out", str(tmp_path / "out")])
    assert listed.exit_code == 0, listed.output
    lines = listed.output.splitlines()
    assert "exact/hallway/value-iteration: 1 seed" in lines  # one line per cell, not per run
    assert "hallway/hallway/q-learning: 10 seeds" in lines
    assert lines[-1] == "84 runs in 4 grids"  # 4 x 1 + 1 x 10 + 3 x 10 + 4 x 10
    assert len(lines) == 4 + 1 + 3 + 4 + 1
    assert not (tmp_path / "out").exists()
    learners = runner.invoke(experiment, ["--list-learners"])
    assert "dyna-q" in learners.output and "thompson" in learners.output


def test_errors_are_reported_cleanly(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace('name = "kl-ucb"', 'name = "kl-ucbb"'))
    runner = CliRunner()
    result = runner.invoke(experiment, [str(path), "--dry-run"])
    assert result.exit_code != 0
    assert f"{path}: grid[1].learner[0].name" in result.output and "'kl-ucbb'" in result.output
    assert result.output.count("\n") == 1 and result.output.startswith("Error: ")
    address = runner.invoke(experiment, ["--address", "x:1", "--dry-run"])
    assert address.exit_code != 0
    assert address.output == "Error: --address needs --backend ray\n"
    gone = runner.invoke(experiment, [str(tmp_path / "missing.toml"), "--dry-run"])
    assert gone.exit_code != 0 and gone.output.count("\n") == 1
    assert "missing.toml: cannot read the experiment file" in gone.output
    missing = runner.invoke(report, [str(tmp_path)])
    assert missing.exit_code != 0 and "no results store" in missing.output
