import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, RandomMDPEnv, TabularEnv, mdp_from_gymnasium
from rlcore.evaluation import ExactDiagnostics
from rlcore.tabular import (
    ExpectedSarsa,
    Linear,
    QLearning,
    Sarsa,
    Softmax,
    VisitCount,
    batched,
    run_batched,
)


def lake() -> TabularEnv:
    return TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake-v1")), max_episode_steps=60)


@pytest.mark.parametrize("cls", [QLearning, Sarsa, ExpectedSarsa])
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"learning_rate": VisitCount(0.8), "epsilon": Linear(1.0, 0.05, 1500)}],
)
def test_each_seed_is_bit_identical_to_its_single_run(cls: type, kwargs: dict) -> None:
    seeds = [0, 5, 17]
    result = run_batched(lake(), seeds=seeds, total_steps=3000, learner=cls, **kwargs)
    for index, seed in enumerate(seeds):
        single = cls(lake(), seed=seed, **kwargs).learn(3000)
        assert np.array_equal(result.q_values[index], single.q_values)
        assert np.array_equal(result.visits[index], single.visits)
        assert result.episode_returns[index].tolist() == single.episode_returns
        assert result.episode_lengths[index].tolist() == single.episode_lengths


@pytest.mark.parametrize("cls", [QLearning, Sarsa])
@pytest.mark.parametrize(
    "make",
    [
        lambda: gym.make("FrozenLake-v1", map_name="8x8"),
        lambda: gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=30),
        lambda: gym.make("CliffWalking-v1"),
        lambda: gym.make("Taxi-v4"),
    ],
)
def test_toy_text_seeds_are_bit_identical_to_their_single_runs(cls: type, make) -> None:
    seeds = [3, 8]
    result = run_batched(make(), seeds=seeds, total_steps=2500, learner=cls, epsilon=0.3)
    for index, seed in enumerate(seeds):
        single = cls(make(), seed=seed, epsilon=0.3, fast=False).learn(2500)
        assert np.array_equal(result.q_values[index], single.q_values)
        assert np.array_equal(result.visits[index], single.visits)
        assert result.episode_returns[index].tolist() == single.episode_returns
        assert result.episode_lengths[index].tolist() == single.episode_lengths


def test_one_seed_on_the_hallway_equals_the_single_run() -> None:
    kwargs = {"learning_rate": 1.0, "gamma": 0.9, "epsilon": 0.5}
    result = run_batched(HallwayEnv(), seeds=[42], total_steps=500, **kwargs)
    single = QLearning(HallwayEnv(), seed=42, **kwargs).learn(500)
    assert np.array_equal(result.q_values[0], single.q_values)


def test_gaps_match_the_exact_diagnostics_callback() -> None:
    env = lake()
    result = run_batched(env, seeds=[1, 2], total_steps=2000, learner="sarsa", eval_every=500,
                         epsilon_optimal=0.5)
    assert result.record_steps.tolist() == [0, 500, 1000, 1500, 2000]
    for index, seed in enumerate([1, 2]):
        diagnostics = ExactDiagnostics(env, every=500, epsilon=0.5)
        Sarsa(lake(), seed=seed).learn(2000, callback=diagnostics)
        assert np.allclose(result.gaps[:, index], diagnostics.history["eval/gap"], atol=1e-9)
        expected = diagnostics.first_epsilon_optimal_step
        assert result.first_epsilon_optimal_step[index] == (-1 if expected is None else expected)


