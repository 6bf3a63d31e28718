import numpy as np

from rlcore.bandits.chapter import (
    chapter_horizon_example,
    exploration_sweep,
    explore_then_exploit_total,
    luck_study,
    plot_exploration_sweep,
    plot_luck_study,
)


def test_concept_62_totals():
    totals = chapter_horizon_example()
    assert totals[(15, 3)] == 120 and totals[(15, 10)] == 75
    assert totals[(100, 3)] == 970 and totals[(100, 10)] == 1350
    assert explore_then_exploit_total(10, 4, 2.0, reward_while_exploring=1.0) == 16.0


def test_exploration_sweep_longer_horizon_explores_longer(tmp_path):
    sweep = exploration_sweep(explore_steps=[0, 2, 4, 6, 10, 20, 30], num_seeds=1000, seed=0)
    best = sweep.best_explore_steps()
    assert best[15] < best[100]
    assert np.isnan(sweep.mean_total_reward[0, -1])  # 30 turns cannot fit a horizon of 15
    plot_exploration_sweep(sweep, tmp_path / "sweep.png")
    assert (tmp_path / "sweep.png").stat().st_size > 1000


def test_luck_study_bad_luck_persists_good_luck_is_corrected(tmp_path):
    study = luck_study(exploration_pulls=[1, 3, 8], horizon=300, num_runs=1000, seed=0)
    # greedy never undoes the best arm's bad luck: about as often stuck as explore-then-commit
    assert np.all(study.greedy_bad_luck >= 0.7 * study.commit_bad_luck)
    # but it does undo the worse arm's good luck, which explore-then-commit keeps
    assert np.all(study.greedy_good_luck < 0.5 * study.commit_good_luck)
    # more exploration, less misleading luck
    assert study.commit_bad_luck[-1] < study.commit_bad_luck[0]
    plot_luck_study(study, tmp_path / "luck.png")
    assert (tmp_path / "luck.png").stat().st_size > 1000
