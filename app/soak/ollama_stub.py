"""A local HTTP server that speaks Ollama's ``/api/chat`` (non-streaming): the LLM of tests and of
``wmplan soak``'s fault runs.

Scripted per use: ``answers`` is a list of behaviours consumed in order -- a string (returned
as ``message.content``), ``("status", code, error)`` for an HTTP error, or ``("sleep", s)`` to
stall past the client's timeout. Requests are recorded.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class OllamaStub:
    def __init__(self) -> None:
        self.answers: list = []
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802
                outer.requests.append({"path": self.path, "body": None})
                if self.path == "/api/version":
                    return self._json(200, {"version": "0.13.5"})
                if self.path == "/api/tags":
                    return self._json(
                        200, {"models": [{"name": "gemma4:26b", "model": "gemma4:26b"}]}
                    )
                return self._json(404, {"error": "404 page not found"})

            def do_POST(self) -> None:  # noqa: N802
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append({"path": self.path, "body": body})
                if self.path != "/api/chat":
                    return self._json(404, {"error": "404 page not found"})
                beh = outer.answers.pop(0) if outer.answers else ""
                if isinstance(beh, tuple) and beh[0] == "status":
                    return self._json(beh[1], {"error": beh[2]})
                if isinstance(beh, tuple) and beh[0] == "sleep":
                    time.sleep(beh[1])
                    beh = ""
                self._json(
                    200,
                    {
                        "model": body["model"],
                        "created_at": "2026-12-13T12:00:00.000000Z",
                        "message": {"role": "assistant", "content": beh},
                        "done": True,
                        "done_reason": "stop",
                        "total_duration": 1_200_000_000,
                        "load_duration": 10_000_000,
                        "prompt_eval_count": 420,
                        "prompt_eval_duration": 300_000_000,
                        "eval_count": 64,
                        "eval_duration": 850_000_000,
                    },
                )

            def _json(self, code: int, doc: dict) -> None:
                data = json.dumps(doc).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json; charset=utf-8")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                with contextlib.suppress(BrokenPipeError):  # client gave up (timeout test)
                    self.wfile.write(data)

            def log_message(self, *args) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}"
        self._t = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    @property
    def chat_calls(self) -> int:
        return sum(1 for r in self.requests if r["path"] == "/api/chat")

    def __enter__(self) -> OllamaStub:
        self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop answering (an LLM that went down); closing twice is harmless."""
        self.httpd.shutdown()
        self.httpd.server_close()
