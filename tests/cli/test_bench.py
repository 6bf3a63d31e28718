import sys

import pytest
from click.testing import CliRunner

from rlcore.cli.bench import bench, benchmark_folder, missing_modules


def test_bench_lists_the_benchmarks_of_the_checkout():
    result = CliRunner().invoke(bench, [])
    assert result.exit_code == 0
    assert "value-iteration" in result.output
    assert (benchmark_folder() / "bench_value_iteration.py").is_file()


def test_unknown_benchmark_is_refused_with_the_known_names():
    result = CliRunner().invoke(bench, ["nope"])
    assert result.exit_code == 2
    assert "unknown benchmark 'nope'" in result.output and "value-iteration" in result.output


@pytest.mark.parametrize("hidden", [["threadpoolctl"], ["threadpoolctl", "mdptoolbox"]])
def test_missing_peer_library_is_one_line_naming_the_extra(monkeypatch, hidden):
    import subprocess

    from rlcore.cli import main

    for name in hidden:
        monkeypatch.setitem(sys.modules, name, None)  # as if not installed
    monkeypatch.setattr(subprocess, "run", _must_not_run)
    result = CliRunner().invoke(main, ["bench", "value-iteration"])
    assert result.exit_code == 1
    (line,) = result.output.strip().splitlines()  # one line; without the bench extra it
    # names its other peers too (pymdptoolbox), with the bench extra threadpoolctl alone
    needs, _, advice = line.partition(" (not installed): ")
    assert needs.startswith("Error: benchmark value-iteration needs ")
    named = needs.removeprefix("Error: benchmark value-iteration needs ").split(", ")
    assert set(hidden) <= set(named)
    assert advice == "pip install -c constraints.txt -e '.[bench]'"
    assert "Traceback" not in result.output


def test_missing_modules_reads_top_level_imports_only(tmp_path):
    (tmp_path / "helpers.py").write_text("")
    script = tmp_path / "bench_demo.py"
    script.write_text(
        "import os, no_such_module_a\n"
        "from no_such_package_b.sub import thing\n"
        "import helpers\n"
        "from numpy import ones\n"
        "try:\n    import no_such_optional\nexcept ImportError:\n    pass\n"
        "def later():\n    import no_such_lazy\n"
    )
    assert missing_modules(script) == ["no_such_module_a", "no_such_package_b"]


def _must_not_run(*arguments, **options):
    raise AssertionError("the benchmark must not start when a module is missing")
