"""Executing one run of an experiment: an exact solve, a learner of an MDP, or a bandit agent.

:func:`execute_run` is the unit every backend calls (in the same process, in a spawned
worker, or on a Ray worker): it opens its own connection to the results store, rebuilds the
run from its JSON, runs it, and records what it measured, all of it in the run's final
transaction, fenced by its attempt number. Everything depends on the run's seed only, so a
run gives the same metrics wherever it executes.

Learners are consumed through the protocols only (``learn``, ``predict``,
``episode_returns``, ``episode_lengths``): a run passes its whole budget to one ``learn``
call and measures through the callback at every ``measure.eval_every`` budget units (and at
the end), so a run learns exactly what the same configuration learns alone with the same
seed. Exact diagnostics
(:class:`~rlcore.evaluation.diagnostics.ExactDiagnostics`) are added when the environment's
model is known; greedy Monte Carlo returns always.
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np

from rlcore.envs import action_arrows, grid_shape, make_registered, make_registered_vector
from rlcore.evaluation.diagnostics import GAP, POLICY_VALUE, VALUE_ERROR, ExactDiagnostics, model_of
from rlcore.evaluation.monte_carlo import evaluate
from rlcore.experiments.registry import learner_spec
from rlcore.experiments.spec import EnvSpec, RunSpec
from rlcore.experiments.store import MetricWriter, ResultsStore, StaleAttemptError
from rlcore.mdp import TabularMDP
from rlcore.seeding import spawn_seeds

__all__ = [
    "EPISODE_LENGTH",
    "EPISODE_RETURN",
    "EPISODE_TIME",
    "GREEDY_RETURN",
    "REGRET",
    "batchable",
    "execute_batch",
    "execute_run",
    "known_model",
    "make_environment",
]

GREEDY_RETURN = "eval/greedy_return"
EPISODE_RETURN = "rollout/episode_return"
EPISODE_LENGTH = "rollout/episode_length"
EPISODE_TIME = "rollout/episode_time"
REGRET = "bandit/regret"


def make_environment(spec: EnvSpec, *, seed: int = 0, vector: bool = False) -> Any:
    """The environment of ``spec``: its registered id made with its kwargs, or the bandit.

    Ids are made through :func:`rlcore.envs.make_registered` (Gymnasium's registry only,
    kwargs checked), as the experiment's preflight made them. ``vector``: a learner's
    training env, the vector env of ``spec.num_envs`` sub-envs where the spec has one
    (:func:`rlcore.envs.make_registered_vector`); evaluations and models take one env.
    """
    if spec.bandit is not None:
        from rlcore.envs import bandits

        family = bandits.BernoulliBandit if spec.bandit == "bernoulli" else bandits.GaussianBandit
        return family(**spec.kwargs, seed=seed)
    if vector and spec.num_envs is not None:
        return make_registered_vector(str(spec.id), spec.num_envs, spec.kwargs)
    return make_registered(str(spec.id), spec.kwargs)


def known_model(env: Any) -> TabularMDP | None:
    """The env's exact model when it has one (rlcore envs, toy text), else None."""
    try:
        return model_of(env)
    except (ValueError, TypeError, AttributeError):
        return None


def execute_run(
    store_path: str,
    run_id: int,
    spec_json: str,
    progress: bool = False,
    *,
    attempt: int | None = None,
) -> str:
    """Run one run and record it in the store at ``store_path``; return its final status.

    ``attempt`` is the run's current attempt (the runner's
    :meth:`~rlcore.experiments.store.ResultsStore.reset_run`; None opens one here). The run's
    rows and its ``finished`` status commit together at the end; an attempt found stale
    (the run was redone since) writes nothing and returns ``"stale"``. Exceptions mark the
    run failed (with the error, its rows dropped) and are not re-raised, except
    KeyboardInterrupt and SystemExit, which mark it failed and propagate. ``progress``
    shows a bar over the run's budget (the serial backend; workers show none).
    """
    spec = RunSpec.from_json(spec_json)
    store = ResultsStore(store_path, verify=False)  # the runner verified it
    try:
        with store.writer(run_id, attempt=attempt) as writer:
            kind = learner_spec(spec.learner).kind
            if kind == "solver":
                result = _solve(spec, writer)
            elif kind == "bandit":
                result = _play_bandit(spec, writer)
            else:
                result = _learn(spec, writer, progress)
            writer.finish(result)
        return "finished"
    except StaleAttemptError:
        return "stale"
    except Exception:
        return "failed"
    finally:
        store.close()


