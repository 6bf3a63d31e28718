import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlcore.envs  # noqa: F401
from rlcore.envs import (
    ENVIRONMENTS,
    ChainEnv,
    GridWorldEnv,
    HallwayEnv,
    RandomMDPEnv,
    TabularEnv,
    random_mdp,
)

ALL_ENVS = [
    lambda: HallwayEnv(),
    lambda: HallwayEnv(10, step_reward=-1.0, max_episode_steps=50),
    lambda: ChainEnv(6, slip=0.2),
    lambda: GridWorldEnv(slip=0.2),
    lambda: GridWorldEnv(size=(5, 7)),
    lambda: RandomMDPEnv(20, 3),
    lambda: TabularEnv(random_mdp(6, 2, seed=1), max_episode_steps=10),
]


@pytest.mark.parametrize("make", ALL_ENVS)
def test_check_env_passes(make):
    check_env(make(), skip_render_check=True)


@pytest.mark.parametrize("env_id", [row[0] for row in ENVIRONMENTS])
def test_registered_ids_make_and_pass_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(env.unwrapped, TabularEnv)


def rollout(env, seed, steps=200):
    rng = np.random.default_rng(123)
    observation, _ = env.reset(seed=seed)
    trace = [observation]
    for _ in range(steps):
        observation, reward, terminated, truncated, _ = env.step(
            int(rng.integers(env.action_space.n))
        )
        trace += [observation, reward]
        if terminated or truncated:
            observation, _ = env.reset()
            trace.append(observation)
    return trace


@pytest.mark.parametrize("make", ALL_ENVS)
def test_same_seed_same_trajectory(make):
    assert rollout(make(), 7) == rollout(make(), 7)


def test_different_seeds_differ_on_a_stochastic_env():
    assert rollout(RandomMDPEnv(20, 3), 1) != rollout(RandomMDPEnv(20, 3), 2)


def test_sampling_matches_the_transition_probabilities():
    mdp = random_mdp(3, 2, seed=5)
    env = TabularEnv(mdp)
    counts = np.zeros(3)
    env.reset(seed=0)
    for _ in range(20_000):
        env.reset(options={"state": 1})
        next_state, *_ = env.step(1)
        counts[next_state] += 1
    expected = mdp.transitions[1, 1]
    assert np.max(np.abs(counts / counts.sum() - expected)) < 0.015


def test_hallway_rewards_and_termination():
    env = HallwayEnv()
    assert env.reset(seed=0) == (0, {})
    assert env.step(1) == (1, 0.0, False, False, {})
    assert env.step(1)[:3] == (2, 0.0, False)
    assert env.step(1)[:3] == (3, 0.0, False)
    assert env.step(1) == (4, 1000.0, True, False, {})
    env.reset()
    assert env.step(0) == (4, 1.0, True, False, {})
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)


def test_hallway_variants():
    env = HallwayEnv(10, step_reward=-1.0)
    assert env.observation_space.n == 11
    env.reset(seed=0)
    assert env.step(1)[1] == -1.0
    assert env.mdp.state_names[0] == "h0"
    assert HallwayEnv().mdp.state_names == ("s0", "b", "c", "d", "end")


def test_truncation_only_from_the_time_limit():
    env = HallwayEnv(max_episode_steps=3)
    env.reset(seed=0)
    assert env.step(1)[2:4] == (False, False)
    env.step(0)
    assert env.step(1)[2:4] == (False, True)


@pytest.mark.parametrize("action", [2, -1, 1.0, True, np.array([1]), "1", None])
def test_bad_actions_name_the_space_and_value(action):
    env = HallwayEnv()
    env.reset(seed=0)
    with pytest.raises(
        ValueError,
        match=r"action .* (is not an integer action of|is outside the action space) Discrete\(2\)",
    ):
        env.step(action)


def test_numpy_integer_actions_are_accepted():
    env = HallwayEnv()
    env.reset(seed=0)
    assert env.step(np.int64(1))[0] == 1
    assert env.step(np.array(1))[0] == 2


def test_transition_rewards_are_paid_per_outcome():
    transitions = np.array([[[0.5, 0.5]], [[0.0, 1.0]]])
    rewards = np.array([[[10.0, -10.0]], [[0.0, 0.0]]])
    from rlcore.mdp import TabularMDP

    env = TabularEnv(TabularMDP(transitions, rewards, 0.9, terminal=np.array([False, True])))
    env.reset(seed=0)
    seen = set()
    for _ in range(50):
        env.reset(options={"state": 0})
        next_state, reward, *_ = env.step(0)
        seen.add((next_state, reward))
    assert seen == {(0, 10.0), (1, -10.0)}


def test_constructor_errors():
    with pytest.raises(TypeError, match="TabularMDP"):
        TabularEnv("not an mdp")
    with pytest.raises(ValueError, match="max_episode_steps must be a positive integer; got 0"):
        HallwayEnv(max_episode_steps=0)
    with pytest.raises(ValueError, match="length must be a positive integer; got 0"):
        HallwayEnv(0)
    with pytest.raises(ValueError, match="slip must be in"):
        GridWorldEnv(slip=1.5)
    with pytest.raises(ValueError, match="unknown cells"):
        GridWorldEnv(["S.X"])
    with pytest.raises(ValueError, match="length 2; expected 3"):
        GridWorldEnv(["S..", ".G"])
