"""``rlcore play``: a saved learner acting greedily, as text in the terminal or as a GIF."""

from __future__ import annotations

import importlib.util
import sys

import pytest
from click.testing import CliRunner

from rlcore.cli import main
from rlcore.cli.evaluate import load_learner
from rlcore.envs import make_registered
from rlcore.evaluation import evaluate


def run(*arguments):
    return CliRunner().invoke(main, list(arguments))


@pytest.fixture(scope="module")
def hallway_model(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("hallway") / "q.safetensors")
    trained = run("train", "q-learning", "--env", "rlcore/Hallway-v0", "--episodes", "40",
                  "--gamma", "0.9", "--learning-rate", "1", "--epsilon", "0.5", "--save", path,
                  "--no-progress", "--eval-episodes", "1")
    assert trained.exit_code == 0, trained.output
    return path


@pytest.fixture(scope="module")
def lake_model(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("lake") / "q.safetensors")
    trained = run("train", "model-based", "--env", "FrozenLake-v1", "--steps", "3000", "--save",
                  path, "--no-progress", "--eval-episodes", "1")
    assert trained.exit_code == 0, trained.output
    return path


def test_play_prints_the_hallway_as_a_strip_of_cells(hallway_model):
    result = run("play", hallway_model, "--env", "rlcore/Hallway-v0", "--episodes", "2")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].endswith("2 episodes from evaluation seed 0, greedy actions")
    assert "+1 |[s0]| b  | c  | d  | +1000" in lines  # the agent's cell in brackets
    assert "+1 | s0 | b  | c  |[d ]| +1000" in lines
    assert "step 4: action right, reward 1000, state 4" in lines
    assert lines.count("episode 1: undiscounted return 1000, 4 steps, terminated") == 1
    assert "episode 2: undiscounted return 1000, 4 steps, terminated" in lines


def test_play_shows_the_episodes_evaluate_scores(lake_model):
    result = run("play", lake_model, "--env", "FrozenLake-v1", "--episodes", "3", "--seed", "4")
    assert result.exit_code == 0, result.output
    assert "@" in result.output and "HFFG" in result.output  # the map, the agent's cell marked
    played = [float(line.split("return ")[1].split(",")[0])
              for line in result.output.splitlines() if line.startswith("episode ")]
    learner = load_learner(lake_model, "FrozenLake-v1", {})
    scored = evaluate(learner, make_registered("FrozenLake-v1"), episodes=3, seed=4)
    assert played == scored.returns.tolist()  # one seed rule for play and evaluate


@pytest.mark.skipif(importlib.util.find_spec("pygame") is None,
                    reason="FrozenLake's rgb_array rendering needs pygame")
def test_play_writes_a_gif_of_frozen_lake(lake_model, tmp_path):
    from PIL import Image

    gif = tmp_path / "lake.gif"
    result = run("play", lake_model, "--env", "FrozenLake-v1", "--episodes", "2", "--out",
                 str(gif), "--max-steps", "30")
    assert result.exit_code == 0, result.output
    assert f"wrote {gif} (" in result.output and "at 4 fps" in result.output
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.size == (256, 256) and image.n_frames > 1
    assert list(tmp_path.iterdir()) == [gif]  # written atomically: no temporary file left


def test_a_missing_renderer_is_one_line(lake_model, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # as if pygame were not installed
    result = run("play", lake_model, "--env", "FrozenLake-v1", "--out", str(tmp_path / "l.gif"))
    assert result.exit_code == 1 and result.output.count("\n") == 1, result.output
    assert result.output.startswith("Error: FrozenLake-v1 cannot render: pygame is not installed")
    assert not list(tmp_path.iterdir())


def test_play_user_errors_are_one_line(hallway_model, tmp_path):
    cases = [
        (["--out", str(tmp_path / "h.gif")], "rlcore/Hallway-v0 renders no frames"),
        (["--out", str(tmp_path / "h.png")], "write a .gif or .mp4 file"),
        (["--out", str(tmp_path / "missing" / "h.gif")], "does not exist"),
        (["--env-kwarg", "render_mode=human"], "play chooses it"),
    ]
    if importlib.util.find_spec("imageio") is None:
        cases.append((["--out", str(tmp_path / "h.mp4")], "needs imageio with ffmpeg"))
    for extra, message in cases:
        result = run("play", hallway_model, "--env", "rlcore/Hallway-v0", *extra)
        assert result.exit_code == 1, result.output
        assert result.output.startswith("Error: ") and result.output.count("\n") == 1
        assert message in result.output, result.output
    wrong = run("play", hallway_model, "--env", "FrozenLake-v1")
    assert wrong.exit_code == 1 and "cannot load" in wrong.output
