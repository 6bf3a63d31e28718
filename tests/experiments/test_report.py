"""Reports: the PNG files and report.html from a tiny experiment, and a real headless browser."""

from __future__ import annotations

import base64
import re
import shutil
import subprocess

import numpy as np
import pytest
from matplotlib import image

from rlcore.experiments.experiment_file import parse_experiment
from rlcore.experiments.report import write_report
from rlcore.experiments.runner import run_experiment

GRID = """
[experiment]
name = "report"
seeds = 3

[[grid]]
name = "exact"
seeds = 1
env = { id = "FrozenLake-v1", label = "lake" }
[[grid.learner]]
name = "value-iteration"

[[grid]]
name = "lake"
env = { id = "FrozenLake-v1", label = "lake" }
budget = { steps = 400 }
measure = { eval_every = 100, eval_episodes = 2 }
[[grid.learner]]
name = "q-learning"
[[grid.learner]]
name = "dyna-q"
planning_steps = 2

[[grid]]
name = "hallway"
env = { id = "rlcore/Hallway-v0", label = "hall" }
budget = { episodes = 10 }
measure = { eval_every = 1, eval_episodes = 1, eval_max_steps = 20, success_return = 1000.0 }
[[grid.learner]]
name = "q-learning"
learning_rate = 1.0
gamma = 0.9
epsilon = 0.5

[[grid]]
name = "arms"
env = { bandit = "bernoulli", means = [0.3, 0.7], label = "bern" }
budget = { rounds = 200 }
measure = { eval_every = 20 }
[[grid.learner]]
name = "ucb1"
[[grid.learner]]
name = "thompson"
"""

EXPECTED = {
    "exact--lake--values",
    "lake--lake--greedy", "lake--lake--rollout", "lake--lake--gap", "lake--lake--value-error",
    "lake--lake--values",
    "hallway--hall--greedy", "hallway--hall--rollout", "hallway--hall--gap",
    "hallway--hall--value-error",
    "arms--bern--regret",
}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    result = run_experiment(parse_experiment(GRID), folder, backend="serial", progress=False)
    assert result.complete
    return write_report(folder)


def test_figures_are_written_and_decode(report):
    names = {path.stem for path in report.figures}
    assert names == EXPECTED
    for path in report.figures:
        assert path.parent == report.html.parent
        pixels = image.imread(path)
        assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.shape[1] > 100
        assert np.ptp(pixels) > 0  # not a blank image


def test_html_is_self_contained_with_every_figure(report):
    page = report.html.read_text()
    sources = re.findall(r"src='([^']*)'", page)
    assert len(sources) == len(EXPECTED)
    assert all(src.startswith("data:image/png;base64,") for src in sources)
    for src in sources:
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert "http://" not in page and "https://" not in page
    for name in EXPECTED:
        assert f"data-name='{name}'" in page


def test_summary_table(report):
    rows = {(row["grid"], row["learner"]): row for row in report.summary}
    assert rows[("exact", "value-iteration")]["V*(s0)"]
    hallway = rows[("hallway", "q-learning")]
    assert "final gap" in hallway and "steps to 0.01-optimal" in hallway
    assert "successes before epsilon-optimal" in hallway
    assert rows[("arms", "thompson")]["Lai-Robbins bound"]
    assert "±" in rows[("lake", "q-learning")]["final greedy return"] or rows[
        ("lake", "q-learning")]["final greedy return"]
    assert all(row["wall time (s)"] for row in report.summary)
    page = report.html.read_text()
    assert "<table>" in page and "Lai-Robbins bound" in page


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(
    _chromium() is None, reason="chromium is not installed (apt-get install -y chromium)"
)
def test_report_opens_in_a_headless_browser(report, tmp_path):
    command = [
        str(_chromium()), "--headless", "--no-sandbox", "--disable-gpu",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=5000", "--dump-dom", report.html.as_uri(),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    dom = done.stdout
    status = re.search(r"<p id=\"report-status\"([^>]*)>([^<]*)</p>", dom)
    assert status is not None, dom[:2000]
    assert status.group(2) == f"report-ok {len(EXPECTED)} images", status.group(0)
    assert f'data-images="{len(EXPECTED)}"' in status.group(1)
    assert 'data-broken="0"' in status.group(1)
