"""Pytest configuration shared by the tests, the doctests in rlcore/ and the docs."""

import matplotlib

matplotlib.use("Agg")

# Running the command line is not a doctest.
collect_ignore = ["rlcore/__main__.py"]
