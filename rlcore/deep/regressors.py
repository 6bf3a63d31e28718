"""Regressors for fitted Q-learning: a torch MLP trained from scratch on every ``fit``.

Any object with ``fit(X, y)`` and ``predict(X) -> (N,)`` can stand in for
:class:`MLPRegressor` (for example scikit-learn's ``ExtraTreesRegressor``, the classic
choice of Ernst, Geurts and Wehenkel, 2005). Shapes: X (N, F) float, y (N,).

>>> import numpy as np
>>> X = np.eye(3, dtype=np.float32)
>>> model = MLPRegressor(hidden=(16,), min_steps=300, seed=0).fit(X, np.array([0.0, 5.0, 10.0]))
>>> bool(np.allclose(model.predict(X), [0.0, 5.0, 10.0], atol=0.5))
True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
import torch

from rlcore.deep.config import FittedQConfig
from rlcore.deep.losses import squared_error
from rlcore.deep.networks import build_mlp
from rlcore.validation import check_integer, check_number, check_seed, check_sizes

__all__ = ["MLPRegressor", "Regressor"]

#: The default MLP's settings are FittedQConfig's (its one declaration).
_DEFAULTS = FittedQConfig()


def _child_seed(seed: int, fit: int, purpose: int) -> int:
    """A 63-bit torch seed for (seed, fit index, purpose), independent across all three."""
    state = np.random.SeedSequence([seed, fit, purpose]).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


class Regressor(Protocol):
    """What fitted Q-learning needs of a regressor."""

    def fit(self, features: Any, targets: Any) -> Any:
        """Fit from scratch on (X, y)."""

    def predict(self, features: Any) -> Any:
        """Predictions (N,) for X (N, F)."""


class MLPRegressor:
    """An MLP fitted from scratch by Adam on the squared error, targets standardised.

    Each ``fit`` re-initialises the weights (from ``seed`` and the fit's index), then takes
    max(``min_steps``, ``epochs`` x ceil(N / ``batch_size``)) Adam steps on minibatches cut
    from fresh shuffles of the data. Targets are scaled to mean 0 and standard deviation 1
    while fitting (Q-values of 1000 train as well as Q-values of 1).

    The defaults are :class:`~rlcore.deep.config.FittedQConfig`'s ``net_arch``,
    ``learning_rate``, ``batch_size``, ``epochs`` and ``min_steps``.

    Args:
        hidden: hidden layer sizes.
        learning_rate: Adam's step size.
        batch_size: minibatch size.
        epochs: passes over the data per fit (at least ``min_steps`` steps are taken).
        min_steps: the least number of gradient steps per fit.
        seed: seed of the initialisations and shuffles.

    """

    def __init__(
        self,
        hidden: Sequence[int] = _DEFAULTS.net_arch,
        *,
        learning_rate: float = _DEFAULTS.learning_rate,
        batch_size: int = _DEFAULTS.batch_size,
        epochs: int = _DEFAULTS.epochs,
        min_steps: int = _DEFAULTS.min_steps,
        seed: int = 0,
    ) -> None:
        self.hidden = check_sizes(hidden, "hidden")
        self.learning_rate = check_number(learning_rate, "learning_rate", low=0.0, low_open=True)
        self.batch_size = check_integer(batch_size, "batch_size", minimum=1)
        self.epochs = check_integer(epochs, "epochs", minimum=1)
        self.min_steps = check_integer(min_steps, "min_steps", minimum=0)
        self.seed = check_seed(seed)
        self.fits = 0
        self.network: torch.nn.Sequential | None = None
        self.scale = (0.0, 1.0)

    def build(self, num_features: int) -> torch.nn.Sequential:
        """A fresh network for ``num_features`` inputs, initialised from (seed, fits)."""
        generator = torch.Generator().manual_seed(_child_seed(self.seed, self.fits, 0))
        return build_mlp([num_features, *self.hidden, 1], generator)

    def fit(self, features: Any, targets: Any) -> MLPRegressor:
        """Train a new network from scratch on (X, y), shuffled; replaces the old one."""
        x = torch.as_tensor(np.asarray(features, dtype=np.float32))
        y = torch.as_tensor(np.asarray(targets, dtype=np.float32)).reshape(-1)
        if x.shape[0] != y.shape[0] or x.shape[0] == 0:
            raise ValueError(
                f"fit needs as many targets as rows; got X {tuple(x.shape)}, y {tuple(y.shape)}"
            )
        mean, std = float(y.mean()), float(y.std()) if y.shape[0] > 1 else 1.0
        std = std if std > 1e-8 and math.isfinite(std) else 1.0
        network = self.build(x.shape[1])
        optimizer = torch.optim.Adam(network.parameters(), lr=self.learning_rate, fused=True)
        shuffle = torch.Generator().manual_seed(_child_seed(self.seed, self.fits, 1))
        scaled, count = (y - mean) / std, x.shape[0]
        batches = math.ceil(count / self.batch_size)
        steps, done = max(self.min_steps, self.epochs * batches), 0
        while done < steps:
            order = torch.randperm(count, generator=shuffle)
            for start in range(0, count, self.batch_size):
                rows = order[start : start + self.batch_size]
                loss = squared_error(network(x[rows]).reshape(-1), scaled[rows])
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                done += 1
                if done >= steps:
                    break
        self.network, self.scale, self.fits = network, (mean, std), self.fits + 1
        return self

    def predict(self, features: Any) -> np.ndarray:
        """Predictions (N,) of the last fit (zeros before the first)."""
        x = np.asarray(features, dtype=np.float32)
        if self.network is None:
            return np.zeros(x.shape[0])
        with torch.inference_mode():
            out = self.network(torch.as_tensor(x)).reshape(-1).numpy()
        return out.astype(np.float64) * self.scale[1] + self.scale[0]
