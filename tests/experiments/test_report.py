"""Reports: the PNG files and report.html from a tiny experiment, and a real headless browser."""

from __future__ import annotations

import base64
import re
import shutil
import subprocess
from html.parser import HTMLParser

import gymnasium as gym
import numpy as np
import pytest
from matplotlib import image

from rlcore.experiments.experiment_file import experiment_descriptions, parse_experiment
from rlcore.experiments.figures import (
    Curve,
    band,
    coinciding,
    curve_figure,
    mean_interval,
    policy_cells,
    regret_figure,
)
from rlcore.experiments.report import write_report
from rlcore.experiments.runner import run_experiment
from rlcore.experiments.spec import ExperimentError

GRID = """
[experiment]
name = "report"
description = "A tiny experiment that the report must explain."
seeds = 3

[[grid]]
name = "exact"
description = "The exact answers of both models."
seeds = 1
env = [{ id = "FrozenLake-v1", label = "lake" }, { id = "rlcore/Hallway-v0", label = "hall" }]
[[grid.learner]]
name = "value-iteration"
[[grid.learner]]
name = "policy-iteration"

[[grid]]
name = "lake"
description = "Q-learning against Dyna-Q on FrozenLake."
env = { id = "FrozenLake-v1", label = "lake" }
budget = { steps = 2000 }
measure = { eval_every = 500, eval_episodes = 10 }
[[grid.learner]]
name = "q-learning"
[[grid.learner]]
name = "dyna-q"
planning_steps = 2

[[grid]]
name = "hallway"
env = { id = "rlcore/Hallway-v0", label = "hall" }
budget = { episodes = 60 }
measure = { eval_every = 1, eval_episodes = 1, eval_max_steps = 20, success_return = 1000.0 }
[[grid.learner]]
name = "q-learning"
learning_rate = 1.0
gamma = 0.9
epsilon = 0.5

[[grid]]
name = "arms"
description = "Two Bernoulli arms."
env = { bandit = "bernoulli", means = [0.3, 0.7], label = "bern" }
budget = { rounds = 200 }
measure = { eval_every = 20 }
[[grid.learner]]
name = "ucb1"
[[grid.learner]]
name = "thompson"
"""

EXPECTED = {
    "exact--lake--values", "exact--hall--values",
    *(f"{grid}--{env}--{name}" for grid, env in (("lake", "lake"), ("hallway", "hall"))
      for name in ("greedy", "policy-value", "rollout", "gap", "value-error", "values")),
    "arms--bern--regret",
}
HOOK = re.compile(r"report-(ok|broken|loading|status)|data-|\w--\w")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    result = run_experiment(
        parse_experiment(GRID), folder, backend="serial", progress=False, source_text=GRID
    )
    assert result.complete
    return write_report(folder)


