"""The tabular update rules as small pure functions over a Q-table, with hand-worked tests.

Each function applies one update in place to ``q_values`` (shape (S, A)) and returns the
TD error ``td_target - Q(s, a)`` measured before the update. The per-step discount is
``gamma * (1 - terminated)``, so one formula covers terminal steps (no bootstrap through
termination) and truncated ones (which bootstrap: pass ``terminated=False``).

All three write Q(s, a) <- (1 - alpha) Q(s, a) + alpha * td_target literally, in that
order of floating-point operations, so that alpha = 1 gives exactly the target (the
chapter's hallway numbers), and so that the batched mode reproduces them bit for bit.

>>> import numpy as np
>>> q = np.zeros((2, 2)); q[1] = [3.0, 5.0]
>>> q_learning_update(q, 0, 1, 1.0, 1, False, 0.5, 0.9)  # target 1 + 0.9 * 5 = 5.5
5.5
>>> float(q[0, 1])
2.75
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "expected_sarsa_update",
    "expected_value",
    "q_learning_update",
    "sarsa_update",
    "td_update",
]


def expected_value(values: Sequence[float], probabilities: Sequence[float]) -> float:
    """sum_a p(a) v(a), accumulated left to right (the order the batched mode uses too)."""
    total = 0.0
    for probability, value in zip(probabilities, values, strict=True):
        total += float(probability) * float(value)
    return total


def td_update(
    q_values: np.ndarray,
    state: int,
    action: int,
    reward: float,
    next_value: float,
    terminated: bool,
    learning_rate: float,
    gamma: float,
) -> float:
    """Q(s, a) <- (1 - alpha) Q(s, a) + alpha (r + gamma (1 - terminated) next_value).

    ``next_value`` is the bootstrap value of s' (max, sampled or expected); returns the
    TD error r + gamma (1 - terminated) next_value - Q(s, a) before the update.
    """
    discount = gamma * (1.0 - float(terminated))
    td_target = float(reward) + discount * float(next_value)
    old = float(q_values[state, action])
    q_values[state, action] = (1.0 - learning_rate) * old + learning_rate * td_target
    return td_target - old


def q_learning_update(
    q_values: np.ndarray,
    state: int,
    action: int,
    reward: float,
    next_state: int,
    terminated: bool,
    learning_rate: float,
    gamma: float,
) -> float:
    """Q-learning (Watkins, 1989): target r + gamma max_a' Q(s', a'); returns the TD error."""
    next_value = max(q_values[next_state].tolist())
    return td_update(q_values, state, action, reward, next_value, terminated, learning_rate, gamma)


def sarsa_update(
    q_values: np.ndarray,
    state: int,
    action: int,
    reward: float,
    next_state: int,
    next_action: int,
    terminated: bool,
    learning_rate: float,
    gamma: float,
) -> float:
    """SARSA (Rummery and Niranjan, 1994): target r + gamma Q(s', a'), a' the next action taken."""
    next_value = float(q_values[next_state, next_action])
    return td_update(q_values, state, action, reward, next_value, terminated, learning_rate, gamma)


def expected_sarsa_update(
    q_values: np.ndarray,
    state: int,
    action: int,
    reward: float,
    next_state: int,
    next_probabilities: np.ndarray,
    terminated: bool,
    learning_rate: float,
    gamma: float,
) -> float:
    """Expected SARSA (van Seijen et al., 2009): target r + gamma sum_a' pi(a'|s') Q(s', a')."""
    next_value = expected_value(q_values[next_state].tolist(), list(next_probabilities))
    return td_update(q_values, state, action, reward, next_value, terminated, learning_rate, gamma)
