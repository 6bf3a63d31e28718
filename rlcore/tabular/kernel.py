"""The compiled kernel of the batched mode: N tabular runs stepped over arrays, seed by seed.

:func:`compiled_kernel` returns ``run_seeds``, which advances every seed of a batch from its
current step towards a target step. The runs are independent, so it takes them one after
another (seed-major: one seed's Q-table stays in the CPU's cache while it runs), compiled
to machine code by Numba for one learner and one number of actions A (constants of the
compiled loop). Everything lives in arrays the caller owns: Q-tables and visit counts
(N, S, A), states, episode counters, so a batch can be stopped at any step, inspected and
continued.

Each seed draws from two buffered uniform streams, rows of ``explore`` and ``env`` (N, B)
read from positions ``explore_at`` and ``env_at``. A seed stops early when a step might run
its buffers out (at most four exploration uniforms and two env uniforms per step); the
caller refills them (:meth:`SeedStreams.refill`) and calls again. Within a step the kernel
does the arithmetic of the single-run code, operation for operation and in the same order
(IEEE doubles; Numba neither fuses multiply-adds nor reassociates without ``fastmath``),
which makes each batched seed bit-identical to its single run:

- action: :func:`rlcore.exploration.choose` (two uniforms: explore when the first is
  below epsilon, then action ``floor(u * A)``, else the tie of rank ``floor(u * ties)``);
- next state: :class:`rlcore.tabular.simulator.TabularSimulator` (one uniform for a
  stochastic row, scaled by the row's total and bisected in its cumulative sums);
- reset: ``TabularEnv.reset``'s inversion of the start distribution (one uniform);
- update: :func:`rlcore.tabular.updates.td_update`, ``(1 - alpha) q + alpha target``.

Indices in the loop are cast to unsigned (:func:`_u`), which spares every array access
Numba's negative-index wraparound; greedy ties are resolved by a table lookup (:data:`TIES`)
instead of a loop whose exit the CPU cannot predict (docs/tabular.md gives the timings).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numba import njit

__all__ = ["ALGORITHMS", "SeedStreams", "compiled_kernel"]

#: The learners the kernel knows, by their LEARNERS names.
ALGORITHMS = {"q_learning": 0, "sarsa": 1, "expected_sarsa": 2}

EXPLORE_PER_STEP = 4  # at most: SARSA's action after a truncation, then the next action
ENV_PER_STEP = 2  # at most: a stochastic transition, then a reset


class SeedStreams:
    """N uniform streams (one generator each) in an (N, B) buffer; each has its position."""

    def __init__(self, rngs: list[np.random.Generator], block: int) -> None:
        self.rngs = rngs
        self.buffer = np.empty((len(rngs), block))
        for rng, row in zip(rngs, self.buffer, strict=True):
            rng.random(out=row)
        self.position = np.zeros(len(rngs), dtype=np.int64)

    def refill(self, need: int) -> None:
        """Keep each stream's unread uniforms and top up every row with fewer than ``need``."""
        block = self.buffer.shape[1]
        for index in np.flatnonzero(self.position > block - need):
            start = int(self.position[index])
            row, left = self.buffer[index], block - start
            row[:left] = row[start:]
            self.rngs[index].random(out=row[left:])
            self.position[index] = 0


@njit(cache=True, nogil=True, inline="always")
def _u(index: int) -> np.uint64:
    """``index`` as unsigned: indexing with it skips the negative-index wraparound."""
    return np.uint64(index)


def _tie_table(width: int) -> np.ndarray:
    """T[mask, k]: the k-th set bit of ``mask`` (k < popcount), T[mask, width]: popcount."""
    table = np.zeros((2**width, width + 1), dtype=np.int64)
    for mask in range(2**width):
        bits = [bit for bit in range(width) if mask >> bit & 1]
        table[mask, : len(bits)] = bits
        table[mask, width] = len(bits)
    return table


#: For rows of at most TIE_WIDTH actions, the k-th of several ties is one lookup in TIES.
TIE_WIDTH = 8
TIES = _tie_table(TIE_WIDTH)


