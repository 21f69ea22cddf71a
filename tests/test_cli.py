"""The command line contract: files written, formats, one-line errors with exit code 2."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from codesign.cli import main


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "codesign.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("study", ["example1-case1", "example1-case2"])
def test_run_robust_writes_the_contracted_files(study: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", study, "--controllers", "robust", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {
        "robust.csv", "metrics.json", "study.toml", "provenance.json", f"{study}.png", ".codesign-run"}
    rows = list(csv.reader((out / "robust.csv").open()))
    assert rows[0][:6] == ["k", "x1", "x2", "x3", "u1", "s1"]
    assert len(rows) == 1 + 201 and rows[1][0] == "0" and rows[-1][0] == "200"
    assert rows[-1][4] == "" and rows[-1][5] == "" and rows[-1][1] != ""
    assert [float(v) for v in rows[1][1:4]] == [-1.0, 1.0, -5.0]
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) == {"robust"}
    assert m["robust"]["params"]["mu0"] == 0.1 and len(m["robust"]["params"]["G"][0]) == 2
    assert {"settling_step", "iae", "ise", "energy", "chattering", "reaching_step", "disturbances"} <= set(
        m["robust"]["metrics"])
    prov = json.loads((out / "provenance.json").read_text())
    assert {"git_revision", "seed", "packages", "python"} <= set(prov)


def test_same_study_twice_gives_identical_csvs(tmp_path: Path) -> None:
    for d in ("a", "b"):
        assert main(["run", "example1-case1", "--controllers", "robust", "--no-plot", "--out", str(tmp_path / d)]) == 0
    assert (tmp_path / "a" / "robust.csv").read_bytes() == (tmp_path / "b" / "robust.csv").read_bytes()


def test_design_g_json() -> None:
    r = cli("design-g", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d) >= {"G", "R1", "gamma", "max_eig", "solver"} and d["max_eig"] < 0
    assert d["G"][0] == pytest.approx([0.0728, 0.4562], abs=5e-4)


@pytest.mark.parametrize("args", [
    ["run", "no-such-study"],
    ["run", "example1-case1", "--set", "robust.mu0=7"],
    ["run", "example1-case1", "--set", "bogus=1"],
    ["run", "example1-case1", "--controllers", "nope"],
    ["design-g", "--solver", "GUROBI"],
])
def test_bad_input_is_one_line_exit_2(args: list[str], tmp_path: Path) -> None:
    r = cli(*args, *(["--out", str(tmp_path / "o")] if args[0] == "run" else []))
    assert r.returncode == 2
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("codesign: error: ") and "Traceback" not in r.stderr
