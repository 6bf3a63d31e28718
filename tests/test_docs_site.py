"""The documentation site: mkdocs.yml builds with warnings as errors, with the API reference.

Skipped where the docs extra (MkDocs, mkdocs-material, mkdocstrings[python]) is not installed.
"""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs")
pytest.importorskip("material")
pytest.importorskip("mkdocstrings_handlers.python")

ROOT = Path(__file__).resolve().parents[1]

#: API page (under site/api/) -> the package or module it documents.
API_PAGES = {
    "rlcore": "rlcore",
    "mdp": "rlcore.mdp",
    "envs": "rlcore.envs",
    "tabular": "rlcore.tabular",
    "model_based": "rlcore.model_based",
    "deep": "rlcore.deep",
    "policy_search": "rlcore.policy_search",
    "bandits": "rlcore.bandits",
    "evaluation": "rlcore.evaluation",
    "experiments": "rlcore.experiments",
    "schedules": "rlcore.schedules",
    "exploration": "rlcore.exploration",
    "budget": "rlcore.budget",
    "validation": "rlcore.validation",
    "configuration": "rlcore.configuration",
    "saving": "rlcore.saving",
    "seeding": "rlcore.seeding",
}


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site, built once as scripts/docs.sh builds it, into a temporary folder."""
    site_dir = tmp_path_factory.mktemp("docs") / "site"
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site_dir)],
        cwd=ROOT,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return site_dir


def anchors(page: Path) -> set[str]:
    return set(re.findall(r'id="([^"]+)"', page.read_text(encoding="utf-8")))


def test_the_api_pages_of_q_learning_and_run_experiment_exist(site: Path) -> None:
    assert "rlcore.tabular.QLearning" in anchors(site / "api" / "tabular" / "index.html")
    assert "rlcore.experiments.run_experiment" in anchors(
        site / "api" / "experiments" / "index.html"
    )


@pytest.mark.parametrize(("page", "module"), sorted(API_PAGES.items()))
def test_every_public_package_has_a_page_with_its_exports(
    site: Path, page: str, module: str
) -> None:
    ids = anchors(site / "api" / page / "index.html")
    assert module in ids
    exported = importlib.import_module(module).__all__
    lazy = {"Report", "write_report", "MLPSoftmaxPolicy"}  # shown from their defining modules
    assert [name for name in exported if f"{module}.{name}" not in ids and name not in lazy] == []


def test_docstrings_render_doctests_as_code_and_sphinx_roles_as_links(site: Path) -> None:
    page = (site / "api" / "configuration" / "index.html").read_text(encoding="utf-8")
    assert "<blockquote>" not in page
    assert '<span class="gp">&gt;&gt;&gt; </span>' in page  # a doctest prompt, highlighted
    # ":mod:`rlcore.validation`" in the module docstring: a link to the validation page
    assert 'href="../validation/#rlcore.validation"><code>rlcore.validation</code></a>' in page
    assert ":mod:" not in page and ":func:" not in page


def test_the_guide_pages_are_in_the_site(site: Path) -> None:
    for markdown in (ROOT / "docs").glob("*.md"):
        name = "" if markdown.stem == "index" else markdown.stem
        assert (site / name / "index.html").is_file(), markdown.name


@pytest.fixture(scope="module")
def extension():
    pytest.importorskip("griffe")
    spec = importlib.util.spec_from_file_location(
        "griffe_docstrings", ROOT / "scripts" / "griffe_docstrings.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bare_doctests_get_a_fence_with_their_indentation(extension) -> None:
    text = "Text.\n\n  >>> 1 + 1  # doctest: +SKIP\n  2\n\nMore.\n```\n>>> kept\n```"
    assert extension.fence_doctests(text) == (
        "Text.\n\n  ```pycon\n  >>> 1 + 1\n  2\n  ```\n\nMore.\n```\n>>> kept\n```"
    )
