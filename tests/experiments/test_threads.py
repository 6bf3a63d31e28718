"""Torch's threads when rlcore runs deep learners for you: one by default, the user's say first."""

import importlib.util
import os
import subprocess
import sys

import pytest

from rlcore.experiments.threads import TORCH_THREADS_VARIABLE, chosen_threads


def test_the_rules_in_order():
    assert chosen_threads(3, environ={TORCH_THREADS_VARIABLE: "5", "OMP_NUM_THREADS": "7"}) == 3
    assert chosen_threads(None, environ={TORCH_THREADS_VARIABLE: "5", "OMP_NUM_THREADS": "7"}) == 5
    assert chosen_threads(None, environ={"OMP_NUM_THREADS": "7"}) is None  # torch reads it
    assert chosen_threads(None, environ={"MKL_NUM_THREADS": "2"}) is None
    assert chosen_threads(None, environ={}) == 1
    with pytest.raises(ValueError, match="RLCORE_TORCH_THREADS must be a positive integer"):
        chosen_threads(None, environ={TORCH_THREADS_VARIABLE: "many"})
    with pytest.raises(ValueError, match="threads must be an integer >= 1; got 0"):
        chosen_threads(0, environ={})


@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch")
@pytest.mark.parametrize(("environ", "expected"), [({}, 1), ({TORCH_THREADS_VARIABLE: "2"}, 2)])
def test_a_process_worker_starts_torch_on_the_chosen_count(environ, expected):
    code = (
        "from rlcore.experiments.runner import _start_worker\n"
        "_start_worker(None)\n"
        "import torch\n"
        "print(torch.get_num_threads())\n"
    )
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    result = subprocess.run([sys.executable, "-c", code], env={**clean, **environ},
                            capture_output=True, text=True, check=True)
    assert int(result.stdout.split()[-1]) == expected


@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs torch")
def test_a_worker_whose_main_module_imported_torch_still_gets_the_chosen_count():
    # A spawned worker re-imports the caller's main module before its initializer runs: a
    # script that imports torch has torch imported there already, on one thread per core.
    code = (
        "import torch\n"
        "torch.set_num_threads(2)\n"
        "from rlcore.experiments.runner import _start_worker\n"
        "_start_worker(None)\n"
        "print(torch.get_num_threads())\n"
    )
    clean = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    result = subprocess.run([sys.executable, "-c", code], env=clean,
                            capture_output=True, text=True, check=True)
    assert int(result.stdout.split()[-1]) == 1
