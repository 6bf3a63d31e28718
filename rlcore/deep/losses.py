"""The losses of deep Q-learning: the chapter's squared error (Definition 36) and Huber.

Both compare Q(s_i, a_i; theta) with the TD targets

    y_i = r_i + gamma (1 - terminated_i) max_a' Q(s'_i, a'; theta_target)

over a batch of n experiences. Shapes: ``q_values`` and ``targets`` (n,); a 0-d result.

>>> import torch
>>> squared_error(torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0])).item()  # (1 + 4) / 2
2.5
>>> huber(torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0])).item()  # (0.5 + 1.5) / 2
1.0
"""

from __future__ import annotations

from collections.abc import Callable

import torch

__all__ = ["LOSSES", "huber", "squared_error", "td_targets"]


def squared_error(q_values: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """L(theta) = (1 / n) sum_i (y_i - Q(s_i, a_i; theta))^2, Definition 36 (no factor 1/2).

    Reference: the chapter's Definition 36; Mnih et al. (2015), equation 2.
    """
    return torch.mean(torch.square(targets - q_values))


def huber(q_values: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """(1 / n) sum_i h(y_i - Q_i), h(x) = x^2 / 2 for |x| <= 1, |x| - 1/2 beyond.

    The error clipping of Mnih et al. (2015) (Methods) and SB3's DQN loss (smooth L1).
    """
    return torch.nn.functional.smooth_l1_loss(q_values, targets)


def td_targets(
    rewards: torch.Tensor, terminated: torch.Tensor, next_values: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Y = r + gamma (1 - terminated) V(s'): no bootstrap past a terminal state, (n,)."""
    return rewards + gamma * (1.0 - terminated) * next_values


#: loss name -> function: the one table of losses.
LOSSES: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "squared": squared_error,
    "huber": huber,
}
