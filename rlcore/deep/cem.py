"""The cross-entropy method for arg max_a Q(s, a) over a Box action space.

Used by the ``per_state`` and ``state_action`` layouts (:mod:`rlcore.deep.networks`) for
Box actions. Shapes: observations (B, ...), actions (B, K), values (B,).
"""

from __future__ import annotations

import math
from typing import Any

import torch

__all__ = ["cem_argmax"]


def cem_argmax(
    network: Any,
    observations: torch.Tensor,
    *,
    generator: torch.Generator | None,
    samples: int = 64,
    elites: int = 6,
    iterations: int = 3,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Approximate arg max_a Q(s, a) over a Box by the cross-entropy method.

    Each of ``iterations`` rounds draws ``samples`` actions per state from a normal
    N(mean, std^2) clipped to the bounds (first round: centred, std = half the width),
    scores them with ``network.evaluate_many`` and refits mean and std to the ``elites``
    best. Returns the best action seen (B, K) and its value (B,). Reference: Rubinstein
    (1999); Kalashnikov et al. (2018), QT-Opt.
    """
    low, high = network.action_low, network.action_high
    batch = observations.shape[0]
    mean = ((low + high) / 2).expand(batch, -1)
    std = ((high - low) / 2).expand(batch, -1)
    best_actions = mean.clone()
    best_values = torch.full((batch,), -math.inf)
    for _ in range(iterations):
        noise = torch.randn(batch, samples, low.shape[0], generator=generator)
        candidates = torch.minimum(
            torch.maximum(mean.unsqueeze(1) + std.unsqueeze(1) * noise, low), high
        )
        values = network.evaluate_many(observations, candidates)  # (B, N)
        top_values, top = values.topk(elites, dim=1)
        chosen = candidates.gather(1, top.unsqueeze(2).expand(-1, -1, low.shape[0]))
        improved = top_values[:, 0] > best_values
        best_values = torch.where(improved, top_values[:, 0], best_values)
        best_actions = torch.where(improved.unsqueeze(1), chosen[:, 0], best_actions)
        mean, std = chosen.mean(dim=1), chosen.std(dim=1) + 1e-3
    return best_actions, best_values
