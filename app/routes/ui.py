"""The ops dashboard: ``/ui/`` serves the page's static files (no build step) with the security
headers a page holding an API key needs; ``/`` redirects to it."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import urlsplit

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response

from app.problems import Problem

router = APIRouter(include_in_schema=False)
UI_DIR = (Path(__file__).parent.parent / "ui").resolve()


def tile_source(url: str | None) -> str | None:
    """The CSP source of a tile URL template (``https://{s}.tile.example.org/{z}/{x}/{y}.png``
    -> ``https://*.tile.example.org``); None when unset or not http(s)."""
    if not url:
        return None
    parts = urlsplit(url.replace("{s}", "x-sub"))
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return None
    host = parts.netloc.replace("x-sub", "*")
    return f"{parts.scheme}://{host}"


def security_headers(request: Request) -> dict[str, str]:
    """No inline script or style, nothing fetched from elsewhere but the configured tiles, not
    framed (the page holds a key), no referrer."""
    tiles = tile_source(request.app.state.rt.settings.ui_tile_url)
    img = "'self' data: blob:" + (f" {tiles}" if tiles else "")
    csp = (
        "default-src 'self'; script-src 'self'; style-src 'self'; "
        f"img-src {img}; connect-src 'self'; font-src 'self'; object-src 'none'; "
        "base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
    )
    return {
        "Content-Security-Policy": csp,
        "X-Content-Type-Options": "nosniff",
        "X-Frame-Options": "DENY",
        "Referrer-Policy": "no-referrer",
        "Cache-Control": "no-cache",
    }


@router.get("/")
def root() -> Response:
    return RedirectResponse("/ui/", status_code=307)


@router.get("/ui")
def ui_root() -> Response:
    return RedirectResponse("/ui/", status_code=307)


@router.get("/ui/config.json")
def ui_config(request: Request) -> Response:
    """What the page may not hard-code: the basemap's tile URL (WGS84 missions only)."""
    st = request.app.state.rt.settings
    doc = {"tile_url": st.ui_tile_url, "tile_attribution": st.ui_tile_attribution}
    return JSONResponse(doc, headers=security_headers(request))


@router.get("/ui/{path:path}")
def ui_file(request: Request, path: str) -> Response:
    f = (UI_DIR / (path or "index.html")).resolve()
    if not f.is_relative_to(UI_DIR) or not f.is_file():
        raise Problem(404, "Not Found", f"no page file {path!r}")
    return FileResponse(f, headers=security_headers(request))