# -- exact solvers ----------------------------------------------------------------------
def _solve(spec: RunSpec, writer: MetricWriter) -> dict[str, Any]:
    env = make_environment(spec.env)
    mdp = known_model(env)
    if mdp is None:
        raise ValueError(f"{spec.env.id!r} has no known model to solve")
    if spec.config.gamma is not None:
        mdp = mdp.with_gamma(spec.config.gamma)
    solver = learner_spec(spec.learner).factory(env, spec.config, spec.seed)
    started = time.perf_counter()
    solution = (
        solver(mdp, tol=spec.config.tol) if spec.learner == "value-iteration" else solver(mdp)
    )
    elapsed = time.perf_counter() - started
    start_value = float(mdp.initial @ solution.values)
    writer.log("solve/iterations", solution.iterations, step=0)
    writer.log("solve/optimal_value", start_value, step=0)
    writer.log("solve/seconds", elapsed, step=0)
    writer.log("solve/converged", float(solution.converged), step=0)
    return {
        **_grid_result(env, mdp, solution.values, solution.policy),
        "optimal_values": solution.values.tolist(),
        "optimal_policy": solution.policy.tolist(),
        "gamma": mdp.gamma,
    }


def _grid_result(env: Any, mdp: TabularMDP, values: Any, policy: Any) -> dict[str, Any]:
    shape = grid_shape(env)
    if shape is not None and shape[0] * shape[1] != mdp.num_states:
        shape = None
    return {
        "values": np.asarray(values, dtype=float).tolist(),
        "policy": np.asarray(policy, dtype=int).tolist(),
        "terminal": mdp.terminal.tolist(),
        "grid_shape": list(shape) if shape is not None else None,
        "arrows": list(action_arrows(env) or []) or None,
    }


