"""What the compiled kernel steps in place of ``env.step``: an env's model, as arrays.

:func:`kernel_env` looks at a learner's env and returns a :class:`KernelEnv` when the kernel
can produce exactly what ``env.step`` and ``env.reset`` would (or a sentence saying why
not). That is the case for

- an rlcore :class:`~rlcore.envs.TabularEnv` (or a subclass keeping its ``step`` and
  ``reset``), read from ``env.mdp``: one uniform from the env's generator for a stochastic
  row (bisected in the row's cumulative probabilities, as ``TabularEnv.step`` does), none for
  a deterministic one, one for a reset;
- Gymnasium's ``FrozenLakeEnv``, ``CliffWalkingEnv`` and ``TaxiEnv`` (any map, slippery or
  not; not rendering to a window; Taxi without ``fickle_passenger``), read from
  ``unwrapped.P`` and ``initial_state_distrib``: ``categorical_sample`` draws one uniform for
  every step, deterministic rows too, and one for every reset;

under any of Gymnasium's ``OrderEnforcing`` and ``PassiveEnvChecker`` (which change nothing a
step returns) and at most one ``TimeLimit``: ``gymnasium.make``'s default chain. Any other
wrapper may change observations, rewards or resets, and sends ``learn`` through ``env.step``.

A :class:`KernelEnv` also reads and writes the env's state, so that after the kernel has
run the env stands where ``env.step`` would have left it: its state (``s`` for toy text,
with ``lastaction``), its step counts (the TabularEnv's and the TimeLimit's), whether the
TabularEnv's episode is over. The generator needs nothing: the kernel draws from it in place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.sparse as sp
from gymnasium.envs.toy_text import CliffWalkingEnv, FrozenLakeEnv, TaxiEnv

from rlcore.envs import TabularEnv

__all__ = ["STEP_COUNTERS", "EnvModel", "KernelEnv", "kernel_env", "tabular_model"]

#: Wrappers that change nothing ``step`` returns (the time limit is read separately).
_TRANSPARENT_WRAPPERS = (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)
_TOY_TEXT = (FrozenLakeEnv, CliffWalkingEnv, TaxiEnv)

#: The attributes in which Gymnasium's TimeLimit and rlcore's TabularEnv keep what a step
#: changes. Neither offers a public way to set them, which leaving the env as ``env.step``
#: would, or resuming in the middle of an episode, must do; these are the one place that
#: names them (the checkpoint reads :data:`STEP_COUNTERS` too).
_LIMIT_COUNT, _LIMIT_MAX = "_elapsed_steps", "_max_episode_steps"
_TABULAR_STATE, _TABULAR_COUNT, _TABULAR_DONE = "_state", "_elapsed", "_done"
#: Each kind of env layer and the attribute in which it counts the steps into its episode.
STEP_COUNTERS: tuple[tuple[type, str], ...] = (
    (gym.wrappers.TimeLimit, _LIMIT_COUNT),
    (TabularEnv, _TABULAR_COUNT),
)


@dataclass(frozen=True)
class EnvModel:
    """An env's dynamics as the kernel reads them: a CSR row of entries per (s, a).

    Row ``s * A + a`` is ``indptr[row] : indptr[row + 1]``; each entry has its cumulative
    probability within the row, next state, reward and whether it terminates.
    """

    indptr: np.ndarray
    """Row starts, (S * A + 1,) int64."""
    cumulative: np.ndarray
    """Cumulative probability of each entry within its row, (E,) float64."""
    next_states: np.ndarray
    """(E,) int64."""
    rewards: np.ndarray
    """(E,) float64."""
    terminated: np.ndarray
    """(E,) bool."""
    initial_cumulative: np.ndarray
    """Cumulative start distribution, (S,) float64."""
    toy_text: bool
    """Draw as ``categorical_sample`` does (every step) rather than as TabularEnv does."""
    state_type: type = int
    """The type of the next states in the env's table (toy text keeps it in ``s``)."""

    def arrays(self) -> tuple[Any, ...]:
        """The kernels' model arguments, in their order."""
        return (self.indptr, self.cumulative, self.next_states, self.rewards, self.terminated,
                self.initial_cumulative, self.toy_text)  # fmt: skip


def _row_cumulative(matrix: sp.csr_matrix) -> np.ndarray:
    """Cumulative probabilities within each CSR row, computed as TabularEnv computes them."""
    data = matrix.data.astype(np.float64)
    running = np.cumsum(data)
    starts = matrix.indptr[:-1]
    offsets = np.zeros(matrix.shape[0])
    nonempty = matrix.indptr[1:] > starts
    offsets[nonempty] = (running - data)[starts[nonempty]]
    return running - np.repeat(offsets, np.diff(matrix.indptr))


def tabular_model(mdp: Any) -> EnvModel:
    """The model of a TabularEnv over ``mdp``, as ``TabularEnv.step`` samples it."""
    matrix = sp.csr_matrix(mdp.transition_matrix)
    matrix.eliminate_zeros()
    rows = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr))
    states, actions = np.divmod(rows, mdp.num_actions)
    next_states = matrix.indices.astype(np.int64)
    if mdp.transition_rewards is None:
        rewards = mdp.rewards[states, actions]
    else:
        rewards = mdp.transition_rewards[states, actions, next_states]
    return EnvModel(
        indptr=matrix.indptr.astype(np.int64),
        cumulative=_row_cumulative(matrix),
        next_states=next_states,
        rewards=np.asarray(rewards, dtype=np.float64),
        terminated=np.asarray(mdp.terminal)[next_states].astype(np.bool_),
        initial_cumulative=np.cumsum(mdp.initial).astype(np.float64),
        toy_text=False,
    )


