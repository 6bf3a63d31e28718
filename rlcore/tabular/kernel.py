"""The compiled kernels: one tabular run, or N seeds over arrays, stepped by Numba.

Two kernels share the arithmetic of one step. :func:`compiled_single_run` returns
``run_single``, which carries one learner's run (the ``learn`` of
:class:`~rlcore.tabular.learners.QLearning`, SARSA and expected SARSA) forward from where it
stands until the next point where Python must look (see :mod:`rlcore.tabular.loop`).
:func:`compiled_kernel` returns ``run_seeds``, which advances every seed of a batch
(:mod:`rlcore.tabular.batched`), one seed after another (seed-major: one seed's Q-table stays
in the CPU's cache while it runs). Both are compiled to machine code for one learner and one
number of actions A (constants of the compiled loop) and cached on disk; everything lives in
arrays the caller owns, so a run can be stopped at any step, inspected and continued.

Within a step a kernel does the arithmetic of the reference path (``act``, ``env.step``,
``update``), operation for operation and in the same order (IEEE doubles; Numba neither
fuses multiply-adds nor reassociates without ``fastmath``), which makes it bit-identical:

- action: :func:`rlcore.exploration.choose` (two uniforms: explore when the first is
  below epsilon, then action ``floor(u * A)``, else the tie of rank ``floor(u * ties)``);
- next state, the env's own ``step`` read from its model (:mod:`rlcore.tabular.simulator`):
  a TabularEnv draws one uniform for a stochastic row, scaled by the row's total and
  bisected in its cumulative sums, and none for a deterministic row; a Gymnasium toy-text
  env draws one for every step (``categorical_sample``: the first entry whose cumulative
  probability exceeds it);
- reset: ``TabularEnv.reset``'s inversion of the start distribution, or the toy text's
  ``categorical_sample`` of ``initial_state_distrib`` (one uniform each);
- update: :func:`rlcore.tabular.updates.td_update`, ``(1 - alpha) q + alpha target``;
- schedules: :mod:`rlcore.schedules`' formulas, with the same operations (``pow`` is the
  C library's, as Python's ``**`` is).

The single run draws the env's uniforms from the env's own generator, in place: the
compiled code calls NumPy's ``next_double`` of its bit generator (:func:`generator_pointers`),
so after a chunk ``env.unwrapped.np_random`` stands exactly where ``env.step`` would have
left it. The batched mode reads buffered rows of uniforms (:class:`SeedStreams`).

Indices in the loops are cast to unsigned (:func:`_u`), which spares every array access
Numba's negative-index wraparound; greedy ties are resolved by a table lookup (:data:`TIES`)
instead of a loop whose exit the CPU cannot predict (docs/tabular.md gives the timings).
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from rlcore.schedules import Constant, Exponential, Linear, Schedule, VisitCount

__all__ = [
    "ALGORITHMS",
    "FLAGS",
    "REGISTERS",
    "SeedStreams",
    "compiled_kernel",
    "compiled_single_run",
    "generator_pointers",
    "schedule_parameters",
]

#: The learners the kernel knows, by their LEARNERS names.
ALGORITHMS = {"q_learning": 0, "sarsa": 1, "expected_sarsa": 2}

EXPLORE_PER_STEP = 4  # at most: SARSA's first action of an episode, then its action ahead
ENV_PER_STEP = 2  # at most: a transition, then a reset

#: The single run's state between chunks, one int64 each in ``registers`` (in and out).
REGISTERS = (
    "step",  # the learner's step count
    "state",  # the state of the episode in progress; -1 between episodes
    "ahead",  # SARSA: the action chosen ahead for ``state``; -1 none
    "pending_state",  # the state ``ahead`` was chosen in (kept after a truncation)
    "length",  # steps into the episode
    "env_state",  # the env's state (the last next state, or the state reset to)
    "env_elapsed",  # the TabularEnv's own count of steps into the episode
    "limit_elapsed",  # the TimeLimit wrapper's count
    "env_done",  # the TabularEnv's end-of-episode flag
    "last_action",  # the last action stepped; -1 when the env's last event was a reset
    "explore_at",  # the position in the exploration uniforms
    "last_change",  # the last step that moved a Q-value by tol or more
    "since_new",  # steps without a new state in the episode
    "visited",  # states in ``visited_list``
    "ended",  # finished episodes written to ``ended_*`` (the caller empties them)
    "finished",  # finished episodes in all
    "resets",  # resets done in the kernel
    "cuts",  # episodes cut short as stuck
    "logged",  # greedy-policy changes written to ``log_*`` (the caller empties them)
)
(R_STEP, R_STATE, R_AHEAD, R_PENDING, R_LENGTH, R_ENV_STATE, R_ENV_ELAPSED, R_LIMIT_ELAPSED,
 R_ENV_DONE, R_LAST_ACTION, R_EXPLORE_AT, R_LAST_CHANGE, R_SINCE_NEW, R_VISITED, R_ENDED,
 R_FINISHED, R_RESETS, R_CUTS, R_LOGGED) = range(len(REGISTERS))  # fmt: skip

#: Why ``run_single`` returned (bits of its result).
FLAGS = {
    "episode_end": 1,  # the last step ended an episode
    "episode_point": 2,  # ... one that reaches the episode budget or a callback point
    "step_point": 4,  # the step count reached ``stop_step``
    "converged": 8,  # no Q-value moved by tol in ``window`` steps
    "stuck": 16,  # stuck, and the rule stops learning
    "need_uniforms": 32,  # (before a step) the exploration uniforms run low
    "need_room": 64,  # (before a step) ``ended_*`` or ``log_*`` is full
}
EPISODE_END, EPISODE_POINT, STEP_POINT = 1, 2, 4
CONVERGED, STUCK, NEED_UNIFORMS, NEED_ROOM = 8, 16, 32, 64

#: Schedule kinds in :func:`schedule_parameters`' rows.
CONSTANT, LINEAR, EXPONENTIAL, VISIT_COUNT = 0, 1, 2, 3


def schedule_parameters(schedule: Schedule) -> list[float]:
    """``[kind, a, b, c]``: a schedule as the kernel reads it (see :func:`_schedule`)."""
    if isinstance(schedule, Constant):
        return [CONSTANT, float(schedule.value), 0.0, 0.0]
    if isinstance(schedule, Linear):
        return [LINEAR, float(schedule.start), float(schedule.end), float(schedule.duration)]
    if isinstance(schedule, Exponential):
        return [EXPONENTIAL, float(schedule.start), float(schedule.rate), float(schedule.minimum)]
    if isinstance(schedule, VisitCount):
        return [VISIT_COUNT, float(schedule.power), 0.0, 0.0]
    raise ValueError(f"the kernel has no schedule {schedule!r}")


def generator_pointers(rng: np.random.Generator) -> np.ndarray:
    """(next_double, state) addresses of ``rng``'s bit generator, for :func:`_next_double`.

    NumPy's documented ``bit_generator.ctypes`` interface; the generator must outlive the
    kernel call that draws from it (the caller holds it).
    """
    interface: Any = rng.bit_generator.ctypes
    function = ctypes.cast(interface.next_double, ctypes.c_void_p).value
    return np.array([function, interface.state_address], dtype=np.uint64)


@intrinsic
def _next_double(typingctx: Any, function: Any, state: Any) -> Any:
    """``next_double(state)`` through the bit generator's own function pointer.

    The uniform is the one ``rng.random()`` would return, and the generator advances as it
    would (Numba's own Generator support calls the same pointer, but unboxing a Generator
    costs microseconds per kernel call).
    """
    signature = types.float64(types.uint64, types.uint64)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        pointer = ir.IntType(8).as_pointer()
        function_type = ir.FunctionType(ir.DoubleType(), [pointer])
        callee = builder.inttoptr(args[0], function_type.as_pointer())
        return builder.call(callee, [builder.inttoptr(args[1], pointer)])

    return signature, codegen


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
def _max_value(q: np.ndarray, row: int, num_actions: int) -> float:
    """max_a Q(s, a) as Python's ``max`` of the row returns it (the first of equal values)."""
    value = q[_u(row)]
    for other in range(1, num_actions):
        candidate = q[_u(row + other)]
        value = candidate if candidate > value else value
    return value


