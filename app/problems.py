"""RFC 9457 problem details: every error the API returns is ``application/problem+json``."""

from __future__ import annotations

import json
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import DataError
from starlette.exceptions import HTTPException as StarletteHTTPException

PROBLEM = "application/problem+json"
_MEMBER = re.compile(r'"((?:[^"\\]|\\.){1,64})"\s*:')


class ProblemDoc(BaseModel):
    type: str = "about:blank"
    title: str
    status: int
    detail: str = ""
    instance: str | None = None
    errors: list[dict] | None = None


class Problem(Exception):  # noqa: N818
    """Raise to answer with a problem document (``extra`` become members of it)."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str = "",
        headers: dict[str, str] | None = None,
        **extra,
    ) -> None:
        super().__init__(detail or title)
        self.status, self.title, self.detail, self.extra = status, title, detail, extra
        self.headers = headers


class AsciiJSONResponse(JSONResponse):
    """JSON with every non-ASCII character escaped: any Python string renders, a lone
    surrogate echoed from a request (``"\\udfff"``) included, so an error about bad input can
    never become a 500 itself."""

    def render(self, content) -> bytes:
        return json.dumps(
            content, ensure_ascii=True, allow_nan=False, separators=(",", ":")
        ).encode("ascii")


def problem_response(
    status: int,
    title: str,
    detail: str = "",
    instance: str | None = None,
    headers: dict | None = None,
    **extra,
) -> JSONResponse:
    body = {"type": "about:blank", "title": title, "status": status, "detail": detail}
    if instance:
        body["instance"] = instance
    body.update(extra)
    return AsciiJSONResponse(body, status_code=status, media_type=PROBLEM, headers=headers)


def _json_error(e: dict, doc: object) -> dict:
    """A JSON syntax error as a field error: the position, and the last member name before it
    (the field being written when the text went wrong)."""
    loc = e.get("loc", ())
    pos = loc[1] if len(loc) > 1 and isinstance(loc[1], int) else 0
    text = doc[:pos] if isinstance(doc, str) else ""
    names = _MEMBER.findall(text)
    why = (e.get("ctx") or {}).get("error", "invalid JSON")
    return {
        "field": names[-1] if names else "body",
        "message": f"invalid JSON at char {pos} (line {text.count(chr(10)) + 1}): {why}",
    }


def _field(loc: tuple | list) -> str:
    return ".".join(str(p) for p in loc if p not in ("body",)) or "body"


def install(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem):
        return problem_response(
            exc.status,
            exc.title,
            exc.detail,
            str(request.url.path),
            headers=exc.headers,
            **exc.extra,
        )

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        errors = []
        for e in exc.errors():
            if e.get("type") == "json_invalid":
                errors.append(_json_error(e, exc.body))
                continue
            msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
            errors.append({"field": _field(e.get("loc", ())), "message": msg})
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors[:5])
        return problem_response(
            422, "Invalid request", detail, str(request.url.path), errors=errors
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        titles = {404: "Not Found", 405: "Method Not Allowed", 401: "Unauthorized"}
        return problem_response(
            exc.status_code,
            titles.get(exc.status_code, "Error"),
            str(exc.detail or ""),
            str(request.url.path),
            headers=getattr(exc, "headers", None),
        )

    @app.exception_handler(DataError)
    async def _unstorable(request: Request, exc: DataError):  # e.g. NUL in a text field
        first = str(exc.orig).splitlines()[0] if exc.orig else "invalid value"
        return problem_response(
            422, "Invalid request", f"a value cannot be stored: {first}", str(request.url.path)
        )

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception):  # a bug, never client input
        import logging

        logging.getLogger("wmplan.api").exception("unhandled error on %s", request.url.path)
        # Connection: close, so the client is told the connection ends with this answer.
        return problem_response(
            500,
            "Internal Server Error",
            f"{type(exc).__name__}; see the server log",
            str(request.url.path),
            headers={"Connection": "close"},
        )


ERRORS = {
    code: {"model": ProblemDoc, "content": {PROBLEM: {}}, "description": desc}
    for code, desc in (
        (401, "missing or unknown API key"),
        (403, "the key's role does not allow this"),
        (404, "no such resource"),
        (409, "conflict with the current state"),
        (413, "the body is larger than this route accepts"),
        (422, "invalid request; `errors` names each field"),
        (429, "request rate limit reached; see Retry-After"),
    )
}