# -- learners of an MDP ------------------------------------------------------------------
class _Measurements:
    """Everything measured between chunks: greedy returns, exact metrics, the episodes.

    ``like``: another run's measurements of the same cell, whose evaluation env, model and
    solved reference this one shares (the seeds of a batch; evaluations reset the env with
    their own seed, so sharing it changes nothing).
    """

    def __init__(
        self,
        spec: RunSpec,
        env: Any,
        writer: MetricWriter,
        eval_seed: int,
        like: _Measurements | None = None,
    ) -> None:
        if isinstance(env, gym.vector.VectorEnv):  # the model and the grid: one sub-env's
            env = make_environment(spec.env)
        self.spec, self.writer, self.eval_seed, self.env = spec, writer, eval_seed, env
        self.eval_env: Any
        self.model: TabularMDP | None
        self.diagnostics: ExactDiagnostics | None
        if like is not None:
            self.eval_env, self.model = like.eval_env, like.model
            self.diagnostics = like.diagnostics.fresh() if like.diagnostics is not None else None
        else:
            self.eval_env = make_environment(spec.env) if spec.measure.eval_episodes else None
            self.model = known_model(env) if spec.measure.exact else None
            self.diagnostics = (
                ExactDiagnostics(
                    self.model, every=spec.measure.eval_every, epsilon=spec.measure.epsilon
                )
                if self.model is not None
                else None
            )
        self.episodes_logged = 0
        self.steps_logged = 0
        self.episode_parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.started = time.perf_counter()

    def episodes(self, learner: Any) -> int:
        """Keep the episodes finished since the last call; return the steps taken so far.

        Each episode is logged (by :meth:`write_episodes`) at the step it ended (the sum of
        the lengths so far) with its return, its length and the wall time it was seen at.
        """
        returns, lengths = learner.episode_returns, learner.episode_lengths
        start, end = self.episodes_logged, len(returns)
        if end > start:
            new_lengths = np.asarray(lengths[start:end], dtype=np.int64)
            self.episode_parts.append(
                (np.asarray(returns[start:end], dtype=float), new_lengths,
                 np.full(end - start, time.perf_counter() - self.started))
            )  # fmt: skip
            self.steps_logged += int(new_lengths.sum())
        self.episodes_logged = end
        return int(getattr(learner, "num_timesteps", self.steps_logged))

    def write_episodes(self) -> None:
        """Log every episode kept, as three series (:meth:`MetricWriter.log_series`)."""
        if not self.episode_parts:
            return
        returns, lengths, seen = (
            np.concatenate(part) for part in zip(*self.episode_parts, strict=True)
        )
        steps, episodes = np.cumsum(lengths), np.arange(lengths.size)
        self.writer.log_series(EPISODE_RETURN, steps, episodes, returns)
        self.writer.log_series(EPISODE_LENGTH, steps, episodes, lengths)
        self.writer.log_series(EPISODE_TIME, steps, episodes, seen)
        self.episode_parts = []

    def measure(self, learner: Any, step: int) -> None:
        """Greedy Monte Carlo return, and the exact gap and ||Q - Q*|| where known."""
        episode = self.episodes_logged
        if self.eval_env is not None:
            result = evaluate(
                learner,
                self.eval_env,
                episodes=self.spec.measure.eval_episodes,
                seed=self.eval_seed,
                max_episode_steps=self.spec.measure.eval_max_steps,
            )
            self.writer.log(GREEDY_RETURN, result.mean_return, step=step, episode=episode)
        if self.diagnostics is not None:
            self.diagnostics(learner)
            history = self.diagnostics.history
            for name in (GAP, POLICY_VALUE, VALUE_ERROR):
                if history[name] and np.isfinite(history[name][-1]):
                    self.writer.log(name, history[name][-1], step=step, episode=episode)

    def result(self, learner: Any) -> dict[str, Any]:
        """Final values and policy for heatmaps (known models only)."""
        if self.diagnostics is None or self.model is None:
            return {}
        reference = self.diagnostics.reference(learner)
        policy = (
            np.asarray(learner.policy())
            if callable(getattr(learner, "policy", None))
            else np.array([learner.predict(s) for s in range(self.model.num_states)])
        )
        table = getattr(learner, "q_values", None)
        values = (
            np.max(table, axis=1)
            if isinstance(table, np.ndarray)
            else np.full(self.model.num_states, np.nan)
        )
        return {
            **_grid_result(self.eval_env or self.env, self.model, values, policy),
            "optimal_values": reference.solution.values.tolist(),
            "optimal_policy": reference.solution.policy.tolist(),
            "first_epsilon_optimal_step": self.diagnostics.first_epsilon_optimal_step,
        }


class _MeasurementPoints:
    """The run's callback: measure at every ``eval_every`` budget units (the learn contract).

    For a step budget it asks to be called every ``eval_every`` steps (``every``), for an
    episode budget every ``eval_every`` finished episodes (``every_episodes``); learners
    also call it before their first step, which is the measurement at step 0.
    """

    def __init__(self, measurements: _Measurements, unit: str, every: int) -> None:
        self.measurements = measurements
        if unit == "steps":
            self.every = every
        else:
            self.every_episodes = every
        self.last: tuple[int, int] | None = None

    @property
    def greedy_changes(self) -> bool:
        """Whether the learner should log its greedy policy's changes (the learn contract).

        True while the exact diagnostics look for the first epsilon-optimal step.
        """
        diagnostics = self.measurements.diagnostics
        return diagnostics is not None and diagnostics.greedy_changes

    def __call__(self, learner: Any) -> None:
        step = self.measurements.episodes(learner)
        self.measurements.measure(learner, step)
        self.last = (step, len(learner.episode_returns))