def test_seed_count_and_shapes() -> None:
    result = run_batched(HallwayEnv(), seeds=7, total_steps=10)
    assert result.seeds.tolist() == list(range(7))
    assert result.q_values.shape == (7, 5, 2) and result.policies().shape == (7, 5)
    assert len(result.episode_returns) == 7


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="unknown learner 'dqn'"):
        run_batched(HallwayEnv(), seeds=2, total_steps=10, learner="dqn")
    with pytest.raises(ValueError, match="epsilon-greedy and greedy"):
        run_batched(HallwayEnv(), seeds=2, total_steps=10, exploration=Softmax(1.0))
    with pytest.raises(ValueError, match="wrapped in TransformReward"):
        wrapped = gym.wrappers.TransformReward(gym.make("FrozenLake-v1"), lambda r: 2 * r)
        run_batched(wrapped, seeds=2, total_steps=10)
    with pytest.raises(ValueError, match="seeds"):
        run_batched(HallwayEnv(), seeds=0, total_steps=10)
    with pytest.raises(ValueError, match=r"learning_rate must stay in \[0, 1\]"):
        run_batched(HallwayEnv(), seeds=2, total_steps=10, learning_rate=-1.0)


def single_runs_agree(env_factory, result, seeds, cls, steps, **kwargs) -> None:
    for index, seed in enumerate(seeds):
        single = cls(env_factory(), seed=seed, **kwargs).learn(steps)
        assert np.array_equal(result.q_values[index], single.q_values)
        assert np.array_equal(result.visits[index], single.visits)
        assert result.episode_returns[index].tolist() == single.episode_returns
        assert result.episode_lengths[index].tolist() == single.episode_lengths


@pytest.mark.parametrize("cls", [QLearning, Sarsa, ExpectedSarsa])
def test_taxi_six_actions_and_deterministic_rows(cls: type) -> None:
    def taxi() -> TabularEnv:
        return TabularEnv(mdp_from_gymnasium(gym.make("Taxi-v4")), max_episode_steps=200)

    result = run_batched(taxi(), seeds=[3, 4], total_steps=2500, learner=cls, epsilon=0.2)
    single_runs_agree(taxi, result, [3, 4], cls, 2500, epsilon=0.2)


@pytest.mark.parametrize("cls", [QLearning, Sarsa, ExpectedSarsa])
def test_more_actions_than_the_tie_table_and_wide_rows(cls: type) -> None:
    # 10 actions (> kernel.TIE_WIDTH: the tie loop) and dense rows of 12 successors.
    def env() -> TabularEnv:
        return RandomMDPEnv(12, 10, branching=None, seed=5, max_episode_steps=25)

    result = run_batched(env(), seeds=[0, 9], total_steps=1500, learner=cls, epsilon=0.3)
    single_runs_agree(env, result, [0, 9], cls, 1500, epsilon=0.3)


def test_refills_and_short_kernel_calls(monkeypatch: pytest.MonkeyPatch) -> None:
    # Tiny buffers and records: every seed refills its streams many times and each kernel
    # call runs a few steps, so stopping early and resuming is exercised throughout.
    monkeypatch.setattr(batched, "STREAM_UNIFORMS", 3 * 16)
    monkeypatch.setattr(batched, "EPISODE_RECORDS", 3 * 5)
    kwargs = {"learning_rate": VisitCount(0.7), "epsilon": Linear(1.0, 0.1, 800)}
    result = run_batched(lake(), seeds=[1, 2, 8], total_steps=1200, learner=Sarsa, **kwargs)
    single_runs_agree(lake, result, [1, 2, 8], Sarsa, 1200, **kwargs)


def test_a_tabular_mdp_runs_without_a_time_limit() -> None:
    mdp = HallwayEnv(length=4).mdp
    result = run_batched(mdp, seeds=[11], total_steps=300, learning_rate=0.5, epsilon=0.3)
    single = QLearning(TabularEnv(mdp), seed=11, learning_rate=0.5, epsilon=0.3).learn(300)
    assert np.array_equal(result.q_values[0], single.q_values)
    assert result.episode_lengths[0].tolist() == single.episode_lengths


def test_records_every_k_steps_up_to_the_budget() -> None:
    result = run_batched(lake(), seeds=2, total_steps=1200, eval_every=500)
    assert result.record_steps.tolist() == [0, 500, 1000]
    assert result.gaps.shape == (3, 2) and result.total_steps == 1200
    assert int(result.visits[0].sum()) == 1200
