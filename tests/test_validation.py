import numpy as np
import pytest

from fitmatch.errors import InputError
from fitmatch.validation import as_float_array, as_points, positive_float, positive_int


def test_as_points_copies_and_checks():
    a = np.zeros((3, 2))
    b = as_points(a, "src")
    b[0, 0] = 5
    assert a[0, 0] == 0
    with pytest.raises(InputError, match=r"src must have shape \(any, 2\)"):
        as_points(np.zeros((3, 3)), "src")
    with pytest.raises(InputError, match="src contains a non-finite value nan"):
        as_points([[0, 1], [np.nan, 2]], "src")
    with pytest.raises(InputError, match="numeric"):
        as_float_array([["a", "b"]], "x")


@pytest.mark.parametrize("bad", [0, -1, np.inf, np.nan, "2", True])
def test_positive_float_rejects(bad):
    with pytest.raises(InputError, match="eps"):
        positive_float(bad, "eps")


def test_positive_int():
    assert positive_int(3, "k") == 3
    for bad in (0, 1.5, True, "3"):
        with pytest.raises(InputError, match="k"):
            positive_int(bad, "k")