def _learn(spec: RunSpec, writer: MetricWriter, progress: bool = False) -> dict[str, Any]:
    """One learner's run: its whole budget in one ``learn`` call, measured by the callback."""
    assert spec.budget is not None
    learner_seed, eval_seed = spawn_seeds(spec.seed, 2)
    env = make_environment(spec.env, vector=True)
    learner = learner_spec(spec.learner).factory(env, spec.config, learner_seed)
    measurements = _Measurements(spec, env, writer, eval_seed)
    unit, amount = spec.budget.unit, spec.budget.amount
    points = _MeasurementPoints(measurements, unit, spec.measure.eval_every)
    budget = {"total_steps": amount} if unit == "steps" else {"episodes": amount}
    learner.learn(**budget, callback=points, progress=progress)
    step = measurements.episodes(learner)
    if points.last != (step, len(learner.episode_returns)):  # the end, between two points
        measurements.measure(learner, step)
    measurements.write_episodes()
    return measurements.result(learner)


# -- the seeds of a cell as one batch -----------------------------------------------------
def batchable(spec: RunSpec) -> bool:
    """Whether ``spec``'s cell may run as one batch (:func:`execute_batch`).

    Its learner's registry row says so and its budget is in steps. A tabular learner also
    needs epsilon-greedy or greedy exploration and ``fast=True``; DQN a configuration
    :class:`~rlcore.deep.BatchedDQN` takes (:func:`rlcore.deep.config.batch_refusal`);
    REINFORCE the MLP softmax policy (:class:`~rlcore.policy_search.BatchedReinforce`).
    Seeds on vector envs (``num_envs``) step as one batch of vector envs, each as alone.
    Whether the env can be batched is known only once made: :func:`execute_batch` runs the
    seeds one by one when it cannot.
    """
    row, config = learner_spec(spec.learner), spec.config
    if not (row.batched and spec.budget is not None and spec.budget.unit == "steps"):
        return False
    if row.class_name == "DQN":
        from rlcore.deep.config import batch_refusal

        return batch_refusal(config) is None
    if row.class_name == "Reinforce":
        return config.policy in ("auto", "mlp_softmax")
    return (
        getattr(config, "exploration", None) in ("epsilon_greedy", "greedy")
        and getattr(config, "fast", False) is True
    )


def execute_batch(store_path: str, runs: list[tuple[int, str, int]]) -> list[str]:
    """Run the runs of one cell, ``(run id, run JSON, attempt)`` each, as one batch.

    Every seed learns and is measured exactly as :func:`execute_run` would (the batched
    kernel gives each seed its single run's trajectory, and the measurements are taken at
    the same points through :class:`~rlcore.tabular.batched.SeedView`), so each run's rows
    and result equal those of the run alone, wall times aside. The runs start in one
    transaction and finish in one (each fenced by its attempt), so an interrupted batch
    leaves none of them finished and the next runner redoes the batch. A failure fails every
    run of the batch with the same error. Returns each run's status.
    """
    specs = [RunSpec.from_json(text) for _, text, _ in runs]
    learn = _batch_learning(specs[0])
    if learn is None:
        return [execute_run(store_path, run, text, attempt=attempt)
                for run, text, attempt in runs]  # fmt: skip
    store = ResultsStore(store_path, verify=False)  # the runner verified it
    try:
        started = store.start_runs([(run, attempt) for run, _, attempt in runs])
        statuses = ["finished" if ok else "stale" for ok in started]
        live = [index for index, ok in enumerate(started) if ok]
        writers = [MetricWriter(store, runs[i][0], runs[i][2], batch_size=1 << 62) for i in live]
        try:
            results = learn([specs[i] for i in live], writers) if live else []
        except BaseException as error:
            for writer in writers:
                writer.fail(f"{type(error).__name__}: {error}")
            if not isinstance(error, Exception):
                raise
            return ["failed" if ok else "stale" for ok in started]
        finished = [writer.finished_attempt(result)
                    for writer, result in zip(writers, results, strict=True)]  # fmt: skip
        for index, ok in zip(live, store.finish_attempts(finished), strict=True):
            statuses[index] = "finished" if ok else "stale"
        return statuses
    finally:
        store.close()


