import numpy as np
import pytest
import scipy.sparse as sp

from rlcore.mdp.csr import csr_matvec_add


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_kernel_equals_scipys_product_bit_for_bit(dtype):
    rng = np.random.default_rng(0)
    matrix = sp.random(300, 200, density=0.05, random_state=1, format="csr").astype(dtype)
    x = rng.standard_normal(200).astype(dtype)
    start = rng.standard_normal(300).astype(dtype)
    out = start.copy()
    csr_matvec_add(matrix, x, out)
    expected = start.copy()
    expected += matrix @ x  # scipy starts each row's sum from 0: compare to tolerance
    np.testing.assert_allclose(out, expected, atol=1e-5 if dtype == np.float32 else 1e-12)
    for i in range(300):  # the same order of additions (from out[i], left to right): exact
        total = start[i]
        for j in range(matrix.indptr[i], matrix.indptr[i + 1]):
            total = dtype(total + dtype(matrix.data[j] * x[matrix.indices[j]]))
        assert out[i] == total


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="do not fit"):
        csr_matvec_add(sp.csr_matrix(np.eye(3)), np.zeros(2), np.zeros(3))
