"""The CLI contract: ``wmplan validate --checks --json`` prints the documented document."""

import json
import subprocess
import sys

import pytest

from app.cli import main


def test_validate_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["validate", "--platform", "asv", "--checks", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert doc["platform"] == "asv" and len(doc["checks"]) == 12
    assert len({c["name"] for c in doc["checks"]}) == 12  # twelve different checks
    assert all(set(c) == {"name", "passed", "detail"} for c in doc["checks"])
    assert all(c["passed"] is True for c in doc["checks"])
    assert "rmse" not in doc  # --checks: the component checks only


def test_validate_exits_nonzero_when_a_check_fails(monkeypatch, capsys) -> None:
    """The full ``validate``: a failed check sets the exit code, and the surrogate's RMSE
    tables (the one test of that path) are still reported. One real check beside the broken
    one: the twelve run in ``test_validate_json_shape`` and one by one in test_vehicles."""
    from models.validation import checks

    def broken(platform: str):
        raise RuntimeError("boom")

    monkeypatch.setattr(checks, "CHECKS", (checks.CHECKS[0], broken))
    rc = main(["validate", "--platform", "asv", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert len(doc["checks"]) == 2 and doc["checks"][0]["passed"] is True
    assert doc["checks"][-1] == {
        "name": "broken",
        "passed": False,
        "detail": "error: RuntimeError('boom')",
    }
    assert doc["trajectories"] == 50
    for table in ("rmse", "physics_only_rmse", "correction_only_rmse"):
        assert set(doc[table]) == {"10", "30", "60"}
    # the shipped hybrid is closer to the analytical truth than physics-only at 60 s
    assert doc["rmse"]["60"]["position_m"] < doc["physics_only_rmse"]["60"]["position_m"]


def test_unknown_platform_is_a_usage_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "validate", "--platform", "rov"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "invalid choice: 'rov'" in proc.stderr


def test_platforms_document_lists_macros_per_platform() -> None:
    from app.api import platforms_document

    doc = platforms_document()
    names = {p["platform"]: [m["name"] for m in p["macros"]] for p in doc["platforms"]}
    assert "sway_left" in names["auv"] and "sway_left" not in names["asv"]
    assert doc["limits"]["max_obstacles"] == 64


def test_map_render_ingest_and_eval(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setenv("WMPLAN_OLLAMA_HOST", "http://127.0.0.1:9")  # the VLM is down: said so
    png = str(tmp_path / "slalom.png")
    assert main(["map", "render", "--mission", "slalom", "--out", png, "--json"]) == 0
    g = json.loads(capsys.readouterr().out)["georef"]
    rc = main(
        [
            "map",
            "ingest",
            "--image",
            png,
            "--m-per-px",
            str(g["m_per_px"]),
            "--top-left-ned",
            *map(str, g["top_left_ned"]),
            "--start",
            "0",
            "0",
            "--goal",
            "36",
            "0",
            "--json",
        ]
    )
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["classifier"] == "chart" and len(doc["boxes"]) >= 2
    assert "VLM unavailable" in doc["classifier_notes"][0]
    rc = main(
        [
            "map",
            "ingest",
            "--image",
            png,
            "--m-per-px",
            "0.1",
            "--top-left-ned",
            "0",
            "0",
            "--start",
            "0",
            "0",
            "--goal",
            "36",
            "0",
        ]
    )
    assert rc == 2 and "outside the map" in capsys.readouterr().err
    assert main(["map", "eval", "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert {
        "cells",
        "navigable_accuracy",
        "six_class_accuracy",
        "box_max_error_m",
        "classifier",
    } <= set(ev)
