"""``rlcore evaluate MODEL --env ENV_ID``: judge a saved learner, by Monte Carlo and exactly.

The evaluation-seed rule, shared with ``rlcore train`` (its ``--eval-seed``) and
``rlcore play``: the greedy episodes' first reset is ``env.reset(seed=SEED)`` (default 0) and
later resets continue the env's generator (:func:`rlcore.evaluation.evaluate`), so the same
model, episodes and seed give the same figures in every command, and each prints the seed
it used. The mean return is printed with its 95% bootstrap interval over the episodes
(:mod:`rlcore.cli.intervals`).
"""

from __future__ import annotations

import importlib
from typing import Any

import click
import numpy as np

from rlcore.cli.environments import env_model, format_policy, make_env, parse_env_kwargs
from rlcore.cli.intervals import bootstrap_estimate, interval_name, interval_text, number_text
from rlcore.evaluation import ExactReference
from rlcore.evaluation import evaluate as monte_carlo
from rlcore.experiments.registry import LEARNERS
from rlcore.saving import load_file

__all__ = [
    "EVAL_SEED",
    "MAX_SUB_ENVS",
    "SAVED_LEARNERS",
    "evaluate",
    "greedy_policy_of",
    "load_learner",
    "print_evaluation",
]

#: Saved class name -> "module:Class" that loads it: the registry's learners of an MDP.
SAVED_LEARNERS: dict[str, str] = {
    row.class_name: row.learner for row in LEARNERS.values() if row.kind == "mdp"
}
#: The most sub-envs ``load_learner`` builds for a file saved with a vector env: a file's
#: count is data, and this many CartPoles take a second (load larger ones with your own env).
MAX_SUB_ENVS = 4096
#: The default evaluation seed of ``train``, ``evaluate`` and ``play``: the first reset's.
EVAL_SEED = 0


def load_learner(path: str, env_id: str, kwargs: dict[str, Any]) -> Any:
    """Load the learner saved at ``path`` with the class its file names (one format for all).

    It is loaded onto ``env_id`` made with ``kwargs``: one env, or a vector env of as many
    sub-envs as it was trained on (``rlcore train --num-envs``).
    """
    saved = load_file(path)  # FileFormatError (a ValueError) names the file and the problem
    if saved.learner not in SAVED_LEARNERS:
        known = ", ".join(SAVED_LEARNERS)
        raise click.ClickException(
            f"{path!r} holds a {saved.learner}, which rlcore cannot load as a learner of an MDP "
            f"(it loads: {known})"
        )
    vector = saved.state.get("vector")
    num_envs = vector.get("num_envs") if isinstance(vector, dict) else None
    if vector is not None and (isinstance(num_envs, bool) or not isinstance(num_envs, int)
                               or not 1 <= num_envs <= MAX_SUB_ENVS):  # fmt: skip
        raise saved.error(
            f"its vector env's num_envs must be an integer in [1, {MAX_SUB_ENVS}] (the sub-envs "
            f"this command builds to load it); got {num_envs!r}"
        )
    env = make_env(env_id, kwargs, num_envs)
    module, _, class_name = SAVED_LEARNERS[saved.learner].partition(":")
    return getattr(importlib.import_module(module), class_name).load(path, env=env)


def greedy_policy_of(learner: Any, num_states: int) -> np.ndarray:
    """The learner's greedy policy, shape (S,): its ``policy()``, else ``predict`` per state."""
    if callable(getattr(learner, "policy", None)):
        return np.asarray(learner.policy())
    return np.array([learner.predict(state) for state in range(num_states)])


def print_evaluation(
    learner: Any, env_id: str, env_kwargs: dict[str, Any], episodes: int, seed: int
) -> None:
    """Print the greedy policy's Monte Carlo return and, where the model is known, its exact gap.

    The Monte Carlo return is undiscounted; V^pi(s0) and V*(s0) are exact and discounted at
    the learner's gamma.
    """
    env = make_env(env_id, env_kwargs)
    result = monte_carlo(learner, env, episodes=episodes, seed=seed)
    estimate = bootstrap_estimate(result.returns.tolist())
    interval = interval_text(estimate)
    if interval:
        interval = f", {interval_name(episodes, 'episode')} {interval}"
    click.echo(f"greedy evaluation: {episodes} episodes from evaluation seed {seed}")
    click.echo(f"  undiscounted return: mean {number_text(estimate.mean)}{interval}")
    try:
        mdp = env_model(env, getattr(learner, "gamma", None))
    except click.UsageError:
        click.echo("exact optimality gap: not available (the env's model is unknown)")
        return
    policy = greedy_policy_of(learner, mdp.num_states)
    reference = ExactReference(mdp)
    policy_value = reference.policy_value(policy)
    click.echo("greedy policy:")
    click.echo(format_policy(env, mdp, policy))
    click.echo(
        f"exact optimality gap V*(s0) - V^pi(s0): "
        f"{reference.optimal_start_value - policy_value:.6g} (gamma = {mdp.gamma:g})"
    )
    click.echo(
        f"  exact discounted values: V^pi(s0) = {policy_value:.6g}, "
        f"V*(s0) = {reference.optimal_start_value:.6g}"
    )


@click.command()
@click.argument("model", type=click.Path(exists=True, dir_okay=False))
@click.option("--env", "env_id", required=True, help="A Gymnasium id, e.g. FrozenLake-v1.")
@click.option(
    "--env-kwarg",
    "env_kwargs",
    multiple=True,
    metavar="KEY=VALUE",
    help="Keyword argument for gymnasium.make (repeatable).",
)
@click.option("--episodes", type=click.IntRange(min=1), default=100, show_default=True,
              help="Greedy Monte Carlo evaluation episodes.")
@click.option("--seed", type=click.IntRange(min=0), default=EVAL_SEED, show_default=True,
              help="Evaluation seed: the first episode's reset seed; later episodes continue "
              "its generator (the rule of rlcore train's --eval-seed).")
def evaluate(
    model: str, env_id: str, env_kwargs: tuple[str, ...], episodes: int, seed: int
) -> None:
    """Evaluate the learner saved in MODEL (by rlcore train ... --save) on ENV_ID.

    Prints the greedy policy's mean undiscounted return with its 95% bootstrap interval over
    the episodes, and, where the env's model is known, the policy and its exact gap.
    """
    kwargs = parse_env_kwargs(env_kwargs)
    learner = load_learner(model, env_id, kwargs)
    click.echo(f"{type(learner).__name__} from {model}")
    print_evaluation(learner, env_id, kwargs, episodes, seed)
