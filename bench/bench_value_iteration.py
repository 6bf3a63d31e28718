"""Value iteration: rlcore against pymdptoolbox, side by side in one process.

Run: .venv/bin/python bench/bench_value_iteration.py [--quick] [--no-huge]
(needs the bench extra: pip install -c constraints.txt -e ".[bench]")

Prints, per case: time per Bellman sweep, the memory-bandwidth bound on one sweep (bytes of T
read once / the best read bandwidth measured in this run), build time, iterations,
end-to-end time (build, validate, solve) and the ratios. Both solvers stop at the same
epsilon-optimality guarantee (gamma = 0.99, epsilon = 0.01: the span of V_(k+1) - V_k below
epsilon (1 - gamma) / gamma), and both policies are checked against a tight solve.

Then the large grids: the 10^6-state grid world end to end (build + solve) with synchronous
sweeps and with the default (``sweeps="auto"``: Gauss-Seidel there), each as a multiple of
the one-sweep bound (target: at most 450x for the default), and the 10^7-state grid's build
and solve time and peak memory, in a child process (``--no-huge`` skips it).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mdptoolbox.example
import mdptoolbox.mdp
from common import best_time, print_table, timed

from rlcore.envs import grid_world_mdp, open_grid_layout
from rlcore.mdp import TabularMDP, policy_evaluation, value_iteration
from rlcore.mdp.bellman import BellmanOperator

GAMMA, EPSILON = 0.99, 0.01
#: The 10^6- and 10^7-state grids: 1000 x 1000 and 3163 x 3163 cells.
MILLION_SIDE, TEN_MILLION_SIDE = 1000, 3163
#: The 10^6-state grid end to end with the default sweeps, in one-sweep bounds (issue 14).
LARGE_TARGET = 450.0


def significant(value: object) -> object:
    """Floats to three significant digits (ints and strings as they are)."""
    if isinstance(value, float):
        if value != value or value in (float("inf"), float("-inf")):
            return str(value)
        return f"{value:#.3g}".rstrip(".") if 1e-3 <= abs(value) < 1e5 else f"{value:.2e}"
    return value


def print_rows(headers: list[str], rows: list) -> None:
    """A table with column headers, floats to three significant digits."""
    print_table(headers, [[significant(cell) for cell in row] for row in rows])


def read_bandwidth(megabytes: int = 512) -> tuple[float, str]:
    """Best read bandwidth (bytes/s): a large NumPy sum, or a large matrix-vector product."""
    size = megabytes * 2**20 // 8
    array = np.random.default_rng(0).random(size)
    reduction = array.nbytes / best_time(array.sum, repeats=5)
    matrix = array.reshape(-1, 4096)
    vector = np.ones(4096)
    results = {"numpy sum": reduction}
    for threads in (1, 2):
        with threadpool_limits(threads, user_api="blas"):
            results[f"matvec {threads} thread(s)"] = matrix.nbytes / best_time(
                lambda: matrix @ vector, repeats=5
            )
    name = max(results, key=results.__getitem__)
    return results[name], name


def dense_case(num_states: int, num_actions: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A dense random MDP, rows uniform random numbers normalised (as mdptoolbox.example.rand)."""
    rng = np.random.default_rng(seed)
    transitions = rng.random((num_states, num_actions, num_states))
    transitions /= transitions.sum(axis=2, keepdims=True)
    return transitions, rng.random((num_states, num_actions))


def rlcore_sweep(mdp: TabularMDP, dtype: type = np.float64) -> tuple[float, int]:
    """Best time of one Bellman sweep and the bytes of T it reads."""
    operator = BellmanOperator(mdp, dtype)
    values = np.zeros(mdp.num_states, dtype=dtype)
    out = np.empty_like(values)
    return best_time(lambda: operator.backup(values, out), repeats=7, number=5), operator.nbytes


def pymdp_sweep(solver: mdptoolbox.mdp.ValueIteration) -> float:
    """Best time of one of pymdptoolbox's Bellman sweeps."""
    solver.V = np.zeros(solver.S)
    return best_time(solver._bellmanOperator, repeats=7, number=5)


def check_policies(mdp: TabularMDP, *policies: np.ndarray) -> str:
    """'ok' when every policy's value is within EPSILON of a tight solve, else the worst gap."""
    optimum = value_iteration(mdp, tol=1e-10).values
    gaps = [float(np.max(optimum - policy_evaluation(mdp, np.asarray(p)))) for p in policies]
    return "ok" if max(gaps) <= EPSILON else f"gap {max(gaps):.2g}"


def best_of(function, large: bool):
    """(result, best seconds): one call for large cases, else the best of five."""
    result, seconds = timed(function)
    if not large:
        seconds = min(seconds, best_time(function, repeats=5))
    return result, seconds


