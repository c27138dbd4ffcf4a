"""Bad input and auth cases against a live service: each class of bad request sent several
ways, counted by answer; any 5xx or dropped connection is a failure (target: none)."""

from __future__ import annotations

import base64
import json
import socket
import struct
import threading
import time
import zlib
from collections import Counter
from datetime import UTC, datetime, timedelta

import httpx

from app.soak.cluster import Service

MISSION = {
    "platform": "asv",
    "vehicle_id": "bb1",
    "start": [0.0, 0.0, 0.0],
    "goal": [6.0, 1.0],
    "boxes": [{"center": [3.0, -1.5], "half": [0.5, 0.5], "label": "buoy"}],
    "planner": "uniform",
    "options": {"use_llm": False},
}
STATE = [1.0, 0.1, 0.1, 0.5, 0.0, 0.0, 20.0, 20.0, 0.99, 0.0]
JSON = {"content-type": "application/json"}


def _now(**delta: float) -> str:
    return (datetime.now(UTC) + timedelta(**delta)).isoformat()


def _bomb_png(w: int = 30000, h: int = 30000) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + data))
        return struct.pack(">I", len(data)) + kind + data + crc

    ihdr = struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0)
    idat = chunk(b"IDAT", zlib.compress(b"\0"))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + idat + chunk(b"IEND", b"")


def _mission(**patch) -> bytes:
    return json.dumps({**MISSION, **patch}).encode()


