"""Q-networks in the chapter's three layouts (Concept 37) and the shared-trunk network.

Every network maps a batch of raw observations to Q-values. Discrete observations (state
indices) are one-hot encoded inside the network; Box observations are flattened and used
as they are. Shapes: B = batch, D = encoded observation size, A = number of actions (for a
Discrete action space), K = action dimension (for a Box action space).

- ``"shared"``: one MLP, state in, A values out: Q(s, .) = f(s).
- ``"per_action"``: one MLP per action, state in, one value out: Q(s, a) = f_a(s).
- ``"per_state"``: one MLP per state of a small Discrete state space, action in, value out:
  Q(s, a) = f_s(a).
- ``"state_action"``: one MLP on the concatenated state and action: Q(s, a) = f([s, a]).

The arg max over actions is exact for Discrete action spaces (every action is evaluated)
and found by the cross-entropy method for Box action spaces (``per_state`` and
``state_action`` only). Reference: the chapter's Concept 37; Mnih et al. (2015) for the
shared layout; Rubinstein (1999) for the cross-entropy method.

>>> import gymnasium as gym, torch
>>> net = build_q_network("per_action", gym.spaces.Discrete(3), gym.spaces.Discrete(2),
...                       net_arch=[8], seed=0)
>>> net(torch.tensor([0, 2])).shape
torch.Size([2, 2])
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from rlcore.deep.config import ARCHITECTURES
from rlcore.validation import check_choice, check_sizes

__all__ = [
    "ARCHITECTURES",
    "MAX_PER_STATE_STATES",
    "EnsembleMLP",
    "PerActionQNetwork",
    "PerStateQNetwork",
    "QNetwork",
    "SharedQNetwork",
    "StateActionQNetwork",
    "build_mlp",
    "build_q_network",
    "check_spaces",
    "mlp_parameter_count",
    "parameter_count",
]

#: Largest Discrete state space the per_state layout accepts (one network per state).
MAX_PER_STATE_STATES = 256


def check_spaces(architecture: str, observation_space: Any, action_space: Any) -> None:
    """Raise a ValueError naming the bad space (or architecture) if the pair is unsupported."""
    check_choice(architecture, "architecture", ARCHITECTURES)
    if not isinstance(observation_space, (gym.spaces.Discrete, gym.spaces.Box)):
        raise ValueError(
            f"unsupported observation space {observation_space}: rlcore.deep needs Discrete or Box"
        )
    if not isinstance(action_space, (gym.spaces.Discrete, gym.spaces.Box)):
        raise ValueError(f"unsupported action space {action_space}: needs Discrete or Box")
    if isinstance(action_space, gym.spaces.Box):
        if architecture not in ("state_action", "per_state"):
            raise ValueError(
                f"architecture {architecture!r} needs a Discrete action space; got {action_space}. "
                "Use architecture='state_action' for Box actions."
            )
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ValueError(f"a Box action space needs finite bounds; got {action_space}")
    if architecture == "per_state":
        small = (
            isinstance(observation_space, gym.spaces.Discrete)
            and int(observation_space.n) <= MAX_PER_STATE_STATES
        )
        if not small:
            raise ValueError(
                "architecture 'per_state' needs a Discrete observation space of at most "
                f"{MAX_PER_STATE_STATES} states (one network per state); got {observation_space}"
            )


def _uniform_(tensor: torch.Tensor, fan_in: int, generator: torch.Generator) -> None:
    """PyTorch's default Linear initialisation, U(-1/sqrt(fan_in), 1/sqrt(fan_in)), seeded."""
    bound = 1.0 / math.sqrt(fan_in)
    with torch.no_grad():
        tensor.uniform_(-bound, bound, generator=generator)


def build_mlp(sizes: Sequence[int], generator: torch.Generator) -> nn.Sequential:
    """Linear layers of ``sizes`` with ReLU between them, initialised from ``generator``."""
    layers: list[nn.Module] = []
    for index, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        linear = nn.utils.skip_init(nn.Linear, fan_in, fan_out)
        _uniform_(linear.weight, fan_in, generator)
        _uniform_(linear.bias, fan_in, generator)
        layers.append(linear)
        if index < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class EnsembleMLP(nn.Module):
    """``count`` independent MLPs of the same shape, evaluated together with batched products.

    Member k has its own weights ``weights[i][k]`` (in, out) and biases; it is exactly the
    MLP x -> W_L^T relu(... relu(W_1^T x + b_1) ...) + b_L. Shapes: ``forward(x)`` takes x of
    (count, B, in) and gives (count, B, out); ``forward_members(x, members)`` takes x of
    (B, N, in) and member indices (B,) and gives (B, N, out).
    """

    def __init__(self, count: int, sizes: Sequence[int], generator: torch.Generator) -> None:
        super().__init__()
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            weight = torch.empty(count, fan_in, fan_out)
            bias = torch.empty(count, 1, fan_out)
            _uniform_(weight, fan_in, generator)
            _uniform_(bias, fan_in, generator)
            self.weights.append(nn.Parameter(weight))
            self.biases.append(nn.Parameter(bias))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """All members on their own inputs: (count, B, in) -> (count, B, out)."""
        last = len(self.weights) - 1
        for index, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(bias, x, weight)
            if index < last:
                x = torch.relu(x)
        return x

    def forward_members(self, x: torch.Tensor, members: torch.Tensor) -> torch.Tensor:
        """Sample i through member ``members[i]``: x (B, N, in) -> (B, N, out)."""
        last = len(self.weights) - 1
        for index, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(bias[members], x, weight[members])
            if index < last:
                x = torch.relu(x)
        return x


