"""Pytest configuration shared by the tests, the doctests in rlcore/ and the docs."""

import matplotlib

matplotlib.use("Agg")

import importlib.util

# Running the command line is not a doctest.
collect_ignore = ["rlcore/__main__.py"]

# The deep extra is optional: without torch its doctests and pages are not collected
# (tests/deep skip themselves with pytest.importorskip).
if importlib.util.find_spec("torch") is None:
    collect_ignore += ["rlcore/deep", "docs/deep.md", "docs/forgetting.md"]