def bad_input_classes(plan_id: str) -> dict[str, list[tuple[str, str, dict]]]:
    """class -> requests ``(method, path, httpx kwargs)``; ``plan_id``: a succeeded plan."""
    rp = f"/v1/plans/{plan_id}/replan"

    def rep(**patch) -> dict:
        body = {"step_index": 0, "seq": 1, "timestamp": _now(), "state": STATE, **patch}
        return {"content": json.dumps(body).encode(), "headers": JSON, "vessel": True}

    m = lambda body: {"content": body, "headers": JSON}  # noqa: E731
    return {
        "malformed JSON": [
            ("POST", "/v1/missions", m(b))
            for b in (
                b"{",
                b"{]",
                b'{"platform": "asv",}',
                b"nul",
                b"\x7f\x7f",
                b'{"a": 1e99999}',
                b"[" * 100_000,
                b'{"goal": [1, 2' + b", 3" * 5000,
            )
        ],
        "not UTF-8 / UTF-16 / NUL": [
            ("POST", "/v1/missions", m(b))
            for b in (
                json.dumps(MISSION).encode("utf-16"),
                json.dumps(MISSION).encode("utf-32"),
                b'{"name": "\xff\xfe"}',
                b'{"name": "a\x00b"}',
            )
        ],
        "lone surrogates": [
            ("POST", "/v1/missions", m(_mission(**p)))
            for p in (
                {"name": "\udfff"},
                {"boxes": [{"center": [3, -1.5], "half": [0.5, 0.5], "label": "\ud800x"}]},
                {"\udfff": 1},
            )
        ],
        "booleans as numbers": [
            ("POST", "/v1/missions", m(_mission(**p)))
            for p in (
                {"start": [True, 0, 0]},
                {"goal": [False, 1.0]},
                {"boxes": [{"center": [True, 0], "half": [1, 1]}]},
            )
        ]
        + [("POST", rp, rep(step_index=True)), ("POST", rp, rep(state=[True] * 10))],
        "non-finite and absurd numbers": [
            ("POST", "/v1/missions", m(b))
            for b in (
                _mission(start=[0, 0, 0]).replace(b"[0, 0, 0]", b"[NaN, 0, 0]"),
                _mission(start=[0, 0, 0]).replace(b"[0, 0, 0]", b"[Infinity, 0, 0]"),
                _mission(start=[0.0, 0.0, 1e300]),
                _mission(goal=[1e308, 0.0]),
                _mission(goal=[7, 1]).replace(b"[7, 1]", b"[1" + b"0" * 400 + b", 1]"),
                _mission(environment={"wind_speed": 1e308}),
            )
        ],
        "schema violations": [
            ("POST", "/v1/missions", m(_mission(**p)))
            for p in (
                {"platform": "rov"},
                {"start": [0.0]},
                {"goal": "north"},
                {"boxes": {"a": 1}},
                {"boxes": [{"center": [1, 1], "half": [-1, 1]}]},
                {"vehicle_id": "x" * 500},
                {"planner": None},
                {"options": {"budget": {"cd_rounds": 10**9}}},
                {"extra": 1},
                {"boxes": [{"center": [9, 9], "half": [1, 1]}] * 1000},
                {"name": "n" * 100_000},
            )
        ],
        "geometry the planner refuses": [
            ("POST", "/v1/missions", m(_mission(**p)))
            for p in (
                {"boxes": [{"center": [0.5, 0.0], "half": [1.0, 1.0]}]},  # start inside
                {"goal": [3.0, -1.5]},  # goal inside
                {"environment": {"current_ned": [5.0, 0.0]}},
                {"goal": [600.0, 0.0]},
            )
        ],
        "implausible telemetry": [
            ("POST", rp, rep(**p))
            for p in (
                {"state": [1.0, 0.1, 0.1, 1e4, 0, 0, 20, 20, 0.99, 0]},
                {"state": STATE[:5]},
                {"state": [1.0, 0.1, 0.1, 0.5, 0, 0, 900, 20, 0.99, 0]},
                {"timestamp": "1970-01-01T00:00:00Z"},
                {"timestamp": "2999-01-01T00:00:00Z"},
                {"step_index": 99},
                {"seq": -1},
                {"wave_hs": 1e9},
            )
        ],
        "bad maps": [
            (
                "POST",
                "/v1/maps",
                m(
                    json.dumps(
                        {"image_base64": img, "georef": {"top_left_ned": [0, 0], "m_per_px": 0.1}}
                    ).encode()
                ),
            )
            for img in (
                base64.b64encode(_bomb_png()).decode(),
                "!!!not base64!!!" * 4,
                base64.b64encode(b"GIF89a" + b"\0" * 64).decode(),
            )
        ],
        "bad paths and queries": [
            ("GET", p, {})
            for p in (
                "/v1/plans/" + "a" * 5000,
                "/v1/plans/%00",
                "/v1/plans/../../etc/passwd",
                "/v1/plans?limit=-1",
                "/v1/plans?limit=abc",
                "/v1/plans?cursor=" + "z" * 500,
                "/v1/plans?status=everything",
                "/v1/maps/" + "b" * 100,
                "/v1/nothing-here",
            )
        ],
        "oversized bodies": [
            ("POST", "/v1/missions", m(b"{" + b" " * 300_000 + b"}")),
            ("POST", "/v1/maps", m(b"[" + b"0," * 6_000_000 + b"0]")),
        ],
    }


def run_bad_input(svc: Service, vessel_key: str, plan_id: str) -> dict:
    """Send every class; ``{class: {"requests", "codes", "5xx", "dropped"}}``."""
    out = {}
    vh = {"Authorization": f"Bearer {vessel_key}"}
    with httpx.Client(base_url=svc.url, timeout=30, headers=svc.http.headers) as c:
        for name, reqs in bad_input_classes(plan_id).items():
            codes: Counter = Counter()
            dropped = 0
            for method, path, kw in reqs:
                kw = dict(kw)
                headers = {**kw.pop("headers", {}), **(vh if kw.pop("vessel", False) else {})}
                try:
                    codes[c.request(method, path, headers=headers, **kw).status_code] += 1
                except httpx.HTTPError:
                    dropped += 1
            out[name] = {
                "requests": len(reqs),
                "codes": dict(sorted(codes.items())),
                "5xx": sum(n for k, n in codes.items() if k >= 500),
                "dropped": dropped,
            }
    return out


