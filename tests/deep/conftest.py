"""Fixtures of the deep learners' tests: two learners compared through their saved files."""

import numpy as np
import pytest

from rlcore.saving import load_file


@pytest.fixture
def assert_same_learner(tmp_path):
    """``check(first, second)``: their saved files hold equal configs, states and arrays.

    A saved file holds everything a learner resumes from (weights, optimizer, replay window,
    data set, counters, generators, the episode in progress), so equal files are equal
    learners.
    """

    def check(first, second):
        paths = tmp_path / "first.safetensors", tmp_path / "second.safetensors"
        first.save(paths[0])
        second.save(paths[1])
        a, b = load_file(paths[0]), load_file(paths[1])
        assert a.config == b.config
        assert a.state == b.state
        assert a.arrays.keys() == b.arrays.keys()
        for name in a.arrays:
            np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=name)

    return check


@pytest.fixture
def deterministic_torch():
    """Deterministic torch algorithms for the test (same result, same thread count)."""
    torch = pytest.importorskip("torch")
    torch.use_deterministic_algorithms(True)
    yield
    torch.use_deterministic_algorithms(False)


@pytest.fixture
def one_torch_thread():
    """Torch on one thread for the test (as the runner sets it), restored afterwards."""
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
