"""EstimatedMDP and the agent's in-place re-planning: the same arrays, the same runs."""

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import rlcore.model_based.estimate as estimate_module
from rlcore.envs import HallwayEnv, TabularEnv, random_mdp
from rlcore.mdp import TabularMDP
from rlcore.model_based import EstimatedMDP, ModelBasedAgent, TransitionCounts


def assert_same_mdp(first: TabularMDP, second: TabularMDP) -> None:
    """The same model, array for array (bit for bit)."""
    assert first.is_sparse == second.is_sparse
    np.testing.assert_array_equal(first.rewards, second.rewards)
    np.testing.assert_array_equal(first.terminal, second.terminal)
    np.testing.assert_array_equal(first.initial, second.initial)
    assert first.gamma == second.gamma
    if first.is_sparse:
        for name in ("indptr", "indices", "data"):
            a, b = (getattr(mdp.transition_matrix, name) for mdp in (first, second))
            np.testing.assert_array_equal(a, b, err_msg=name)
    else:
        np.testing.assert_array_equal(first.transitions, second.transitions)


def rebuilt(estimate: EstimatedMDP) -> TabularMDP:
    """What ``to_mdp`` builds from the same counts and settings."""
    counts = estimate.counts
    threshold = estimate.known_threshold
    return counts.to_mdp(
        estimate.gamma,
        smoothing=estimate.smoothing,
        default_reward=estimate.default_reward,
        unknown=None if threshold is None else counts.visits < threshold,
        unknown_reward=estimate.unknown_reward,
    )


def observe_random(counts: TransitionCounts, truth: TabularMDP, rng: np.random.Generator) -> None:
    """One transition of a random pair of ``truth``, with random noisy rewards."""
    state = int(rng.integers(counts.num_states))
    action = int(rng.integers(counts.num_actions))
    next_state = int(rng.choice(counts.num_states, p=truth.transitions[state, action]))
    reward = float(truth.rewards[state, action] + rng.normal())
    counts.observe(state, action, reward, next_state, terminated=next_state in (0, 7))


SETTINGS = {
    "laplace": {"smoothing": 1.0},
    "perks": {"smoothing": 1.0 / 12},
    "maximum likelihood": {"smoothing": 0.0},
    "rmax": {"smoothing": 0.0, "known_threshold": 3, "unknown_reward": 5.0},
    "rmax smoothed": {"smoothing": 0.5, "known_threshold": 2, "unknown_reward": 2.0},
    "default reward": {"smoothing": 0.0, "default_reward": -1.0, "unknown_reward": 3.0},
}


#: (dense counts?, settings): sparse counts need smoothing 0.
CASES = [(True, name) for name in SETTINGS] + [
    (False, name) for name, settings in SETTINGS.items() if settings["smoothing"] == 0.0
]


@pytest.mark.parametrize(("dense", "name"), CASES, ids=[
    f"{'dense' if dense else 'sparse'}-{name}" for dense, name in CASES
])
@pytest.mark.parametrize("every", [1, 5, 40])
def test_in_place_update_equals_a_rebuild(dense: bool, name: str, every: int) -> None:
    settings: dict[str, Any] = SETTINGS[name]
    truth = random_mdp(12, 3, gamma=0.9, branching=4, seed=2)
    counts = TransitionCounts(12, 3, dense=dense)
    estimate = EstimatedMDP(counts, 0.9, rebuild_fraction=1.0, **settings)
    first = estimate.refresh()
    rng = np.random.default_rng(every)
    for step in range(1, 601):
        observe_random(counts, truth, rng)
        if step % every == 0:
            mdp = estimate.refresh()
            assert mdp is first  # updated in place, never rebuilt
            assert_same_mdp(mdp, rebuilt(estimate))
    assert counts.num_observations == 600 and first.terminal[[0, 7]].all()


@pytest.mark.parametrize("dense", [True, False], ids=["dense", "sparse"])
def test_a_refresh_of_many_pairs_rebuilds_with_the_same_arrays(dense: bool) -> None:
    truth = random_mdp(12, 3, gamma=0.9, branching=4, seed=2)
    counts = TransitionCounts(12, 3, dense=dense)
    estimate = EstimatedMDP(counts, 0.9, smoothing=0.0, rebuild_fraction=0.25)
    first = estimate.refresh()
    rng = np.random.default_rng(0)
    observe_random(counts, truth, rng)
    assert estimate.refresh() is first  # one pair: in place
    for _ in range(200):
        observe_random(counts, truth, rng)
    again = estimate.refresh()
    assert again is not first  # more than a quarter of the 36 pairs: rebuilt
    assert_same_mdp(again, rebuilt(estimate))


def test_refresh_without_new_observations_changes_nothing() -> None:
    counts = TransitionCounts(5, 2)
    counts.observe(0, 1, 2.0, 3)
    estimate = EstimatedMDP(counts, 0.5)
    mdp = estimate.refresh()
    transitions = mdp.transitions.copy()
    assert estimate.refresh() is mdp
    np.testing.assert_array_equal(mdp.transitions, transitions)


def test_loaded_counts_give_the_same_model_and_keep_updating_in_place() -> None:
    truth = random_mdp(12, 3, gamma=0.9, branching=4, seed=2)
    rng = np.random.default_rng(4)
    for dense in (True, False):
        counts = TransitionCounts(12, 3, dense=dense)
        for _ in range(300):
            observe_random(counts, truth, rng)
        loaded = TransitionCounts.from_arrays(12, 3, counts.to_arrays(), dense=dense)
        assert loaded.num_observations == 300
        assert loaded.pairs_observed_since(299).tolist() == np.flatnonzero(loaded.visits).tolist()
        estimate = EstimatedMDP(loaded, 0.9, smoothing=0.0, known_threshold=2,
                                unknown_reward=1.0, rebuild_fraction=1.0)
        original = EstimatedMDP(counts, 0.9, smoothing=0.0, known_threshold=2,
                                unknown_reward=1.0)
        assert_same_mdp(estimate.refresh(), original.refresh())
        first = estimate.refresh()
        for _ in range(200):
            observe_random(loaded, truth, rng)
            assert estimate.refresh() is first
        assert_same_mdp(first, rebuilt(estimate))


