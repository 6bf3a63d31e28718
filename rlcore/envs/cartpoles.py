"""K CartPole envs stepped as one NumPy computation, each exactly as its own ``step`` steps it.

The batched learners (:class:`rlcore.deep.BatchedDQN`, :class:`rlcore.policy_search.
BatchedReinforce`) run K seeds, each with its own ``gym.make("CartPole-v1")``. Stepping K
envs one by one costs K Python calls through Gymnasium's wrappers per step; :class:`CartPoles`
steps the K cart-poles as arrays (Gymnasium's own physics, line for line, on (K,) arrays), and
gives, env by env, the floats ``env.step`` gives (NumPy's float64 arithmetic, cos and sin are
elementwise, so a row of the arrays is the scalar computation; tests/envs/test_cartpoles.py
checks it step for step). Gymnasium's ``CartPoleVectorEnv`` is not used: it draws every
sub-env's resets from one generator, so a seed's episodes would depend on its batch-mates.

Resets stay the envs' own (``env.reset()``, drawing from each env's own generator); call
:meth:`CartPoles.started` after resetting env k. Each env's ``state``, its
``steps_beyond_terminated`` and its TimeLimit's count are written back at the end of an
episode and by :meth:`CartPoles.write_back`, so an env is left as ``env.step`` leaves it.

Only the chain ``gym.make("CartPole-v1")`` builds (TimeLimit, OrderEnforcing,
PassiveEnvChecker around CartPoleEnv, Euler integration, the usual reward, no rendering) is
taken; :func:`cartpoles_refusal` says why another env is not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium.envs.classic_control import CartPoleEnv
from gymnasium.vector import AutoresetMode

__all__ = ["CartPoles", "cartpoles_refusal", "vector_cartpoles"]

_TRANSPARENT = (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)
#: TimeLimit keeps its count in this attribute and offers no public way to set it, which
#: leaving the env as ``env.step`` would leave it must do (rlcore.tabular.simulator does the
#: same for the toy-text envs).
_LIMIT_COUNT, _LIMIT_MAX = "_elapsed_steps", "_max_episode_steps"


def _layers(env: Any) -> tuple[gym.wrappers.TimeLimit | None, Any, str | None]:
    """(the TimeLimit or None, the innermost env, why the chain is not taken or None)."""
    limit = None
    layer = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, gym.wrappers.TimeLimit) and limit is None:
            limit = layer
        elif not isinstance(layer, _TRANSPARENT):
            return None, None, f"wrapper {type(layer).__name__}"
        layer = layer.env
    return limit, layer, None


def cartpoles_refusal(env: Any) -> str | None:
    """Why :class:`CartPoles` cannot step ``env`` (None: it can)."""
    _, inner, reason = _layers(env)
    if reason is not None:
        return reason
    if type(inner) is not CartPoleEnv:
        return f"{type(inner).__name__} is not CartPoleEnv"
    if inner.kinematics_integrator != "euler" or getattr(inner, "_sutton_barto_reward", False):
        return "a CartPoleEnv with non-default dynamics or reward"
    if inner.render_mode is not None:
        return f"render_mode={inner.render_mode!r}"
    return None


def vector_cartpoles(vector_envs: Sequence[Any]) -> CartPoles | None:
    """One :class:`CartPoles` over the sub-envs of all ``vector_envs``, in order, or None.

    Each must be a ``SyncVectorEnv`` in autoreset mode SAME_STEP whose sub-envs
    :class:`CartPoles` takes; an ended sub-env is then reset with its own ``reset()``, as
    ``SyncVectorEnv.step`` resets it (the caller's part, followed by :meth:`CartPoles.started`).
    """
    subenvs = []
    for env in vector_envs:
        if type(env) is not gym.vector.SyncVectorEnv:
            return None
        if AutoresetMode(env.metadata["autoreset_mode"]) != AutoresetMode.SAME_STEP:
            return None
        subenvs.extend(env.envs)
    if any(cartpoles_refusal(sub) is not None for sub in subenvs):
        return None
    return CartPoles(subenvs)


class CartPoles:
    """K CartPole envs stepped together; row k is env k's state (x, x_dot, theta, theta_dot).

    >>> envs = [gym.make("CartPole-v1") for _ in range(2)]
    >>> poles = CartPoles(envs)
    >>> for k, env in enumerate(envs):
    ...     _ = env.reset(seed=k)
    ...     poles.started(k)
    >>> observations, rewards, terminated, truncated = poles.step(np.array([0, 1]))
    >>> observations.shape, rewards.tolist(), terminated.tolist()
    ((2, 4), [1.0, 1.0], [False, False])
    """

    def __init__(self, envs: Sequence[gym.Env[Any, Any]]) -> None:
        self.envs = list(envs)
        self.limits: list[Any] = []
        self.inner: list[CartPoleEnv] = []
        for index, env in enumerate(self.envs):
            reason = cartpoles_refusal(env)
            if reason is not None:
                raise ValueError(f"CartPoles cannot step env {index}: {reason}")
            limit, inner, _ = _layers(env)
            self.limits.append(limit)
            self.inner.append(inner)
        count = len(self.envs)
        self.state = np.zeros((4, count))
        self.elapsed = np.zeros(count, dtype=np.int64)
        self.max_steps = np.array(
            [np.iinfo(np.int64).max if limit is None else getattr(limit, _LIMIT_MAX)
             for limit in self.limits], dtype=np.int64,
        )  # fmt: skip
        first = self.inner[0]
        self._constants = np.array([first.force_mag, first.polemass_length, first.total_mass,
                                    first.gravity, first.length, first.masspole, first.tau,
                                    first.x_threshold, first.theta_threshold_radians])  # fmt: skip
        names = ("gravity", "masspole", "total_mass", "length", "polemass_length",
                 "force_mag", "tau", "theta_threshold_radians", "x_threshold")  # fmt: skip
        for index, inner in enumerate(self.inner):
            if any(getattr(inner, name) != getattr(first, name) for name in names):
                raise ValueError(f"env {index}'s CartPole constants differ from env 0's")

    def started(self, k: int) -> None:
        """Read env k's state: after its reset (through ``env.reset``), or mid-episode."""
        state = self.inner[k].state
        if state is None:
            raise ValueError(f"env {k} has not been reset")
        self.state[:, k] = state
        limit = self.limits[k]
        self.elapsed[k] = 0 if limit is None else getattr(limit, _LIMIT_COUNT)

    def step(
        self, actions: np.ndarray, rows: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step envs ``rows`` (all when None) with ``actions``, as each ``env.step`` would.

        Returns observations (n, 4) float32, rewards (n,), terminated (n,), truncated (n,).
        """
        indices = np.arange(len(self.envs)) if rows is None else np.asarray(rows, np.int64)
        observations = np.empty((indices.size, 4), dtype=np.float32)
        terminated = np.empty(indices.size, dtype=np.bool_)
        truncated = np.empty(indices.size, dtype=np.bool_)
        _step_kernel(self.state, self.elapsed, self.max_steps, self._constants,
                     indices, np.asarray(actions, np.int64), observations, terminated,
                     truncated)  # fmt: skip
        for k in indices[terminated | truncated]:
            self._write_back(int(k))
        return observations, np.ones(indices.size), terminated, truncated

    def _write_back(self, k: int) -> None:
        inner = self.inner[k]
        inner.state = self.state[:, k].copy()
        theta, x = self.state[2, k], self.state[0, k]
        if (abs(x) > inner.x_threshold or abs(theta) > inner.theta_threshold_radians) and (
            inner.steps_beyond_terminated is None
        ):
            inner.steps_beyond_terminated = 0  # type: ignore[assignment]
        limit = self.limits[k]
        if limit is not None:
            setattr(limit, _LIMIT_COUNT, int(self.elapsed[k]))

    def write_back(self) -> None:
        """Leave every env as its own ``step`` calls would have left it."""
        for k in range(len(self.envs)):
            if self.inner[k].state is not None:
                self._write_back(k)


@numba.njit(cache=True)
def _step_kernel(
    state: np.ndarray,
    elapsed: np.ndarray,
    max_steps: np.ndarray,
    constants: np.ndarray,
    rows: np.ndarray,
    actions: np.ndarray,
    observations: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> None:
    """CartPoleEnv.step's Euler physics (Gymnasium 1.x), operation for operation, per row.

    No operation is fused or reordered (Numba contracts nothing without fastmath), and
    math.cos and math.sin give NumPy's values (tests/envs/test_cartpoles.py compares).
    """
    force_mag, polemass_length, total_mass = constants[0], constants[1], constants[2]
    gravity, length, masspole, tau = constants[3], constants[4], constants[5], constants[6]
    x_threshold, theta_threshold = constants[7], constants[8]
    for j in range(rows.size):
        k = rows[j]
        x, x_dot, theta, theta_dot = state[0, k], state[1, k], state[2, k], state[3, k]
        force = force_mag if actions[j] == 1 else -force_mag
        costheta = math.cos(theta)
        sintheta = math.sin(theta)
        temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
        thetaacc = (gravity * sintheta - costheta * temp) / (
            length * (4.0 / 3.0 - masspole * (costheta * costheta) / total_mass)
        )
        xacc = temp - polemass_length * thetaacc * costheta / total_mass
        x = x + tau * x_dot
        x_dot = x_dot + tau * xacc
        theta = theta + tau * theta_dot
        theta_dot = theta_dot + tau * thetaacc
        state[0, k], state[1, k], state[2, k], state[3, k] = x, x_dot, theta, theta_dot
        observations[j, 0], observations[j, 1] = x, x_dot
        observations[j, 2], observations[j, 3] = theta, theta_dot
        terminated[j] = (
            x < -x_threshold or x > x_threshold or theta < -theta_threshold
            or theta > theta_threshold
        )  # fmt: skip
        elapsed[k] += 1
        truncated[j] = elapsed[k] >= max_steps[k]
