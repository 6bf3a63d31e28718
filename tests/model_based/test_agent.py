from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, mdp_from_gymnasium
from rlcore.evaluation import ExactReference
from rlcore.evaluation.diagnostics import ExactDiagnostics
from rlcore.mdp import value_iteration
from rlcore.model_based import ModelBasedAgent
from rlcore.saving import FileFormatError
from rlcore.tabular import Linear


def test_frozen_lake_near_optimal_within_20000_steps() -> None:
    env = gym.make("FrozenLake-v1")  # 4x4, slippery
    reference = ExactReference(mdp_from_gymnasium(env, gamma=0.99))
    agent = ModelBasedAgent(env, gamma=0.99, seed=0).learn(20_000)
    assert reference.gap(agent.policy()) <= 0.02
    assert agent.num_timesteps == 20_000


@pytest.mark.parametrize(("length", "max_episodes"), [(4, 3), (10, 6)])
def test_rmax_reaches_the_hallway_goal(length: int, max_episodes: int) -> None:
    env = HallwayEnv(length)
    agent = ModelBasedAgent(env, gamma=0.9, exploration="rmax", known_threshold=1, seed=0)
    agent.learn(episodes=max_episodes)
    assert 1000.0 in agent.episode_returns
    assert agent.policy()[:length].tolist() == [1] * length
    # Once the model is known the plan is the optimum of the true MDP.
    np.testing.assert_allclose(agent.values[:length], value_iteration(env.mdp).values[:length])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rmax_beats_epsilon_greedy_on_the_hallway(seed: int) -> None:
    def first_goal(exploration: str) -> int:
        agent = ModelBasedAgent(HallwayEnv(10), gamma=0.9, exploration=exploration, seed=seed)
        agent.learn(episodes=60)
        returns = agent.episode_returns
        return returns.index(1000.0) if 1000.0 in returns else len(returns)

    assert first_goal("rmax") < first_goal("epsilon_greedy")


def test_exact_diagnostics_callback() -> None:
    env = HallwayEnv()
    diagnostics = ExactDiagnostics(env, every=10, epsilon=0.05)
    agent = ModelBasedAgent(env, gamma=0.9, exploration="rmax", known_threshold=1, seed=0)
    agent.learn(60, callback=diagnostics)
    assert diagnostics.history["time/steps"][:3] == [0, 10, 20]
    assert diagnostics.first_epsilon_optimal_step is not None
    assert diagnostics.history["eval/gap"][-1] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("replan", ["doubling", "interval"])
def test_replanning_rules_agree_on_the_hallway(replan: str) -> None:
    agent = ModelBasedAgent(
        HallwayEnv(), gamma=0.9, exploration="rmax", known_threshold=2, replan=replan, seed=3
    )
    assert agent.learn(episodes=10).policy()[:4].tolist() == [1, 1, 1, 1]


def test_same_seed_same_run_and_different_seeds_differ() -> None:
    def run(seed: int) -> ModelBasedAgent:
        return ModelBasedAgent(gym.make("FrozenLake-v1"), seed=seed, epsilon=0.3).learn(1500)

    first, again, other = run(5), run(5), run(6)
    np.testing.assert_array_equal(first.q_values, again.q_values)
    np.testing.assert_array_equal(first.model.counts, again.model.counts)
    assert first.episode_returns == again.episode_returns
    assert first.episode_lengths != other.episode_lengths


@pytest.mark.parametrize(
    ("env_name", "settings"),
    [
        ("frozen_lake", {"epsilon": Linear(1.0, 0.1, 500)}),
        ("hallway", {"exploration": "rmax", "known_threshold": 2, "gamma": 0.9}),
    ],
)
def test_save_load_resume_equals_uninterrupted(
    tmp_path: Path,
    resume_in_fresh_process,
    make_env,
    assert_same_checkpoint,
    env_name: str,
    settings: dict,
) -> None:
    whole = ModelBasedAgent(make_env(env_name), seed=4, **settings).learn(1200)
    whole.save(tmp_path / "whole.safetensors")
    half = ModelBasedAgent(make_env(env_name), seed=4, **settings).learn(517)  # mid-episode
    half.save(tmp_path / "half.safetensors")
    half_path = tmp_path / "half.safetensors"
    resumed = resume_in_fresh_process("ModelBasedAgent", env_name, half_path, 683)
    assert_same_checkpoint(tmp_path / "whole.safetensors", resumed)
    loaded = ModelBasedAgent.load(resumed, env=make_env(env_name))
    np.testing.assert_array_equal(loaded.q_values, whole.q_values)
    assert loaded.episode_returns == whole.episode_returns