@njit(cache=True, nogil=True, inline="always")
def _greedy(q: np.ndarray, row: int, num_actions: int, uniform: float) -> int:
    """Greedy action in ``q[row : row + A]``: the tie of rank floor(uniform * ties).

    As greedy_choice: one maximum is returned as it is; among several (a table starts
    with all ties), the rank's tie is read from :data:`TIES` by the ties' bit mask rather
    than found by a loop whose exit the CPU cannot predict.
    """
    if num_actions <= TIE_WIDTH:
        best = q[_u(row)]
        mask = 1  # bit a set when action a ties for the maximum so far
        for action in range(1, num_actions):
            value = q[_u(row + action)]
            if value > best:
                best, mask = value, 1 << action
            elif value == best:
                mask |= 1 << action
        return TIES[_u(mask), _u(int(uniform * TIES[_u(mask), TIE_WIDTH]))]
    best = q[_u(row)]
    first = 0
    count = 1
    for action in range(1, num_actions):
        value = q[_u(row + action)]
        if value > best:
            best, first, count = value, action, 1
        elif value == best:
            count += 1
    if count == 1:
        return first
    rank = int(uniform * count)
    for action in range(first, num_actions):
        if q[_u(row + action)] == best:
            if rank == 0:
                return action
            rank -= 1
    return num_actions - 1  # not reached: rank < count


@njit(cache=True, nogil=True, inline="always")
def _choose(
    q: np.ndarray, row: int, num_actions: int, epsilon: float, u_explore: float, u_action: float
) -> int:
    """Epsilon-greedy from two uniforms (rlcore.exploration.choose)."""
    if u_explore < epsilon:
        return int(u_action * num_actions)
    return _greedy(q, row, num_actions, u_action)


@njit(cache=True, nogil=True, inline="always")
def _expected_value(q: np.ndarray, row: int, num_actions: int, epsilon: float) -> float:
    """Sum over a of pi(a | s) Q(s, a) under epsilon-greedy, left to right (expected_value)."""
    best = q[_u(row)]
    for action in range(1, num_actions):
        if q[_u(row + action)] > best:
            best = q[_u(row + action)]
    count = 0
    for action in range(num_actions):
        count += q[_u(row + action)] == best
    explore = epsilon / num_actions
    greedy_share = explore + (1.0 - epsilon) / count
    value = 0.0
    for action in range(num_actions):
        share = greedy_share if q[_u(row + action)] == best else explore
        value = value + share * q[_u(row + action)]
    return value


@njit(cache=True, nogil=True, inline="always")
def _reset(initial_cumulative: np.ndarray, uniform: float) -> int:
    """TabularEnv.reset: searchsorted(cumulative, u * total, side='right'), at most S - 1."""
    u = uniform * initial_cumulative[-1]
    low, high = 0, initial_cumulative.size
    while low < high:  # bisect_right
        middle = (low + high) // 2
        if u < initial_cumulative[_u(middle)]:
            high = middle
        else:
            low = middle + 1
    return min(low, initial_cumulative.size - 1)


