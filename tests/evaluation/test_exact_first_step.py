"""The first epsilon-optimal step, exact to the step for learners that log greedy changes."""

import gymnasium as gym
import numpy as np
import pytest

from rlcore.budget import GreedyLog
from rlcore.envs import HallwayEnv, hallway_mdp, mdp_from_gymnasium
from rlcore.evaluation import ExactDiagnostics, ExactReference
from rlcore.evaluation.diagnostics import GAP, STEPS
from rlcore.mdp import policy_evaluation
from rlcore.tabular import QLearning, Sarsa
from rlcore.tabular.batched import run_batched


class EveryStep:
    """Brute force: exact diagnostics at every step, without asking for greedy changes."""

    every = 1

    def __init__(self, env: object, epsilon: float) -> None:
        self.diagnostics = ExactDiagnostics(env, every=1, epsilon=epsilon)  # type: ignore[arg-type]

    def __call__(self, learner: object) -> None:
        self.diagnostics(learner)


def lake() -> gym.Env:
    return gym.make("FrozenLake-v1", is_slippery=False)


def test_policy_values_batched_equal_one_at_a_time_bit_for_bit() -> None:
    mdp = mdp_from_gymnasium(gym.make("FrozenLake-v1", map_name="8x8"), gamma=0.99)
    reference = ExactReference(mdp)
    policies = np.random.default_rng(0).integers(0, 4, size=(40, 64))
    batch = reference.policy_values(policies)
    one_at_a_time = np.array([reference.policy_value(policy) for policy in policies])
    np.testing.assert_array_equal(batch, one_at_a_time)
    np.testing.assert_array_equal(reference.policy_values(policies[5:8]), batch[5:8])
    solved = [float(mdp.initial @ policy_evaluation(mdp, policy)) for policy in policies]
    np.testing.assert_allclose(batch, solved, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match=r"actions in 0\.\.3"):
        reference.policy_values(np.full((2, 64), 4))
    with pytest.raises(ValueError, match="shape"):
        reference.policy_values(np.zeros(64, dtype=int))


def test_hand_worked_changes_on_the_hallway() -> None:
    # From "left everywhere", the changes turn d, c, b right, then s0: only the last
    # policy goes right all the way (V = 729); before it, s0's value is 1 or it loops.
    class Logged:
        gamma = 0.9
        num_timesteps = 0

        def __init__(self) -> None:
            self.q_values = np.zeros((5, 2))
            self.greedy_log = GreedyLog(np.zeros(5, dtype=np.int64))

    learner, diagnostics = Logged(), ExactDiagnostics(hallway_mdp(), every=100, epsilon=1e-9)
    diagnostics(learner)
    for step, state in ((3, 3), (5, 2), (7, 1), (9, 0)):
        learner.greedy_log.record(step, state, 1)
        learner.q_values[state, 1] = 1.0
    learner.num_timesteps = 100
    diagnostics(learner)
    assert diagnostics.first_epsilon_optimal_step == 9
    assert diagnostics.history[STEPS] == [0, 100] and not diagnostics.greedy_changes


@pytest.mark.parametrize(
    ("learner_class", "fast"), [(QLearning, True), (QLearning, False), (Sarsa, True)]
)
def test_exact_step_equals_brute_force_and_precedes_the_grid(learner_class: type, fast: bool):
    settings = {"learning_rate": 0.5, "epsilon": 0.3, "gamma": 0.9, "fast": fast, "seed": 1}
    brute = EveryStep(lake(), 1e-6)
    learner_class(lake(), **settings).learn(4000, callback=brute)
    expected = brute.diagnostics.first_epsilon_optimal_step
    assert expected is not None and expected % 100 != 0
    diagnostics = ExactDiagnostics(lake(), every=100, epsilon=1e-6)
    learner = learner_class(lake(), **settings).learn(4000, callback=diagnostics)
    assert diagnostics.first_epsilon_optimal_step == expected
    grid = next(step for step, gap in zip(diagnostics.history[STEPS], diagnostics.history[GAP],
                                          strict=True) if gap <= 1e-6)  # fmt: skip
    assert expected < grid == -(-expected // 100) * 100
    assert learner.greedy_log is None  # found: it stopped asking


def test_learn_split_in_calls_finds_the_same_step() -> None:
    settings = {"learning_rate": 0.5, "epsilon": 0.3, "gamma": 0.9, "seed": 2}
    whole, split = (ExactDiagnostics(lake(), every=250, epsilon=1e-6) for _ in range(2))
    QLearning(lake(), **settings).learn(4000, callback=whole)
    learner = QLearning(lake(), **settings)
    for _ in range(8):
        learner.learn(500, callback=split)
    assert whole.first_epsilon_optimal_step == split.first_epsilon_optimal_step is not None


def test_a_learner_without_greedy_log_keeps_the_grid() -> None:
    class Switching:  # the optimal policy from step 23 on
        gamma = 0.9

        def __init__(self) -> None:
            self.num_timesteps = 0

        def policy(self) -> np.ndarray:
            return np.array([1, 1, 1, 1, 0] if self.num_timesteps >= 23 else [0] * 5)

    learner, diagnostics = Switching(), ExactDiagnostics(HallwayEnv(), every=10, epsilon=1e-9)
    for step in range(0, 60, 10):
        learner.num_timesteps = step
        diagnostics(learner)
    assert diagnostics.first_epsilon_optimal_step == 30


def test_fresh_shares_the_solved_references() -> None:
    diagnostics = ExactDiagnostics(HallwayEnv(), every=7, epsilon=0.5)
    learner = QLearning(HallwayEnv(), gamma=0.9)
    other = diagnostics.fresh()
    assert other.reference(learner) is diagnostics.reference(learner)
    assert (other.every, other.epsilon, other.gamma) == (7, 0.5, None)
    assert other.history[STEPS] == [] and other.first_epsilon_optimal_step is None


def test_run_batched_first_step_is_exact() -> None:
    settings = {"learning_rate": 1.0, "gamma": 0.9, "epsilon": 0.5, "epsilon_optimal": 1e-6}
    env = HallwayEnv(3, step_reward=-1.0)
    coarse = run_batched(env, seeds=12, total_steps=600, eval_every=50, **settings)
    fine = run_batched(env, seeds=12, total_steps=600, eval_every=1, **settings)
    np.testing.assert_array_equal(coarse.first_epsilon_optimal_step,
                                  fine.first_epsilon_optimal_step)  # fmt: skip
    np.testing.assert_array_equal(coarse.first_epsilon_optimal_episode,
                                  fine.first_epsilon_optimal_episode)  # fmt: skip
    assert (coarse.first_epsilon_optimal_step % 50 != 0).any()
    for index in (0, 5):
        diagnostics = ExactDiagnostics(env, every=50, epsilon=1e-6)
        QLearning(env, seed=index, learning_rate=1.0, gamma=0.9, epsilon=0.5).learn(
            600, callback=diagnostics
        )
        assert diagnostics.first_epsilon_optimal_step == coarse.first_epsilon_optimal_step[index]
