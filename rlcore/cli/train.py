"""``rlcore train LEARNER``: train a learner on a Gymnasium env and report how it did.

Example: ``rlcore train q-learning --env FrozenLake-v1 --steps 200000 --seed 0``.

The learners come from one table, :data:`TRAINERS`: a row names the learner, its options
(click options) and a factory; adding a learner (dyna-q, dqn, ...) adds one row.
At the end the command prints the greedy policy (arrows for grid envs), the return earned
while learning, a Monte Carlo evaluation of the greedy policy and, where the env's model is
known, the exact optimality gap V*(s0) - V^pi(s0) at the learner's discount.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import click
import gymnasium as gym
import numpy as np

from rlcore.cli.environments import check_output_file, make_env, parse_env_kwargs
from rlcore.cli.evaluate import print_evaluation
from rlcore.model_based import DynaQ, ModelBasedAgent, PrioritizedSweeping
from rlcore.tabular import ExpectedSarsa, QLearning, Sarsa, parse_schedule

__all__ = ["TRAINERS", "Trainer", "train"]


def _schedule(_context: click.Context, parameter: click.Parameter, text: str) -> Any:
    try:
        return parse_schedule(text)
    except ValueError as error:
        raise click.BadParameter(str(error), param_hint=f"--{parameter.name}") from None


@dataclass(frozen=True)
class Trainer:
    """One row of the learner table: how to build it and which options it takes."""

    build: Callable[[gym.Env[Any, Any], dict[str, Any], int], Any]
    """``build(env, options, seed) -> learner`` (options: the parsed click options)."""
    options: tuple[click.Option, ...]
    """The learner's own options."""
    summary: str
    """One line for ``--help``."""


TABULAR_OPTIONS = (
    click.Option(["--learning-rate"], default="0.1", show_default=True, callback=_schedule,
                 help="alpha: a number or a schedule (linear:1,0.05,10000, visit_count:0.8)."),
    click.Option(["--epsilon"], default="0.1", show_default=True, callback=_schedule,
                 help="epsilon-greedy's epsilon: a number or a schedule."),
    click.Option(["--gamma"], type=click.FloatRange(0.0, 1.0), default=0.99, show_default=True,
                 help="The discount."),
    click.Option(["--q-init"], type=float, default=0.0, show_default=True,
                 help="Initial Q-value (large values explore optimistically)."),
)


def _tabular(cls: type[Any]) -> Callable[[gym.Env[Any, Any], dict[str, Any], int], Any]:
    def build(env: gym.Env[Any, Any], options: dict[str, Any], seed: int) -> Any:
        return cls(env, learning_rate=options["learning_rate"], gamma=options["gamma"],
                   epsilon=options["epsilon"], q_init=options["q_init"], seed=seed)

    return build