class QNetwork(nn.Module):
    """The interface every layout offers; subclasses give ``forward`` or ``evaluate``.

    ``forward(observations)`` -> (B, A) for Discrete actions; ``evaluate(observations,
    actions)`` -> (B,) = Q(s_i, a_i); ``greedy(observations)`` -> (arg max actions, max
    values). Observations are raw: (B,) integer indices for a Discrete space, (B, *shape)
    floats for a Box.
    """

    def __init__(self, observation_space: Any, action_space: Any) -> None:
        super().__init__()
        self.observation_space = observation_space
        self.action_space = action_space
        self.discrete_observations = isinstance(observation_space, gym.spaces.Discrete)
        self.discrete_actions = isinstance(action_space, gym.spaces.Discrete)
        if self.discrete_observations:
            self.observation_size = int(observation_space.n)
            self.observation_start = int(observation_space.start)
        else:
            self.observation_size = int(np.prod(observation_space.shape))
            self.observation_start = 0
        if self.discrete_actions:
            self.num_actions = int(action_space.n)
            self.action_size = self.num_actions
        else:
            self.num_actions = 0
            self.action_size = int(np.prod(action_space.shape))
            self.register_buffer(
                "action_low",
                torch.as_tensor(action_space.low, dtype=torch.float32).reshape(-1),
                persistent=False,
            )
            self.register_buffer(
                "action_high",
                torch.as_tensor(action_space.high, dtype=torch.float32).reshape(-1),
                persistent=False,
            )
        self.cem_generator: torch.Generator | None = None

    def encode(self, observations: torch.Tensor) -> torch.Tensor:
        """Raw observations -> (B, D) floats: one-hot for Discrete, flattened for Box."""
        if self.discrete_observations:
            indices = observations.reshape(-1).long() - self.observation_start
            return nn.functional.one_hot(indices, self.observation_size).to(torch.float32)
        return observations.reshape(observations.shape[0], -1).to(torch.float32)

    def encode_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """Actions -> (B, action_size): one-hot for Discrete, flattened floats for Box."""
        if self.discrete_actions:
            return nn.functional.one_hot(actions.reshape(-1).long(), self.num_actions).float()
        return actions.reshape(actions.shape[0], -1).to(torch.float32)

    def evaluate(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s_i, a_i) for each sample: (B,)."""
        values = self(observations)
        return values.gather(1, actions.reshape(-1, 1).long()).squeeze(1)

    def greedy(self, observations: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(arg max_a Q(s, a), max_a Q(s, a)): actions (B,) or (B, K), values (B,)."""
        if self.discrete_actions:
            values, actions = self(observations).max(dim=1)
            return actions, values
        from rlcore.deep.cem import cem_argmax

        return cem_argmax(self, observations, generator=self.cem_generator)


class SharedQNetwork(QNetwork):
    """One MLP with A outputs: Q(s, .) = f(s), (B, D) -> (B, A); the DQN of Mnih et al."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        net_arch: Sequence[int],
        generator: torch.Generator,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.body = build_mlp([self.observation_size, *net_arch, self.num_actions], generator)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Q(s, .) for every action: (B, A)."""
        return self.body(self.encode(observations))

    def numpy_q_values(self, observation: np.ndarray) -> np.ndarray:
        """Q(s, .) of one Box observation in NumPy (A,), through views of the live weights.

        The same arithmetic as ``forward`` (float32), without torch's per-call overhead; used
        by the acting loop. The views share memory with the parameters, so they never go stale.
        """
        if not hasattr(self, "_numpy_layers"):
            self._numpy_layers = [
                (layer.weight.detach().numpy(), layer.bias.detach().numpy())
                for layer in self.body
                if isinstance(layer, nn.Linear)
            ]
        x = np.asarray(observation, dtype=np.float32).reshape(-1)
        last = len(self._numpy_layers) - 1
        for index, (weight, bias) in enumerate(self._numpy_layers):
            x = weight @ x + bias
            if index < last:
                x = np.maximum(x, 0.0)
        return x


class PerActionQNetwork(QNetwork):
    """One MLP per action, state in, one value out: Q(s, a) = f_a(s); (B, D) -> (B, A)."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        net_arch: Sequence[int],
        generator: torch.Generator,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.members = EnsembleMLP(
            self.num_actions, [self.observation_size, *net_arch, 1], generator
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Q(s, .) for every action: (B, A), member a giving column a."""
        x = self.encode(observations)
        out = self.members(x.unsqueeze(0).expand(self.num_actions, -1, -1))  # (A, B, 1)
        return out.squeeze(2).transpose(0, 1)


