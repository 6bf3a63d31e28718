from click.testing import CliRunner

from rlcore.cli.bench import bench, benchmark_folder


def test_bench_lists_the_benchmarks_of_the_checkout():
    result = CliRunner().invoke(bench, [])
    assert result.exit_code == 0
    assert "value-iteration" in result.output
    assert (benchmark_folder() / "bench_value_iteration.py").is_file()


def test_unknown_benchmark_is_refused_with_the_known_names():
    result = CliRunner().invoke(bench, ["nope"])
    assert result.exit_code == 2
    assert "unknown benchmark 'nope'" in result.output and "value-iteration" in result.output
