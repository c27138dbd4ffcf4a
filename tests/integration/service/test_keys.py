"""Key administration over the API and the CLI: list (never the key), create with an expiry,
revoke; OpenAPI security schemes and the offline /docs page."""

from __future__ import annotations

import json
from datetime import timedelta

import pytest

from app.auth import create_key
from app.cli import main
from app.db import ApiKey, utcnow
from tests.integration.service.conftest import Api


def test_list_create_revoke_over_the_api(api: Api) -> None:
    c, h = api.client, api.h("operator")
    assert c.get("/v1/keys", headers=api.h("viewer")).status_code == 403
    keys = c.get("/v1/keys", headers=h).json()
    assert len(keys) == 4 and all(k["key"] is None and k["state"] == "active" for k in keys)
    r = c.post(
        "/v1/keys",
        json={"role": "vessel", "vehicle_id": "bb9", "name": "boat 9", "expires_in_days": 30},
        headers=h,
    )
    assert r.status_code == 201, r.text
    new = r.json()
    assert new["key"].startswith("wmp_") and new["expires_at"] is not None
    vh = {"Authorization": f"Bearer {new['key']}"}
    assert c.get("/v1/plans", headers=vh).status_code == 200
    bad = c.post("/v1/keys", json={"role": "vessel"}, headers=h)
    assert bad.status_code == 422 and "vehicle" in bad.json()["detail"]
    r = c.post(f"/v1/keys/{new['id']}/revoke", headers=h)
    assert r.status_code == 200 and r.json()["state"] == "revoked"
    r = c.get("/v1/plans", headers=vh)
    assert r.status_code == 401 and r.json()["detail"] == "this API key was revoked"
    assert len(c.get("/v1/keys", headers=h).json()) == 4
    assert len(c.get("/v1/keys?all=true", headers=h).json()) == 5
    me = next(
        k for k in c.get("/v1/keys", headers=h).json() if k["prefix"] == api.keys["operator"][:10]
    )
    assert c.post(f"/v1/keys/{me['id']}/revoke", headers=h).status_code == 409
    assert c.post("/v1/keys/nope/revoke", headers=h).status_code == 404


def test_an_expired_key_is_refused(api: Api) -> None:
    row, key = create_key(api.rt.db, "viewer", expires_at=utcnow() + timedelta(hours=1))
    assert api.client.get("/v1/plans", headers={"X-API-Key": key}).status_code == 200
    with api.rt.db.session() as s:
        s.get(ApiKey, row.id).expires_at = utcnow() - timedelta(seconds=1)
    r = api.client.get("/v1/plans", headers={"X-API-Key": key})
    assert r.status_code == 401 and r.json()["detail"] == "this API key expired"
    with pytest.raises(ValueError, match="future"):
        create_key(api.rt.db, "viewer", expires_at=utcnow() - timedelta(days=1))


def test_keys_cli_finds_the_service_database_or_refuses(
    api: Api, monkeypatch, tmp_path, capsys
) -> None:
    monkeypatch.delenv("WMPLAN_DATABASE_URL", raising=False)
    monkeypatch.chdir(tmp_path)  # no var/ here: a new database must not be made
    with pytest.raises(SystemExit, match="no wmplan database under"):
        main(["keys", "list"])
    assert not (tmp_path / "var").exists()
    monkeypatch.setenv("WMPLAN_DATABASE_URL", api.rt.db.url)
    assert main(["keys", "create", "--role", "viewer", "--expires-in-days", "1", "--json"]) == 0
    made = json.loads(capsys.readouterr().out)
    assert main(["keys", "revoke", made["id"], "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["state"] == "revoked"
    assert main(["keys", "list", "--all", "--json"]) == 0
    listed = {k["id"]: k["state"] for k in json.loads(capsys.readouterr().out)}
    assert listed[made["id"]] == "revoked" and len(listed) == 5
    assert main(["keys", "revoke", "nope"]) == 2


def test_openapi_security_and_offline_docs(api: Api) -> None:
    spec = api.client.get("/openapi.json").json()
    schemes = spec["components"]["securitySchemes"]
    assert schemes["HTTPBearer"]["scheme"] == "bearer"
    assert schemes["APIKeyHeader"] == {
        "type": "apiKey",
        "in": "header",
        "name": "X-API-Key",
        "description": "the same key",
    }
    op = spec["paths"]["/v1/missions"]["post"]
    assert {"HTTPBearer": []} in op["security"]
    page = api.client.get("/docs").text
    assert "/docs-assets/swagger-ui-bundle.js" in page and "cdn" not in page.lower()
    js = api.client.get("/docs-assets/swagger-ui-bundle.js")
    assert js.status_code == 200 and len(js.content) > 1_000_000
    assert api.client.get("/docs-assets/swagger-ui.css").status_code == 200
