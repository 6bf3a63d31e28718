"""``rlcore bandit``: play a bandit agent over many seeds and report regret against the bound.

Example: ``rlcore bandit --agent thompson --means 0.1,0.5,0.9 --horizon 100000 --seeds 100``.

The final regret is printed as its mean over seeds with the 95% bootstrap interval over the
seeds (:mod:`rlcore.cli.intervals`, the interval every command prints), beside the
Lai-Robbins bound, an asymptotic lower bound: at a finite horizon a good agent's regret can
lie below it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
import numpy as np
from tqdm import tqdm

from rlcore.bandits import (
    KLUCB,
    UCB1,
    BatchedBanditResult,
    EpsilonGreedy,
    ExploreThenCommit,
    ThompsonSampling,
    lai_robbins_bound,
    run_bandit,
    run_bandit_batch,
)
from rlcore.cli.environments import check_output_file
from rlcore.cli.intervals import bootstrap_estimate, interval_name, interval_text, number_text
from rlcore.cli.suggestions import SuggestingChoice
from rlcore.envs.bandits import BernoulliBandit
from rlcore.seeding import spawn_seeds

__all__ = ["AGENTS", "bandit"]

AgentFactory = Callable[[int, dict[str, Any], int], Any]

AGENTS: dict[str, AgentFactory] = {
    "epsilon-greedy": lambda arms, options, seed: EpsilonGreedy(
        arms, options["epsilon"], seed=seed
    ),
    "explore-then-commit": lambda arms, options, seed: ExploreThenCommit(
        arms, options["explore_steps"], seed=seed
    ),
    "ucb1": lambda arms, options, seed: UCB1(arms, seed=seed),
    "kl-ucb": lambda arms, options, seed: KLUCB(arms, seed=seed),
    "thompson": lambda arms, options, seed: ThompsonSampling(arms, seed=seed),
}
"""The agents the command can run, by name: ``factory(num_arms, options, seed)``."""

_BLOCK = 100  # seeds per batched block (and per progress-bar step)
#: Memory a round of an online run holds until the run ends (arm, reward, regret and the
#: Python lists behind them), and the most ``--online`` may ask for.
ONLINE_BYTES_PER_ROUND = 64
MEMORY_LIMIT = 4 * 2**30


def _parse_means(_context: click.Context, _parameter: click.Parameter, text: str) -> list[float]:
    try:
        means = [float(part) for part in text.split(",")]
    except ValueError:
        raise click.ClickException(
            f"--means: expected comma-separated numbers; got {text!r}"
        ) from None
    for arm, mean in enumerate(means):
        if not 0.0 <= mean <= 1.0:
            raise click.ClickException(f"--means: means[{arm}] must be in [0, 1]; got {mean}")
    return means


def _play(
    means: list[float], agent: str, options: dict[str, Any], horizon: int, seeds: int,
    seed: int, online: bool,
) -> BatchedBanditResult:
    """Play ``seeds`` runs, ``_BLOCK`` seeds at a time, with a progress bar over seeds."""
    env, histories, totals = BernoulliBandit(means), [], []
    rounds = np.arange(1, horizon + 1) if online else np.empty(0, dtype=np.int64)
    with tqdm(total=seeds, desc=f"{agent}", unit="seed") as bar:
        for block, child in enumerate(spawn_seeds(seed, -(-seeds // _BLOCK))):
            size = min(_BLOCK, seeds - block * _BLOCK)
            if online:
                runs = [run_bandit(env, AGENTS[agent](len(means), options, run_seed), horizon,
                                   seed=run_seed) for run_seed in spawn_seeds(child, size)]
                histories.append(np.stack([run.regret for run in runs]))
                totals.append(np.array([run.rewards.sum() for run in runs]))
            else:
                result = run_bandit_batch(env, AGENTS[agent](len(means), options, 0), horizon,
                                          num_seeds=size, seed=child, block_size=size)
                rounds = result.rounds
                histories.append(result.regret)
                totals.append(result.total_rewards)
            bar.update(size)
    if online:
        keep = np.unique(np.append(np.arange(max(1, horizon // 1000), horizon + 1,
                                             max(1, horizon // 1000)), horizon)) - 1
        return BatchedBanditResult(rounds[keep], np.concatenate(histories)[:, keep],
                                   np.concatenate(totals))
    return BatchedBanditResult(rounds, np.concatenate(histories), np.concatenate(totals))


@click.command("bandit")
@click.option("--agent", type=SuggestingChoice(sorted(AGENTS)), default="thompson",
              show_default=True)
@click.option("--means", callback=_parse_means, default="0.1,0.5,0.9", show_default=True,
              help="Comma-separated Bernoulli means, one per arm.")
@click.option("--horizon", type=click.IntRange(min=1), default=10_000, show_default=True)
@click.option("--seeds", type=click.IntRange(min=1), default=100, show_default=True)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True)
@click.option("--epsilon", type=click.FloatRange(0, 1), default=0.1, show_default=True)
@click.option("--explore-steps", type=click.IntRange(min=0), default=100, show_default=True)
@click.option("--online", is_flag=True, help="Play each seed round by round instead of batched.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the regret plot (PNG) here.")
def bandit(
    agent: str, means: list[float], horizon: int, seeds: int, seed: int, epsilon: float,
    explore_steps: int, online: bool, plot: Path | None,
) -> None:
    """Play a bandit agent on Bernoulli arms and compare its regret with the Lai-Robbins bound."""
    check_output_file(plot, "--plot")
    if online and horizon * ONLINE_BYTES_PER_ROUND > MEMORY_LIMIT:
        raise click.ClickException(
            f"--online with --horizon {horizon} needs about "
            f"{horizon * ONLINE_BYTES_PER_ROUND / 2**30:.1f} GiB ({ONLINE_BYTES_PER_ROUND} bytes "
            f"a round); the limit is {MEMORY_LIMIT / 2**30:.0f} GiB: lower --horizon, or play "
            "batched (drop --online), which keeps 1000 points of each curve"
        )
    options = {"epsilon": epsilon, "explore_steps": explore_steps}
    result = _play(means, agent, options, horizon, seeds, seed, online)
    estimate = bootstrap_estimate(result.final_regret.tolist())
    interval = interval_text(estimate)
    bound = lai_robbins_bound(means, horizon)
    click.echo(f"agent {agent}, means {means}, horizon {horizon}, {seeds} seeds")
    click.echo(
        f"final regret: mean {number_text(estimate.mean)}"
        + (f", {interval_name(seeds, 'seed')} {interval}" if interval else "")
    )
    ratio = f"{estimate.mean / bound:.2f}" if bound > 0 else "n/a"
    click.echo(
        f"Lai-Robbins bound at T={horizon}: {bound:.2f} (regret / bound = {ratio}); an "
        "asymptotic lower bound: finite-horizon regret can lie below it"
    )
    if plot is not None:
        from rlcore.bandits.plots import plot_regret

        plot_regret({agent: result}, means, plot)
        click.echo(f"wrote {plot}")
