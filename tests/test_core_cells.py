"""Tests of gtawid.core.cells: a column of text cells read as numbers.

Oracle: pandas.to_numeric of the same cells (read by gtawid without importing pandas).
"""

from __future__ import annotations

import sys

import numpy as np


def test_plain_decimal_cells_read_without_pandas_equal_pandas_to_numeric(monkeypatch):
    # parse_cells reads cells that are all plain decimals with float() (no pandas: a line
    # of `online --follow` in microseconds); oracle: pandas.to_numeric of the same cells,
    # every spelling a log writer uses (repr, %g, %.4f, %e), the regex's edges (15 integer
    # digits, 24 after the point, 3-digit and subnormal exponents), and empty output
    # cells (NaN)
    import pandas as pd

    from gtawid.core.cells import parse_cells

    rng = np.random.default_rng(3)
    x = (rng.standard_normal(2000) * 10.0 ** rng.integers(-9, 9, 2000)).tolist()
    cells = [f(v) for v, f in zip(x, [repr, "{:.4f}".format, "{:.12g}".format,
                                       "{:.9e}".format] * 500)]
    cells += ["123456789012345", "0.000000012345678901234567", "-.5", "+7.", "1e308", "4e-320",
              "", "007", "-0"]
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "pandas", None)          # read without importing pandas
        got, problem = parse_cells(cells, may_miss=True)
    want = pd.to_numeric(pd.Series(cells, dtype=object).replace("", np.nan),
                         errors="coerce").to_numpy(dtype=float)
    assert problem is None
    np.testing.assert_array_equal(got, want)
    assert np.signbit(got[-1]) and np.isnan(got[-3])
    # a 16-digit integer is pandas' to read (as int64 first), with the same value
    assert parse_cells(["1234567890123456789"], may_miss=True)[0][0] == 1234567890123456789.0
    # an empty time or input cell, or an overflow, is still judged (and named) as before
    assert parse_cells(["1.5", ""], may_miss=False)[1] == (
        1, "empty (time and inputs are required)")
    assert parse_cells(["1.5", "1e999"], may_miss=True)[1] == (
        1, "'1e999' is not a finite number")