def chunked_flood(port: int, key: str | None, server_pid: int, megabytes: int = 60) -> dict:
    """POST a chunked body of ``megabytes`` to the server on ``port`` (with ``key``, or none)
    while timing its /healthz; what it read before answering, its answer, and the RSS growth
    of process ``server_pid``."""
    import psutil

    proc = psutil.Process(server_pid)
    rss0 = proc.memory_info().rss
    sent, answer = [0], [b""]

    def flood() -> None:
        chunk = b"[" + b"1," * 32_767 + b"1"
        auth = f"Authorization: Bearer {key}\r\n" if key else ""
        with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
            s.sendall(
                f"POST /v1/missions HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n"
                f"Content-Type: application/json\r\n{auth}\r\n".encode()
            )
            try:
                while sent[0] < megabytes * 1024 * 1024:
                    s.sendall(f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n")
                    sent[0] += len(chunk)
                answer[0] = s.recv(4096)
            except OSError:
                answer[0] = answer[0] or _recv_quietly(s)

    t = threading.Thread(target=flood)
    t.start()
    worst, probes = 0.0, 0
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as c:
        while t.is_alive() or probes < 20:  # through the flood, and a while after it
            t0 = time.perf_counter()
            c.get("/healthz")
            worst, probes = max(worst, time.perf_counter() - t0), probes + 1
            time.sleep(0.02)
    t.join()
    return {
        "body_mb": megabytes,
        "with_key": key is not None,
        "sent_mb": round(sent[0] / 2**20, 1),
        "answer": answer[0].split(b"\r\n", 1)[0].decode(errors="replace"),
        "connection_close": b"connection: close" in answer[0].lower(),
        "healthz_worst_ms": round(worst * 1000, 1),
        "rss_growth_mb": round((proc.memory_info().rss - rss0) / 2**20, 1),
    }


def auth_cases(plan_id: str) -> list[tuple[str, str, str, int]]:
    """``(principal, method, path, expected status)``; ``plan_id`` is vehicle bb1's plan."""
    plan, rp = f"/v1/plans/{plan_id}", f"/v1/plans/{plan_id}/replan"
    ops = [
        ("GET", "/v1/plans"),
        ("GET", plan),
        ("POST", "/v1/missions"),
        ("POST", plan + "/cancel"),
        ("POST", rp),
        ("GET", "/v1/keys"),
        ("POST", "/v1/maps"),
        ("GET", "/v1/platforms"),
    ]
    expect = {  # principal -> the code of each op above (bodies are {}: a 422 passed auth)
        "none": [401] * 8,
        "unknown key": [401] * 8,
        "revoked key": [401] * 8,
        "expired key": [401] * 8,
        "viewer": [200, 200, 403, 403, 403, 403, 403, 200],
        "vessel bb1": [200, 200, 403, 403, 422, 403, 403, 200],
        "vessel bb2": [200, 404, 403, 403, 422, 403, 403, 200],  # {} fails before the lookup
        "operator": [200, 200, 422, 409, 403, 200, 422, 200],
    }
    return [
        (who, m, p, code)
        for who, codes in expect.items()
        for (m, p), code in zip(ops, codes, strict=True)
    ]


def run_auth(svc: Service, keys: dict[str, str | None], plan_id: str) -> dict:
    """Every case of :func:`auth_cases`; ``keys``: principal -> key (None: no header)."""
    ok, wrong = 0, []
    with httpx.Client(base_url=svc.url, timeout=30) as c:
        for who, method, path, want in auth_cases(plan_id):
            key = keys[who]
            h = {"Authorization": f"Bearer {key}", **JSON} if key else dict(JSON)
            got = c.request(method, path, headers=h, content=b"{}" if method == "POST" else None)
            if got.status_code == want:
                ok += 1
            else:
                wrong.append(
                    {
                        "who": who,
                        "request": f"{method} {path}",
                        "want": want,
                        "got": got.status_code,
                    }
                )
    return {"cases": ok + len(wrong), "as_expected": ok, "unexpected": wrong}


def _recv_quietly(s: socket.socket) -> bytes:
    try:
        return s.recv(4096)
    except OSError:
        return b""