def test_load_without_env_uses_the_registered_id(tmp_path: Path) -> None:
    agent = ModelBasedAgent(gym.make("FrozenLake-v1", map_name="8x8"), seed=1).learn(300)
    agent.save(tmp_path / "agent.safetensors")
    loaded = ModelBasedAgent.load(tmp_path / "agent.safetensors")
    assert loaded.num_states == 64
    assert loaded.predict(0) == agent.predict(0)
    with pytest.raises(FileFormatError, match="holds a ModelBasedAgent, not a DynaQ"):
        from rlcore.model_based import DynaQ

        DynaQ.load(tmp_path / "agent.safetensors")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"gamma": 1.5}, r"gamma must be a number in \[0, 1\); got 1.5"),
        ({"gamma": 1.0}, r"gamma must be a number in \[0, 1\); got 1.0"),
        ({"exploration": "ucb"}, "exploration must be one of .* got 'ucb'"),
        ({"epsilon": 2.0}, "epsilon must stay in"),
        ({"smoothing": -1.0}, "smoothing must be a number >= 0; got -1.0"),
        ({"known_threshold": 0}, "known_threshold must be an integer >= 1; got 0"),
        ({"replan": "never"}, "replan must be one of .* got 'never'"),
        ({"planning_interval": 0}, "planning_interval must be an integer >= 1; got 0"),
        ({"planning_tol": 0.0}, "planning_tol must be a number > 0; got 0.0"),
        ({"max_reward": float("inf")}, "max_reward must be a finite number; got inf"),
        ({"planning_steps": 3}, "ModelBasedAgent has no setting 'planning_steps'"),
        ({"seed": -1}, "seed must be an integer >= 0; got -1"),
    ],
)
def test_bad_settings_raise_naming_the_value(settings: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ModelBasedAgent(HallwayEnv(), **settings)


def test_bad_env_and_steps() -> None:
    with pytest.raises(ValueError, match=r"ModelBasedAgent .* needs a Discrete observation space"):
        ModelBasedAgent(gym.make("CartPole-v1"))
    agent = ModelBasedAgent(HallwayEnv())
    with pytest.raises(ValueError, match=r"action 2 is outside the action space Discrete\(2\)"):
        agent.update(0, 2, 0.0, 1, False)
    with pytest.raises(ValueError, match=r"state 9 is outside the observation space Discrete\(5\)"):
        agent.predict(9)
    with pytest.raises(ValueError, match="total_steps must be an integer >= 0; got -5"):
        agent.learn(-5)
    with pytest.raises(ValueError, match="needs total_steps or episodes"):
        agent.learn()
    with pytest.raises(ValueError, match="exploration='rmax' needs max_reward"):
        ModelBasedAgent(gym.make("FrozenLake-v1"), exploration="rmax")


def test_sparse_model_for_a_large_env() -> None:
    from rlcore.envs import RandomMDPEnv

    env = RandomMDPEnv(num_states=2000, num_actions=4, branching=3, seed=0)
    agent = ModelBasedAgent(env, gamma=0.9, seed=0).learn(300)
    assert not agent.model.dense and agent.smoothing == 0.0
    assert agent.q_values.shape == (2000, 4)
    with pytest.raises(ValueError, match=r"smoothing=0\.5 needs dense counts"):
        ModelBasedAgent(env, smoothing=0.5)


def test_load_into_a_different_env_raises(tmp_path: Path) -> None:
    ModelBasedAgent(gym.make("FrozenLake-v1"), seed=0).learn(50).save(tmp_path / "a.safetensors")
    message = r"saved for FrozenLake-v1 \(observations Discrete\(16\), actions Discrete\(4\)\)"
    with pytest.raises(FileFormatError, match=message):
        ModelBasedAgent.load(tmp_path / "a.safetensors", env=HallwayEnv())


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frozen_lake_8x8_near_optimal(seed: int) -> None:
    env = gym.make("FrozenLake8x8-v1")
    reference = ExactReference(mdp_from_gymnasium(env, gamma=0.99))
    agent = ModelBasedAgent(env, gamma=0.99, seed=seed).learn(100_000)
    assert reference.gap(agent.policy()) <= 0.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_frozen_lake_4x4_near_optimal_over_seeds(seed: int) -> None:
    env = gym.make("FrozenLake-v1")
    reference = ExactReference(mdp_from_gymnasium(env, gamma=0.99))
    agent = ModelBasedAgent(env, gamma=0.99, seed=seed).learn(30_000)
    assert reference.gap(agent.policy()) <= 0.02


def test_learners_follow_the_protocol() -> None:
    from rlcore.model_based import DynaQ, PrioritizedSweeping
    from rlcore.protocols import Learner

    for cls in (ModelBasedAgent, DynaQ, PrioritizedSweeping):
        assert isinstance(cls(HallwayEnv()), Learner)