def _toy_text_model(unwrapped: Any) -> EnvModel:
    """The model of a toy-text env from ``P[s][a] = [(p, s', r, terminated), ...]``."""
    num_states, num_actions = int(unwrapped.observation_space.n), int(unwrapped.action_space.n)
    indptr: list[int] = [0]
    cumulative: list[float] = []
    next_states: list[int] = []
    rewards: list[float] = []
    terminated: list[bool] = []
    kinds: set[type] = set()
    for state in range(num_states):
        row = unwrapped.P[state]
        for action in range(num_actions):
            # categorical_sample's np.cumsum of the row: additions from the left, in order
            running = 0.0
            for probability, next_state, reward, done in row[action]:
                running += float(probability)
                cumulative.append(running)
                kinds.add(type(next_state))
                next_states.append(int(next_state))
                rewards.append(float(reward))
                terminated.append(bool(done))
            indptr.append(len(next_states))
    return EnvModel(
        indptr=np.asarray(indptr, dtype=np.int64),
        cumulative=np.asarray(cumulative, dtype=np.float64),
        next_states=np.asarray(next_states, dtype=np.int64),
        rewards=np.asarray(rewards, dtype=np.float64),
        terminated=np.asarray(terminated, dtype=np.bool_),
        initial_cumulative=np.cumsum(np.asarray(unwrapped.initial_state_distrib)).astype(
            np.float64
        ),
        toy_text=True,
        state_type=kinds.pop() if len(kinds) == 1 else int,
    )


class KernelEnv:
    """An env the kernel steps in place of ``env.step``: its model, its limits, its state."""

    def __init__(self, env: gym.Env[Any, Any], time_limit: Any, model: EnvModel) -> None:
        base: Any = env.unwrapped
        self.env, self.unwrapped = env, base
        self.time_limit = time_limit
        self.model = model
        self.toy_text = model.toy_text
        own = None if self.toy_text else base.max_episode_steps
        self.env_limit = 0 if own is None else int(own)
        """The TabularEnv's own ``max_episode_steps`` (0: none)."""
        self.wrapper_limit = 0 if time_limit is None else int(getattr(time_limit, _LIMIT_MAX))
        """The TimeLimit wrapper's ``max_episode_steps`` (0: none)."""

    @property
    def generator(self) -> np.random.Generator:
        """The env's generator, the one ``step`` and ``reset`` draw from."""
        generator: np.random.Generator = self.unwrapped.np_random
        return generator

    def state(self) -> int:
        """The env's current state."""
        return int(self.unwrapped.s if self.toy_text else self.unwrapped.state)

    def counts(self) -> tuple[int, int, bool]:
        """(TabularEnv's step count, TimeLimit's step count, TabularEnv's episode over)."""
        limit = 0
        if self.time_limit is not None:
            limit = getattr(self.time_limit, _LIMIT_COUNT) or 0
        if self.toy_text:
            return 0, int(limit), False
        unwrapped = self.unwrapped
        return int(getattr(unwrapped, _TABULAR_COUNT)), int(limit), bool(
            getattr(unwrapped, _TABULAR_DONE)
        )

    def leave(
        self, state: int, counts: tuple[int, int, bool], last_action: int, resets: int
    ) -> None:
        """Leave the env as ``env.step`` would: in ``state`` after ``last_action`` (-1: a reset).

        ``resets``: how many resets the kernel did since the last call (their side effects
        on a toy-text env: ``lastaction`` None, Taxi's orientation back to 0).
        """
        elapsed, limit_elapsed, done = counts
        if self.time_limit is not None:
            setattr(self.time_limit, _LIMIT_COUNT, limit_elapsed)
        unwrapped = self.unwrapped
        if not self.toy_text:
            setattr(unwrapped, _TABULAR_STATE, state)
            setattr(unwrapped, _TABULAR_COUNT, elapsed)
            setattr(unwrapped, _TABULAR_DONE, done)
            return
        # after a reset ``s`` is categorical_sample's NumPy integer, after a step P's entry
        unwrapped.s = np.intp(state) if last_action < 0 else self.model.state_type(state)
        unwrapped.lastaction = None if last_action < 0 else last_action
        if resets and isinstance(unwrapped, TaxiEnv):
            unwrapped.taxi_orientation = 0


def _layers(env: gym.Env[Any, Any]) -> tuple[Any, Any, str | None]:
    """(the innermost env, the TimeLimit or None, why the chain is not transparent or None)."""
    time_limit, current = None, env
    while isinstance(current, gym.Wrapper):
        if type(current) is gym.wrappers.TimeLimit and time_limit is None:
            time_limit = current
        elif type(current) not in _TRANSPARENT_WRAPPERS:
            return current, None, f"the env is wrapped in {type(current).__name__}"
        current = current.env
    return current, time_limit, None


def kernel_env(env: gym.Env[Any, Any]) -> KernelEnv | str:
    """The :class:`KernelEnv` of ``env``, or why the kernel cannot step it (module docstring)."""
    base, time_limit, refusal = _layers(env)
    if refusal is not None:
        return refusal
    kind = type(base)
    if isinstance(base, TabularEnv):
        if kind.step is not TabularEnv.step or kind.reset is not TabularEnv.reset:
            return f"{kind.__name__} has its own step or reset"
        return KernelEnv(env, time_limit, tabular_model(base.mdp))
    if kind not in _TOY_TEXT:
        return f"{kind.__name__} is neither an rlcore TabularEnv nor a Gymnasium toy-text env"
    if getattr(base, "render_mode", None) == "human":
        return "the env renders every step to a window (render_mode='human')"
    if getattr(base, "fickle_passenger", False):
        return "the fickle passenger draws more than categorical_sample does"
    return KernelEnv(env, time_limit, _toy_text_model(base))
