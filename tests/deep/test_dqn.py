import math
import re

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rlcore.deep import DQN, DQNConfig  # noqa: E402
from rlcore.envs import ChainEnv  # noqa: E402
from rlcore.evaluation.metrics import ExactReference  # noqa: E402
from rlcore.protocols import Learner  # noqa: E402

CHAIN = {
    "gamma": 0.9,
    "net_arch": (32,),
    "learning_rate": 3e-3,
    "learning_starts": 200,
    "train_freq": 1,
    "gradient_steps": 1,
    "learning_rate_final": None,
    "batch_size": 32,
    "target_update_interval": 100,
    "exploration_fraction": 0.5,
}


def greedy_policy(agent, num_states):
    return [agent.predict(s) for s in range(num_states)]


@pytest.mark.parametrize("architecture", ["shared", "per_action", "per_state", "state_action"])
def test_dqn_solves_a_small_chain_in_each_layout(architecture):
    env = ChainEnv(6, gamma=0.9)
    reference = ExactReference(env.mdp)
    agent = DQN(env, architecture=architecture, seed=0, **CHAIN).learn(1500)
    assert reference.gap(greedy_policy(agent, 6)) < 1e-6
    q_values = np.array([agent.q_values(s) for s in range(6)])
    assert reference.value_error(q_values) < 0.1


def test_double_dqn_and_huber_solve_the_chain():
    env = ChainEnv(6, gamma=0.9)
    settings = {**CHAIN, "target_update_interval": 1}
    agent = DQN(env, double=True, loss="huber", tau=0.05, seed=1, **settings).learn(1500)
    assert ExactReference(env.mdp).gap(greedy_policy(agent, 6)) < 1e-6


def test_follows_the_learner_protocol():
    agent = DQN(ChainEnv(4), seed=0, learning_starts=10, net_arch=(8,)).learn(50)
    assert isinstance(agent, Learner)
    assert agent.num_timesteps == 50
    assert len(agent.episode_returns) == len(agent.episode_lengths) > 0


def weights(agent):
    return [p.detach().clone() for p in agent.q_network.parameters()]


def run(seed, steps=400, **extra):
    settings = {**CHAIN, "learning_starts": 50, "train_freq": 2, **extra}
    return DQN(ChainEnv(5, gamma=0.9), seed=seed, **settings).learn(steps)


def test_same_seed_same_result_and_different_seeds_differ():
    first, second, other = run(0), run(0), run(1)
    assert all(torch.equal(a, b) for a, b in zip(weights(first), weights(second), strict=False))
    assert first.episode_returns == second.episode_returns
    assert not all(torch.equal(a, b) for a, b in zip(weights(first), weights(other), strict=False))


def test_learning_in_pieces_equals_learning_at_once(assert_same_learner):
    settings = {**CHAIN, "learning_starts": 50, "train_freq": 2, "horizon": 400}
    whole = DQN(ChainEnv(5, gamma=0.9), seed=3, **settings).learn(400)
    pieces = DQN(ChainEnv(5, gamma=0.9), seed=3, **settings).learn(150)
    assert pieces.progress.observation is not None  # the split falls inside an episode
    pieces.learn(250)
    assert_same_learner(whole, pieces)


def test_learning_by_episodes_in_pieces_equals_learning_at_once(assert_same_learner):
    settings = {**CHAIN, "learning_starts": 50, "train_freq": 2}
    whole = DQN(ChainEnv(5, gamma=0.9), seed=4, **settings).learn(episodes=6)
    pieces = DQN(ChainEnv(5, gamma=0.9), seed=4, **settings).learn(episodes=2).learn(episodes=4)
    assert len(whole.episode_returns) == 6
    assert_same_learner(whole, pieces)


CARTPOLE_SMALL = {
    "learning_starts": 100,
    "train_freq": 16,
    "gradient_steps": 4,
    "batch_size": 16,
    "target_update_interval": 16,
    "buffer_size": 1000,
    "net_arch": (8,),
    "horizon": 2000,
}


def test_schedules_come_from_the_horizon_not_the_first_budget(deterministic_torch):
    """The bug this guards: decays fixed over the first call left a step size of 0 after it."""
    agent = DQN(gym.make("CartPole-v1"), seed=0, **{**CARTPOLE_SMALL, "exploration_fraction": 0.25})
    assert agent.exploration.duration == 500  # 0.25 x horizon
    assert agent.learning_rate_schedule.duration == 2000
    agent.learn(100)
    before = weights(agent)
    agent.learn(100)  # a second call still trains: the step size decays over 2000 steps
    assert not all(torch.equal(a, b) for a, b in zip(before, weights(agent), strict=True))
    assert agent.optimizer.param_groups[0]["lr"] > 0.0


