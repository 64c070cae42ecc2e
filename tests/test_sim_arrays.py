"""tog_sim.arrays: the env's fast numpy helpers give numpy's own results."""

import numpy as np
import pytest

from tog_sim.arrays import nan_to_num


@pytest.mark.parametrize("kwargs", [{}, {"nan": np.inf}, {"nan": 1.0, "posinf": 0.0, "neginf": 0.0}])
def test_nan_to_num_is_numpys(kwargs):
    cases = [np.array([1.0, np.nan, np.inf, -np.inf, -2.5]), np.array([[0.5, 1.5], [2.5, -3.5]]),
             np.arange(4), np.array([True, False]), np.array([], dtype=float), np.float32([np.nan, 1.0])]
    for x in cases:
        got, want = nan_to_num(x, **kwargs), np.nan_to_num(x, **kwargs)
        np.testing.assert_array_equal(got, want)
        assert got.dtype == want.dtype and got.shape == want.shape


def test_nan_to_num_returns_a_copy_on_the_fast_path():
    x = np.array([1.0, 2.0])
    y = nan_to_num(x)
    y[0] = 5.0
    assert x[0] == 1.0
