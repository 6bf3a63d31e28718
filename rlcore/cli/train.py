"""``rlcore train LEARNER``: train a learner on a Gymnasium env and report how it did.

Example: ``rlcore train q-learning --env FrozenLake-v1 --steps 200000 --seed 0``.

One subcommand per learner of the registry (:data:`rlcore.experiments.registry.LEARNERS`),
and one option per field of the learner's configuration dataclass, with the field's type,
default and docstring (as CleanRL's configurations become its command lines): nothing about
a learner's settings is typed here. A configuration with a ``horizon`` (the steps its
schedules decay over, e.g. DQN's) gets the run's ``--steps`` unless ``--horizon`` is given.
DQN and REINFORCE train on a vector env with ``--num-envs N``
(:func:`rlcore.envs.make_registered_vector`; SB3's meaning of steps: ``--steps`` counts the
env steps of all sub-envs). Deep learners run torch on ``--threads`` threads (default:
one, unless ``OMP_NUM_THREADS`` or ``RLCORE_TORCH_THREADS`` says otherwise; see
:mod:`rlcore.experiments.threads`).

At the end the command prints the (undiscounted) return earned while learning, a Monte Carlo
evaluation of the greedy policy and, where the env's model is known, the greedy policy
(arrows for grid envs) and the exact optimality gap V*(s0) - V^pi(s0) at the learner's
discount. The evaluation follows ``rlcore evaluate``'s seed rule (:mod:`rlcore.cli.evaluate`):
its first reset uses ``--eval-seed`` (default 0, whatever the training ``--seed``), so
``rlcore evaluate MODEL --seed 0`` with as many episodes repeats it exactly.
"""

from __future__ import annotations

from typing import Any

import click
import numpy as np

from rlcore.cli.environments import check_output_file, make_env, parse_env_kwargs
from rlcore.cli.evaluate import EVAL_SEED, print_evaluation
from rlcore.cli.settings import config_from_options, config_options
from rlcore.cli.suggestions import SuggestingGroup
from rlcore.experiments.registry import LEARNERS, LearnerSpec
from rlcore.experiments.threads import use_torch_threads

__all__ = ["train"]

COMMON_OPTIONS = (
    click.Option(["--env", "env_id"], required=True, help="A Gymnasium id, e.g. FrozenLake-v1."),
    click.Option(["--env-kwarg", "env_kwargs"], multiple=True, metavar="KEY=VALUE",
                 help="Keyword argument for gymnasium.make (repeatable)."),
    click.Option(["--steps"], type=click.IntRange(min=0), default=None,
                 help="Environment steps to train for."),
    click.Option(["--episodes"], type=click.IntRange(min=0), default=None,
                 help="Episodes to train for (with --steps: whichever comes first)."),
    click.Option(["--seed"], type=click.IntRange(min=0), default=0, show_default=True,
                 help="Training seed (the learner's and its env's generators)."),
    click.Option(["--save"], type=click.Path(dir_okay=False), default=None,
                 help="Save the trained learner to this .safetensors file."),
    click.Option(["--eval-episodes"], type=click.IntRange(min=1), default=100, show_default=True,
                 help="Greedy Monte Carlo evaluation episodes."),
    click.Option(["--eval-seed"], type=click.IntRange(min=0), default=EVAL_SEED,
                 show_default=True,
                 help="Evaluation seed: the first evaluation episode's reset seed, as rlcore "
                 "evaluate's --seed."),
    click.Option(["--progress/--no-progress"], default=True, show_default=True),
)

THREADS_OPTION = click.Option(
    ["--threads"], type=click.IntRange(min=1), default=None,
    help="Torch threads (default 1: small networks run fastest on one; OMP_NUM_THREADS or "
    "RLCORE_TORCH_THREADS, when set, decide instead).",
)


NUM_ENVS_OPTION = click.Option(
    ["--num-envs"], type=click.IntRange(min=1), default=None,
    help="Train on a vector env of this many sub-envs (SyncVectorEnv, autoreset SAME_STEP; "
    "--steps counts the env steps of all of them); the evaluation takes one env.",
)


def _report(learner: Any, env_id: str, env_kwargs: dict[str, Any], options: dict[str, Any]) -> None:
    returns = list(learner.episode_returns)
    click.echo(f"steps: {learner.num_timesteps}   episodes: {len(returns)}")
    if returns:
        last = returns[-100:]
        click.echo(f"undiscounted return while learning: mean {np.mean(returns):.4g} over all "
                   f"episodes, {np.mean(last):.4g} over the last {len(last)}")
    print_evaluation(learner, env_id, env_kwargs, options["eval_episodes"], options["eval_seed"])


def _command(name: str, spec: LearnerSpec) -> click.Command:
    config_type = spec.config_type

    def run(**options: Any) -> None:
        if options["steps"] is None and options["episodes"] is None:
            raise click.UsageError("give --steps or --episodes")
        save = check_output_file(options["save"], "--save")  # before training, not after
        config = config_from_options(config_type, options, horizon=options["steps"])
        env_kwargs = parse_env_kwargs(options["env_kwargs"])
        env = make_env(options["env_id"], env_kwargs, options.get("num_envs"))
        if spec.extra == "deep":
            use_torch_threads(options.get("threads"))
        learner = spec.factory(env, config, options["seed"])
        learner.learn(options["steps"], episodes=options["episodes"], progress=options["progress"])
        if save is not None:  # before the report: the training is kept whatever happens next
            learner.save(save)
        _report(learner, options["env_id"], env_kwargs, options)
        if save is not None:
            click.echo(f"saved to {save}")

    extra = ((THREADS_OPTION,) if spec.extra == "deep" else ()) + (
        (NUM_ENVS_OPTION,) if spec.vector else ()
    )
    return click.Command(
        name,
        callback=run,
        params=[*COMMON_OPTIONS, *extra, *config_options(config_type)],
        help=f"{spec.summary} Train on --env and report. Every setting of "
        f"{config_type.__name__} is an option.",
    )


@click.group(cls=SuggestingGroup, noun="learner",
             context_settings={"help_option_names": ["-h", "--help"]})
def train() -> None:
    """Train a learner on a Gymnasium env (one subcommand per learner)."""


for _name, _spec in LEARNERS.items():
    if _spec.kind == "mdp":
        train.add_command(_command(_name, _spec))
