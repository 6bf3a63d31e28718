import numpy as np
import pytest

from rlcore.bandits import (
    KLUCB,
    UCB1,
    EpsilonGreedy,
    ExploreThenCommit,
    GaussianThompsonSampling,
    LinearThompsonSampling,
    LinUCB,
    PerContext,
    Softmax,
    ThompsonSampling,
    lai_robbins_bound,
    run_bandit,
)
from rlcore.envs.bandits import (
    BernoulliBandit,
    ContextualBandit,
    GaussianBandit,
    LinearContextualBandit,
)

TEN_ARMS = np.linspace(0.1, 0.9, 10)

FACTORIES = {
    "epsilon_greedy": lambda seed: EpsilonGreedy(10, 0.1, seed=seed),
    "explore_then_commit": lambda seed: ExploreThenCommit(10, 200, seed=seed),
    "ucb1": lambda seed: UCB1(10, seed=seed),
    "kl_ucb": lambda seed: KLUCB(10, seed=seed),
    "thompson": lambda seed: ThompsonSampling(10, seed=seed),
    "softmax": lambda seed: Softmax(10, 0.1, seed=seed),
    "gaussian_thompson": lambda seed: GaussianThompsonSampling(10, reward_std=0.5, seed=seed),
}


def _mean_regret(factory, horizon, seeds=5):
    env = BernoulliBandit(TEN_ARMS)
    runs = [run_bandit(env, factory(s), horizon, seed=s) for s in range(seeds)]
    return np.mean([run.final_regret for run in runs])


def test_thompson_within_twice_lai_robbins_at_20000():
    regret = _mean_regret(FACTORIES["thompson"], 20_000)
    assert regret <= 2 * lai_robbins_bound(TEN_ARMS, 20_000)


def test_ucb1_beats_epsilon_greedy():
    ucb1 = _mean_regret(FACTORIES["ucb1"], 20_000)
    assert ucb1 < _mean_regret(FACTORIES["epsilon_greedy"], 20_000)


def test_kl_ucb_regret_small_budget():
    regret = _mean_regret(FACTORIES["kl_ucb"], 5_000, seeds=3)
    assert regret < 1.5 * lai_robbins_bound(TEN_ARMS, 5_000)


def test_explore_then_commit_explores_each_arm_then_commits():
    agent = ExploreThenCommit(4, explore_steps=12, seed=1)
    env = BernoulliBandit([0.1, 0.2, 0.9, 0.3], seed=0)
    result = run_bandit(env, agent, 100, seed=0)
    assert sorted(np.bincount(result.arms[:12], minlength=4).tolist()) == [3, 3, 3, 3]
    assert len(set(result.arms[12:].tolist())) == 1
    assert result.arms[12] == agent.committed_arm


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_same_seed_identical_different_seeds_differ(name):
    env = BernoulliBandit(TEN_ARMS)
    first = run_bandit(env, FACTORIES[name](3), 500, seed=3).arms
    again = run_bandit(env, FACTORIES[name](3), 500, seed=3).arms
    other = run_bandit(env, FACTORIES[name](4), 500, seed=4).arms
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize("name", sorted(FACTORIES))
def test_save_load_continues_identically(name, tmp_path):
    env = BernoulliBandit(TEN_ARMS, seed=1)
    agent = FACTORIES[name](7)
    for _ in range(300):
        arm = agent.select()
        agent.update(arm, env.pull(arm))
    agent.save(tmp_path / "agent.safetensors")
    loaded = type(agent).load(tmp_path / "agent.safetensors")
    rewards = np.random.default_rng(0).random(200) < 0.5
    for reward in rewards:
        arm, loaded_arm = agent.select(), loaded.select()
        assert arm == loaded_arm
        agent.update(arm, float(reward))
        loaded.update(loaded_arm, float(reward))


def test_load_rejects_other_agent(tmp_path):
    UCB1(3).save(tmp_path / "ucb.safetensors")
    with pytest.raises(ValueError, match="holds a UCB1, not a KLUCB"):
        KLUCB.load(tmp_path / "ucb.safetensors")


def test_callable_schedule_cannot_be_saved(tmp_path):
    agent = EpsilonGreedy(3, lambda t: 1 / (t + 1))
    assert 0 <= agent.select() < 3
    with pytest.raises(TypeError, match="callable epsilon schedule cannot be saved"):
        agent.save(tmp_path / "x.safetensors")