class PerStateQNetwork(QNetwork):
    """One MLP per state, action in, value out: Q(s, a) = f_s(a); needs a small Discrete S."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        net_arch: Sequence[int],
        generator: torch.Generator,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.members = EnsembleMLP(
            self.observation_size, [self.action_size, *net_arch, 1], generator
        )

    def _states(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.reshape(-1).long() - self.observation_start

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Q(s, .) for every action (Discrete actions): network f_s on each one-hot action."""
        states = self._states(observations)
        actions = torch.eye(self.num_actions).expand(states.shape[0], -1, -1)  # (B, A, A)
        return self.members.forward_members(actions, states).squeeze(2)

    def evaluate(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s_i, a_i) = f_{s_i}(a_i): (B,)."""
        states = self._states(observations)
        encoded = self.encode_actions(actions).unsqueeze(1)  # (B, 1, K)
        return self.members.forward_members(encoded, states).reshape(-1)

    def evaluate_many(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s_i, a_ij) for N candidate Box actions per sample: actions (B, N, K) -> (B, N)."""
        return self.members.forward_members(actions, self._states(observations)).squeeze(2)


class StateActionQNetwork(QNetwork):
    """One MLP on the concatenated encoded state and action: Q(s, a) = f([s, a]) -> (B,)."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        net_arch: Sequence[int],
        generator: torch.Generator,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.body = build_mlp([self.observation_size + self.action_size, *net_arch, 1], generator)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Q(s, .) by enumerating every Discrete action: (B, A)."""
        states = self.encode(observations)
        batch, num_actions = states.shape[0], self.num_actions
        actions = torch.eye(num_actions).repeat(batch, 1)  # (B * A, A)
        inputs = torch.cat([states.repeat_interleave(num_actions, dim=0), actions], dim=1)
        return self.body(inputs).reshape(batch, num_actions)

    def evaluate(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s_i, a_i) = f([s_i, a_i]): (B,)."""
        inputs = torch.cat([self.encode(observations), self.encode_actions(actions)], dim=1)
        return self.body(inputs).reshape(-1)

    def evaluate_many(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q(s_i, a_ij) for N candidate Box actions per sample: actions (B, N, K) -> (B, N)."""
        batch, count = actions.shape[0], actions.shape[1]
        states = self.encode(observations).unsqueeze(1).expand(-1, count, -1)
        return self.body(torch.cat([states, actions], dim=2)).reshape(batch, count)


#: architecture name -> network class: the one table of layouts (names: config.ARCHITECTURES).
NETWORKS: dict[str, Callable[..., QNetwork]] = {
    "shared": SharedQNetwork,
    "per_action": PerActionQNetwork,
    "per_state": PerStateQNetwork,
    "state_action": StateActionQNetwork,
}
if tuple(NETWORKS) != ARCHITECTURES:  # pragma: no cover - a table edited in one place only
    raise ImportError("rlcore.deep.config.ARCHITECTURES and NETWORKS disagree")


def mlp_parameter_count(sizes: Sequence[int]) -> int:
    """The number of weights of :func:`build_mlp` of ``sizes``, computed, not built."""
    return sum(fan_in * fan_out + fan_out for fan_in, fan_out in itertools.pairwise(sizes))


def parameter_count(
    architecture: str, observation_space: Any, action_space: Any, net_arch: Sequence[int]
) -> int:
    """The number of weights :func:`build_q_network` would allocate, computed, not built.

    Loading a file checks it against the weights the file holds before building anything, so
    a file can never make rlcore allocate a network larger than the file itself.
    """
    discrete = isinstance(observation_space, gym.spaces.Discrete)
    observation_size = (
        int(observation_space.n) if discrete else int(np.prod(observation_space.shape))
    )
    if isinstance(action_space, gym.spaces.Discrete):
        num_actions = action_size = int(action_space.n)
    else:
        num_actions, action_size = 0, int(np.prod(action_space.shape))
    hidden = [int(size) for size in net_arch]
    layouts = {
        "shared": (1, [observation_size, *hidden, num_actions]),
        "per_action": (num_actions, [observation_size, *hidden, 1]),
        "per_state": (observation_size, [action_size, *hidden, 1]),
        "state_action": (1, [observation_size + action_size, *hidden, 1]),
    }
    count, sizes = layouts[architecture]
    return count * mlp_parameter_count(sizes)


def build_q_network(
    architecture: str,
    observation_space: Any,
    action_space: Any,
    *,
    net_arch: Sequence[int],
    seed: int = 0,
) -> QNetwork:
    """A Q-network of ``architecture`` for the spaces, initialised from ``seed``; or raise.

    ``net_arch``: the hidden layer sizes of each MLP (DQN passes ``DQNConfig.net_arch``).
    """
    check_spaces(architecture, observation_space, action_space)
    sizes = list(check_sizes(net_arch, "net_arch"))
    generator = torch.Generator().manual_seed(int(seed))
    network = NETWORKS[architecture](observation_space, action_space, sizes, generator)
    if not network.discrete_actions:
        network.cem_generator = torch.Generator().manual_seed(int(seed) + 1)
    return network
