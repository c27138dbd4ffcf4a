"""An OpenAI-compatible chat endpoint (vLLM, llama.cpp's server, LM Studio, ...).

Uses the official ``openai`` client (``POST {base_url}/chat/completions``) with
``response_format={"type": "json_schema", ...}``, which such servers enforce with a grammar;
an answer is still validated by the caller, since not every server honours the field. Images
go as ``image_url`` parts with ``data:`` URLs. Connection errors, timeouts, HTTP errors and an
empty answer become :class:`LLMUnavailable` with a reason. The client does not retry: the
plan's deadline is the retry policy (one call per mission).
"""

from __future__ import annotations

import base64
import hashlib
import threading
import time

import openai

from services.llm.base import TEMPERATURE, LLMReply, LLMUnavailable, prompt_hash


def _image_part(data: bytes) -> dict:
    kind = "png" if data.startswith(b"\x89PNG") else "jpeg"
    url = f"data:image/{kind};base64,{base64.b64encode(data).decode()}"
    return {"type": "image_url", "image_url": {"url": url}}


class OpenAIClient:
    """Args: ``base_url`` (``http://host:port/v1``), ``model`` name on that server,
    ``api_key`` (servers on loopback usually ignore it), timeout in seconds, temperature."""

    def __init__(
        self,
        base_url: str,
        model: str,
        api_key: str | None = None,
        timeout_s: float = 120.0,
        temperature: float = TEMPERATURE,
    ) -> None:
        self.backend = "openai"
        self.base_url, self.model = base_url, model
        self.timeout_s, self.temperature = timeout_s, temperature
        self._client = openai.OpenAI(
            base_url=base_url, api_key=api_key or "unused", timeout=timeout_s, max_retries=0
        )
        self.calls = 0
        self._calls_lock = threading.Lock()

    def chat_json(
        self, system: str, user: str, schema: dict | None, images: list[bytes] | None = None
    ) -> LLMReply:
        """One chat completion; returns the raw assistant content (unparsed). ``schema`` None:
        no ``response_format`` (free text)."""
        content: str | list[dict] = user
        if images:
            content = [{"type": "text", "text": user}, *map(_image_part, images)]
        messages = [{"role": "system", "content": system}, {"role": "user", "content": content}]
        fmt = {}
        if schema is not None:
            fmt["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": "answer", "schema": schema},
            }
        t0 = time.perf_counter()
        with self._calls_lock:
            self.calls += 1
        where = f"the OpenAI-compatible server at {self.base_url}"
        try:
            resp = self._client.chat.completions.create(
                model=self.model,
                messages=messages,
                temperature=self.temperature,
                **fmt,
            )
        except openai.APITimeoutError as exc:
            raise LLMUnavailable(f"{where} timed out after {self.timeout_s:g} s") from exc
        except openai.APIConnectionError as exc:
            raise LLMUnavailable(f"{where} is unreachable: {exc}") from exc
        except openai.APIStatusError as exc:
            raise LLMUnavailable(
                f"{where} answered HTTP {exc.status_code}: {str(exc.message)[:200]}"
            ) from exc
        except openai.OpenAIError as exc:  # a body that is not a chat completion
            raise LLMUnavailable(f"{where} gave no usable answer: {exc}") from exc
        choice = resp.choices[0] if resp.choices else None
        text = choice.message.content if choice is not None else None
        if not text:
            raise LLMUnavailable(f"{where} answered with no content")
        hashed = [dict(m) for m in messages]
        if images:  # hash the image bytes, not their base64 text
            hashed[1]["content"] = [user, *(hashlib.sha256(b).hexdigest() for b in images)]
        return LLMReply(
            text,
            resp.model or self.model,
            time.perf_counter() - t0,
            prompt_hash(hashed, schema),
            "openai",
        )