#: learner name -> how to build it: the one table the command is made from.
TRAINERS: dict[str, Trainer] = {
    "q-learning": Trainer(_tabular(QLearning), TABULAR_OPTIONS, "Tabular Q-learning."),
    "sarsa": Trainer(_tabular(Sarsa), TABULAR_OPTIONS, "Tabular SARSA (on-policy)."),
    "expected-sarsa": Trainer(_tabular(ExpectedSarsa), TABULAR_OPTIONS, "Tabular expected SARSA."),
    "model-based": Trainer(
        lambda env, options, seed: ModelBasedAgent(
            env, gamma=options["gamma"], epsilon=options["epsilon"],
            exploration=options["exploration"], known_threshold=options["known_threshold"],
            max_reward=options["max_reward"], seed=seed,
        ),
        (
            *TABULAR_OPTIONS[1:3],
            click.Option(["--exploration"], default="epsilon_greedy", show_default=True,
                         type=click.Choice(["epsilon_greedy", "rmax"]),
                         help="epsilon-greedy, or R-max optimism for unknown pairs."),
            click.Option(["--known-threshold"], type=click.IntRange(min=1), default=5,
                         show_default=True, help="R-max's m: visits before a pair is known."),
            click.Option(["--max-reward"], type=float, default=None,
                         help="R-max's r_max (default: the largest reward of env.mdp)."),
        ),
        "Model-based: re-plan on the estimated MDP by value iteration.",
    ),
    "dyna-q": Trainer(
        lambda env, options, seed: DynaQ(
            env, learning_rate=options["learning_rate"], gamma=options["gamma"],
            epsilon=options["epsilon"], q_init=options["q_init"],
            planning_steps=options["planning_steps"], seed=seed,
        ),
        (
            *TABULAR_OPTIONS,
            click.Option(["--planning-steps"], type=click.IntRange(min=0), default=10,
                         show_default=True, help="Simulated updates per real step (n)."),
        ),
        "Dyna-Q: Q-learning plus n model-replay updates per real step.",
    ),
    "prioritized-sweeping": Trainer(
        lambda env, options, seed: PrioritizedSweeping(
            env, gamma=options["gamma"], epsilon=options["epsilon"], q_init=options["q_init"],
            seed=seed,
        ),
        TABULAR_OPTIONS[1:],
        "Prioritized sweeping: model backups ordered by their change.",
    ),
    "dqn": Trainer(
        lambda env, options, seed: __import__("rlcore.deep", fromlist=["DQN"]).DQN(
            env, architecture=options["architecture"], gamma=options["gamma"], seed=seed
        ),
        (
            click.Option(["--architecture"], default="shared", show_default=True,
                         type=click.Choice(["shared", "per_action", "per_state", "state_action"]),
                         help="Q-network layout (Concept 37)."),
            TABULAR_OPTIONS[2],
        ),
        "Deep Q-learning (DQN): replay window and target network (needs torch).",
    ),
    "fitted-q": Trainer(
        lambda env, options, seed: __import__("rlcore.deep", fromlist=["FittedQ"]).FittedQ(
            env, points_per_iteration=options["points_per_iteration"], gamma=options["gamma"],
            epsilon=options["epsilon"], seed=seed,
        ),
        (
            click.Option(["--points-per-iteration"], type=click.IntRange(min=1), default=1000,
                         show_default=True, help="m: experiences gathered per fit."),
            *TABULAR_OPTIONS[1:3],
        ),
        "Fitted Q-learning: gather m points with Q_old, fit Q_new from scratch (needs torch).",
    ),
    "finite-difference": Trainer(
        lambda env, options, seed: __import__(
            "rlcore.policy_search", fromlist=["FiniteDifference"]
        ).FiniteDifference(
            env, options["policy"], step_size=options["step_size"],
            perturbation=options["perturbation"],
            episodes_per_estimate=options["episodes_per_estimate"], central=options["central"],
            gamma=options["gamma"], seed=seed,
        ),
        (
            click.Option(["--policy"], default="auto", show_default=True,
                         type=click.Choice(["auto", "tabular_softmax", "linear_softmax",
                                            "linear_gaussian", "mlp_softmax"]),
                         help="P(a | s; theta); auto: linear softmax, tabular or Gaussian."),
            click.Option(["--step-size"], type=float, default=0.1, show_default=True,
                         help="eta of theta <- theta + eta grad R."),
            click.Option(["--perturbation"], type=float, default=0.1, show_default=True,
                         help="epsilon of Key Equation 48 (> 0)."),
            click.Option(["--episodes-per-estimate"], type=click.IntRange(min=1), default=2,
                         show_default=True, help="Episodes averaged for each return."),
            click.Option(["--central/--forward"], default=False, show_default=True,
                         help="Central or forward differences."),
            TABULAR_OPTIONS[2],
        ),
        "Finite-difference policy gradient ascent (Key Equation 48).",
    ),
    "reinforce": Trainer(
        lambda env, options, seed: __import__(
            "rlcore.policy_search", fromlist=["Reinforce"]
        ).Reinforce(
            env, options["policy"], learning_rate=options["learning_rate"],
            baseline=False if options["baseline"] == "none" else options["baseline"],
            gamma=options["gamma"], seed=seed,
        ),
        (
            click.Option(["--policy"], default="auto", show_default=True,
                         type=click.Choice(["auto", "tabular_softmax", "linear_softmax",
                                            "linear_gaussian", "mlp_softmax"]),
                         help="P(a | s; theta); auto: MLP softmax (torch), tabular or Gaussian."),
            click.Option(["--learning-rate"], type=float, default=0.01, show_default=True,
                         help="Adam's step size."),
            click.Option(["--baseline"], default="running_mean", show_default=True,
                         type=click.Choice(["running_mean", "learned", "none"]),
                         help="The baseline subtracted from the reward-to-go."),
            TABULAR_OPTIONS[2],
        ),
        "REINFORCE: likelihood-ratio policy gradient with reward-to-go and a baseline.",
    ),
}

COMMON_OPTIONS = (
    click.Option(["--env", "env_id"], required=True, help="A Gymnasium id, e.g. FrozenLake-v1."),
    click.Option(["--env-kwarg", "env_kwargs"], multiple=True, metavar="KEY=VALUE",
                 help="Keyword argument for gymnasium.make (repeatable)."),
    click.Option(["--steps"], type=click.IntRange(min=0), default=None,
                 help="Environment steps to train for."),
    click.Option(["--episodes"], type=click.IntRange(min=0), default=None,
                 help="Episodes to train for (with --steps: whichever comes first)."),
    click.Option(["--seed"], type=click.IntRange(min=0), default=0, show_default=True),
    click.Option(["--save"], type=click.Path(dir_okay=False), default=None,
                 help="Save the trained learner to this .safetensors file."),
    click.Option(["--eval-episodes"], type=click.IntRange(min=1), default=100, show_default=True,
                 help="Greedy Monte Carlo evaluation episodes."),
    click.Option(["--progress/--no-progress"], default=True, show_default=True),
)


def _report(learner: Any, env_id: str, env_kwargs: dict[str, Any], options: dict[str, Any]) -> None:
    returns = list(learner.episode_returns)
    click.echo(f"steps: {learner.num_timesteps}   episodes: {len(returns)}")
    if returns:
        last = returns[-100:]
        click.echo(f"return while learning: mean {np.mean(returns):.4g} over all episodes, "
                   f"{np.mean(last):.4g} over the last {len(last)}")
    print_evaluation(learner, env_id, env_kwargs, options["eval_episodes"], options["seed"] + 1)


def _command(name: str, trainer: Trainer) -> click.Command:
    def run(**options: Any) -> None:
        if options["steps"] is None and options["episodes"] is None:
            raise click.UsageError("give --steps or --episodes")
        save = check_output_file(options["save"], "--save")  # before training, not after
        env_kwargs = parse_env_kwargs(options["env_kwargs"])
        env = make_env(options["env_id"], env_kwargs)
        learner = trainer.build(env, options, options["seed"])
        learner.learn(options["steps"], episodes=options["episodes"], progress=options["progress"])
        _report(learner, options["env_id"], env_kwargs, options)
        if save is not None:
            learner.save(save)
            click.echo(f"saved to {save}")

    return click.Command(name, callback=run, params=[*COMMON_OPTIONS, *trainer.options],
                         help=f"{trainer.summary} Train on --env and report.")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def train() -> None:
    """Train a learner on a Gymnasium env (one subcommand per learner)."""


for _name, _trainer in TRAINERS.items():
    train.add_command(_command(_name, _trainer))