def run_case(name: str, build_rlcore, build_pymdp, bound_bandwidth: float, rows: list) -> None:
    """Measure one case, append its rows, and say so at once (a late failure loses nothing)."""
    start = time.perf_counter()
    try:
        _run_case(name, build_rlcore, build_pymdp, bound_bandwidth, rows)
    except Exception as error:  # a benchmark reports a failing case and goes on
        rows.append([name, "rlcore", f"error: {error}", *[""] * 9])
    print(f"  {name}: {time.perf_counter() - start:.1f} s", flush=True)
    for row in rows[-2:]:
        if row[0] == name:
            print("    " + " | ".join(str(cell) for cell in row), flush=True)


def _run_case(name: str, build_rlcore, build_pymdp, bound_bandwidth: float, rows: list) -> None:
    mdp, build = timed(build_rlcore)
    large = mdp.num_states * mdp.num_actions > 200_000 or mdp.num_states > 5000
    if not large:
        mdp, build = best_of(build_rlcore, large)
    solution, solve = best_of(lambda: value_iteration(mdp, tol=EPSILON), large)
    sweep_options = {}
    for threads in (1, 2):
        with threadpool_limits(threads, user_api="blas"):
            sweep_options[threads] = rlcore_sweep(mdp)
    threads = min(sweep_options, key=lambda t: sweep_options[t][0])
    sweep, nbytes = sweep_options[threads]
    bound = nbytes / bound_bandwidth
    single, _ = rlcore_sweep(mdp, np.float32) if not mdp.is_sparse else (float("nan"), 0)
    row = [
        name,
        "rlcore",
        sweep * 1e3,
        bound * 1e3,
        sweep / bound,
        build * 1e3,
        solution.iterations,
        (build + solve) * 1e3,
        threads,
        single / sweep,
    ]
    if build_pymdp is None:
        rows.append([*row, "", check_policies(mdp, solution.policy)])
        return
    solver, peer_build = best_of(build_pymdp, large)
    _, peer_solve = timed(solver.run)
    if not large:

        def fresh_run():
            fresh = build_pymdp()
            start = time.perf_counter()
            fresh.run()
            return time.perf_counter() - start

        peer_solve = min(peer_solve, *(fresh_run() for _ in range(4)))
    peer_sweep = pymdp_sweep(solver)
    peer_total = peer_build + peer_solve
    verdict = check_policies(mdp, solution.policy, np.asarray(solver.policy))
    rows.append([*row, (build + solve) / peer_total, verdict])
    rows.append(
        [
            name,
            "pymdptoolbox",
            peer_sweep * 1e3,
            bound * 1e3,
            peer_sweep / bound,
            peer_build * 1e3,
            solver.iter,
            peer_total * 1e3,
            "",
            "",
            "",
            "",
        ]
    )


def pymdp_from_arrays(transitions: np.ndarray, rewards: np.ndarray):
    per_action = np.ascontiguousarray(transitions.transpose(1, 0, 2))
    return lambda: mdptoolbox.mdp.ValueIteration(per_action, rewards, GAMMA, epsilon=EPSILON)