def _batch_learning(first: RunSpec) -> Any:
    """How a cell's seeds learn together, ``learn(specs, writers) -> results``; None: alone."""
    env = make_environment(first.env)
    if learner_spec(first.learner).class_name == "DQN":
        from rlcore.deep.config import batch_refusal

        if batch_refusal(first.config, env.observation_space, env.action_space) is not None:
            return None
        return _learn_dqn_batch
    if learner_spec(first.learner).class_name == "Reinforce":
        box = isinstance(env.observation_space, gym.spaces.Box)
        discrete = isinstance(env.action_space, gym.spaces.Discrete)
        return _learn_reinforce_batch if box and discrete else None  # the MLP softmax's spaces
    from rlcore.tabular.simulator import kernel_env

    if isinstance(kernel_env(env), str):
        return None
    return lambda specs, writers: _learn_batch(specs, env, writers)


def _learn_batch(
    specs: list[RunSpec], env: Any, writers: list[MetricWriter]
) -> list[dict[str, Any]]:
    """The seeds of one cell, stepped together, measured as :func:`_learn` measures one."""
    from rlcore.tabular.batched import BatchedRun

    first = specs[0]
    assert first.budget is not None
    seeds = [spawn_seeds(spec.seed, 2) for spec in specs]
    measurements: list[_Measurements] = []
    for spec, writer, (_, eval_seed) in zip(specs, writers, seeds, strict=True):
        like = measurements[0] if measurements else None
        measurements.append(_Measurements(spec, env, writer, eval_seed, like))
    batch = BatchedRun(
        env,
        seeds=[learner_seed for learner_seed, _ in seeds],
        learner=learner_spec(first.learner).learner_class,
        config=first.config,
        greedy_changes=measurements[0].diagnostics is not None,
    )
    every, amount = first.measure.eval_every, first.budget.amount
    points = list(range(0, amount + 1, every))
    if points[-1] != amount:  # the end, between two points
        points.append(amount)
    shared = measurements[0].diagnostics
    for target in points:
        batch.advance(target)
        if shared is not None:  # every seed's policies evaluated in one go, then looked up
            shared.prepare([(m.diagnostics, view) for m, view in zip(measurements, batch.views,
                                                                     strict=True)
                            if m.diagnostics is not None])  # fmt: skip
        for measured, view in zip(measurements, batch.views, strict=True):
            measured.measure(view, measured.episodes(view))
            if measured.diagnostics is not None and not measured.diagnostics.greedy_changes:
                view.greedy_log = None  # found: this seed logs no more
    results = []
    for measured, view in zip(measurements, batch.views, strict=True):
        measured.write_episodes()
        results.append(measured.result(view))
    return results


class _BatchPoints:
    """A BatchedDQN's callback: every seed measured at every ``every`` steps, as alone."""

    def __init__(self, measurements: list[_Measurements], every: int) -> None:
        self.measurements, self.every = measurements, every
        self.last = -1

    def __call__(self, batch: Any) -> None:
        for measured, learner in zip(self.measurements, batch.learners, strict=True):
            measured.measure(learner, measured.episodes(learner))
        self.last = batch.num_timesteps


def _seed_learners(
    specs: list[RunSpec], writers: list[MetricWriter]
) -> tuple[list[Any], list[_Measurements]]:
    """Each run's learner and measurements, built as :func:`_learn` builds them alone."""
    row = learner_spec(specs[0].learner)
    learners: list[Any] = []
    measurements: list[_Measurements] = []
    for spec, writer in zip(specs, writers, strict=True):
        learner_seed, eval_seed = spawn_seeds(spec.seed, 2)
        env = make_environment(spec.env, vector=True)
        learners.append(row.factory(env, spec.config, learner_seed))
        like = measurements[0] if measurements else None
        measurements.append(_Measurements(spec, learners[-1].env, writer, eval_seed, like))
    return learners, measurements


