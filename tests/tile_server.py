"""A tile server on loopback for the tests: a PNG of one colour per tile (``tile_colour``) for
every ``.../{z}/{y}/{x}.png`` (Kartverket's WMTS order; Leaflet takes any template), 404 for
the tiles in ``missing``. Each request's path and User-Agent are recorded."""

from __future__ import annotations

import io
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from PIL import Image

from services.mapping.kartverket import TILE_PX


def tile_colour(x: int, y: int) -> tuple[int, int, int]:
    return (x % 7 * 30, y % 7 * 30, 200)


class TileServer:
    def __init__(self, base_path: str = "", missing: set[tuple[int, int]] = frozenset()) -> None:
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802
                outer.requests.append({"path": self.path, "ua": self.headers["User-Agent"]})
                *_, z, y, xpng = self.path.split("/")
                x, y = int(xpng.removesuffix(".png")), int(y)
                if (x, y) in missing:
                    self.send_response(404)
                    self.end_headers()
                    return
                buf = io.BytesIO()
                Image.new("RGB", (TILE_PX, TILE_PX), tile_colour(x, y)).save(buf, "PNG")
                data = buf.getvalue()
                self.send_response(200)
                self.send_header("Content-Type", "image/png")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}{base_path}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