@njit(cache=True, nogil=True, inline="always")
def _first_max(q: np.ndarray, row: int, num_actions: int) -> int:
    """The first action of largest value in ``q[row : row + A]`` (np.argmax of the row)."""
    best = q[_u(row)]
    first = 0
    for action in range(1, num_actions):
        value = q[_u(row + action)]
        if value > best:
            best, first = value, action
    return first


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
def _schedule(parameters: np.ndarray, offset: int, step: int, visits: int) -> float:
    """The schedule in ``parameters[offset : offset + 4]`` at ``step`` (rlcore.schedules).

    Constant: a. Linear(start a, end b, duration c): ``a + min(step / c, 1) * (b - a)``.
    Exponential(start a, rate b, minimum c): ``max(c, a * b ** step)``. VisitCount(power
    a): ``1 / visits ** a``. Python's ``min`` and ``max`` keep their first argument on ties.
    """
    kind = parameters[_u(offset)]
    a = parameters[_u(offset + 1)]
    if kind == CONSTANT:
        return a
    b, c = parameters[_u(offset + 2)], parameters[_u(offset + 3)]
    if kind == LINEAR:
        fraction = step / c
        if fraction > 1.0:
            fraction = 1.0
        return a + fraction * (b - a)
    if kind == EXPONENTIAL:
        value = a * b ** float(step)
        return value if value > c else c
    return 1.0 / float(visits) ** a


