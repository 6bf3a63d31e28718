import numpy as np
import pytest

from rlcore.seeding import generator_from_state, generator_state, make_rng, spawn_rngs, spawn_seeds


def test_same_seed_same_stream_and_generators_pass_through():
    assert make_rng(3).random(5).tolist() == make_rng(3).random(5).tolist()
    assert make_rng(3).random() != make_rng(4).random()
    rng = make_rng(0)
    assert make_rng(rng) is rng


def test_spawned_seeds_are_prefix_stable_and_distinct():
    assert spawn_seeds(5, 3) == spawn_seeds(5, 10)[:3]
    assert len(set(spawn_seeds(5, 100))) == 100
    assert spawn_seeds(5, 3) != spawn_seeds(6, 3)
    first, second = spawn_rngs(1, 2)
    assert first.random() != second.random()


def test_generator_state_round_trips_through_json():
    import json

    rng = make_rng(11)
    rng.random(7)
    state = json.loads(json.dumps(generator_state(rng)))
    assert generator_from_state(state).random(3).tolist() == rng.random(3).tolist()


def test_global_numpy_state_is_untouched():
    np.random.seed(0)
    expected = np.random.random()
    np.random.seed(0)
    make_rng(1).random(10)
    spawn_seeds(2, 4)
    assert np.random.random() == expected


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seeds_are_refused(seed):
    with pytest.raises((TypeError, ValueError), match="seed"):
        make_rng(seed)