def test_learning_in_chunks_equals_one_call(deterministic_torch, assert_same_learner):
    env_id = "CartPole-v1"
    whole = DQN(gym.make(env_id), seed=2, **CARTPOLE_SMALL).learn(2000)
    chunks = DQN(gym.make(env_id), seed=2, **CARTPOLE_SMALL)
    for _ in range(20):
        chunks.learn(100)
    assert chunks.optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-6)
    assert_same_learner(whole, chunks)


@pytest.mark.slow
def test_default_dqn_in_25_chunks_equals_one_call(deterministic_torch, assert_same_learner):
    whole = DQN(gym.make("CartPole-v1"), seed=0).learn(50_000)
    chunks = DQN(gym.make("CartPole-v1"), seed=0)
    for _ in range(25):
        chunks.learn(2000)
    assert_same_learner(whole, chunks)


class RecordResets(gym.Wrapper):
    """Records the seed of every reset."""

    def __init__(self, env):
        super().__init__(env)
        self.seeds = []

    def reset(self, *, seed=None, options=None):
        self.seeds.append(seed)
        return self.env.reset(seed=seed, options=options)


def test_the_env_is_seeded_once_by_the_one_rule():
    from rlcore.seeding import env_seed

    env = RecordResets(gym.make("CartPole-v1"))
    agent = DQN(env, seed=5, learning_starts=1000, net_arch=(8,)).learn(300)
    assert len(env.seeds) == len(agent.episode_returns) + 1 > 3
    assert env.seeds == [env_seed(5)] + [None] * (len(env.seeds) - 1)
    first, _ = gym.make("CartPole-v1").reset(seed=env_seed(5))
    assert agent.replay_buffer.storage["observations"][0].tolist() == first.tolist()


def test_the_callback_is_called_at_the_callback_points():
    calls = []

    def callback(learner):
        calls.append((learner.num_timesteps, len(learner.episode_returns)))

    callback.every = 7
    callback.every_episodes = 2
    agent = DQN(ChainEnv(4), seed=0, learning_starts=10, net_arch=(8,)).learn(40, callback=callback)
    lengths = np.cumsum(agent.episode_lengths)
    ends = {int(step) for index, step in enumerate(lengths) if (index + 1) % 2 == 0}
    expected = sorted({0, *range(7, 41, 7), *ends})
    assert [step for step, _ in calls] == expected


def test_a_callback_returning_false_stops_learning():
    def callback(learner):
        return learner.num_timesteps < 5

    agent = DQN(ChainEnv(4), seed=0, net_arch=(8,)).learn(100, callback=callback)
    assert agent.num_timesteps == 5


def test_update_is_the_loop_step():
    env = ChainEnv(5, gamma=0.9)
    agent = DQN(env, seed=0, **{**CHAIN, "learning_starts": 4, "train_freq": 4})
    metrics = [agent.update(s, 1, 0.0, s + 1, False) for s in range(3)]
    metrics.append(agent.update(3, 1, 1.0, 4, True))
    metrics += [agent.update(0, 0, 0.0, 0, False) for _ in range(4)]
    assert metrics[:7] == [{}] * 7 and set(metrics[7]) == {"loss", "q_mean"}
    assert agent.num_gradient_steps == 1 and len(agent.replay_buffer) == 8


def test_cartpole_and_friends_run():
    for env_id in ("CartPole-v1", "Acrobot-v1", "MountainCar-v0"):
        agent = DQN(
            gym.make(env_id),
            seed=0,
            learning_starts=50,
            train_freq=8,
            gradient_steps=1,
            net_arch=(16,),
        )
        agent.learn(120)
        assert agent.predict(agent.env.reset(seed=0)[0]) in range(agent.env.action_space.n)


def test_pendulum_runs_with_the_state_action_layout():
    env = gym.make("Pendulum-v1")
    agent = DQN(
        env,
        architecture="state_action",
        seed=0,
        learning_starts=50,
        train_freq=10,
        gradient_steps=1,
        batch_size=16,
        net_arch=(16,),
        double=True,
    ).learn(150)
    action = agent.predict(env.reset(seed=0)[0])
    assert action.shape == (1,) and -2.0 <= float(action[0]) <= 2.0
    assert agent.num_gradient_steps == 10


