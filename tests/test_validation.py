"""Public argument validators (calib.validation): accepted values, conversions, messages."""

from __future__ import annotations

import numpy as np
import pytest

from calib.errors import CalibInputError
from calib.validation import integer, integer_in, number, positive, real_samples


def test_number_bounds_and_messages():
    assert number(3, "x") == 3.0 and isinstance(number(np.float32(2.5), "x"), float)
    assert number(0.0, "x", ge=0.0) == 0.0
    assert number(0.5, "x", gt=0.0, lt=1.0) == 0.5
    for bad in (True, "1", None, np.nan, np.inf, 1 + 0j):
        with pytest.raises(CalibInputError, match=r"^x: expected a finite number, got "):
            number(bad, "x")
    with pytest.raises(CalibInputError, match=r"^x: expected a value > 0 and < 1, got 1$"):
        number(1, "x", gt=0.0, lt=1.0)
    with pytest.raises(CalibInputError, match=r"^x: expected a value > 0 and < 1, got 0.0$"):
        number(0.0, "x", gt=0.0, lt=1.0)
    with pytest.raises(CalibInputError, match=r"^x: expected a value >= 2, got 1.5$"):
        number(1.5, "x", ge=2.0)
    assert number(2.0, "x", ge=2.0) == 2.0  # the bound itself is inside for ge ...
    with pytest.raises(CalibInputError, match="> 2"):
        number(2.0, "x", gt=2.0)  # ... and outside for gt


def test_positive():
    assert positive(1e-300, "fs") == 1e-300
    with pytest.raises(CalibInputError, match=r"^fs: expected a value > 0, got 0.0$"):
        positive(0.0, "fs")
    with pytest.raises(CalibInputError, match=r"^fs: expected a value > 0, got -1$"):
        positive(-1, "fs")
    with pytest.raises(CalibInputError, match=r"^fs: expected a finite number, got nan$"):
        positive(float("nan"), "fs")


def test_integer():
    assert integer(2, "period", 2) == 2
    got = integer(np.int64(7), "n", 0)
    assert got == 7 and type(got) is int
    with pytest.raises(CalibInputError, match=r"^period: expected an integer >= 2, got 1$"):
        integer(1, "period", 2)
    with pytest.raises(CalibInputError, match=r"^period: expected an integer >= 2, got 64.0$"):
        integer(64.0, "period", 2)
    with pytest.raises(CalibInputError, match=r"^n: expected an integer >= 0, got True$"):
        integer(True, "n", 0)


def test_integer_in():
    assert integer_in(-6, "direction", -6, 6) == -6 and integer_in(6, "direction", -6, 6) == 6
    with pytest.raises(
        CalibInputError, match=r"^direction: expected an integer in -6 .. 6, got 7$"
    ):
        integer_in(7, "direction", -6, 6)
    with pytest.raises(CalibInputError, match=r"got -7$"):
        integer_in(-7, "direction", -6, 6)
    with pytest.raises(CalibInputError, match=r"got '3'$"):
        integer_in("3", "direction", -6, 6)


def test_real_samples():
    x = real_samples([1, 2, 3], "force")
    assert x.dtype == float and x.shape == (3,)
    src = np.zeros((2, 3))
    assert real_samples(src, "y") is not src  # a copy: the caller's array is never aliased
    with pytest.raises(CalibInputError, match=r"^force: expected real samples, got complex$"):
        real_samples([1j], "force")
    with pytest.raises(CalibInputError, match=r"^force: expected an array of numbers$"):
        real_samples(["a"], "force")
    with pytest.raises(CalibInputError, match=r"^force: expected finite samples, found 2 NaN"):
        real_samples([np.nan, 1.0, np.inf], "force")
    with pytest.raises(CalibInputError, match=r"found 1 NaN or inf$"):
        real_samples([1.0, -np.inf], "force")
