"""Ollama chat with JSON-schema structured output, a timeout and typed errors.

Uses the official ``ollama`` client (``POST /api/chat``, ``stream=False``, the schema in
``format``, which Ollama enforces with a grammar). Connection refused, timeout and HTTP errors
such as 404 model-not-found become :class:`LLMUnavailable` with a reason.
"""

from __future__ import annotations

import hashlib
import threading
import time

import httpx
import ollama

from services.llm.base import TEMPERATURE, LLMReply, LLMUnavailable, prompt_hash

DEFAULT_MODEL = "gemma4:26b"
DEFAULT_HOST = "http://127.0.0.1:11434"


class OllamaClient:
    """Args: host (``http://host:port``), model name, timeout in seconds, temperature."""

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        model: str = DEFAULT_MODEL,
        timeout_s: float = 120.0,
        temperature: float = TEMPERATURE,
    ) -> None:
        self.backend = "ollama"
        self.host = host
        self.model = model
        self.timeout_s = timeout_s
        self.temperature = temperature
        self._client = ollama.Client(host=host, timeout=timeout_s)
        self.calls = 0  # requests sent (tests assert "exactly one per mission")
        self._calls_lock = threading.Lock()  # the VLM classifier calls from worker threads

    def chat_json(
        self, system: str, user: str, schema: dict | None, images: list[bytes] | None = None
    ) -> LLMReply:
        """One chat request; returns the raw assistant content (unparsed; ``schema`` None: free
        text).
        ``images`` (PNG/JPEG bytes) go with the user message (vision models)."""
        messages = [{"role": "system", "content": system}, {"role": "user", "content": user}]
        if images:
            messages[1]["images"] = [ollama.Image(value=b) for b in images]
        t0 = time.perf_counter()
        with self._calls_lock:
            self.calls += 1
        try:
            opts = {"temperature": self.temperature}
            resp = self._client.chat(
                model=self.model, messages=messages, format=schema, options=opts, stream=False
            )
        except ollama.ResponseError as exc:
            hint = (
                " (pull it with `ollama pull " + self.model + "`)" if exc.status_code == 404 else ""
            )
            raise LLMUnavailable(
                f"ollama at {self.host} answered HTTP {exc.status_code}: {exc.error}{hint}"
            ) from exc
        except httpx.TimeoutException as exc:
            raise LLMUnavailable(
                f"ollama at {self.host} timed out after {self.timeout_s} s"
            ) from exc
        except (ConnectionError, httpx.TransportError) as exc:
            raise LLMUnavailable(f"ollama at {self.host} is unreachable: {exc}") from exc
        content = resp.message.content or ""
        hashed = [{k: v for k, v in m.items() if k != "images"} for m in messages]
        if images:  # hash the image bytes, not the client's wrapper objects
            hashed[1]["images"] = [hashlib.sha256(b).hexdigest() for b in images]
        return LLMReply(
            content, self.model, time.perf_counter() - t0, prompt_hash(hashed, schema), "ollama"
        )
