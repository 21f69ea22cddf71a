"""Table cells, CSV text and JSON-safe values: the one place each is formatted.

CSV cells are deterministic: floats by ``repr`` (the shortest string that round-trips), an
empty cell for ``None``. Markdown cells take a format spec and a word for ``None``. JSON
values are plain Python: arrays and NumPy scalars become lists and numbers, dataclasses
dicts, and (with ``finite=True``) a non-finite float becomes ``None`` (strict JSON).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np

__all__ = ["csv_cell", "csv_text", "md_cell", "jsonable"]


def csv_cell(v: Any) -> str:
    """One CSV cell: ``repr`` of a float (NumPy floats included), ``""`` for ``None``.

    Parameters
    ----------
    v : Any
        The value.

    Returns
    -------
    str
        The cell text.
    """
    if v is None:
        return ""
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return str(v)


def csv_text(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text: a header of ``columns``, then one line per row (a missing key is empty).

    Parameters
    ----------
    rows : iterable of mappings
        The rows.
    columns : sequence of str
        Column names, in order.

    Returns
    -------
    str
        The text, ``\\n`` line endings, quoted only where the CSV dialect needs it.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([csv_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def md_cell(v: Any, spec: str = "{:.3g}", none: str = "—") -> str:
    """One Markdown cell: a float through ``spec``, ``none`` for ``None``, else ``str``.

    Parameters
    ----------
    v : Any
        The value.
    spec : str
        ``str.format`` spec for floats.
    none : str
        The text for ``None`` (e.g. ``"never"`` for a settling step).

    Returns
    -------
    str
        The cell text.
    """
    if v is None:
        return none
    if isinstance(v, float):
        return spec.format(v)
    return str(v)


def jsonable(value: Any, finite: bool = False) -> Any:
    """``value`` as plain JSON-serialisable Python.

    Parameters
    ----------
    value : Any
        Nested mappings, sequences, arrays, NumPy scalars, dataclasses.
    finite : bool
        Replace non-finite floats by ``None`` (strict JSON) instead of keeping them.

    Returns
    -------
    Any
        Dicts with string keys, lists, numbers, strings, booleans and ``None``.
    """
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name), finite) for f in fields(value)}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, Mapping):
        return {str(k): jsonable(v, finite) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v, finite) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if finite and isinstance(value, float) and not math.isfinite(value):
        return None
    return value
