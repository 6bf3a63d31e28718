import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from rlcore.deep.cem import cem_argmax  # noqa: E402
from rlcore.deep.networks import (  # noqa: E402
    ARCHITECTURES,
    MAX_PER_STATE_STATES,
    build_q_network,
)

S, A = 3, 2
OBS, ACT = gym.spaces.Discrete(S), gym.spaces.Discrete(A)


def relu(x):
    return np.maximum(x, 0.0)


def numpy_of(tensor):
    return tensor.detach().numpy().astype(np.float64)


def reference_table(architecture, net):
    """Q(s, a) for every pair, written out by hand from the weights."""
    eye_s, eye_a = np.eye(S), np.eye(A)
    table = np.zeros((S, A))
    for s in range(S):
        for a in range(A):
            if architecture == "shared":
                w1, b1 = numpy_of(net.body[0].weight), numpy_of(net.body[0].bias)
                w2, b2 = numpy_of(net.body[2].weight), numpy_of(net.body[2].bias)
                table[s, a] = (w2 @ relu(w1 @ eye_s[s] + b1) + b2)[a]
            elif architecture == "per_action":  # network a sees the state
                w0, b0 = numpy_of(net.members.weights[0][a]), numpy_of(net.members.biases[0][a, 0])
                w1, b1 = numpy_of(net.members.weights[1][a]), numpy_of(net.members.biases[1][a, 0])
                table[s, a] = (relu(eye_s[s] @ w0 + b0) @ w1 + b1)[0]
            elif architecture == "per_state":  # network s sees the action
                w0, b0 = numpy_of(net.members.weights[0][s]), numpy_of(net.members.biases[0][s, 0])
                w1, b1 = numpy_of(net.members.weights[1][s]), numpy_of(net.members.biases[1][s, 0])
                table[s, a] = (relu(eye_a[a] @ w0 + b0) @ w1 + b1)[0]
            else:  # state_action: one network on [s, a]
                w1, b1 = numpy_of(net.body[0].weight), numpy_of(net.body[0].bias)
                w2, b2 = numpy_of(net.body[2].weight), numpy_of(net.body[2].bias)
                x = np.concatenate([eye_s[s], eye_a[a]])
                table[s, a] = (w2 @ relu(w1 @ x + b1) + b2)[0]
    return table


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_forward_and_arg_max_match_a_hand_written_reference(architecture):
    net = build_q_network(architecture, OBS, ACT, net_arch=[4], seed=3)
    expected = reference_table(architecture, net)
    states = torch.arange(S)
    with torch.no_grad():
        got = net(states).numpy()
        actions, values = net.greedy(states)
        evaluated = net.evaluate(states, torch.tensor([1, 0, 1])).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(actions.numpy(), expected.argmax(axis=1))
    np.testing.assert_allclose(values.numpy(), expected.max(axis=1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(evaluated, expected[[0, 1, 2], [1, 0, 1]], rtol=1e-5, atol=1e-6)


def test_per_action_networks_are_independent():
    net = build_q_network("per_action", OBS, ACT, net_arch=[4], seed=0)
    net(torch.tensor([1]))[0, 0].backward()
    for weight in net.members.weights:
        assert weight.grad[0].abs().sum() > 0
        assert torch.all(weight.grad[1] == 0)


def test_per_state_networks_are_independent():
    net = build_q_network("per_state", OBS, ACT, net_arch=[4], seed=0)
    net.evaluate(torch.tensor([2]), torch.tensor([1])).sum().backward()
    for weight in net.members.weights:
        assert torch.all(weight.grad[:2] == 0)
        assert weight.grad[2].abs().sum() > 0


def test_box_observations_are_used_as_they_are():
    space = gym.spaces.Box(-1.0, 1.0, shape=(3,))
    net = build_q_network("shared", space, ACT, net_arch=[5], seed=0)
    x = np.array([0.5, -0.25, 1.0], dtype=np.float32)
    with torch.no_grad():
        expected = net(torch.from_numpy(x)[None])[0].numpy()
    np.testing.assert_allclose(net.numpy_q_values(x), expected, rtol=1e-5, atol=1e-6)


def test_same_seed_same_weights_and_different_seeds_differ():
    first = build_q_network("shared", OBS, ACT, net_arch=[4], seed=1).state_dict()
    second = build_q_network("shared", OBS, ACT, net_arch=[4], seed=1).state_dict()
    third = build_q_network("shared", OBS, ACT, net_arch=[4], seed=2).state_dict()
    assert all(torch.equal(first[k], second[k]) for k in first)
    assert not all(torch.equal(first[k], third[k]) for k in first)


class Quadratic(torch.nn.Module):
    """Q(s, a) = -(a - 0.7)^2: the arg max over [-2, 2] is 0.7."""

    action_low = torch.tensor([-2.0])
    action_high = torch.tensor([2.0])

    def evaluate_many(self, observations, actions):
        return -((actions[..., 0] - 0.7) ** 2)


def test_cem_finds_the_maximum_of_a_known_function():
    actions, values = cem_argmax(
        Quadratic(), torch.zeros(4, 1), generator=torch.Generator().manual_seed(0)
    )
    np.testing.assert_allclose(actions.numpy().ravel(), 0.7, atol=0.05)
    assert torch.all(values <= 0)


@pytest.mark.parametrize("architecture", ["state_action", "per_state"])
def test_box_actions_run_through_cem(architecture):
    obs = (
        gym.spaces.Discrete(4)
        if architecture == "per_state"
        else gym.make("Pendulum-v1").observation_space
    )
    action_space = gym.make("Pendulum-v1").action_space
    net = build_q_network(architecture, obs, action_space, net_arch=[8], seed=0)
    observations = (
        torch.zeros(2, dtype=torch.long) if architecture == "per_state" else torch.zeros(2, 3)
    )
    with torch.no_grad():
        actions, values = net.greedy(observations)
        direct = net.evaluate(observations, actions)
    assert actions.shape == (2, 1)
    assert torch.all((actions >= -2.0) & (actions <= 2.0))
    torch.testing.assert_close(values, direct)


def test_per_state_on_cartpole_is_refused_naming_the_space():
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match=r"per_state.*Box\("):
        build_q_network("per_state", env.observation_space, env.action_space, net_arch=[4])


def test_per_state_on_a_large_state_space_is_refused():
    with pytest.raises(ValueError, match=f"Discrete\\({MAX_PER_STATE_STATES + 1}\\)"):
        build_q_network(
            "per_state", gym.spaces.Discrete(MAX_PER_STATE_STATES + 1), ACT, net_arch=[4]
        )


@pytest.mark.parametrize(
    ("observation_space", "action_space", "architecture", "pattern"),
    [
        (gym.spaces.MultiDiscrete([2, 3]), ACT, "shared", "MultiDiscrete"),
        (OBS, gym.spaces.MultiBinary(3), "shared", "MultiBinary"),
        (OBS, gym.spaces.Box(-1.0, 1.0, (1,)), "shared", r"'shared'.*Box"),
        (OBS, gym.spaces.Box(-np.inf, np.inf, (1,)), "state_action", "finite bounds"),
        (OBS, ACT, "dueling", "'dueling'"),
    ],
)
def test_unsupported_spaces_and_layouts_are_refused(
    observation_space, action_space, architecture, pattern
):
    with pytest.raises(ValueError, match=pattern):
        build_q_network(architecture, observation_space, action_space, net_arch=[4])


def test_bad_net_arch_is_refused():
    with pytest.raises(ValueError, match=r"\[0\]"):
        build_q_network("shared", OBS, ACT, net_arch=[0])
