"""codesign.tables: CSV cells round-trip, CSV text parses back, JSON values are strict JSON."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from codesign.tables import csv_cell, csv_text, jsonable, md_cell


@given(st.floats(allow_nan=False))
def test_csv_cell_keeps_ten_significant_digits(v: float) -> None:
    back = float(csv_cell(v))
    assert csv_cell(np.float64(v)) == csv_cell(v)
    if abs(v) < 1e-12:
        assert back == 0.0
    elif math.isinf(v):
        assert back == v
    else:  # 10 significant digits: relative rounding error at most half a unit in the 10th digit
        assert abs(back - v) <= 5e-10 * abs(v)


# a bare "\r" is not quoted by Python 3.11's csv module with "\n" line ends; no cell holds one
TEXT = st.text(st.characters(blacklist_characters="\r"))
VALUE = st.one_of(st.none(), st.integers(), st.floats(allow_nan=False))


@given(st.lists(st.tuples(TEXT, VALUE), max_size=5))
def test_csv_text_parses_back(pairs: list) -> None:
    rows = [{"a": a, "b": b} for a, b in pairs]
    text = csv_text(rows, ("a", "b"))
    back = list(csv.reader(io.StringIO(text, newline="")))
    assert back[0] == ["a", "b"] and len(back) == len(rows) + 1
    for r, (a, b) in zip(back[1:], pairs, strict=True):
        assert r[0] == a
        assert r[1] == ("" if b is None else csv_cell(b))


def test_missing_column_is_empty() -> None:
    assert csv_text([{"a": 1}], ("a", "b")) == "a,b\n1,\n"


def test_md_cell() -> None:
    assert md_cell(None) == "—" and md_cell(None, none="never") == "never"
    assert md_cell(0.123456) == "0.123" and md_cell(0.5, "{:.0%}") == "50%" and md_cell(7) == "7"


@dataclass
class _D:
    a: np.ndarray
    b: tuple


def test_jsonable() -> None:
    v = {1: [np.float64(1.5), np.int64(2), math.nan, (math.inf,)], "d": _D(np.eye(2), (np.bool_(True),))}
    plain = jsonable(v)
    assert plain["1"][:2] == [1.5, 2] and math.isnan(plain["1"][2]) and plain["d"] == {"a": [[1, 0], [0, 1]],
                                                                                       "b": [True]}
    strict = jsonable(v, finite=True)
    assert strict["1"][2] is None and strict["1"][3] == [None]
    json.dumps(strict, allow_nan=False)
    assert type(strict["1"][1]) is int and type(strict["d"]["b"][0]) is bool