def test_per_state_on_cartpole_is_refused():
    with pytest.raises(ValueError, match=r"per_state.*Box\("):
        DQN(gym.make("CartPole-v1"), architecture="per_state")


def test_unsupported_spaces_are_refused_naming_the_space():
    class Env(gym.Env):
        observation_space = gym.spaces.MultiDiscrete([2, 2])
        action_space = gym.spaces.Discrete(2)

    with pytest.raises(ValueError, match=r"MultiDiscrete\(\[2 2\]\)"):
        DQN(Env())
    with pytest.raises(ValueError, match=r"'shared'.*Box"):
        DQN(gym.make("Pendulum-v1"))


@pytest.mark.parametrize("reward", [float("nan"), float("-inf")])
def test_non_finite_rewards_fail_naming_value_and_step(reward):
    agent = DQN(ChainEnv(4), seed=0)
    agent.update(0, 1, 0.0, 1, False)
    with pytest.raises(ValueError, match=rf"reward {reward!r} at step 2"):
        agent.update(1, 1, reward, 2, False)


def test_non_finite_loss_fails_with_the_step_number():
    agent = DQN(ChainEnv(4), seed=0, learning_starts=10, train_freq=10, net_arch=(8,))
    assert agent.config.gradient_steps > 1  # the failing step is named, not the round
    with torch.no_grad():
        next(agent.q_network.parameters()).fill_(float("nan"))
    with pytest.raises(
        FloatingPointError, match=r"non-finite Q-value .* at environment step 20, gradient step 1;"
    ):
        agent.learn(40)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("learning_rate", -1.0),
        ("gamma", 1.5),
        ("batch_size", 0),
        ("train_freq", 2.5),
        ("architecture", "dueling"),
        ("loss", "l1"),
        ("net_arch", (64, -1)),
        ("tau", 2.0),
    ],
)
def test_bad_hyperparameters_are_refused_naming_the_value(name, value):
    with pytest.raises(ValueError, match=name):
        DQNConfig(**{name: value})
    with pytest.raises(ValueError, match=repr(value).replace("(", r"\(").replace(")", r"\)")):
        DQN(ChainEnv(4), **{name: value})


def test_an_action_outside_the_space_is_refused():
    with pytest.raises(ValueError, match="action 5"):
        DQN(ChainEnv(4)).update(0, 5, 0.0, 1, False)


def test_zoo_settings_carry_over_unchanged():
    zoo = {
        "learning_rate": 2.3e-3,
        "batch_size": 64,
        "buffer_size": 100_000,
        "learning_starts": 1000,
        "gamma": 0.99,
        "target_update_interval": 10,
        "train_freq": 256,
        "gradient_steps": 128,
        "exploration_fraction": 0.16,
        "exploration_final_eps": 0.04,
        "net_arch": (256, 256),
    }
    agent = DQN(gym.make("CartPole-v1"), **zoo)
    assert {k: getattr(agent.config, k) for k in zoo} == zoo


@pytest.mark.slow
def test_default_dqn_reaches_a_solved_policy_on_cartpole():
    """Within its 50,000-step horizon the defaults find a policy averaging 475 or more.

    Whether the policy is still solved at the end of the budget depends on the seed (about
    half the seeds, docs/deep.md): keeping it solved is not yet a property of the defaults.
    """
    from rlcore.evaluation.monte_carlo import evaluate

    class BestEvaluation:
        every = 5_000

        def __init__(self) -> None:
            self.best = -math.inf

        def __call__(self, agent: DQN) -> None:
            if agent.num_timesteps:
                result = evaluate(agent, gym.make("CartPole-v1"), episodes=20, seed=1)
                self.best = max(self.best, result.mean_return)

    best = BestEvaluation()
    DQN(gym.make("CartPole-v1"), seed=0).learn(50_000, callback=best)
    assert best.best >= 475


def test_an_observation_outside_the_space_is_refused():
    with pytest.raises(
        ValueError, match=r"observation 9 is outside the observation space Discrete\(4\)"
    ):
        DQN(ChainEnv(4)).predict(9)


@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(["learning_rate", "gamma", "tau", "exploration_fraction", "batch_size"]),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not 0.0 <= v <= 1.0),
        st.sampled_from([float("nan"), float("inf"), "0.5", None, True]),
    ),
)
def test_fuzzed_bad_hyperparameters_are_refused_naming_the_value(name, value):
    if name == "learning_rate" and isinstance(value, float) and value > 1.0 and value < math.inf:
        return  # large step sizes are allowed
    with pytest.raises(ValueError, match=re.escape(repr(value))):
        DQNConfig(**{name: value})
