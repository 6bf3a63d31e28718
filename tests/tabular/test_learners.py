import gymnasium as gym
import numpy as np
import pytest

from rlcore.envs import HallwayEnv, TabularEnv, mdp_from_gymnasium
from rlcore.mdp import TabularMDP
from rlcore.schedules import schedule_from_dict
from rlcore.seeding import env_seed
from rlcore.tabular import (
    ExpectedSarsa,
    Greedy,
    Linear,
    QLearning,
    Sarsa,
    Softmax,
    VisitCount,
    parse_schedule,
)

LEARNER_CLASSES = [QLearning, Sarsa, ExpectedSarsa]


def frozen_lake_tabular(limit: int = 100) -> TabularEnv:
    return TabularEnv(mdp_from_gymnasium(gym.make("FrozenLake-v1")), max_episode_steps=limit)


def test_learners_follow_the_protocol() -> None:
    from rlcore.protocols import Learner

    for cls in LEARNER_CLASSES:
        assert isinstance(cls(HallwayEnv()), Learner)


def test_constructor_defaults_and_alias() -> None:
    agent = QLearning(HallwayEnv())
    assert agent.q_values.shape == (5, 2) and agent.q is agent.q_values
    assert (agent.q_values == 0).all() and agent.gamma == 0.99
    assert QLearning(HallwayEnv(), q_init=5.0).q_values.min() == 5.0


def test_update_returns_the_td_error_and_handles_termination() -> None:
    agent = QLearning(HallwayEnv(), learning_rate=0.5, gamma=0.9)
    agent.q_values[4] = 100.0  # a terminal row must never be bootstrapped from
    metrics = agent.update(3, 1, 1000.0, 4, True)
    assert metrics["td_error"] == 1000.0 and agent.q_values[3, 1] == 500.0
    metrics = agent.update(2, 1, 0.0, 3, False)  # truncated or not: bootstraps
    assert metrics["td_error"] == pytest.approx(0.9 * 500.0)
    assert agent.num_timesteps == 2 and agent.visits[3, 1] == 1


def test_act_breaks_ties_at_random_and_predict_toward_lowest() -> None:
    agent = QLearning(HallwayEnv(), epsilon=0.0, seed=1)
    assert {agent.act(0) for _ in range(50)} == {0, 1}
    assert agent.predict(0) == 0
    agent.q_values[0, 1] = 1.0
    assert {agent.act(0) for _ in range(20)} == {1}
    assert agent.policy()[0] == 1


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
def test_same_seed_same_table_different_seed_different(cls: type) -> None:
    tables = [cls(gym.make("FrozenLake-v1"), seed=seed).learn(3000).q_values for seed in (4, 4, 5)]
    assert np.array_equal(tables[0], tables[1])
    assert not np.array_equal(tables[0], tables[2])


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
def test_learn_equals_a_manual_loop_of_act_step_update(cls: type) -> None:
    kwargs = {"learning_rate": VisitCount(0.8), "epsilon": Linear(1.0, 0.1, 500), "seed": 3}
    learned = cls(gym.make("FrozenLake-v1"), **kwargs).learn(1500)
    env = gym.make("FrozenLake-v1")
    manual = cls(env, **kwargs)
    state, _ = env.reset(seed=env_seed(manual.seed))
    for _ in range(1500):
        action = manual.act(state)
        next_state, reward, terminated, truncated, _ = env.step(action)
        manual.update(state, action, reward, next_state, terminated)
        state = env.reset()[0] if terminated or truncated else next_state
    assert np.array_equal(learned.q_values, manual.q_values)


@pytest.mark.parametrize("cls", LEARNER_CLASSES)
def test_fast_path_equals_env_step(cls: type) -> None:
    fast = cls(frozen_lake_tabular(30), seed=2).learn(4000)
    slow = cls(frozen_lake_tabular(30), seed=2, fast=False).learn(4000)
    assert fast.fast_path and not slow.fast_path
    assert np.array_equal(fast.q_values, slow.q_values)
    assert fast.episode_returns == slow.episode_returns
    assert fast.episode_lengths == slow.episode_lengths


def test_made_rlcore_env_takes_the_fast_path() -> None:
    assert QLearning(gym.make("rlcore/Hallway-v0")).fast_path
    assert QLearning(gym.make("FrozenLake-v1")).fast_path
    assert QLearning(gym.make("Taxi-v4", render_mode="ansi")).fast_path  # renders on demand


def test_learn_in_pieces_equals_one_call() -> None:
    whole = Sarsa(frozen_lake_tabular(), seed=9).learn(3001)
    pieces = Sarsa(frozen_lake_tabular(), seed=9)
    for budget in (1000, 1, 2000):
        pieces.learn(budget)
    assert np.array_equal(whole.q_values, pieces.q_values)


def test_episode_statistics() -> None:
    agent = QLearning(HallwayEnv(), learning_rate=1.0, gamma=0.9, epsilon=0.5).learn(episodes=30)
    assert len(agent.episode_returns) == len(agent.episode_lengths) == 30
    assert sum(agent.episode_lengths) == agent.num_timesteps
    assert agent.last_stop is not None and agent.last_stop.rule == "episodes"
    assert set(agent.episode_returns) <= {1.0, 1000.0}


def test_other_exploration_strategies_run() -> None:
    for exploration in (Greedy(), Softmax(0.5)):
        agent = ExpectedSarsa(HallwayEnv(), exploration=exploration, seed=0).learn(500)
        assert agent.num_timesteps == 500


