"""`codesign controllers --json`: every controller's parameters with default, doc and, where a
parameter has named options (the baselines' readings), its choices."""

from __future__ import annotations

import json

import pytest

from codesign.cli import main
from codesign.controllers.adaptive import AdaptiveConfig
from codesign.controllers.base import CONTROLLERS, controller_spec
from codesign.controllers.mfac import MFACConfig


def test_json_listing_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["controllers", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    controller_spec("robust")
    assert set(listing) == set(CONTROLLERS) and {"lqr", "mpc", "adaptive", "mfac"} <= set(listing)
    for name, entry in listing.items():
        assert set(entry) == {"params"}
        for field, p in entry["params"].items():
            assert {"default", "doc"} <= set(p) <= {"default", "doc", "choices"}, (name, field)
            if "choices" in p:
                assert p["default"] in p["choices"] or p["default"] is None
    assert listing["adaptive"]["params"]["reading"] == {
        "default": "rate", "doc": listing["adaptive"]["params"]["reading"]["doc"], "choices": ["rate", "leakage"]}
    assert listing["mfac"]["params"]["reading"]["choices"] == ["inverse", "hou"]
    assert listing["robust"]["params"]["compensator"]["choices"] == ["accumulated", "model", "none"]
    assert "choices" not in listing["robust"]["params"]["mu0"]
    assert listing["mpc"]["params"]["H"]["default"] == 10


def test_readings_are_documented_in_their_docstrings() -> None:
    import codesign.controllers.adaptive as adaptive
    import codesign.controllers.mfac as mfac

    for module, cfg, readings in ((adaptive, AdaptiveConfig, adaptive.READINGS), (mfac, MFACConfig, mfac.READINGS)):
        assert cfg().reading == readings[0]  # the default comes first
        for r in readings:
            assert f'reading = "{r}"' in module.__doc__


def test_text_listing_shows_choices(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["controllers", "mfac"]) == 0
    assert "(choices: inverse, hou)" in capsys.readouterr().out


def test_unknown_controller_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["controllers", "--json", "nope"]) == 2
    err = capsys.readouterr()
    assert err.out == "" and err.err.count("\n") == 1 and "known:" in err.err