def test_bad_settings() -> None:
    counts = TransitionCounts(3, 2)
    with pytest.raises(ValueError, match="rebuild_fraction must be"):
        EstimatedMDP(counts, 0.9, rebuild_fraction=2.0)
    with pytest.raises(ValueError, match="known_threshold must be an integer >= 1; got 0"):
        EstimatedMDP(counts, 0.9, known_threshold=0)
    sparse = EstimatedMDP(TransitionCounts(3, 2, dense=False), 0.9, smoothing=1.0)
    with pytest.raises(ValueError, match=r"smoothing=1\.0 would give every row"):
        sparse.refresh()


# -- the agent: step for step what re-planning on a rebuilt model gives ---------------------
class RebuildingAgent(ModelBasedAgent):
    """The agent before in-place updates: ``to_mdp`` rebuilt and validated for each re-plan."""

    @property
    def estimated_mdp(self) -> TabularMDP:
        return self.model.to_mdp(
            self.gamma,
            smoothing=self.smoothing,
            default_reward=self.config.default_reward,
            unknown=self.unknown_pairs(),
            unknown_reward=self.max_reward,
        )


class Trace:
    """A callback recording Q-values, values and sweeps after every step."""

    def __init__(self) -> None:
        self.steps: list[tuple[bytes, bytes, int]] = []

    def __call__(self, agent: ModelBasedAgent) -> None:
        self.steps.append((agent.q_values.tobytes(), agent.values.tobytes(),
                           agent.planning_sweeps))


ENVS = {
    "frozen_lake": (lambda: gym.make("FrozenLake-v1"), 400, {"max_reward": 1.0}),
    "random_1000": (
        lambda: TabularEnv(random_mdp(1000, 4, branching=5, seed=3), max_episode_steps=100),
        160,
        {"gamma": 0.95},
    ),
    "hallway": (lambda: HallwayEnv(10, max_episode_steps=40), 600, {"gamma": 0.9}),
}
EXPLORATION = {
    "epsilon_greedy": {},
    "epsilon_greedy, every step": {"replan": "interval"},
    "rmax": {"exploration": "rmax", "known_threshold": 2},
    "rmax, every step": {"exploration": "rmax", "known_threshold": 1, "replan": "interval"},
}


#: (env, exploration, REBUILD_FRACTION): 1.0 updates in place however many pairs changed;
#: None keeps the default, under which the doubling rule's re-plans also rebuild.
AGENT_CASES = [
    (env_name, exploration, fraction)
    for env_name in ENVS
    for exploration in EXPLORATION
    for fraction in ([1.0] if "every step" in exploration else [1.0, None])
]


@pytest.mark.parametrize(("env_name", "exploration", "fraction"), AGENT_CASES)
def test_the_agent_plans_step_for_step_as_on_a_rebuilt_model(
    monkeypatch: pytest.MonkeyPatch, env_name: str, exploration: str, fraction: float | None
) -> None:
    if fraction is not None:  # in place every time, however many pairs changed
        monkeypatch.setattr(estimate_module, "REBUILD_FRACTION", fraction)
    make_env, steps, settings = ENVS[env_name]
    settings = {**settings, **EXPLORATION[exploration]}
    if "rmax" not in exploration:
        settings.pop("max_reward", None)
    runs = []
    for cls in (RebuildingAgent, ModelBasedAgent):
        trace = Trace()
        agent = cls(make_env(), seed=1, **settings).learn(steps, callback=trace)
        runs.append((agent, trace))
    (old, old_trace), (new, new_trace) = runs
    assert old_trace.steps == new_trace.steps
    assert (old.episode_returns, old.episode_lengths) == (new.episode_returns,
                                                          new.episode_lengths)
    np.testing.assert_array_equal(old.model.visits, new.model.visits)
    assert_same_mdp(new.estimated_mdp, old.estimated_mdp)


@pytest.mark.parametrize("exploration", ["epsilon_greedy", "rmax"])
@pytest.mark.parametrize("env_name", ["frozen_lake", "random_1000"])
def test_after_a_save_and_load_the_model_updated_in_place_equals_a_rebuild(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, env_name: str, exploration: str
) -> None:
    monkeypatch.setattr(estimate_module, "REBUILD_FRACTION", 1.0)
    make_env, steps, settings = ENVS[env_name]
    settings = {**settings, **EXPLORATION[exploration]}
    if exploration != "rmax":
        settings.pop("max_reward", None)
    agent = ModelBasedAgent(make_env(), seed=2, **settings).learn(steps)
    agent.save(tmp_path / "agent.safetensors")
    loaded = ModelBasedAgent.load(tmp_path / "agent.safetensors", env=make_env())
    model = loaded.estimated_mdp
    assert_same_mdp(model, agent.estimated_mdp)

    def check(learner: ModelBasedAgent) -> None:
        assert learner.estimated_mdp is model  # still the one updated in place
        assert_same_mdp(model, RebuildingAgent.estimated_mdp.fget(learner))  # type: ignore[attr-defined]

    check.every = 7  # type: ignore[attr-defined]
    loaded.learn(steps // 2, callback=check)
    agent.learn(steps // 2)
    np.testing.assert_array_equal(loaded.q_values, agent.q_values)
    assert_same_mdp(loaded.estimated_mdp, agent.estimated_mdp)
