import numpy as np
import pytest

from rlcore.bandits import (
    KLUCB,
    UCB1,
    EpsilonGreedy,
    ExploreThenCommit,
    PerContext,
    Softmax,
    ThompsonSampling,
    lai_robbins_bound,
    regret_interval,
    run_bandit,
    run_bandit_batch,
)
from rlcore.envs.bandits import Bandit, BernoulliBandit, ContextualBandit

TEN_ARMS = np.linspace(0.1, 0.9, 10)


def test_run_bandit_regret_uses_true_means():
    env = BernoulliBandit([0.2, 0.5, 0.9])
    result = run_bandit(env, UCB1(3), 300, seed=1)
    assert result.arms.shape == result.rewards.shape == result.regret.shape == (300,)
    gaps = 0.9 - env.means
    assert np.allclose(result.regret, np.cumsum(gaps[result.arms]))
    assert np.all(np.diff(result.regret) >= 0)
    assert result.final_regret == result.regret[-1]


def test_run_bandit_contextual_regret_per_context():
    env = ContextualBandit([[0.1, 0.9], [0.9, 0.1]])
    result = run_bandit(env, PerContext(lambda context: UCB1(2, seed=context)), 400, seed=0)
    assert result.regret[-1] < 0.4 * 400 * 0.8


def test_run_bandit_reseeds_env():
    env = BernoulliBandit([0.5, 0.5])
    first = run_bandit(env, ThompsonSampling(2, seed=1), 200, seed=7)
    second = run_bandit(env, ThompsonSampling(2, seed=1), 200, seed=7)
    assert np.array_equal(first.rewards, second.rewards)


def test_horizon_validated():
    with pytest.raises(ValueError, match=r"horizon must be an integer >= 0; got -5"):
        run_bandit(BernoulliBandit([0.5]), UCB1(1), -5)


BATCHABLE = {
    "epsilon_greedy": lambda seed: EpsilonGreedy(10, 0.1, seed=seed),
    "explore_then_commit": lambda seed: ExploreThenCommit(10, 100, seed=seed),
    "ucb1": lambda seed: UCB1(10, seed=seed),
    "kl_ucb": lambda seed: KLUCB(10, seed=seed),
    "thompson": lambda seed: ThompsonSampling(10, seed=seed),
}


@pytest.mark.parametrize("name", sorted(BATCHABLE))
def test_batched_matches_single_runs_in_distribution(name):
    env, horizon = BernoulliBandit(TEN_ARMS), 400
    batch = run_bandit_batch(env, BATCHABLE[name](0), horizon, num_seeds=400, seed=1)
    single = np.array([run_bandit(env, BATCHABLE[name](s), horizon, seed=s).final_regret
                       for s in range(100)])
    batched = batch.final_regret
    standard_error = np.sqrt(batched.var() / batched.size + single.var() / single.size)
    assert abs(batched.mean() - single.mean()) < 4 * standard_error + 1e-9


def test_batched_first_rounds_follow_priority_order():
    batch_agent = UCB1(4).batched(3, np.random.default_rng(0))
    arms = [batch_agent.select(turn) for turn in range(4)]
    for seed_index in range(3):
        order = batch_agent.arm_order[seed_index].tolist()
        assert [int(turn[seed_index]) for turn in arms] == order


def test_batched_general_distribution_and_recording():
    env = Bandit([0.0, 1.0, 5.0], [[0.5, 0.5, 0.0], [0.9, 0.0, 0.1], [0.2, 0.8, 0.0]])
    result = run_bandit_batch(env, EpsilonGreedy(3, 0.05), 1000, num_seeds=50, record_every=100)
    assert result.rounds.tolist() == list(range(100, 1001, 100))
    assert result.regret.shape == (50, 10)
    assert np.all(np.diff(result.regret, axis=1) >= 0)
    assert result.mean_regret.shape == (10,)


def test_batched_deterministic_and_blocks():
    env = BernoulliBandit(TEN_ARMS)
    first = run_bandit_batch(env, ThompsonSampling(10), 300, num_seeds=30, seed=5, block_size=10)
    second = run_bandit_batch(env, ThompsonSampling(10), 300, num_seeds=30, seed=5, block_size=10)
    other = run_bandit_batch(env, ThompsonSampling(10), 300, num_seeds=30, seed=6, block_size=10)
    assert np.array_equal(first.regret, second.regret)
    assert not np.array_equal(first.regret, other.regret)


def test_batched_rejects_unsupported():
    with pytest.raises(TypeError, match="Softmax has no batched form"):
        run_bandit_batch(BernoulliBandit([0.5]), Softmax(1), 10, num_seeds=2)
    with pytest.raises(TypeError, match="cannot be played batched"):
        run_bandit_batch(ContextualBandit([[0.5]]), UCB1(1), 10, num_seeds=2)


def test_regret_interval():
    mean, low, high = regret_interval(np.array([1.0, 2.0, 3.0]))
    assert mean == 2.0 and low < 2.0 < high


@pytest.mark.slow
def test_batched_results_do_not_depend_on_workers():
    env = BernoulliBandit(TEN_ARMS)
    one = run_bandit_batch(env, UCB1(10), 500, num_seeds=40, seed=3, block_size=20)
    two = run_bandit_batch(env, UCB1(10), 500, num_seeds=40, seed=3, block_size=20, workers=2)
    assert np.array_equal(one.regret, two.regret)


@pytest.mark.slow
def test_thompson_and_kl_ucb_against_lai_robbins_at_100000():
    env, horizon = BernoulliBandit(TEN_ARMS), 100_000
    bound = lai_robbins_bound(TEN_ARMS, horizon)
    thompson = run_bandit_batch(env, ThompsonSampling(10), horizon, num_seeds=100, seed=0)
    assert thompson.final_regret.mean() <= 0.8 * bound
    kl_ucb = run_bandit_batch(env, KLUCB(10), horizon, num_seeds=100, seed=0)
    assert kl_ucb.final_regret.mean() <= 1.0 * bound
