"""A loopback server speaking the OpenAI chat-completions protocol (``POST /v1/chat/completions``,
non-streaming; ``GET /v1/models``), as vLLM, llama.cpp's server and LM Studio do.

Scripted like ``app.soak.ollama_stub``: ``answers`` is consumed in order -- a string (the
assistant's ``content``), ``("status", code, message)`` for an OpenAI-style error body, or
``("sleep", s)`` to stall past the client's timeout. Requests are recorded with their headers.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class OpenAIStub:
    def __init__(self, model: str = "smollm2-135m") -> None:
        self.answers: list = []
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802
                outer.requests.append({"path": self.path, "body": None, "headers": self.headers})
                if self.path == "/v1/models":
                    return self._json(200, {"object": "list", "data": [{"id": model}]})
                return self._error(404, "not found")

            def do_POST(self) -> None:  # noqa: N802
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append({"path": self.path, "body": body, "headers": self.headers})
                if self.path != "/v1/chat/completions":
                    return self._error(404, "not found")
                beh = outer.answers.pop(0) if outer.answers else ""
                if isinstance(beh, tuple) and beh[0] == "status":
                    return self._error(beh[1], beh[2])
                if isinstance(beh, tuple) and beh[0] == "sleep":
                    time.sleep(beh[1])
                    beh = ""
                self._json(
                    200,
                    {
                        "id": "chatcmpl-1",
                        "object": "chat.completion",
                        "created": 1766664000,
                        "model": body["model"],
                        "choices": [
                            {
                                "index": 0,
                                "message": {"role": "assistant", "content": beh},
                                "finish_reason": "stop",
                            }
                        ],
                        "usage": {
                            "prompt_tokens": 420,
                            "completion_tokens": 64,
                            "total_tokens": 484,
                        },
                    },
                )

            def _error(self, code: int, message: str) -> None:
                self._json(code, {"error": {"message": message, "type": "invalid_request_error"}})

            def _json(self, code: int, doc: dict) -> None:
                data = json.dumps(doc).encode()
                self.send_response(code)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                with contextlib.suppress(BrokenPipeError):
                    self.wfile.write(data)

            def log_message(self, *args) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/v1"
        self._t = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> OpenAIStub:
        self._t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
