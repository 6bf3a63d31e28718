"""Exact diagnostics while learning: the chapter's two ways to judge a learner, from one run.

:class:`ExactDiagnostics` is a callback for any learner's ``learn`` that, every ``every``
steps, scores the learner against the true MDP (policy evaluation on the model, not Monte
Carlo) and records, under fixed names:

- ``eval/value_error``: ||Q - Q*||_inf over non-terminal states (learners with a
  ``q_values`` (S, A) table; NaN for others);
- ``eval/policy_value``: V^pi(s0) of the current greedy policy, exactly;
- ``eval/gap``: V*(s0) - V^pi(s0) (s0 drawn from the MDP's start distribution);
- ``rollout/episodes``, ``rollout/episode_return`` (mean return of the episodes finished
  since the previous record), ``rollout/cumulative_return`` (the reward earned while
  learning, summed over finished episodes);
- ``time/steps``: the learner's step count.

It also keeps :attr:`ExactDiagnostics.first_epsilon_optimal_step`, the first step at which
the gap was at most ``epsilon``: how long the learner took to become epsilon-optimal.

- **Exact to the step** for learners that log their greedy policy's changes
  (``learner.greedy_log``, the learn contract of :mod:`rlcore.budget`): the tabular learners
  (Q-learning, SARSA, expected SARSA, on the kernel and the reference path alike) and the
  seeds of :class:`rlcore.tabular.batched.BatchedRun` with ``greedy_changes=True``. Until it has
  found the step, the callback asks for the changes (``greedy_changes`` is True) and, at
  each call, evaluates the policy after every change since its previous call, in order:
  the greedy policy changes only when a row's first arg max does, so the first change
  whose policy has a gap of at most ``epsilon`` is the first such step.
- **On the grid of** ``every`` **steps** (the first record with a gap of at most
  ``epsilon``) for every other learner: model-based agents, Dyna-Q, prioritized sweeping,
  DQN, fitted Q, policy search.

It needs only ``num_timesteps`` and either ``q_values`` (an (S, A) array) or ``policy()``
from the learner, and reads ``episode_returns`` when present, so model-based and other
learners can use it too.

The discount: the reference is the MDP solved at ``gamma`` when given, else at the
learner's own ``gamma`` attribute (the problem it is solving), else at the MDP's gamma.

>>> from rlcore.envs import HallwayEnv
>>> from rlcore.tabular import QLearning
>>> env = HallwayEnv()
>>> diagnostics = ExactDiagnostics(env, every=50, epsilon=1.0)
>>> agent = QLearning(env, learning_rate=1.0, gamma=0.9, epsilon=0.5, seed=0)
>>> _ = agent.learn(200, callback=diagnostics)
>>> diagnostics.history[STEPS]
[0, 50, 100, 150, 200]
>>> [round(gap, 1) for gap in diagnostics.history[GAP]]
[728.0, 0.0, 0.0, 0.0, 0.0]
>>> diagnostics.first_epsilon_optimal_step  # exact: between the records at 0 and 50
26
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.budget import GreedyLog
from rlcore.envs import TabularEnv, mdp_from_gymnasium
from rlcore.evaluation.metrics import ExactReference
from rlcore.mdp import TabularMDP, greedy_policy

__all__ = [
    "CUMULATIVE_RETURN",
    "EPISODES",
    "EPISODE_RETURN",
    "GAP",
    "METRICS",
    "POLICY_VALUE",
    "STEPS",
    "VALUE_ERROR",
    "ExactDiagnostics",
    "model_of",
]

STEPS = "time/steps"
VALUE_ERROR = "eval/value_error"
POLICY_VALUE = "eval/policy_value"
GAP = "eval/gap"
EPISODES = "rollout/episodes"
EPISODE_RETURN = "rollout/episode_return"
CUMULATIVE_RETURN = "rollout/cumulative_return"
#: Every metric name, in the order records list them.
METRICS = (STEPS, VALUE_ERROR, POLICY_VALUE, GAP, EPISODES, EPISODE_RETURN, CUMULATIVE_RETURN)
#: Policies evaluated per batch while looking for the first epsilon-optimal change.
CHANGES_PER_BATCH = 256
#: Policy values kept for reuse (shared by the diagnostics made by ``fresh``), at most.
CACHED_VALUES = 1 << 17


def model_of(source: TabularMDP | gym.Env[Any, Any], *, gamma: float = 0.99) -> TabularMDP:
    """The true MDP of ``source``: itself, an rlcore env's ``mdp``, or a toy-text env's model.

    ``gamma`` is used only for toy-text envs, whose model carries no discount.
    """
    if isinstance(source, TabularMDP):
        return source
    unwrapped: Any = source.unwrapped
    if isinstance(unwrapped, TabularEnv):
        return unwrapped.mdp
    if isinstance(getattr(unwrapped, "mdp", None), TabularMDP):
        return unwrapped.mdp
    return mdp_from_gymnasium(source, gamma=gamma)


def _greedy_policy(learner: Any) -> np.ndarray:
    table = getattr(learner, "q_values", None)
    if isinstance(table, np.ndarray) and table.ndim == 2:
        return greedy_policy(table)
    policy = getattr(learner, "policy", None)
    if callable(policy):
        return np.asarray(policy())
    raise TypeError(
        f"{type(learner).__name__} has neither a q_values (S, A) array nor a policy() method"
    )


def _evaluate(reference: ExactReference, policies: np.ndarray) -> np.ndarray:
    """``reference.policy_values``; -inf for a policy whose value diverges (gamma = 1)."""
    try:
        return reference.policy_values(policies)
    except ValueError:  # gamma = 1 and some policy never terminates: one at a time
        values = np.empty(policies.shape[0])
        for index, policy in enumerate(policies):
            try:
                values[index] = reference.policy_value(policy)
            except ValueError:
                values[index] = float("-inf")
        return values


class ExactDiagnostics:
    """Record exact metrics every ``every`` steps (see the module docstring).

    ``greedy_changes`` (read by ``learn``) is True until :attr:`first_epsilon_optimal_step`
    is found; :meth:`fresh` makes another, empty one that shares the solved references.

    Args:
        model: the true MDP, or an env whose model is known (rlcore envs, toy text).
        every: the recording period in steps (``learn`` reads this attribute).
        epsilon: the gap below which the greedy policy counts as epsilon-optimal.
        gamma: the discount of the reference; default: the learner's, else the MDP's.

    """

    def __init__(
        self,
        model: TabularMDP | gym.Env[Any, Any],
        *,
        every: int = 1000,
        epsilon: float = 0.01,
        gamma: float | None = None,
    ) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be a positive integer; got {every!r}")
        if not epsilon >= 0:
            raise ValueError(f"epsilon must be a non-negative number; got {epsilon!r}")
        self.mdp = model_of(model, gamma=gamma if gamma is not None else 0.99)
        self.every = every
        self.epsilon = float(epsilon)
        self.gamma = gamma
        self.history: dict[str, list[Any]] = {name: [] for name in METRICS}
        self.first_epsilon_optimal_step: int | None = None
        self.greedy_changes = True
        self._references: dict[float, ExactReference] = {}
        self._values: dict[tuple[float, bytes], float] = {}  # (gamma, policy) -> V^pi(s0)
        self._episodes_seen = 0
        self._log: GreedyLog | None = None  # the learner's greedy_log at the last call
        self._policy: np.ndarray | None = None  # its greedy policy then

    def fresh(self) -> ExactDiagnostics:
        """An empty one with the same model, ``every``, ``epsilon`` and ``gamma``.

        It shares this one's solved references (and policy values), so making one per seed
        solves the MDP once.
        """
        other = ExactDiagnostics(self.mdp, every=self.every, epsilon=self.epsilon,
                                 gamma=self.gamma)  # fmt: skip
        other._references, other._values = self._references, self._values
        return other

    def reference(self, learner: Any = None) -> ExactReference:
        """The solved MDP the learner is compared with (at the discount described above)."""
        gamma = self.gamma if self.gamma is not None else getattr(learner, "gamma", None)
        gamma = self.mdp.gamma if gamma is None else float(gamma)
        if gamma not in self._references:
            self._references[gamma] = ExactReference(self.mdp.with_gamma(gamma))
        return self._references[gamma]

    def __call__(self, learner: Any) -> bool:
        """Record the learner's current metrics (once per step count); never stops learning."""
        step = int(getattr(learner, "num_timesteps", 0))
        reference, policy = self.reference(learner), _greedy_policy(learner)
        exact = self._changes(learner, reference)
        self._policy = np.array(policy, dtype=np.int64)
        if self.history[STEPS] and self.history[STEPS][-1] == step:
            return True
        policy_value = float(self._policy_values(reference, policy[None])[0])
        table = getattr(learner, "q_values", None)
        error = reference.value_error(table) if isinstance(table, np.ndarray) else float("nan")
        gap = reference.optimal_start_value - policy_value
        returns = list(getattr(learner, "episode_returns", []))
        recent = returns[self._episodes_seen :]
        self._episodes_seen = len(returns)
        row = (step, error, policy_value, gap, len(returns),
               float(np.mean(recent)) if recent else float("nan"), float(np.sum(returns)))
        for name, value in zip(METRICS, row, strict=True):
            self.history[name].append(value)
        if self.first_epsilon_optimal_step is None and exact is not None:
            self.first_epsilon_optimal_step = exact
        elif self.first_epsilon_optimal_step is None and gap <= self.epsilon:
            self.first_epsilon_optimal_step = step
        self.greedy_changes = self.first_epsilon_optimal_step is None
        return True

    def prepare(self, pairs: Sequence[tuple[ExactDiagnostics, Any]]) -> None:
        """Evaluate at once the policies that the next call of each pair will evaluate.

        ``pairs``: (diagnostics, learner), each diagnostics made by :meth:`fresh` of this one
        (they share its known policy values). Their calls then find the values known, and
        return what they would have returned: the values are the same bit for bit however
        many policies are evaluated together. The experiment runner calls it for the seeds
        of a batch at each measurement.
        """
        policies: list[np.ndarray] = []
        reference = None
        for diagnostics, learner in pairs:
            if diagnostics.known_values is not self._values:
                continue  # not sharing the values: its call evaluates its own
            reference = diagnostics.reference(learner)
            policies.append(diagnostics.next_policies(learner))
        if reference is not None:
            self._policy_values(reference, np.unique(np.concatenate(policies), axis=0))

    @property
    def known_values(self) -> dict[tuple[float, bytes], float]:
        """The policy values known so far, by (gamma, policy bytes); shared by :meth:`fresh`."""
        return self._values

    def next_policies(self, learner: Any) -> np.ndarray:
        """The policies (K, S) that the next call with ``learner`` evaluates.

        Its greedy policy, and while the first epsilon-optimal step is unknown, the policy
        after each change in its greedy log.
        """
        policies = [np.asarray(_greedy_policy(learner), dtype=np.int64)[None]]
        log = getattr(learner, "greedy_log", None)
        if isinstance(log, GreedyLog) and self.first_epsilon_optimal_step is None:
            _, states, actions = log.peek()
            base = self._policy if log is self._log and self._policy is not None else log.initial
            if states.size:
                policies.append(GreedyLog.policies_after(base, states, actions))
        return np.concatenate(policies)

    def _changes(self, learner: Any, reference: ExactReference) -> int | None:
        """Take the learner's greedy changes; the step of the first epsilon-optimal one."""
        log = getattr(learner, "greedy_log", None)
        if not isinstance(log, GreedyLog):
            self._log = None
            return None
        steps, states, actions = log.take()
        base = self._policy if log is self._log and self._policy is not None else log.initial
        self._log = log
        if self.first_epsilon_optimal_step is not None or not steps.size:
            return None
        optimal = reference.optimal_start_value
        for start in range(0, steps.size, CHANGES_PER_BATCH):
            end = min(start + CHANGES_PER_BATCH, steps.size)
            policies = GreedyLog.policies_after(base, states[start:end], actions[start:end])
            gaps = optimal - self._policy_values(reference, policies)
            hits = np.flatnonzero(gaps <= self.epsilon)
            if hits.size:
                return int(steps[start + hits[0]])
            base = policies[-1]
        return None

    def _policy_values(self, reference: ExactReference, policies: np.ndarray) -> np.ndarray:
        """V^pi(s0) of each policy (K, S), known values reused; -inf where pi diverges."""
        policies = np.asarray(policies, dtype=np.int64)
        gamma, values = reference.mdp.gamma, np.empty(policies.shape[0])
        keys = [(gamma, policy.tobytes()) for policy in policies]
        missing = [index for index, key in enumerate(keys) if key not in self._values]
        if missing:
            if len(self._values) + len(missing) > CACHED_VALUES:
                self._values.clear()
            found = _evaluate(reference, policies[missing])
            for index, value in zip(missing, found.tolist(), strict=True):
                self._values[keys[index]] = value
        for index, key in enumerate(keys):
            values[index] = self._values.get(key, float("-inf"))
        return values

    def arrays(self) -> dict[str, np.ndarray]:
        """The history as arrays, one per metric name, all of shape (records,)."""
        return {name: np.asarray(values) for name, values in self.history.items()}
