from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from rlcore.deep import FittedQ, MLPRegressor  # noqa: E402
from rlcore.envs import HallwayEnv  # noqa: E402
from rlcore.evaluation.metrics import ExactReference  # noqa: E402


class TableRegressor:
    """An exact regressor for one-hot features: the mean target of each distinct row."""

    def fit(self, features, targets):
        self.table = {}
        for row, target in zip(map(tuple, features), targets, strict=False):
            self.table.setdefault(row, []).append(target)
        self.table = {row: float(np.mean(values)) for row, values in self.table.items()}
        return self

    def predict(self, features):
        return np.array([self.table.get(tuple(row), 0.0) for row in features])


def q_table(agent, num_states):
    return np.array([agent.q_values(s) for s in range(num_states)])


def test_with_an_exact_regressor_fitted_q_is_value_iteration_on_the_data():
    env = HallwayEnv()
    reference = ExactReference(env.mdp)
    agent = FittedQ(
        env, points_per_iteration=100, gamma=0.9, epsilon=0.5, regressor=TableRegressor(), seed=0
    ).learn(800)
    assert agent.rounds == 8
    assert reference.value_error(q_table(agent, 5)) < 1e-9


def test_fitted_q_with_the_default_mlp_reproduces_q_star_on_the_hallway():
    env = HallwayEnv()
    reference = ExactReference(env.mdp)
    regressor = MLPRegressor((32,), min_steps=300, seed=0)
    agent = FittedQ(
        env, points_per_iteration=100, gamma=0.9, epsilon=0.5, regressor=regressor, seed=0
    ).learn(700)
    assert reference.value_error(q_table(agent, 5)) < 10.0  # Q* spans 1 .. 1000
    assert reference.gap([agent.predict(s) for s in range(5)]) < 1e-9


def test_each_round_fits_from_scratch_on_all_data_with_targets_from_q_old():
    seen = []

    class Recorder(TableRegressor):
        def fit(self, features, targets):
            seen.append((len(features), np.sort(targets)))
            return super().fit(features, targets)

    FittedQ(HallwayEnv(), points_per_iteration=20, gamma=0.9, regressor=Recorder(), seed=0).learn(
        60
    )
    assert [count for count, _ in seen] == [20, 40, 60]
    first_targets = seen[0][1]
    assert set(np.unique(first_targets)) <= {0.0, 1.0, 1000.0}  # Q_old = 0: y = r


def test_fitted_q_runs_on_cartpole():
    agent = FittedQ(
        gym.make("CartPole-v1"),
        points_per_iteration=100,
        regressor=MLPRegressor((16,), min_steps=20),
        seed=0,
    ).learn(200)
    assert agent.rounds == 2 and agent.predict(np.zeros(4, dtype=np.float32)) in (0, 1)


def test_same_seed_same_result():
    def run(seed):
        agent = FittedQ(
            HallwayEnv(),
            points_per_iteration=50,
            gamma=0.9,
            regressor=MLPRegressor((8,), min_steps=30, seed=seed),
            seed=seed,
        ).learn(100)
        return q_table(agent, 5)

    np.testing.assert_array_equal(run(0), run(0))
    assert not np.array_equal(run(0), run(1))


def test_save_and_load_continue_identically(tmp_path):
    def make():
        return FittedQ(
            HallwayEnv(),
            points_per_iteration=30,
            gamma=0.9,
            regressor=MLPRegressor((8,), min_steps=20),
            seed=0,
        )

    agent = make().learn(75)
    path = tmp_path / "fq.safetensors"
    agent.save(path)
    loaded = FittedQ.load(path, env=HallwayEnv())
    np.testing.assert_array_equal(q_table(loaded, 5), q_table(agent, 5))
    agent.learn(45)
    loaded.learn(45)
    np.testing.assert_array_equal(q_table(loaded, 5), q_table(agent, 5))


def test_custom_regressors_cannot_be_saved(tmp_path):
    agent = FittedQ(HallwayEnv(), regressor=TableRegressor())
    with pytest.raises(ValueError, match="TableRegressor"):
        agent.save(tmp_path / "x.safetensors")


def test_bad_input_is_refused_naming_the_value():
    with pytest.raises(ValueError, match=r"Box\("):
        FittedQ(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="-3"):
        FittedQ(HallwayEnv(), points_per_iteration=-3)
    with pytest.raises(ValueError, match="nan"):
        FittedQ(HallwayEnv()).update(0, 1, float("nan"), 1, False)


def test_a_bad_budget_is_refused_naming_the_value():
    agent = FittedQ(HallwayEnv(), seed=0)
    with pytest.raises(ValueError, match="total_steps must be an integer >= 0; got -5"):
        agent.learn(-5)
    with pytest.raises(ValueError, match=r"episodes must be an integer >= 0; got 2\.5"):
        agent.learn(episodes=2.5)
    with pytest.raises(ValueError, match="learn needs total_steps or episodes"):
        agent.learn()
    assert agent.num_timesteps == 0


def test_the_default_regressor_takes_the_configuration_settings():
    from rlcore.deep import FittedQConfig

    config = FittedQConfig(net_arch=(8,), learning_rate=1e-2, batch_size=16, epochs=2, min_steps=3)
    agent = FittedQ(HallwayEnv(), config=config, seed=0)
    regressor = agent.regressor
    assert (regressor.hidden, regressor.learning_rate, regressor.batch_size) == ((8,), 1e-2, 16)
    assert (regressor.epochs, regressor.min_steps) == (2, 3)
    default = MLPRegressor()
    assert default.hidden == FittedQConfig().net_arch  # one default, the configuration's
    assert FittedQ(HallwayEnv(), gamma=0.5, config=config).config == replace(config, gamma=0.5)


def test_learning_in_pieces_equals_learning_at_once(assert_same_learner):
    def make():
        return FittedQ(HallwayEnv(), points_per_iteration=20, gamma=0.9, net_arch=(8,),
                       min_steps=10, seed=2)

    whole = make().learn(70)
    pieces = make().learn(33)
    assert pieces.progress.observation is not None  # the split falls inside an episode
    pieces.learn(37)
    assert_same_learner(whole, pieces)


def test_a_schedule_for_epsilon_is_saved_and_loaded(tmp_path):
    from rlcore.schedules import Linear

    agent = FittedQ(HallwayEnv(), points_per_iteration=20, epsilon=Linear(1.0, 0.1, 50),
                    net_arch=(8,), min_steps=5, seed=0).learn(30)
    agent.save(tmp_path / "fq.safetensors")
    loaded = FittedQ.load(tmp_path / "fq.safetensors", env=HallwayEnv())
    assert loaded.config == agent.config and loaded.epsilon == Linear(1.0, 0.1, 50)
