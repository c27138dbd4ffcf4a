"""The request guard over real HTTP (uvicorn on loopback): bodies counted as received whatever
the transfer encoding, keys checked before a body is read, rates limited per key, text
encodings refused, and the event loop free for other clients meanwhile."""

from __future__ import annotations

import os
import socket
import threading
import time

import pytest
import uvicorn

from app.api import create_app
from app.soak.attacks import chunked_flood
from tests.integration.service.conftest import ASV_MISSION, Api

ATTACK_MB = 60


@pytest.fixture
def live(api: Api):
    """``wmplan``'s app served by uvicorn (h11, as ``wmplan serve`` runs it) on a free port."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(create_app(api.rt), log_level="warning"))
    t = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    t.start()
    deadline = time.time() + 30
    while not server.started and time.time() < deadline:
        time.sleep(0.05)
    yield api, f"http://127.0.0.1:{sock.getsockname()[1]}"
    server.should_exit = True
    t.join(10)


@pytest.mark.parametrize("who", ["anonymous", "operator"])
def test_a_60mb_chunked_body_is_refused_while_healthz_stays_fast(live, who: str) -> None:
    api, base = live
    key = None if who == "anonymous" else api.keys["operator"]
    out = chunked_flood(int(base.rsplit(":", 1)[1]), key, os.getpid(), ATTACK_MB)
    print(f"{who}: {out}")
    assert out["answer"].startswith("HTTP/1.1 401" if key is None else "HTTP/1.1 413"), out
    assert out["connection_close"]
    assert out["sent_mb"] < ATTACK_MB  # the server stopped reading long before the end
    assert out["healthz_worst_ms"] < 100
    assert out["rss_growth_mb"] < 100


def test_declared_length_encodings_and_json_errors(api: Api) -> None:
    c, h = api.client, {**api.h("operator"), "content-type": "application/json"}
    r = c.post("/v1/missions", content=b"{}", headers={**h, "content-length": "99999999"})
    assert r.status_code == 413 and r.headers["connection"] == "close"
    utf16 = '{"platform": "asv"}'.encode("utf-16")
    r = c.post("/v1/missions", content=utf16, headers=h)
    assert r.status_code == 400 and "UTF-8" in r.json()["detail"]
    r = c.post("/v1/missions", content=b'{"name": "\xff"}', headers=h)
    assert r.status_code == 400 and "invalid UTF-8 at byte 10" in r.json()["detail"]
    r = c.post("/v1/missions", content=b'{"platform": "asv", "goal": [1, oops]}', headers=h)
    assert r.status_code == 422
    err = r.json()["errors"][0]
    assert err["field"] == "goal" and "char 32" in err["message"], err


def test_401_challenges_and_unread_bodies_close(api: Api) -> None:
    c = api.client
    r = c.get("/v1/plans")
    assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer")
    assert "connection" not in r.headers  # nothing unread: the connection may stay
    r = c.post("/v1/missions", json=ASV_MISSION, headers={"Authorization": "Bearer wmp_nope"})
    assert r.status_code == 401 and r.headers["connection"] == "close"
    assert r.json()["detail"] == "unknown API key"


def test_rate_limits_answer_429_with_retry_after(api: Api) -> None:
    from app.settings import Settings

    st = Settings(
        database_url=api.rt.db.url,
        compile=False,
        rate_limit_per_s=1.0,
        rate_limit_burst=3,
        anon_rate_limit_per_s=1.0,
        anon_rate_limit_burst=2,
    )
    api.rt.settings = st
    from fastapi.testclient import TestClient

    with TestClient(create_app(api.rt)) as c:
        codes = [c.get("/v1/plans", headers=api.h("viewer")).status_code for _ in range(5)]
        assert codes[:3] == [200] * 3 and codes[3] == 429, codes
        r = c.get("/v1/plans", headers=api.h("viewer"))
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert c.get("/v1/plans", headers=api.h("operator")).status_code == 200  # its own
        bad = [c.get("/v1/plans", headers={"X-API-Key": "guess"}).status_code for _ in range(4)]
        assert bad[:2] == [401, 401] and bad[2:] == [429, 429], bad
        # the guesser's address is limited, not the known keys sent from it
        assert c.get("/v1/plans", headers=api.h("operator")).status_code == 200
        assert c.get("/healthz").status_code == 200  # never limited
