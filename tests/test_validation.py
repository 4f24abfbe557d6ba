"""softkoop._validation.as_array: arrays that are already what is asked for pass through
unchanged, everything else is converted, and non-finite entries are caught either way."""

import warnings

import numpy as np
import pytest

from softkoop._validation import as_array


def test_a_float64_contiguous_array_passes_through_and_others_are_converted():
    x = np.arange(6.0)
    assert as_array(x, "x") is x
    view = np.arange(12.0)[::2]  # not contiguous: copied
    out = as_array(view, "view", shape=(6,))
    assert out is not view and out.flags.c_contiguous
    np.testing.assert_array_equal(out, view)
    ints = as_array([1, 2, 3], "ints")
    assert ints.dtype == np.float64
    with pytest.raises(TypeError, match="x: complex"):
        as_array(np.ones(2, dtype=complex), "x")
    with pytest.raises(ValueError, match=r"x: expected shape \(5\), got \(6,\)"):
        as_array(x, "x", shape=(5,))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_entries_are_caught_on_the_fast_path_too(bad):
    x = np.zeros((2, 3))
    x[1, 2] = bad
    with pytest.raises(ValueError, match=r"x: contains NaN or inf \(first at index \(1, 2\)\)"):
        as_array(x, "x")
    assert as_array(x, "x", finite=False) is x


def test_finite_entries_whose_sum_overflows_are_accepted():
    x = np.array([1e308, 1e308, -1e308])
    with np.errstate(over="ignore"):
        assert not np.isfinite(x.sum())  # the one-reduction check fails: entry by entry then
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the sum's overflow stays silent: no RuntimeWarning
        assert as_array(x, "x") is x
        with pytest.raises(ValueError, match="index \\(1,\\)"):  # inf - inf: invalid
            as_array(np.array([1e308, np.inf, -np.inf]), "x")
    with pytest.raises(ValueError, match="index \\(1,\\)"):
        as_array(np.array([1e308, np.inf]), "x")
