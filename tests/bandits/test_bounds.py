import math

import numpy as np
import pytest

from rlcore.bandits import bernoulli_kl, kl_ucb_index, kl_ucb_indices, lai_robbins_bound, ucb1_index
from rlcore.bandits.bounds import kl_ucb_upper_bound


def test_ucb1_index_by_hand():
    # mean 0.5 after 10 of 100 pulls: 0.5 + sqrt(2 ln 100 / 10) = 0.5 + sqrt(0.921034) = 1.459705
    assert ucb1_index(0.5, 10, 100) == pytest.approx(1.459705, abs=1e-6)
    assert ucb1_index(0.2, 0, 5) == math.inf


def test_kl_ucb_index_by_hand():
    # For mean 1/2, kl(1/2, q) = -log(4 q (1 - q)) / 2, so n kl = log t gives
    # q = (1 + sqrt(1 - exp(-2 log(t) / n))) / 2; with n = 10, t = 100: 0.887909.
    expected = (1 + math.sqrt(1 - math.exp(-2 * math.log(100) / 10))) / 2
    assert kl_ucb_index(0.5, 10, math.log(100)) == pytest.approx(expected, abs=1e-10)
    assert expected == pytest.approx(0.887909, abs=1e-6)
    # mean 0: kl(0, q) = -log(1 - q), so q = 1 - exp(-log(t) / n) = 1 - 100 ** -0.1
    assert kl_ucb_index(0.0, 10, math.log(100)) == pytest.approx(1 - 100**-0.1, abs=1e-12)
    assert kl_ucb_index(1.0, 3, 2.0) == 1.0


def test_kl_ucb_index_solves_its_equation_and_vectorised_agrees():
    rng = np.random.default_rng(0)
    means, counts = rng.random(200), rng.integers(1, 500, 200).astype(float)
    threshold = math.log(1000)
    vector = kl_ucb_indices(means, counts, threshold)
    for mean, count, index in zip(means, counts, vector, strict=False):
        scalar = kl_ucb_index(mean, count, threshold)
        assert scalar == pytest.approx(index, abs=1e-9)
        assert count * bernoulli_kl(mean, scalar) == pytest.approx(threshold, abs=1e-7)
        assert mean <= scalar <= kl_ucb_upper_bound(mean, count, threshold) + 1e-12


def test_lai_robbins_by_hand():
    # kl(0.5, 0.9) = 0.5 log(5/9) + 0.5 log(5) = 0.510826; bound = log(T) * 0.4 / 0.510826
    expected = math.log(1000) * 0.4 / (0.5 * math.log(0.5 / 0.9) + 0.5 * math.log(0.5 / 0.1))
    assert lai_robbins_bound([0.5, 0.9], 1000) == pytest.approx(expected)
    assert lai_robbins_bound([0.3, 0.3], 1000) == 0.0
    # the 10-armed problem: about 100 at T = 100,000
    assert lai_robbins_bound(np.linspace(0.1, 0.9, 10), 100_000) == pytest.approx(100.14, abs=0.01)


@pytest.mark.parametrize(
    ("means", "horizon", "message"),
    [([0.5, 1.2], 10, r"means\[1\] must be in \[0, 1\]; got 1\.2"),
     ([0.5], 0, r"horizon must be an integer >= 1; got 0"),
     ([[0.5]], 10, r"1-D")],
)
def test_lai_robbins_validation(means, horizon, message):
    with pytest.raises(ValueError, match=message):
        lai_robbins_bound(means, horizon)
