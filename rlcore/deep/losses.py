"""The losses of deep Q-learning: the chapter's squared error (Definition 36) and Huber.

Both compare Q(s_i, a_i; theta) with the TD targets

    y_i = r_i + gamma (1 - terminated_i) max_a' Q(s'_i, a'; theta_target)

over a batch of n experiences, as the mean over the batch of each experience's loss; with
``weights`` (prioritized replay's importance-sampling weights w_i), the mean of
w_i * loss_i. Shapes: ``q_values``, ``targets`` and ``weights`` (n,); a 0-d result.

>>> import torch
>>> q, y = torch.tensor([1.0, 2.0]), torch.tensor([0.0, 4.0])
>>> squared_error(q, y).item()  # (1 + 4) / 2
2.5
>>> huber(q, y).item()  # (0.5 + 1.5) / 2
1.0
>>> squared_error(q, y, torch.tensor([1.0, 0.5])).item()  # (1 x 1 + 0.5 x 4) / 2
1.5
>>> huber(q, y, torch.tensor([1.0, 0.5])).item()  # (1 x 0.5 + 0.5 x 1.5) / 2
0.625
"""

from __future__ import annotations

from typing import Protocol

import torch

__all__ = ["LOSSES", "Loss", "huber", "mean_loss_and_gradient", "squared_error", "td_targets"]


class Loss(Protocol):
    """A loss of Q-values against targets, optionally weighted per experience."""

    def __call__(
        self, q_values: torch.Tensor, targets: torch.Tensor, weights: torch.Tensor | None = None
    ) -> torch.Tensor:
        """The (weighted) mean loss over the batch, 0-d."""
        ...


def squared_error(
    q_values: torch.Tensor, targets: torch.Tensor, weights: torch.Tensor | None = None
) -> torch.Tensor:
    """L(theta) = (1 / n) sum_i (y_i - Q(s_i, a_i; theta))^2, Definition 36 (no factor 1/2).

    With weights: (1 / n) sum_i w_i (y_i - Q(s_i, a_i; theta))^2.

    Reference: the chapter's Definition 36; Mnih et al. (2015), equation 2; Schaul et al.
    (2016), Algorithm 1, for the weights.
    """
    if weights is None:
        return torch.mean(torch.square(targets - q_values))
    return torch.mean(weights * torch.square(targets - q_values))


def huber(
    q_values: torch.Tensor, targets: torch.Tensor, weights: torch.Tensor | None = None
) -> torch.Tensor:
    """(1 / n) sum_i h(y_i - Q_i), h(x) = x^2 / 2 for |x| <= 1, |x| - 1/2 beyond.

    With weights: (1 / n) sum_i w_i h(y_i - Q_i). The error clipping of Mnih et al. (2015)
    (Methods) and SB3's DQN loss (smooth L1).
    """
    if weights is None:
        return torch.nn.functional.smooth_l1_loss(q_values, targets)
    elementwise = torch.nn.functional.smooth_l1_loss(q_values, targets, reduction="none")
    return torch.mean(weights * elementwise)


def td_targets(
    rewards: torch.Tensor, terminated: torch.Tensor, next_values: torch.Tensor, gamma: float
) -> torch.Tensor:
    """Y = r + gamma (1 - terminated) V(s'): no bootstrap past a terminal state, (n,)."""
    return rewards + gamma * (1.0 - terminated) * next_values


def mean_loss_and_gradient(
    name: str, q_values: torch.Tensor, targets: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each row's unweighted mean loss and its gradient d loss / d Q, as autograd computes it.

    Rows are K independent batches (K, n): the loss of row k is ``LOSSES[name]`` of that row,
    and the gradient's floats are those autograd's backward pass gives the single learner:
    d mean = 1/n; squared error: d/dQ = -(1/n)(2 (y - Q)) (pow's backward, then sub's);
    Huber: aten's smooth_l1_loss_backward. Returns losses (K,) and gradients (K, n).

    >>> loss, grad = mean_loss_and_gradient("squared", torch.tensor([[1.0, 2.0]]),
    ...                                     torch.tensor([[0.0, 4.0]]))
    >>> loss.tolist(), grad.tolist()  # (1 + 4) / 2; -(1/2)(2(0 - 1)), -(1/2)(2(4 - 2))
    ([2.5], [[1.0, -2.0]])
    """
    scale = torch.ones_like(q_values).div_(q_values.shape[1])  # mean's backward
    if name == "squared":
        error = targets - q_values
        return torch.square(error).mean(dim=1), (scale * (2.0 * error)).neg_()
    if name != "huber":
        raise ValueError(f"loss must be one of {sorted(LOSSES)}; got {name!r}")
    losses = torch.nn.functional.smooth_l1_loss(q_values, targets, reduction="none")
    gradient = torch.ops.aten.smooth_l1_loss_backward(scale, q_values, targets, 0, 1.0)
    return losses.mean(dim=1), gradient


#: loss name -> function: the one table of losses.
LOSSES: dict[str, Loss] = {
    "squared": squared_error,
    "huber": huber,
}
