"""The door every request passes first (a pure ASGI middleware, outside FastAPI's parsing).

In this order, so that no unauthenticated or oversized request costs more than a few
kilobytes and a key lookup:

1. a declared ``Content-Length`` over the route's limit is 413 at once;
2. ``/v1/*`` needs a valid API key *before any body byte is read* (401 with
   ``WWW-Authenticate``); the principal is handed to the route in ``scope["state"]``;
3. per-key and per-client-address request rates (429 with ``Retry-After``);
4. the body is read, counting the bytes actually received whatever the transfer encoding
   (chunked included): over the limit is 413 and the connection is closed unread;
5. a body that is not UTF-8 JSON text (UTF-16/32, a NUL byte, invalid UTF-8) is 400.

Responses that leave part of a body unread carry ``Connection: close``.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Awaitable, Callable

import anyio.to_thread
from starlette.datastructures import Headers

from app.auth import AUTH_CHALLENGE, hash_key, lookup_principal, presented_key
from app.problems import problem_response
from app.rate_limit import TokenBuckets
from app.schemas import MAX_BODY_BYTES, MAX_MAP_BODY_BYTES

Scope = dict
Receive = Callable[[], Awaitable[dict]]
Send = Callable[[dict], Awaitable[None]]
BODY_LIMITS = {"/v1/maps": MAX_MAP_BODY_BYTES}  # everything else: MAX_BODY_BYTES


class RequestGuard:
    def __init__(
        self, app, *, key_rate: float, key_burst: float, addr_rate: float, addr_burst: float
    ) -> None:
        self.app = app
        self.per_key = TokenBuckets(key_rate, key_burst)
        self.per_addr = TokenBuckets(addr_rate, addr_burst)  # requests without a valid key
        # Digests of keys that were valid lately: exempt from the address limit's early stop,
        # so that one client guessing keys cannot lock out the others behind the same address.
        self.recent_valid: OrderedDict[str, None] = OrderedDict()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        path: str = scope["path"]
        headers = Headers(scope=scope)
        limit = BODY_LIMITS.get(path, MAX_BODY_BYTES)
        declared = headers.get("content-length")
        has_body = "transfer-encoding" in headers or (declared not in (None, "0"))
        reply = _Reply(scope, receive, send, path, close=has_body)
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            return await reply.too_large(limit)
        if path.startswith("/v1/") and not await self._admit(scope, headers, reply):
            return
        if has_body:
            body = await _read_body(receive, limit)
            if body is None:
                return await reply.too_large(limit)
            problem = _not_json_text(body)
            if problem:
                return await reply(400, "Bad Request", problem)
            receive = _replay(body, receive)
        await self.app(scope, receive, send)

    async def _admit(self, scope: Scope, headers: Headers, reply: _Reply) -> bool:
        """Authenticate and rate-limit a ``/v1`` request; False when it was answered."""
        addr = (scope.get("client") or ("unknown", 0))[0]
        key = presented_key(headers)
        digest = hash_key(key) if key is not None else ""
        if key is not None and digest not in self.recent_valid and self.per_addr.exhausted(addr):
            await reply.rate_limited(self.per_addr.take(addr))  # stop key guessing early
            return False
        if key is None:
            principal, reason = None, "send an API key: Authorization: Bearer <key>"
        else:
            db = scope["app"].state.rt.db
            principal, reason = await anyio.to_thread.run_sync(lookup_principal, db, key)
        if principal is None:
            wait = self.per_addr.take(addr)
            if wait > 0:
                await reply.rate_limited(wait)
            else:
                await reply(401, "Unauthorized", reason, {"WWW-Authenticate": AUTH_CHALLENGE})
            return False
        self.recent_valid[digest] = None
        self.recent_valid.move_to_end(digest)
        while len(self.recent_valid) > 10_000:
            self.recent_valid.popitem(last=False)
        wait = self.per_key.take(principal.id)
        if wait > 0:
            await reply.rate_limited(wait)
            return False
        scope.setdefault("state", {})["principal"] = principal
        return True


class _Reply:
    """Answers a request from the guard (problem documents, ``Connection: close`` when the
    body is left unread)."""

    def __init__(self, scope: Scope, receive: Receive, send: Send, path: str, close: bool) -> None:
        self.scope, self.receive, self.send, self.path, self.close = (
            scope,
            receive,
            send,
            path,
            close,
        )

    async def __call__(
        self, status: int, title: str, detail: str, headers: dict | None = None
    ) -> None:
        headers = dict(headers or {})
        if self.close:
            headers["Connection"] = "close"
        resp = problem_response(status, title, detail, self.path, headers=headers)
        await resp(self.scope, self.receive, self.send)

    async def too_large(self, limit: int) -> None:
        self.close = True
        await self(413, "Content Too Large", f"request bodies are limited to {limit} bytes here")

    async def rate_limited(self, wait_s: float) -> None:
        secs = max(1, math.ceil(wait_s))
        await self(
            429,
            "Too Many Requests",
            f"request rate limit reached; retry in {secs} s",
            {"Retry-After": str(secs)},
        )


async def _read_body(receive: Receive, limit: int) -> bytes | None:
    """The whole body, or None once more than ``limit`` bytes arrived (the rest unread)."""
    chunks, n = [], 0
    while True:
        msg = await receive()
        if msg["type"] == "http.disconnect":
            return b"".join(chunks)
        chunk = msg.get("body", b"")
        n += len(chunk)
        if n > limit:
            return None
        chunks.append(chunk)
        if not msg.get("more_body", False):
            return b"".join(chunks)


def _not_json_text(body: bytes) -> str | None:
    """Why ``body`` is not UTF-8 JSON text (RFC 8259 section 8.1), or None."""
    if b"\x00" in body:  # JSON never has a raw NUL; UTF-16 and UTF-32 text always does
        return "request bodies must be UTF-8 JSON (this one has NUL bytes: UTF-16 or UTF-32?)"
    try:
        body.decode("utf-8")
    except UnicodeDecodeError as exc:
        return f"request bodies must be UTF-8 JSON: invalid UTF-8 at byte {exc.start}"
    return None


def _replay(body: bytes, receive: Receive) -> Receive:
    sent = False

    async def replay() -> dict:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()  # http.disconnect, when the client goes

    return replay