@njit(cache=True, nogil=True, inline="always")
def _bisect_right(cumulative: np.ndarray, low: int, high: int, value: float) -> int:
    """The first index in [low, high) whose entry exceeds ``value`` (high if none)."""
    while low < high:
        middle = (low + high) // 2
        if value < cumulative[_u(middle)]:
            high = middle
        else:
            low = middle + 1
    return low


@njit(cache=True, nogil=True, inline="always")
def _reset(initial_cumulative: np.ndarray, uniform: float) -> int:
    """TabularEnv.reset: searchsorted(cumulative, u * total, side='right'), at most S - 1."""
    size = initial_cumulative.size
    position = _bisect_right(initial_cumulative, 0, size, uniform * initial_cumulative[-1])
    return min(position, size - 1)


@njit(cache=True, nogil=True, inline="always")
def _toy_reset(initial_cumulative: np.ndarray, uniform: float) -> int:
    """categorical_sample(initial_state_distrib): argmax(cumsum > u), 0 when none exceeds u."""
    size = initial_cumulative.size
    position = _bisect_right(initial_cumulative, 0, size, uniform)
    return position if position < size else 0


@njit(cache=True, nogil=True, inline="always")
def _draws(toy: bool, low: int, high: int) -> bool:
    """Whether the transition of row [low, high) draws a uniform (toy text: always)."""
    return toy or high - low > 1


@njit(cache=True, nogil=True, inline="always")
def _entry(cumulative: np.ndarray, low: int, high: int, toy: bool, uniform: float) -> int:
    """The entry of row [low, high) that a transition with this uniform takes.

    Toy text (``categorical_sample``): the first entry whose cumulative probability exceeds
    u, the row's first when none does. TabularEnv: bisect_right(cumulative, u * total),
    at most the row's last (rows are short: counted, not bisected).
    """
    if toy:
        for entry in range(low, high):
            if cumulative[_u(entry)] > uniform:
                return entry
        return low
    u = uniform * cumulative[_u(high - 1)]
    position = low
    for entry in range(low, high):
        position += cumulative[_u(entry)] <= u
    return min(position, high - 1)


LEARNING_RATE, EPSILON = 0, 4  # offsets of the two schedules in ``schedules``


