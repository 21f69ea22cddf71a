"""The committed outputs do not depend on the CPU: the same command under two OpenBLAS kernels
(``OPENBLAS_CORETYPE``, set in the subprocess only) writes the same bytes.

Another kernel is the nearest single-machine proxy for another CPU: OpenBLAS picks its kernels
by CPU, and e.g. Sandybridge's (no FMA) round differently from SkylakeX's. Before the fix this
guards, C13's warm-start run under Sandybridge used 1 distinct G (max |G| 0.456) where SkylakeX
used 2 (max |G| 120), and imsmc's ``jac_cond``/``opt`` columns differed in their last digits.
The test is skipped where the variable has no effect (threadpoolctl reports the same kernel),
where threadpoolctl is missing, and where ``OPENBLAS_CORETYPE`` is already set (some machines pin
it because older OpenBLAS builds compute wrong results there: it is not overridden).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBE = "import numpy, threadpoolctl; print(*sorted({i.get('architecture') for i in threadpoolctl.threadpool_info()}))"


def _env(coretype: str | None) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("OPENBLAS_CORETYPE", None)
    if coretype:
        env["OPENBLAS_CORETYPE"] = coretype
    return env


def _kernel(coretype: str | None) -> str:
    out = subprocess.run([sys.executable, "-c", PROBE], env=_env(coretype), capture_output=True, text=True,
                         timeout=60, check=True)
    return out.stdout.strip()


@pytest.fixture(scope="module")
def kernels() -> tuple[None, str]:
    """``(None, other)``: the machine's own kernel and another one that OpenBLAS really uses."""
    pytest.importorskip("threadpoolctl")
    if os.environ.get("OPENBLAS_CORETYPE"):
        pytest.skip("OPENBLAS_CORETYPE is pinned on this machine; not overridden")
    own = _kernel(None)
    other = "Haswell" if own == "Sandybridge" else "Sandybridge"
    if _kernel(other) == own:
        pytest.skip(f"OPENBLAS_CORETYPE={other} has no effect here (kernel {own})")
    return None, other


def _cli(coretype: str | None, *args: str) -> None:
    subprocess.run([sys.executable, "-m", "codesign.cli", *args], env=_env(coretype), capture_output=True,
                   timeout=600, check=True)


def _same_bytes(a: Path, b: Path, names: list[str]) -> list[str]:
    assert names
    return [n for n in names if (a / n).read_bytes() != (b / n).read_bytes()]


def test_chaotic_claims_and_an_imsmc_csv_are_kernel_independent(kernels, tmp_path: Path) -> None:
    for i, core in enumerate(kernels):
        _cli(core, "claims", "--only", "C2,C3,C13", "--out", str(tmp_path / f"claims{i}"))
        _cli(core, "run", "example1-case1", "--controllers", "imsmc", "--no-plot", "--out", str(tmp_path / f"run{i}"))
    assert not _same_bytes(tmp_path / "claims0", tmp_path / "claims1", ["claims.json", "claims.md"])
    assert not _same_bytes(tmp_path / "run0", tmp_path / "run1", ["imsmc.csv", "metrics.json"])


COMMITTED_KINDS = (".csv", ".json", ".md", ".toml", ".pdf", ".png")


def _last_digit_flips(a: Path, b: Path) -> tuple[int, int]:
    """``(cells, flips)`` of two CSVs of the same shape; fails on any other difference than a
    value written one unit apart in its last (10th) significant digit (a rounding-boundary flip)."""
    import csv
    import math

    ra, rb = (list(csv.reader(p.open(encoding="utf-8"))) for p in (a, b))
    assert len(ra) == len(rb) and ra[0] == rb[0], a.name
    cells = flips = 0
    for x, y in zip(ra[1:], rb[1:], strict=True):
        for u, v in zip(x, y, strict=True):
            cells += 1
            if u != v:
                fu, fv = float(u), float(v)
                assert abs(fu - fv) <= 1.01 * 10 ** (math.floor(math.log10(abs(fu))) - 9), (a.name, u, v)
                flips += 1
    return cells, flips


@pytest.mark.slow
def test_reproduce_is_kernel_independent(kernels, tmp_path: Path) -> None:
    """Every committed kind of file is the same bytes, except last-digit rounding flips in CSV
    cells (at most 1 in 10,000: a value within its round-off of a rounding boundary)."""
    for i, core in enumerate(kernels):
        _cli(core, "reproduce", "--out", str(tmp_path / f"out{i}"))
    a, b = tmp_path / "out0", tmp_path / "out1"
    names = sorted(
        str(p.relative_to(a)) for p in a.rglob("*")
        if p.suffix in COMMITTED_KINDS and not p.name.endswith(".timing.csv") and p.name != "provenance.json"
    )
    assert "claims.json" in names and "summary.csv" in names and "fig1.png" in names
    differ = _same_bytes(a, b, names)
    assert all(n.endswith(".csv") for n in differ), differ
    cells = flips = 0
    for n in names:
        if n.endswith(".csv"):
            c, f = _last_digit_flips(a / n, b / n)
            cells, flips = cells + c, flips + f
    assert flips <= cells // 10_000, (flips, cells)
