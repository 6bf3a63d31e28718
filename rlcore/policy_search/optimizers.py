"""Gradient ascent steps on a flat parameter vector: plain (SGD) and Adam, in NumPy.

SGD: theta <- theta + alpha g. Adam (Kingma and Ba, 2015): m <- b1 m + (1 - b1) g,
v <- b2 v + (1 - b2) g^2, theta <- theta + alpha m_hat / (sqrt(v_hat) + eps) with the bias
corrections m_hat = m / (1 - b1^t), v_hat = v / (1 - b2^t). Shapes: theta, g, m, v (P,).

>>> adam = Adam(2, learning_rate=0.1)
>>> adam.step(np.zeros(2), np.array([1.0, -4.0])).round(6).tolist()  # first step: alpha * sign
[0.1, -0.1]
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["OPTIMIZERS", "SGD", "Adam"]


class SGD:
    """theta <- theta + learning_rate * gradient (ascent)."""

    def __init__(self, num_parameters: int, *, learning_rate: float) -> None:
        self.learning_rate = float(learning_rate)

    def step(self, theta: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """The ascended theta, shape (P,)."""
        return theta + self.learning_rate * gradient

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(arrays, JSON) to save."""
        return {}, {}

    def restore(self, arrays: dict[str, np.ndarray], state: dict[str, Any]) -> None:
        """Nothing to restore."""


class Adam:
    """Adam's ascent step with beta1 0.9, beta2 0.999 and eps 1e-8 (Kingma and Ba, 2015)."""

    def __init__(
        self,
        num_parameters: int,
        *,
        learning_rate: float,
        beta1: float = 0.9,
        beta2: float = 0.999,
        eps: float = 1e-8,
    ) -> None:
        self.learning_rate, self.beta1, self.beta2, self.eps = learning_rate, beta1, beta2, eps
        self.first = np.zeros(num_parameters)
        self.second = np.zeros(num_parameters)
        self.steps = 0

    def step(self, theta: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """The ascended theta, shape (P,)."""
        self.steps += 1
        self.first = self.beta1 * self.first + (1.0 - self.beta1) * gradient
        self.second = self.beta2 * self.second + (1.0 - self.beta2) * gradient**2
        first = self.first / (1.0 - self.beta1**self.steps)
        second = self.second / (1.0 - self.beta2**self.steps)
        return theta + self.learning_rate * first / (np.sqrt(second) + self.eps)

    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """(arrays, JSON) to save."""
        return {"first": self.first, "second": self.second}, {"steps": self.steps}

    def restore(self, arrays: dict[str, np.ndarray], state: dict[str, Any]) -> None:
        """Put back what :meth:`state` gave."""
        self.first, self.second = arrays["first"].copy(), arrays["second"].copy()
        self.steps = int(state["steps"])


OPTIMIZERS: dict[str, type[SGD] | type[Adam]] = {"sgd": SGD, "adam": Adam}
"""Optimizer name -> class."""
