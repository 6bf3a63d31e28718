import numpy as np

from rlcore.envs import TabularEnv
from rlcore.mdp import TabularMDP


def bandit_env(rewards):
    """A one-step bandit as a TabularEnv: state 0, then the terminal state 1."""
    rewards = np.asarray(rewards, dtype=np.float64)
    num_actions = rewards.size
    transitions = np.zeros((2, num_actions, 2))
    transitions[:, :, 1] = 1.0
    table = np.zeros((2, num_actions))
    table[0] = rewards
    terminal = np.array([False, True])
    return TabularEnv(TabularMDP(transitions, table, 1.0, terminal=terminal, initial=0))

def greedy_return(learner, env, episodes=10, seed=10_000):
    """Mean undiscounted return of ``learner.predict`` over seeded episodes."""
    totals = []
    for index in range(episodes):
        observation, _ = env.reset(seed=seed + index)
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(learner.predict(observation))
            total += float(reward)
            done = terminated or truncated
        totals.append(total)
    return float(np.mean(totals))

def solve_cartpole(learner, budget=100_000, every=5_000):
    """Steps at which a 10-episode greedy evaluation every ``every`` steps first reaches 475."""
    import gymnasium as gym

    evaluation_env, state = gym.make("CartPole-v1"), {"next": every, "solved": None}

    def callback(current):
        if current.num_timesteps >= state["next"]:
            state["next"] += every
            if greedy_return(current, evaluation_env) >= 475:
                state["solved"] = current.num_timesteps
                return False
        return None

    learner.learn(budget, callback=callback)
    return state["solved"]