@functools.cache
def compiled_kernel(algorithm: str, num_actions: int) -> Callable[..., int]:  # noqa: C901
    """The kernel for one learner and A actions, compiled once (and cached on disk).

    Both are constants of the compiled code: no branch on the learner inside the loop, and
    loops over the A actions fully unrolled.
    """
    code = ALGORITHMS[algorithm]

    @njit(cache=True, nogil=True)
    def run_seeds(
        target: int,
        step: np.ndarray,
        first_step: int,
        epsilons: np.ndarray,
        rates: np.ndarray,
        rate_by_visits: bool,
        gamma: float,
        indptr: np.ndarray,
        cumulative: np.ndarray,
        next_states: np.ndarray,
        entry_rewards: np.ndarray,
        terminal: np.ndarray,
        initial_cumulative: np.ndarray,
        max_episode_steps: int,
        q: np.ndarray,
        visits: np.ndarray,
        state: np.ndarray,
        pending: np.ndarray,
        episode_return: np.ndarray,
        episode_length: np.ndarray,
        explore: np.ndarray,
        explore_at: np.ndarray,
        env: np.ndarray,
        env_at: np.ndarray,
        ended_seed: np.ndarray,
        ended_return: np.ndarray,
        ended_length: np.ndarray,
    ) -> int:
        """Run every seed n from ``step[n]`` towards ``target``; return the episodes ended.

        ``epsilons[t - first_step]`` is epsilon at step t (up to ``target``); ``rates`` is
        the learning rate at step t, indexed the same way, or with ``rate_by_visits`` the
        rate by visit count. ``max_episode_steps`` 0 means no time limit. Ended episodes
        go to ``ended_*`` (room for N * (target - first_step) of them) in seed order.
        A seed whose buffers run low stops early, with ``step[n] < target``.
        """
        num_seeds, num_states = q.shape[0], q.shape[1]
        table_size = num_states * num_actions
        q_flat, visits_flat = q.reshape(-1), visits.reshape(-1)
        explore_flat, env_flat = explore.reshape(-1), env.reshape(-1)
        block = explore.shape[1]
        ended = 0
        for n in range(num_seeds):
            table = n * table_size  # offsets of seed n's table and buffers in the flat arrays
            uniforms, taken = n * block, explore_at[n]
            env_uniforms, env_taken = n * block, env_at[n]
            s, ahead, total, length = state[n], pending[n], episode_return[n], episode_length[n]
            t = step[n]
            while t < target:
                if taken + EXPLORE_PER_STEP > block or env_taken + ENV_PER_STEP > block:
                    break
                epsilon = epsilons[_u(t - first_step)]
                here = table + s * num_actions
                if code != 1 or ahead < 0:
                    u_explore = explore_flat[_u(uniforms + taken)]
                    u_action = explore_flat[_u(uniforms + taken + 1)]
                    action = _choose(q_flat, here, num_actions, epsilon, u_explore, u_action)
                    taken += 2
                else:
                    action = ahead
                row = s * num_actions + action
                low, high = indptr[_u(row)], indptr[_u(row + 1)]
                if high - low == 1:
                    position = low
                else:
                    u = env_flat[_u(env_uniforms + env_taken)] * cumulative[_u(high - 1)]
                    env_taken += 1
                    position = low  # bisect_right in the row: low + the entries <= u
                    for entry in range(low, high):
                        position += cumulative[_u(entry)] <= u
                    position = min(position, high - 1)
                next_state = next_states[_u(position)]
                reward = entry_rewards[_u(position)]
                terminated = terminal[_u(next_state)]
                pair = here + action
                count = visits_flat[_u(pair)] + 1
                visits_flat[_u(pair)] = count
                alpha = rates[_u(count)] if rate_by_visits else rates[_u(t - first_step)]
                there = table + next_state * num_actions
                next_epsilon = epsilons[_u(t + 1 - first_step)]
                if code == 0:
                    value = q_flat[_u(there)]
                    for other in range(1, num_actions):
                        candidate = q_flat[_u(there + other)]
                        value = candidate if candidate > value else value
                elif code == 1:
                    if terminated:
                        ahead = -1
                        value = 0.0
                    else:
                        u_explore = explore_flat[_u(uniforms + taken)]
                        u_action = explore_flat[_u(uniforms + taken + 1)]
                        ahead = _choose(
                            q_flat, there, num_actions, next_epsilon, u_explore, u_action
                        )
                        taken += 2
                        value = q_flat[_u(there + ahead)]
                else:
                    value = _expected_value(q_flat, there, num_actions, next_epsilon)
                target_value = reward + (gamma * (0.0 if terminated else 1.0)) * value
                q_flat[_u(pair)] = (1.0 - alpha) * q_flat[_u(pair)] + alpha * target_value
                total += reward
                length += 1
                t += 1
                s = next_state
                if terminated or (max_episode_steps > 0 and length >= max_episode_steps):
                    ended_seed[ended], ended_return[ended], ended_length[ended] = n, total, length
                    ended += 1
                    s = _reset(initial_cumulative, env_flat[_u(env_uniforms + env_taken)])
                    env_taken += 1
                    total, length, ahead = 0.0, 0, -1
            state[n], pending[n], episode_return[n], episode_length[n] = s, ahead, total, length
            explore_at[n], env_at[n], step[n] = taken, env_taken, t
        return ended

    return run_seeds