def test_frozen_lake_reaches_near_optimal_in_a_fixed_budget() -> None:
    env = gym.make("FrozenLake-v1")  # 4x4, slippery
    mdp = mdp_from_gymnasium(env, gamma=0.99)
    agent = QLearning(env, learning_rate=Linear(0.1, 0.005, 100_000), epsilon=0.5, seed=0)
    agent.learn(100_000)
    from rlcore.evaluation import optimality_gap

    assert optimality_gap(mdp, agent.policy()) <= 0.03


@pytest.mark.slow
@pytest.mark.parametrize("cls", LEARNER_CLASSES)
def test_frozen_lake_near_optimal_for_many_seeds(cls: type) -> None:
    from rlcore.evaluation import optimality_gap

    # On-policy learners value the exploring policy: let epsilon decay so that greedy wins.
    mdp = mdp_from_gymnasium(gym.make("FrozenLake-v1"), gamma=0.99)
    gaps = []
    for seed in range(5):
        agent = cls(gym.make("FrozenLake-v1"), learning_rate=Linear(0.1, 0.005, 150_000),
                    epsilon=Linear(0.5, 0.01, 150_000), seed=seed).learn(150_000)
        gaps.append(optimality_gap(mdp, agent.policy()))
    assert sum(gap <= 0.03 for gap in gaps) >= 4, gaps


# -- bad input ------------------------------------------------------------------------------
def test_continuous_spaces_are_refused() -> None:
    with pytest.raises(ValueError, match="Discrete observation space; got Box"):
        QLearning(gym.make("CartPole-v1"))


def test_multidiscrete_action_space_refused() -> None:
    env = HallwayEnv()
    env.action_space = gym.spaces.MultiDiscrete([2, 2])
    with pytest.raises(ValueError, match="Discrete action space; got MultiDiscrete"):
        Sarsa(env)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"learning_rate": -0.1}, r"learning_rate must stay in \[0, 1\]; got -0.1"),
        ({"learning_rate": 1.5}, r"learning_rate must stay in \[0, 1\]; got 1.5"),
        ({"learning_rate": "fast"}, "learning_rate must be a number or a schedule; got 'fast'"),
        ({"epsilon": 1.2}, r"epsilon must stay in \[0, 1\]; got 1.2"),
        ({"epsilon": -0.01}, r"epsilon must stay in \[0, 1\]; got -0.01"),
        ({"epsilon": Linear(1.0, -0.5, 10)}, r"epsilon must stay in \[0, 1\]"),
        ({"gamma": 1.01}, r"gamma must be a number in \[0, 1\]; got 1.01"),
        ({"q_init": float("nan")}, "q_init"),
        ({"seed": -1}, "seed must be an integer >= 0; got -1"),
        ({"temperature": 0.0}, r"temperature must be a number > 0; got 0.0"),
        ({"exploration": "boltzmann"}, "exploration must be one of 'epsilon_greedy', 'greedy', "),
        ({"fast": "yes"}, "fast must be True or False; got 'yes'"),
        ({"alpha": 0.5}, "QLearning has no setting 'alpha' \\(its settings: learning_rate, "),
    ],
)
def test_bad_hyperparameters_raise_naming_the_value(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        QLearning(HallwayEnv(), **kwargs)


def test_unknown_schedule_raises() -> None:
    with pytest.raises(ValueError, match="unknown schedule 'cosine'"):
        parse_schedule("cosine:1,2")
    with pytest.raises(ValueError, match="unknown schedule 'cosine'"):
        schedule_from_dict({"kind": "cosine"})


def test_bad_state_and_action_raise() -> None:
    agent = QLearning(HallwayEnv())
    with pytest.raises(ValueError, match="outside"):
        agent.predict(7)
    with pytest.raises(ValueError, match="outside"):
        agent.update(0, 2, 0.0, 1, False)


def test_a_loop_is_detected_and_reported() -> None:
    # State 0: action 0 stays put forever; action 1 moves to 1, which leads back to 0.
    transitions = np.zeros((2, 2, 2))
    transitions[0, 0, 0] = transitions[0, 1, 1] = transitions[1, :, 0] = 1.0
    env = TabularEnv(TabularMDP(transitions, np.zeros((2, 2)), gamma=0.9))
    agent = QLearning(env).learn(10_000, stuck_steps=50)
    assert agent.last_stop is not None and agent.last_stop.rule == "stuck"
    assert agent.last_stop.states == (0, 1) and agent.num_timesteps < 100
    assert "without a new state" in agent.last_stop.message
    agent = QLearning(env).learn(1000, stuck_steps=50, on_stuck="reset")
    assert agent.last_stop.rule == "total_steps" and agent.last_stop.stuck_episodes >= 10


def test_q_change_tolerance_stops_a_settled_table() -> None:
    agent = QLearning(HallwayEnv(), learning_rate=1.0, gamma=0.9, epsilon=0.5)
    agent.learn(100_000, tol=1e-12, window=500)
    assert agent.last_stop is not None and agent.last_stop.rule == "converged"
    assert agent.num_timesteps < 100_000
    assert agent.q_values[0].tolist() == [1.0, 729.0]


def test_stopping_needs_a_rule() -> None:
    with pytest.raises(ValueError, match="never stop"):
        QLearning(HallwayEnv()).learn()


def test_callback_schedule_and_stop() -> None:
    seen = []

    def callback(learner: QLearning) -> bool:
        seen.append(learner.num_timesteps)
        return learner.num_timesteps < 30

    callback.every = 10  # type: ignore[attr-defined]
    agent = QLearning(HallwayEnv(), epsilon=0.5).learn(100, callback=callback)
    assert seen == [0, 10, 20, 30]
    assert agent.last_stop is not None and agent.last_stop.rule == "callback"


def test_progress_bar_runs(capsys: pytest.CaptureFixture[str]) -> None:
    QLearning(HallwayEnv(), epsilon=0.5).learn(20_000, progress=True)
    assert "20000" in capsys.readouterr().err