def pymdp_from_sparse(mdp: TabularMDP):
    matrix = mdp.transition_matrix
    per_action = [sp.csr_matrix(matrix[a :: mdp.num_actions]) for a in range(mdp.num_actions)]
    rewards = np.asarray(mdp.rewards)
    return lambda: mdptoolbox.mdp.ValueIteration(per_action, rewards, GAMMA, epsilon=EPSILON)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small cases only (smoke run)")
    parser.add_argument("--no-huge", action="store_true", help="skip the 10^7-state grid")
    parser.add_argument("--huge-child", action="store_true", help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.huge_child:
        huge_child()
        return
    quick = arguments.quick
    warnings.filterwarnings("ignore")
    bandwidth, source = read_bandwidth(64 if quick else 512)
    print(f"best read bandwidth: {bandwidth / 1e9:.1f} GB/s ({source})\n")
    rows: list = []
    dense = [(10, 2), (500, 10)] + ([] if quick else [(2000, 4)])
    for num_states, num_actions in dense:
        transitions, rewards = dense_case(num_states, num_actions, seed=num_states)
        run_case(
            f"dense S={num_states} A={num_actions}",
            lambda t=transitions, r=rewards: TabularMDP(t, r, GAMMA),
            pymdp_from_arrays(transitions, rewards),
            bandwidth,
            rows,
        )
    forests = [1000] if quick else [1000, 3000, 10_000]
    for size in forests:
        per_action, rewards = mdptoolbox.example.forest(S=size, is_sparse=True)
        mdp = TabularMDP(list(per_action), rewards, GAMMA)
        run_case(
            f"forest S={size}",
            lambda p=per_action, r=rewards: TabularMDP(list(p), r, GAMMA),
            pymdp_from_sparse(mdp),
            bandwidth,
            rows,
        )
    grids = [100] if quick else [100, 1000]
    for side in grids:
        layout = open_grid_layout(side, side)
        build = lambda cells=layout: grid_world_mdp(cells, slip=0.1, gamma=GAMMA)  # noqa: E731
        peer = pymdp_from_sparse(build()) if side <= 100 else None
        run_case(f"grid {side}x{side}", build, peer, bandwidth, rows)
    print()
    print_rows(
        [
            "case",
            "solver",
            "sweep ms",
            "bound ms",
            "sweep/bound",
            "build ms",
            "iterations",
            "end-to-end ms",
            "BLAS threads",
            "f32/f64 sweep",
            "e2e vs peer",
            "policy",
        ],
        rows,
    )
    if not quick:
        large_grids(bandwidth, huge=not arguments.no_huge)


def solve_grid(side: int, **options) -> dict:
    """Build the side x side grid and solve it to EPSILON: times, sweeps, bytes of T."""
    mdp, build = timed(lambda: grid_world_mdp(open_grid_layout(side, side), slip=0.1, gamma=GAMMA))
    solution, solve = timed(lambda: value_iteration(mdp, tol=EPSILON, progress=True, **options))
    return {
        "states": mdp.num_states,
        "nbytes": BellmanOperator(mdp, options.get("dtype", np.float64), threads=1).nbytes,
        "build": build,
        "solve": solve,
        "iterations": solution.iterations,
        "converged": solution.converged,
    }


def huge_child() -> None:
    """In a child process: the 10^7-state grid, as one JSON line with the peak RSS."""
    result = solve_grid(TEN_MILLION_SIDE)
    result["peak_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    print(json.dumps(result))


def large_grids(bandwidth: float, huge: bool) -> None:
    """The 10^6-state grid end to end, synchronous vs default; the 10^7-state grid."""
    print(f"\nlarge grids (slip 0.1, gamma {GAMMA}, tol {EPSILON}; end to end = build + solve)")
    rows = []
    for label, options in (
        ("synchronous", {"sweeps": "synchronous"}),
        ("default (auto)", {}),
        ("default, float32", {"dtype": np.float32}),
    ):
        start = time.perf_counter()
        result = solve_grid(MILLION_SIDE, **options)
        seconds = time.perf_counter() - start
        print(f"  grid {MILLION_SIDE}x{MILLION_SIDE} {label}: {seconds:.1f} s", flush=True)
        rows.append(_large_row(f"grid {MILLION_SIDE}x{MILLION_SIDE}", label, result, bandwidth))
    if huge:
        print(f"  grid {TEN_MILLION_SIDE}x{TEN_MILLION_SIDE}: in a child process ...", flush=True)
        start = time.perf_counter()
        child = subprocess.run(
            [sys.executable, __file__, "--huge-child"], capture_output=True, text=True, check=False
        )
        print(f"  grid {TEN_MILLION_SIDE}x{TEN_MILLION_SIDE}: {time.perf_counter() - start:.1f} s")
        if child.returncode == 0:
            result = json.loads(child.stdout.strip().splitlines()[-1])
            rows.append(
                _large_row(
                    f"grid {TEN_MILLION_SIDE}x{TEN_MILLION_SIDE}",
                    "default (auto)",
                    result,
                    bandwidth,
                )
            )
        else:
            tail = (child.stderr.strip().splitlines() or ["no output"])[-1]
            rows.append(
                [f"grid {TEN_MILLION_SIDE}x{TEN_MILLION_SIDE}", f"error: {tail}", *[""] * 10]
            )
    print()
    print_rows(
        [
            "case",
            "sweeps",
            "states",
            "build s",
            "solve s",
            "end-to-end s",
            "bound ms",
            "e2e/bound",
            "target",
            "iterations",
            "converged",
            "peak GB",
        ],
        rows,
    )
    if not huge:
        print(f"grid {TEN_MILLION_SIDE}x{TEN_MILLION_SIDE} (10^7 states) skipped (--no-huge)")


def _large_row(case: str, label: str, result: dict, bandwidth: float) -> list:
    bound = result["nbytes"] / bandwidth
    total = result["build"] + result["solve"]
    target = (
        f"<= {LARGE_TARGET:.0f}"
        if case.endswith(f"{MILLION_SIDE}x{MILLION_SIDE}") and label == "default (auto)"
        else ""
    )
    peak = result.get("peak_bytes")
    return [
        case,
        label,
        result["states"],
        result["build"],
        result["solve"],
        total,
        bound * 1e3,
        total / bound,
        target,
        result["iterations"],
        result["converged"],
        "" if peak is None else peak / 1e9,
    ]


if __name__ == "__main__":
    main()
