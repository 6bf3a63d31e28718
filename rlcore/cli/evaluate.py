"""``rlcore evaluate MODEL --env ENV_ID``: judge a saved learner, by Monte Carlo and exactly."""

from __future__ import annotations

import importlib
from typing import Any

import click
import numpy as np

from rlcore.cli.environments import env_model, format_policy, make_env, parse_env_kwargs
from rlcore.evaluation import evaluate as monte_carlo
from rlcore.evaluation import optimality_gap
from rlcore.experiments.registry import LEARNERS
from rlcore.saving import load_file

__all__ = ["SAVED_LEARNERS", "evaluate", "load_learner", "print_evaluation"]

#: Saved class name -> "module:Class" that loads it: the registry's learners of an MDP.
SAVED_LEARNERS: dict[str, str] = {
    row.class_name: row.learner for row in LEARNERS.values() if row.kind == "mdp"
}


def load_learner(path: str, env: Any) -> Any:
    """Load the learner saved at ``path`` with the class its file names (one format for all)."""
    saved = load_file(path)  # FileFormatError (a ValueError) names the file and the problem
    if saved.learner not in SAVED_LEARNERS:
        known = ", ".join(SAVED_LEARNERS)
        raise click.ClickException(
            f"{path!r} holds a {saved.learner}, which rlcore evaluate cannot judge (it judges: "
            f"{known})"
        )
    module, _, class_name = SAVED_LEARNERS[saved.learner].partition(":")
    return getattr(importlib.import_module(module), class_name).load(path, env=env)


def print_evaluation(
    learner: Any, env_id: str, env_kwargs: dict[str, Any], episodes: int, seed: int
) -> None:
    """Print the greedy policy's Monte Carlo return and, where the model is known, its exact gap."""
    env = make_env(env_id, env_kwargs)
    result = monte_carlo(learner, env, episodes=episodes, seed=seed)
    click.echo(
        f"greedy evaluation: mean return {result.mean_return:.4g} "
        f"(+/- {result.standard_error:.2g}) over {episodes} episodes"
    )
    try:
        mdp = env_model(env, getattr(learner, "gamma", None))
    except click.UsageError:
        click.echo("exact optimality gap: not available (the env's model is unknown)")
        return
    if callable(getattr(learner, "policy", None)):
        policy = np.asarray(learner.policy())
    else:
        policy = np.array([learner.predict(state) for state in range(mdp.num_states)])
    click.echo("greedy policy:")
    click.echo(format_policy(env, mdp, policy))
    click.echo(
        f"exact optimality gap V*(s0) - V^pi(s0): {optimality_gap(mdp, policy):.6g} "
        f"(gamma = {mdp.gamma:g})"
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
@click.option("--episodes", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
def evaluate(
    model: str, env_id: str, env_kwargs: tuple[str, ...], episodes: int, seed: int
) -> None:
    """Evaluate the learner saved in MODEL (by ``rlcore train ... --save``) on ENV_ID."""
    kwargs = parse_env_kwargs(env_kwargs)
    learner = load_learner(model, make_env(env_id, kwargs))
    click.echo(f"{type(learner).__name__} from {model}")
    print_evaluation(learner, env_id, kwargs, episodes, seed)