@functools.cache
def compiled_single_run(algorithm: str, num_actions: int) -> Callable[..., int]:  # noqa: C901
    """The single-run kernel for one learner and A actions, compiled once (cached on disk)."""
    code = ALGORITHMS[algorithm]

    @njit(cache=True)
    def run_single(  # noqa: C901 - one step of act, env.step and update, inlined
        registers: np.ndarray,
        episode_return: np.ndarray,
        stop_step: int,
        episode_target: int,
        every_episodes: int,
        tol: float,
        window: int,
        stuck_limit: int,
        stuck_stops: bool,
        schedules: np.ndarray,
        gamma: float,
        indptr: np.ndarray,
        cumulative: np.ndarray,
        next_states: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        initial_cumulative: np.ndarray,
        toy: bool,
        env_limit: int,
        wrapper_limit: int,
        q: np.ndarray,
        visits: np.ndarray,
        explore: np.ndarray,
        generator: np.ndarray,
        ended_return: np.ndarray,
        ended_length: np.ndarray,
        visited: np.ndarray,
        visited_list: np.ndarray,
        log_on: bool,
        greedy: np.ndarray,
        log_steps: np.ndarray,
        log_states: np.ndarray,
        log_actions: np.ndarray,
    ) -> int:
        """Step one run until Python must look; return why (bits of :data:`FLAGS`).

        It returns after the step that reaches ``stop_step``, ends an episode that brings
        ``finished`` to ``episode_target`` (-1: none) or to a multiple of
        ``every_episodes`` (0: none), converges (``tol`` > 0) or gets stuck with
        ``stuck_stops``; or before a step when ``explore`` or ``ended_*`` run short.
        ``env_limit`` and ``wrapper_limit`` are the TabularEnv's and the TimeLimit's
        ``max_episode_steps`` (0: none); ``schedules`` holds the learning rate's and
        epsilon's :func:`schedule_parameters`; ``generator`` the env generator's pointers.
        With ``log_on``, every change of the greedy policy ``greedy`` (S,) (the first arg max
        of the row just updated, kept up to date in place) is written to ``log_*`` as
        (step, state, action); it returns before a step when they are full.
        """
        q_flat, visits_flat = q.reshape(-1), visits.reshape(-1)
        function, rng = generator[0], generator[1]
        t, s, ahead = registers[R_STEP], registers[R_STATE], registers[R_AHEAD]
        pending, length = registers[R_PENDING], registers[R_LENGTH]
        env_state, env_elapsed = registers[R_ENV_STATE], registers[R_ENV_ELAPSED]
        limit_elapsed, env_done = registers[R_LIMIT_ELAPSED], registers[R_ENV_DONE]
        last_action, at = registers[R_LAST_ACTION], registers[R_EXPLORE_AT]
        last_change, since_new = registers[R_LAST_CHANGE], registers[R_SINCE_NEW]
        seen, ended, finished = registers[R_VISITED], registers[R_ENDED], registers[R_FINISHED]
        resets, cuts, logged = registers[R_RESETS], registers[R_CUTS], registers[R_LOGGED]
        total = episode_return[0]
        flags = 0
        while True:
            if at + EXPLORE_PER_STEP > explore.size:
                flags = NEED_UNIFORMS
                break
            if ended >= ended_return.size or (log_on and logged >= log_steps.size):
                flags = NEED_ROOM
                break
            if s < 0:  # the env's reset
                u: float = _next_double(function, rng)  # type: ignore[call-arg]
                s = _toy_reset(initial_cumulative, u) if toy else _reset(initial_cumulative, u)
                env_state, env_elapsed, limit_elapsed, env_done, last_action = s, 0, 0, 0, -1
                total, length, ahead, pending = 0.0, 0, -1, -1
                resets += 1
                if stuck_limit > 0:
                    for index in range(seen):
                        visited[_u(visited_list[_u(index)])] = False
                    visited[_u(s)], visited_list[0], seen, since_new = True, s, 1, 0
            here = s * num_actions
            if code == 1 and ahead >= 0:
                action = ahead
            else:
                epsilon = _schedule(schedules, EPSILON, t, 1)
                action = _choose(q_flat, here, num_actions, epsilon, explore[_u(at)],
                                 explore[_u(at + 1)])  # fmt: skip
                at += 2
            pair = here + action
            low, high = indptr[_u(pair)], indptr[_u(pair + 1)]
            position = low
            if _draws(toy, low, high):
                uniform: float = _next_double(function, rng)  # type: ignore[call-arg]
                position = _entry(cumulative, low, high, toy, uniform)
            next_state, reward = next_states[_u(position)], rewards[_u(position)]
            ends = terminated[_u(position)]
            env_elapsed += 1
            limit_elapsed += 1
            env_state, last_action = next_state, action
            truncated = env_limit > 0 and env_elapsed >= env_limit and not ends
            env_done = ends or truncated
            truncated = truncated or (wrapper_limit > 0 and limit_elapsed >= wrapper_limit)
            count = visits_flat[_u(pair)] + 1
            visits_flat[_u(pair)] = count
            alpha = _schedule(schedules, LEARNING_RATE, t, count)
            t += 1
            there = next_state * num_actions
            ahead = -1
            if ends:
                value = 0.0
            elif code == 0:
                value = _max_value(q_flat, there, num_actions)
            elif code == 1:
                epsilon = _schedule(schedules, EPSILON, t, 1)
                ahead = _choose(q_flat, there, num_actions, epsilon, explore[_u(at)],
                                explore[_u(at + 1)])  # fmt: skip
                at += 2
                value = q_flat[_u(there + ahead)]
            else:
                epsilon = _schedule(schedules, EPSILON, t, 1)
                value = _expected_value(q_flat, there, num_actions, epsilon)
            pending = next_state if ahead >= 0 else -1
            target_value = reward + (gamma * (0.0 if ends else 1.0)) * value
            old = q_flat[_u(pair)]
            new = (1.0 - alpha) * old + alpha * target_value
            q_flat[_u(pair)] = new
            if log_on:
                best = _first_max(q_flat, here, num_actions)
                if best != greedy[_u(s)]:
                    greedy[_u(s)] = best
                    log_steps[_u(logged)], log_states[_u(logged)] = t, s
                    log_actions[_u(logged)] = best
                    logged += 1
            total += reward
            length += 1
            if tol > 0.0 and abs(new - old) >= tol:
                last_change = t
            episode_over = ends or truncated
            flags = 0
            if not episode_over:
                s = next_state
                if stuck_limit > 0:
                    if not visited[_u(next_state)]:
                        visited[_u(next_state)], visited_list[_u(seen)] = True, next_state
                        seen, since_new = seen + 1, 0
                    else:
                        since_new += 1
                        if since_new >= stuck_limit:
                            if stuck_stops:
                                flags |= STUCK
                            else:  # cut short: it ends here like any other
                                episode_over, cuts = True, cuts + 1
            if episode_over:
                s = -1
                ended_return[_u(ended)], ended_length[_u(ended)] = total, length
                ended, finished = ended + 1, finished + 1
                flags |= EPISODE_END
                if (episode_target >= 0 and finished >= episode_target) or (
                    every_episodes > 0 and finished % every_episodes == 0
                ):
                    flags |= EPISODE_POINT
            if tol > 0.0 and t - last_change >= window:
                flags |= CONVERGED
            if t >= stop_step:
                flags |= STEP_POINT
            if flags > EPISODE_END:
                break
        registers[R_STEP], registers[R_STATE], registers[R_AHEAD] = t, s, ahead
        registers[R_PENDING], registers[R_LENGTH] = pending, length
        registers[R_ENV_STATE], registers[R_ENV_ELAPSED] = env_state, env_elapsed
        registers[R_LIMIT_ELAPSED], registers[R_ENV_DONE] = limit_elapsed, env_done
        registers[R_LAST_ACTION], registers[R_EXPLORE_AT] = last_action, at
        registers[R_LAST_CHANGE], registers[R_SINCE_NEW] = last_change, since_new
        registers[R_VISITED], registers[R_ENDED], registers[R_FINISHED] = seen, ended, finished
        registers[R_RESETS], registers[R_CUTS], registers[R_LOGGED] = resets, cuts, logged
        episode_return[0] = total
        return flags

    return run_single