class _Page(HTMLParser):
    """The visible text, the headings, and what each <section> holds, of an HTML page."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.visible: list[str] = []
        self.headings: list[str] = []
        self.sections: list[dict[str, object]] = []
        self.open: list[dict[str, object]] = []
        self.skip = 0
        self.heading: list[str] | None = None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        if tag in ("script", "style", "title"):
            self.skip += 1
        if tag == "section":
            self.open.append({"id": dict(attrs).get("id") or dict(attrs).get("data-env"),
                              "figures": 0, "tables": 0})
        if tag in ("img", "table") and self.open:
            self.open[-1]["figures" if tag == "img" else "tables"] += 1
        if tag in ("h1", "h2", "h3"):
            self.heading = []

    def handle_endtag(self, tag):
        if tag in ("script", "style", "title"):
            self.skip -= 1
        if tag == "section":
            self.sections.append(self.open.pop())
        if tag in ("h1", "h2", "h3") and self.heading is not None:
            self.headings.append("".join(self.heading).strip())
            self.heading = None

    def handle_data(self, data):
        if not self.skip:
            self.visible.append(data)
            if self.heading is not None:
                self.heading.append(data)


def _check_page(text: str) -> _Page:
    """No test hook in the visible text, a figure or table in every section, no title twice."""
    page = _Page(text)
    visible = " ".join(page.visible)
    assert HOOK.search(visible) is None, HOOK.search(visible)
    assert page.sections and all(s["figures"] or s["tables"] for s in page.sections), page.sections
    assert len(page.headings) == len(set(page.headings)), page.headings
    return page


def test_figures_are_written_and_decode(report):
    names = {path.stem for path in report.figures}
    assert names == EXPECTED
    for path in report.figures:
        assert path.parent == report.html.parent
        pixels = image.imread(path)
        assert pixels.ndim == 3 and pixels.shape[0] > 100 and pixels.shape[1] > 100
        assert pixels.shape[1] <= 800  # readable in an 800 px window, unscaled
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


def test_no_hook_is_visible_and_every_section_holds_a_figure_or_a_table(report):
    page = _check_page(report.html.read_text())
    grids = {s["id"] for s in page.sections}
    assert {"grid-1", "grid-2", "grid-3", "grid-4", "lake", "hall"} <= grids
    captions = re.findall(r"<figcaption>([^<]*)</figcaption>", report.html.read_text())
    assert len(captions) == len(EXPECTED) == len(set(captions))
    assert all(re.fullmatch(r"Figure \d+\. [A-Z].*\.", caption) for caption in captions)


def test_the_page_explains_itself(report):
    page = report.html.read_text()
    assert "A tiny experiment that the report must explain." in page
    for about in ("The exact answers of both models.", "Q-learning against Dyna-Q on FrozenLake.",
                  "Two Bernoulli arms."):
        assert f"<p class='about'>{about}</p>" in page
    summaries = re.findall(r"<p class='summary'>([^<]*)</p>", page)
    assert len(summaries) == 4
    exact, lake, hallway, arms = summaries
    assert "the solvers agree (value-iteration and policy-iteration): V*(s0) =" in exact
    assert "the first to become 0.01-optimal" in lake and "V*(s0) =" in lake
    assert "Episodes that earned at least 1000" in hallway
    assert "Lai-Robbins asymptotic lower bound at T" in arms
    assert "can lie below it" in page  # the bound is asymptotic, said in words


def test_one_table_per_kind_with_only_its_columns_and_the_settings(report):
    page = report.html.read_text()
    tables = dict(re.findall(r"<table data-kind='([^']*)'>(.*?)</table>", page))
    assert set(tables) == {"Exact solutions", "MDP learners", "Bandit agents"}
    exact, bandits = tables["Exact solutions"], tables["Bandit agents"]
    assert "V*(s0), discounted" in exact and "regret" not in exact and "V^π" not in exact
    assert "regret at T = 200" in bandits and "Lai-Robbins bound at T" in bandits
    assert "V*(s0)" not in bandits
    rows = {(row["grid"], row["env"], row["learner"]): row for row in report.summary}
    hallway = rows[("hallway", "hall", "q-learning")]
    assert hallway["settings"] == "epsilon=0.5, gamma=0.9, learning_rate=1.0"
    assert rows[("lake", "lake", "dyna-q")]["settings"] == "planning_steps=2"
    assert rows[("lake", "lake", "q-learning")]["settings"] == "defaults"
    assert re.search(r"\([0-3] of 3 seeds\)$", hallway["first 0.01-optimal episode"])
    assert "episodes earning 1000 before" in hallway
    for solver in ("value-iteration", "policy-iteration"):
        assert rows[("exact", "lake", solver)]["V*(s0), discounted"] == "0.542 at γ = 0.99"
        assert rows[("exact", "hall", solver)]["V*(s0), discounted"] == "729 at γ = 0.9"
    assert hallway["V*(s0), discounted"] == "729 at γ = 0.9"
    for row in report.summary:  # every return says whether it is discounted
        returns = [key for key in row if "return" in key or "V^π" in key or "V*" in key]
        assert all("discounted" in key for key in returns), returns
        assert bool(returns) == (row["kind"] != "bandit")
        assert re.fullmatch(r"[\d.]+ (s|ms)", row["time per run"])


def _numbers(text: str) -> list[float]:
    return [float(number) for number in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]\d+)?", text)]


def test_intervals_stay_inside_the_possible_range(report):
    rows = {(row["grid"], row["learner"]): row for row in report.summary}
    for learner in ("q-learning", "dyna-q"):  # FrozenLake's returns lie in [0, 1]
        row = rows[("lake", learner)]
        assert "[" in row["final greedy return, undiscounted (Monte Carlo)"]  # an interval
        for key in ("final greedy return, undiscounted (Monte Carlo)",
                    "return while learning, undiscounted (per episode)"):
            assert all(0.0 <= value <= 1.0 for value in _numbers(row[key])), row[key]
    hallway = rows[("hallway", "q-learning")]  # the hallway's lie in [0, 1000]
    assert all(0.0 <= v <= 1000.0 for v in _numbers(hallway["final greedy return, undiscounted "
                                                             "(Monte Carlo)"]))


def test_a_band_of_returns_in_0_1_stays_inside_0_1():
    returns = np.array([[0.0, 0.0, 1.0, 1.0], [0.0, 1.0, 1.0, 1.0], [1.0, 0.0, 0.0, 1.0]])
    mean, low, high = band(returns)
    assert np.all(low >= 0.0) and np.all(high <= 1.0) and np.all(low <= mean)
    assert np.all(mean <= high)
    # the Student-t interval this replaces leaves the range: 0.667 +- 4.30 * 0.577 / sqrt(3)
    assert 2 / 3 + 4.303 * np.std([0.0, 1.0, 1.0], ddof=1) / np.sqrt(3) > 1.0
    figure = curve_figure([Curve("lake", np.arange(4.0), returns)], title="t", xlabel="step",
                          ylabel="return", bounds=(0.0, 1.0))
    vertices = figure.axes[0].collections[0].get_paths()[0].vertices
    assert vertices[:, 1].min() >= 0.0 and vertices[:, 1].max() <= 1.0
    labels = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert labels == ["lake (3 seeds)", "shaded: 95% bootstrap interval over 3 seeds"]
    assert mean_interval([1.0]) == (1.0, 1.0, 1.0)  # one seed: no interval


def test_the_report_prints_the_command_lines_intervals(report):
    from rlcore.cli.intervals import bootstrap_estimate, estimate_text

    rows = {(row["grid"], row["learner"]): row for row in report.summary}
    for values in ([0.0, 1.0, 1.0], [2.0, 3.0, 7.0, 7.5], list(np.linspace(0.0, 1.0, 30) ** 2)):
        estimate = bootstrap_estimate(values)
        mean, low, high = mean_interval(values)
        assert (estimate.mean, estimate.low, estimate.high) == pytest.approx((mean, low, high))
    text = rows[("arms", "ucb1")]["regret at T = 200"]
    assert re.fullmatch(r"[\d.]+ \[[\d.]+, [\d.]+\]", text)
    assert estimate_text(bootstrap_estimate([5.0, 6.0])) == "5.5 [5, 6]"


def test_regret_is_on_log_axes_beside_the_asymptotic_bound():
    x = np.arange(10.0, 1001.0, 10.0)
    curves = [Curve("kl-ucb", x, np.log(x)[None, :] * np.array([[1.0], [1.2]]))]
    figure = regret_figure(curves, (x, 2.0 * np.log(x)), title="regret")
    axes = figure.axes[0]
    assert axes.get_xscale() == "log"
    labels = [text.get_text() for text in axes.get_legend().get_texts()]
    assert any(label.startswith("Lai-Robbins asymptotic lower bound") for label in labels)
    assert any("can lie below it" in label for label in labels)


def test_holes_and_goals_are_marked_as_rlcore_solve_marks_them(report):
    from rlcore.cli.environments import env_model, format_policy

    env = gym.make("FrozenLake-v1")
    mdp = env_model(env, None)
    policy = np.zeros(16, dtype=int)
    letters = [cell.decode() for cell in env.unwrapped.desc.ravel()]
    cells = policy_cells(policy, mdp.terminal, "<v>^", letters)
    assert " ".join(cells) == format_policy(env, mdp, policy).replace("\n", " ")
    assert cells[5] == "H" and cells[15] == "G" and "*" not in cells
    page = report.html.read_text()
    alt = re.search(r"<img alt='([^']*)' data-name='exact--lake--values'", page).group(1)
    rows = alt.split(": ", 1)[1].split(" / ")
    assert [row.split()[3] for row in rows] == ["^", "H", "H", "G"]
    assert rows[1].split()[1] == "H" and rows[3].split()[0] == "H"
    caption = re.search(r"data-name='exact--lake--values'.*?<figcaption>([^<]*)<", page).group(1)
    assert "G the goal and H a hole" in caption
    hallway = re.search(r"data-name='exact--hall--values'.*?<figcaption>([^<]*)<", page).group(1)
    assert "same V* (within 1e-6) and the same policy" in hallway


def test_curves_that_coincide_are_said_to_coincide():
    x = np.arange(5.0)
    values = np.ones((2, 5))
    groups = coinciding([Curve("a", x, values), Curve("b", x, values.copy()),
                         Curve("c", x, values * 2)])
    assert groups == [["a", "b"]]
    figure = curve_figure([Curve("a", x, values), Curve("b", x, values.copy())], title="t",
                          xlabel="x", ylabel="y")
    assert [line.get_linestyle() for line in figure.axes[0].get_lines()] == ["-", "--"]


def test_grid_descriptions_are_read_and_checked():
    experiment = parse_experiment(GRID)
    assert [grid.description for grid in experiment.grids] == [
        "The exact answers of both models.", "Q-learning against Dyna-Q on FrozenLake.", "",
        "Two Bernoulli arms.",
    ]
    about, grids = experiment_descriptions(GRID)
    assert about == experiment.description and grids["arms"] == "Two Bernoulli arms."
    assert experiment_descriptions("not [toml") == ("", {})
    bad = GRID.replace('description = "Two Bernoulli arms."', "description = 3")
    with pytest.raises(ExperimentError, match=r"grid\[3\]\.description: must be a string"):
        parse_experiment(bad)


def test_the_bandit_plot_band_is_the_interval_the_command_prints(tmp_path):
    from rlcore.bandits import BatchedBanditResult
    from rlcore.bandits.plots import plot_regret, regret_band
    from rlcore.cli.intervals import bootstrap_estimate

    regret = np.random.default_rng(0).random((20, 50)).cumsum(axis=1)
    result = BatchedBanditResult(np.arange(1, 51), regret, regret[:, -1])
    _, low, high = regret_band(result.regret)
    printed = bootstrap_estimate(result.final_regret.tolist())
    assert (low[-1], high[-1]) == pytest.approx((printed.low, printed.high), abs=1e-12)
    plot_regret({"ucb1": result}, [0.3, 0.7], tmp_path / "regret.png")
    assert image.imread(tmp_path / "regret.png").shape[1] > 100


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
        "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--window-size=800,1000",
        "--virtual-time-budget=5000", "--dump-dom", report.html.as_uri(),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    dom = done.stdout
    body = re.search(r"<body([^>]*)>", dom)
    assert body is not None, dom[:2000]
    attributes = dict(re.findall(r'([\w-]+)="([^"]*)"', body.group(1)))
    assert attributes["data-report-status"] == "ok", attributes
    assert attributes["data-images"] == str(len(EXPECTED))
    assert attributes["data-broken"] == "0"
    assert int(attributes["data-page-width"]) <= int(attributes["data-window-width"]) <= 800
    _check_page(dom)  # as the browser built it