def _results(learners: list[Any], measurements: list[_Measurements]) -> list[dict[str, Any]]:
    results = []
    for measured, learner in zip(measurements, learners, strict=True):
        measured.write_episodes()
        results.append(measured.result(learner))
    return results


def _learn_dqn_batch(specs: list[RunSpec], writers: list[MetricWriter]) -> list[dict[str, Any]]:
    """The seeds of one DQN cell as one :class:`~rlcore.deep.BatchedDQN`.

    Each is measured as :func:`_learn` measures it alone (the same learner, callback points
    and evaluations).
    """
    from rlcore.deep import BatchedDQN

    first = specs[0]
    assert first.budget is not None
    learners, measurements = _seed_learners(specs, writers)
    batch = BatchedDQN.from_learners(learners)
    points = _BatchPoints(measurements, first.measure.eval_every)
    batch.learn(first.budget.amount, callback=points)
    if points.last != batch.num_timesteps:  # the end, between two points
        points(batch)
    return _results(batch.learners, measurements)


class _SeedPoints:
    """A BatchedReinforce's callback: each seed's own :class:`_MeasurementPoints`."""

    def __init__(self, points: dict[int, _MeasurementPoints], every: int) -> None:
        self.points, self.every = points, every

    def __call__(self, learner: Any) -> None:
        self.points[id(learner)](learner)


def _learn_reinforce_batch(
    specs: list[RunSpec], writers: list[MetricWriter]
) -> list[dict[str, Any]]:
    """The seeds of one REINFORCE cell as one :class:`~rlcore.policy_search.BatchedReinforce`.

    Each is measured where and as :func:`_learn` measures it alone.
    """
    from rlcore.policy_search import BatchedReinforce

    first = specs[0]
    assert first.budget is not None
    learners, measurements = _seed_learners(specs, writers)
    every = first.measure.eval_every
    points = {id(learner): _MeasurementPoints(measured, "steps", every)
              for learner, measured in zip(learners, measurements, strict=True)}  # fmt: skip
    BatchedReinforce.from_learners(learners).learn(
        first.budget.amount, callback=_SeedPoints(points, every)
    )
    for learner, measured in zip(learners, measurements, strict=True):
        step = measured.episodes(learner)
        if points[id(learner)].last != (step, len(learner.episode_returns)):  # the end
            measured.measure(learner, step)
    return _results(learners, measurements)


# -- bandits ----------------------------------------------------------------------------
def _play_bandit(spec: RunSpec, writer: MetricWriter) -> dict[str, Any]:
    from rlcore.bandits import lai_robbins_bound, run_bandit

    assert spec.budget is not None
    agent_seed, env_seed = spawn_seeds(spec.seed, 2)
    env = make_environment(spec.env, seed=env_seed)
    agent = learner_spec(spec.learner).factory(env, spec.config, agent_seed)
    horizon = spec.budget.amount
    result = run_bandit(env, agent, horizon, seed=env_seed)
    every = spec.measure.eval_every
    rounds = sorted({*range(every, horizon + 1, every), horizon})
    for turn in rounds:
        writer.log(REGRET, float(result.regret[turn - 1]), step=turn)
    rewards = np.cumsum(result.rewards)
    for turn in rounds:
        writer.log("bandit/average_reward", float(rewards[turn - 1] / turn), step=turn)
    summary: dict[str, Any] = {
        "means": list(spec.env.kwargs["means"]),
        "final_regret": result.final_regret,
    }
    if spec.env.bandit == "bernoulli":
        summary["lai_robbins"] = lai_robbins_bound(spec.env.kwargs["means"], horizon)
    return summary