@functools.cache
def compiled_kernel(algorithm: str, num_actions: int) -> Callable[..., int]:  # noqa: C901
    """The batched kernel for one learner and A actions, compiled once (cached on disk).

    Both are constants of the compiled code: no branch on the learner inside the loop, and
    loops over the A actions fully unrolled.
    """
    code = ALGORITHMS[algorithm]

    @njit(cache=True, nogil=True)
    def run_seeds(  # noqa: C901 - one step of act, env.step and update, inlined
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
        terminated: np.ndarray,
        initial_cumulative: np.ndarray,
        toy: bool,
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
        log_on: bool,
        greedy: np.ndarray,
        log_steps: np.ndarray,
        log_states: np.ndarray,
        log_actions: np.ndarray,
        logged: np.ndarray,
    ) -> int:
        """Run every seed n from ``step[n]`` towards ``target``; return the episodes ended.

        ``epsilons[t - first_step]`` is epsilon at step t (up to ``target``); ``rates`` is
        the learning rate at step t, indexed the same way, or with ``rate_by_visits`` the
        rate by visit count. ``terminated`` is per model entry; ``toy`` picks the toy-text
        draws. ``max_episode_steps`` 0 means no time limit. Ended episodes go to
        ``ended_*`` (room for N * (target - first_step) of them) in seed order. A seed
        whose buffers run low stops early, with ``step[n] < target``. With ``log_on``, every
        change of seed n's greedy policy ``greedy[n]`` (S,) (the first arg max of the row
        just updated, kept up to date in place) is written to row n of ``log_*`` as (step,
        state, action), ``logged[n]`` of them (the caller empties them; a seed whose row is
        full stops early too).
        """
        num_seeds, num_states = q.shape[0], q.shape[1]
        table_size = num_states * num_actions
        q_flat, visits_flat = q.reshape(-1), visits.reshape(-1)
        explore_flat, env_flat = explore.reshape(-1), env.reshape(-1)
        block = explore.shape[1]
        greedy_flat = greedy.reshape(-1)
        log_size = log_steps.shape[1]
        log_steps_flat, log_states_flat = log_steps.reshape(-1), log_states.reshape(-1)
        log_actions_flat = log_actions.reshape(-1)
        ended = 0
        for n in range(num_seeds):
            table = n * table_size  # offsets of seed n's table and buffers in the flat arrays
            uniforms, taken = n * block, explore_at[n]
            env_uniforms, env_taken = n * block, env_at[n]
            s, ahead, total, length = state[n], pending[n], episode_return[n], episode_length[n]
            t = step[n]
            changes = logged[n]
            while t < target:
                if taken + EXPLORE_PER_STEP > block or env_taken + ENV_PER_STEP > block:
                    break
                if log_on and changes >= log_size:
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
                position = low
                if _draws(toy, low, high):
                    u = env_flat[_u(env_uniforms + env_taken)]
                    env_taken += 1
                    position = _entry(cumulative, low, high, toy, u)
                next_state = next_states[_u(position)]
                reward = entry_rewards[_u(position)]
                ends = terminated[_u(position)]
                pair = here + action
                count = visits_flat[_u(pair)] + 1
                visits_flat[_u(pair)] = count
                alpha = rates[_u(count)] if rate_by_visits else rates[_u(t - first_step)]
                there = table + next_state * num_actions
                next_epsilon = epsilons[_u(t + 1 - first_step)]
                if code == 0:
                    value = _max_value(q_flat, there, num_actions)
                elif code == 1:
                    if ends:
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
                target_value = reward + (gamma * (0.0 if ends else 1.0)) * value
                q_flat[_u(pair)] = (1.0 - alpha) * q_flat[_u(pair)] + alpha * target_value
                t += 1
                if log_on:
                    best = _first_max(q_flat, here, num_actions)
                    where = n * num_states + s
                    if best != greedy_flat[_u(where)]:
                        greedy_flat[_u(where)] = best
                        entry = n * log_size + changes
                        log_steps_flat[_u(entry)], log_states_flat[_u(entry)] = t, s
                        log_actions_flat[_u(entry)] = best
                        changes += 1
                total += reward
                length += 1
                s = next_state
                if ends or (max_episode_steps > 0 and length >= max_episode_steps):
                    ended_seed[ended], ended_return[ended], ended_length[ended] = n, total, length
                    ended += 1
                    u = env_flat[_u(env_uniforms + env_taken)]
                    env_taken += 1
                    s = _toy_reset(initial_cumulative, u) if toy else _reset(initial_cumulative, u)
                    total, length, ahead = 0.0, 0, -1
            state[n], pending[n], episode_return[n], episode_length[n] = s, ahead, total, length
            explore_at[n], env_at[n], step[n] = taken, env_taken, t
            logged[n] = changes
        return ended

    return run_seeds
