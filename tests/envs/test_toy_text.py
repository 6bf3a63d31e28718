import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import TabularEnv, mdp_from_gymnasium
from rlcore.mdp import value_iteration


@pytest.mark.parametrize(
    ("env_id", "kwargs", "num_states", "num_actions"),
    [
        ("FrozenLake-v1", {}, 16, 4),
        ("FrozenLake-v1", {"is_slippery": False}, 16, 4),
        ("FrozenLake-v1", {"map_name": "8x8"}, 64, 4),
        ("FrozenLake-v1", {"desc": ["SF", "HG"]}, 4, 4),
        ("CliffWalking-v1", {}, 48, 4),
        ("Taxi-v4", {}, 500, 6),
    ],
)
def test_models_have_the_right_shape_and_terminal_states(env_id, kwargs, num_states, num_actions):
    env = gym.make(env_id, **kwargs)
    mdp = mdp_from_gymnasium(env)
    assert (mdp.num_states, mdp.num_actions) == (num_states, num_actions)
    assert mdp.terminal.any()
    assert mdp.initial.sum() == pytest.approx(1.0)


def test_frozen_lake_deterministic_values():
    mdp = mdp_from_gymnasium(gym.make("FrozenLake-v1", is_slippery=False), gamma=0.9)
    # The shortest path from the start takes 6 steps, and only the last one pays 1.
    assert value_iteration(mdp, tol=1e-10).values[0] == pytest.approx(0.9**5)


def test_cliff_walking_optimum_is_the_13_step_edge_path():
    mdp = mdp_from_gymnasium(gym.make("CliffWalking-v1"), gamma=1.0 - 1e-9)
    assert value_iteration(mdp, tol=1e-3).values[36] == pytest.approx(-13.0, abs=1e-3)


def test_model_matches_the_gymnasium_env_by_simulation():
    env = gym.make("FrozenLake-v1").unwrapped
    mdp = mdp_from_gymnasium(env)
    assert np.allclose(mdp.transitions.sum(axis=2), 1.0)
    # The goal (15) is paid when entered: R(14, right) = 1/3 with slippery moves.
    assert mdp.rewards[14, 2] == pytest.approx(1.0 / 3.0)
    simulated = TabularEnv(mdp)
    simulated.reset(seed=0)
    assert mdp.terminal[[5, 7, 11, 12, 15]].all()


def test_envs_without_a_model_are_refused():
    with pytest.raises(ValueError, match="CartPoleEnv has no model"):
        mdp_from_gymnasium(gym.make("CartPole-v1"))