def test_epsilon_schedule_is_followed():
    agent = EpsilonGreedy(5, lambda t: 1.0 if t < 100 else 0.0, seed=0)
    arms = []
    for _ in range(200):
        arm = agent.select()
        arms.append(arm)
        agent.update(arm, 1.0 if arm == 2 else 0.0)
    assert len(set(arms[:100])) == 5 and set(arms[100:]) == {2}


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: EpsilonGreedy(3, 1.5), r"epsilon must be a number in \[0, 1\]; got 1\.5"),
        (lambda: EpsilonGreedy(0, 0.1), r"num_arms must be an integer >= 1; got 0"),
        (lambda: EpsilonGreedy(3, 0.1, step_size=2.0),
         r"step_size must be a number in \[0, 1\]; got 2\.0"),
        (lambda: ExploreThenCommit(3, -1), r"explore_steps must be an integer >= 0; got -1"),
        (lambda: UCB1(2.5), r"num_arms must be an integer >= 1; got 2\.5"),
        (lambda: KLUCB(3, exploration=-1.0), r"exploration must be a number >= 0; got -1\.0"),
        (lambda: ThompsonSampling(3, prior_successes=0.0),
         r"prior_successes must be a number > 0; got 0\.0"),
        (lambda: Softmax(3, 0.0), r"temperature must be a number > 0; got 0\.0"),
        (lambda: GaussianThompsonSampling(3, reward_std=float("nan")),
         r"reward_std must be a number > 0; got nan"),
        (lambda: LinUCB(3, 0, 1.0), r"dimension must be an integer >= 1; got 0"),
        (lambda: LinUCB(3, 2, -1.0), r"alpha must be a number >= 0; got -1\.0"),
        (lambda: PerContext(3), r"agent_factory must be callable; got 3"),
    ],
)
def test_validation_errors_name_the_value(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_update_validation():
    with pytest.raises(ValueError, match=r"arm must be an integer in \[0, 2\]; got 3"):
        UCB1(3).update(3, 1.0)
    with pytest.raises(ValueError, match=r"rewards in \[0, 1\]; got 2\.0"):
        ThompsonSampling(3).update(0, 2.0)
    with pytest.raises(ValueError, match=r"PerContext needs a context.*got None"):
        PerContext(lambda context: UCB1(2)).select()
    with pytest.raises(ValueError, match=r"shape \(2,\); got \(3,\)"):
        LinUCB(2, 2).select(np.ones(3))


def test_gaussian_thompson_on_gaussian_arms():
    env = GaussianBandit([0.0, 0.5, 1.0], std=1.0)
    result = run_bandit(env, GaussianThompsonSampling(3, seed=0), 3000, seed=0)
    assert np.mean(result.arms[-1000:] == 2) > 0.8


def _is_sublinear(regret):
    horizon = regret.size
    late_slope = (regret[-1] - regret[horizon // 2]) / (horizon - horizon // 2)
    early_slope = regret[horizon // 10] / (horizon // 10)
    return late_slope < 0.5 * early_slope


def test_per_context_reaches_sublinear_regret():
    env = ContextualBandit([[0.2, 0.8, 0.5], [0.9, 0.1, 0.4]], seed=0)
    agent = PerContext(lambda context: ThompsonSampling(3, seed=context))
    result = run_bandit(env, agent, 4000, seed=0)
    assert _is_sublinear(result.regret)
    assert set(agent.agents) == {0, 1}


@pytest.mark.parametrize("agent_class", [LinUCB, LinearThompsonSampling])
def test_linear_agents_reach_sublinear_regret(agent_class):
    env = LinearContextualBandit.random(4, 3, num_contexts=50, noise_std=0.1, seed=2)
    agent = agent_class(4, 3, 0.5, seed=0)
    result = run_bandit(env, agent, 3000, seed=0)
    assert _is_sublinear(result.regret)


def test_contextual_agents_save_and_load(tmp_path):
    env = LinearContextualBandit.random(3, 2, num_contexts=10, seed=0)
    agent = LinUCB(3, 2, 1.0)
    run_bandit(env, agent, 100, seed=0)
    agent.save(tmp_path / "lin.safetensors")
    loaded = LinUCB.load(tmp_path / "lin.safetensors")
    context = env.draw_context()
    assert loaded.select(context) == agent.select(context)
    assert np.allclose(loaded.theta, agent.theta)

    def factory(context):
        return UCB1(2, seed=context)

    per_context = PerContext(factory)
    run_bandit(ContextualBandit([[0.1, 0.9], [0.7, 0.3]]), per_context, 200, seed=0)
    per_context.save(tmp_path / "per.safetensors")
    restored = PerContext.load(tmp_path / "per.safetensors", factory)
    for context in (0, 1):
        counts = per_context.agents[context].estimates.counts
        assert restored.agents[context].estimates.counts == counts
        assert restored.select(context) == per_context.select(context)
