"""``rlcore solve ENV_ID``: solve a tabular environment exactly."""

from __future__ import annotations

import time

import click

from rlcore.cli.environments import env_model, format_policy, make_env, parse_env_kwargs
from rlcore.mdp import policy_iteration, value_iteration

__all__ = ["solve"]

_SOLVERS = {"value-iteration": value_iteration, "policy-iteration": policy_iteration}


@click.command()
@click.argument("env_id")
@click.option(
    "--gamma",
    type=click.FloatRange(0.0, 1.0),
    default=None,
    help="Discount (default: an rlcore env's own, 0.99 for Gymnasium's).",
)
@click.option(
    "--method", type=click.Choice(sorted(_SOLVERS)), default="value-iteration", show_default=True
)
@click.option(
    "--tol",
    type=click.FloatRange(min=0.0, min_open=True),
    default=1e-8,
    show_default=True,
    help="Value-iteration tolerance on V*.",
)
@click.option(
    "--env-kwarg",
    "env_kwargs",
    multiple=True,
    metavar="KEY=VALUE",
    help="Keyword argument for gymnasium.make (repeatable).",
)
def solve(
    env_id: str, gamma: float | None, method: str, tol: float, env_kwargs: tuple[str, ...]
) -> None:
    """Solve ENV_ID exactly; print V*(s0), iterations, time and the greedy policy.

    ENV_ID is a Gymnasium id with a known model: rlcore/Hallway-v0, rlcore/GridWorld-v0,
    FrozenLake-v1, CliffWalking-v1, Taxi-v4, ...
    """
    env = make_env(env_id, parse_env_kwargs(env_kwargs))
    mdp = env_model(env, gamma)
    start = time.perf_counter()
    try:
        solution = (
            value_iteration(mdp, tol=tol, progress=True)  # a bar once it has run a second
            if method == "value-iteration"
            else policy_iteration(mdp)
        )
    except ValueError as error:
        raise click.UsageError(str(error)) from None
    elapsed = time.perf_counter() - start
    start_value = float(mdp.initial @ solution.values)
    click.echo(
        f"{env_id}: {mdp.num_states} states, {mdp.num_actions} actions, gamma = {mdp.gamma:g}"
    )
    click.echo(
        f"V*(s0) = {start_value:.6g}  ({method}, {solution.iterations} iterations, "
        f"{'converged' if solution.converged else 'NOT converged'}, {elapsed * 1e3:.2f} ms)"
    )
    click.echo("greedy policy:")
    click.echo(format_policy(env, mdp, solution.policy))
