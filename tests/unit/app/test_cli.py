"""The CLI contract: ``wmplan validate --checks --json`` prints the documented document."""

import json
import subprocess
import sys
import threading
import urllib.request

import pytest

from app.cli import main


def test_validate_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["validate", "--platform", "asv", "--checks", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert doc["platform"] == "asv" and len(doc["checks"]) == 12
    assert all(set(c) == {"name", "passed", "detail"} for c in doc["checks"])
    assert all(c["passed"] is True for c in doc["checks"])


def test_validate_exits_nonzero_when_a_check_fails(monkeypatch, capsys) -> None:
    from models.dynamics import checks

    def broken(platform: str):
        raise RuntimeError("boom")

    monkeypatch.setattr(checks, "CHECKS", (*checks.CHECKS[:-1], broken))
    rc = main(["validate", "--platform", "asv", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1
    assert doc["checks"][-1] == {
        "name": "broken",
        "passed": False,
        "detail": "error: RuntimeError('boom')",
    }


def test_unknown_platform_is_a_usage_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "validate", "--platform", "rov"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "invalid choice: 'rov'" in proc.stderr


def test_placeholder_server_serves_platforms() -> None:
    from http.server import ThreadingHTTPServer

    from app.placeholder_server import _Handler

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    try:
        base = f"http://127.0.0.1:{httpd.server_port}"
        with urllib.request.urlopen(base + "/v1/platforms") as r:
            doc = json.load(r)
        names = {p["platform"]: [m["name"] for m in p["macros"]] for p in doc["platforms"]}
        assert "sway_left" in names["auv"] and "sway_left" not in names["asv"]
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + "/nope")
        assert err.value.code == 404
        assert err.value.headers["Content-Type"] == "application/problem+json"
    finally:
        httpd.shutdown()
