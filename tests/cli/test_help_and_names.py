"""Help texts render as plain text, and mistyped names get a suggestion in one Error line."""

from __future__ import annotations

import re

import click
from click.testing import CliRunner

from rlcore.cli import main
from rlcore.cli.help_text import plain

MARKUP = re.compile(r"``|:[a-z]+:`|`")


def _commands(command, path=()):
    yield path, command
    if isinstance(command, click.Group):
        for name, subcommand in command.commands.items():
            yield from _commands(subcommand, (*path, name))


def test_every_help_text_is_plain():
    runner = CliRunner()
    paths = list(_commands(main))
    assert ("play",) in [path for path, _ in paths] and ("train", "dqn") in [p for p, _ in paths]
    for path, _ in paths:
        result = runner.invoke(main, [*path, "--help"], terminal_width=100)
        assert result.exit_code == 0, (path, result.output)
        assert not MARKUP.search(result.output), (path, MARKUP.search(result.output))


def test_plain_drops_roles_literals_and_plurals():
    assert plain(":func:`rlcore.configuration.describe` gives ``describe(cls)``") == (
        "rlcore.configuration.describe gives describe(cls)"
    )
    assert plain("the library's ``ValueError`` s and :class:`~a.b.Store` s") == (
        "the library's ValueErrors and Stores"
    )
    assert plain("``replan=\"interval\"``: k steps") == 'replan="interval": k steps'


def _error(*arguments):
    result = CliRunner().invoke(main, list(arguments))
    assert result.exit_code != 0
    assert result.output.startswith("Error: ") and result.output.count("\n") == 1, result.output
    return result.output


def test_mistyped_names_get_a_suggestion():
    learner = _error("train", "q-learnin", "--env", "FrozenLake-v1")
    assert "unknown learner 'q-learnin' (did you mean 'q-learning'?)" in learner
    assert "known learners: " in learner and "dyna-q" in learner
    assert "No such command 'trian' (did you mean 'train'?)" in _error("trian")
    assert "'thompsn' (did you mean 'thompson'?)" in _error("bandit", "--agent", "thompsn")
    choice = _error("train", "model-based", "--env", "FrozenLake-v1", "--steps", "1",
                    "--exploration", "rmaxx")
    assert "'rmaxx' (did you mean 'rmax'?) is not one of: epsilon_greedy, rmax" in choice
    listed = _error("experiment", "--list-learners", "q-lerning")
    assert "unknown learner 'q-lerning' (did you mean 'q-learning'?)" in listed
    option = _error("train", "q-learning", "--env", "FrozenLake-v1", "--step", "3")
    assert "--step" in option and "(Did you mean" in option and "'--steps'" in option


def test_list_learners_shows_one_learners_keys_defaults_and_docs():
    result = CliRunner().invoke(main, ["experiment", "--list-learners", "q-learning"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0] == "q-learning (mdp): Tabular Q-learning."
    assert lines[1].startswith("settings of TabularConfig")
    cells = {re.split(r"\s{2,}", line.strip())[0]: re.split(r"\s{2,}", line.strip())[1:]
             for line in lines[3:] if not line.startswith(" " * 10)}
    assert cells["learning_rate"][0] == "0.1" and cells["gamma"][0] == "0.99"
    assert cells["exploration"][0] == "epsilon_greedy"
    assert cells["gamma"][1].startswith("The learner's discount in [0, 1]")
    assert "``" not in result.output and all(len(line) <= 100 for line in lines)
    every = CliRunner().invoke(main, ["experiment", "--list-learners"])
    assert every.exit_code == 0 and "thompson" in every.output
    headers: dict[str, str] = {}  # a learner's name line and its wrapped summary
    name = ""
    for line in every.output.splitlines():
        if not line.startswith(" "):
            name = line.split()[0]
            headers[name] = line
        elif line.startswith(" " * 31):
            headers[name] += " " + line.strip()
    vector = [name for name, header in headers.items() if "vector envs" in header]
    assert vector == ["dqn", "reinforce"]  # the registry's vector column
    assert all(len(line) <= 100 for line in every.output.splitlines())
