import numpy as np
import pytest

from rlcore.envs import GridWorldEnv, grid_world_mdp, open_grid_layout
from rlcore.mdp import value_iteration


def test_deterministic_moves_walls_and_edges():
    mdp = grid_world_mdp(["S.#", "..G"])  # states: 0 1 2 / 3 4 5
    T = mdp.transitions
    assert T[0, 0, 0] == 1.0  # left off the grid: stay
    assert T[0, 2, 1] == 1.0  # right
    assert T[1, 2, 1] == 1.0  # right into the wall: stay
    assert T[0, 1, 3] == 1.0  # down
    assert mdp.terminal.tolist() == [False, False, True, False, False, True]  # wall, goal
    assert mdp.rewards[4, 2] == 1.0  # entering the goal


def test_slip_goes_perpendicular():
    mdp = grid_world_mdp(["...", ".S.", "..."], slip=0.2)
    row = mdp.transitions[4, 2]  # right from the centre
    assert (
        row[5] == pytest.approx(0.8)
        and row[1] == pytest.approx(0.1)
        and row[7] == pytest.approx(0.1)
    )


def test_values_on_a_corridor_are_powers_of_gamma():
    mdp = grid_world_mdp(["S...G"], gamma=0.9)
    values = value_iteration(mdp, tol=1e-10).values
    assert values[:4] == pytest.approx([0.9**3, 0.9**2, 0.9, 1.0])


def test_pit_reward_and_step_reward():
    mdp = grid_world_mdp(["SP"], step_reward=-0.1, pit_reward=-5.0)
    assert mdp.rewards[0, 2] == pytest.approx(-5.1)
    assert mdp.rewards[0, 0] == pytest.approx(-0.1)


def test_open_grid_and_size_argument():
    env = GridWorldEnv(size=(3, 4))
    assert env.grid_shape == (3, 4) and env.observation_space.n == 12
    assert open_grid_layout(2, 2) == ("S.", ".G")
    with pytest.raises(ValueError, match="either layout or size"):
        GridWorldEnv(["SG"], size=(1, 2))


def test_large_grid_is_sparse_and_builds():
    mdp = grid_world_mdp(open_grid_layout(300, 300), slip=0.1)
    assert mdp.is_sparse and mdp.num_states == 90_000
    assert mdp.transition_matrix.nnz <= 3 * 4 * 90_000
    assert np.allclose(np.asarray(mdp.transition_matrix.sum(axis=1)).ravel(), 1.0)
