import pytest

from rlcore.experiments.model_based_comparison import (
    LEARNERS,
    PROBLEMS,
    run_one,
    sample_efficiency_table,
)


def test_small_table_runs_and_rmax_finds_the_hallway_goal() -> None:
    # The docs' table at 2 seeds and 5 percent of the budgets (the full one: 20 seeds, 1.0).
    table = sample_efficiency_table(seeds=2, scale=0.05, problems=["hallway-4", "hallway-10"])
    assert table.budgets == {"hallway-4": 100, "hallway-10": 250}
    for problem in ("hallway-4", "hallway-10"):
        rmax = table.results[problem]["model-based, R-max"]
        assert all(run.steps_to_optimal is not None for run in rmax)
        assert all(run.reward_while_learning >= 1000.0 for run in rmax)
    markdown = table.to_markdown()
    assert markdown.count("\n") == 2 + 2 * len(LEARNERS) - 1
    assert "| hallway-10 (250) | model-based, R-max |" in markdown


def test_every_problem_and_learner_runs() -> None:
    for problem in PROBLEMS:
        result = run_one(problem, "model-based, R-max", 0, scale=0.002)
        assert result.reward_while_learning == result.reward_while_learning  # not NaN
    for learner in LEARNERS:
        first = run_one("hallway-4, step -1", learner, 3, scale=0.05)
        assert first == run_one("hallway-4, step -1", learner, 3, scale=0.05)


def test_unknown_names_raise() -> None:
    with pytest.raises(ValueError, match="unknown name 'hallway-5'; known: hallway-4"):
        run_one("hallway-5", "Dyna-Q", 0)
    with pytest.raises(ValueError, match="unknown name 'SARSA'"):
        run_one("hallway-4", "SARSA", 0)
