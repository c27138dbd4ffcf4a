"""What every LLM backend answers with, how it fails, and the interface the planner calls.

A backend sends one chat (a system and a user message) whose answer must follow a JSON schema,
and returns the raw assistant text; parsing and validating it is the caller's job. Every
failure to get an answer -- unreachable, timed out, model missing, still loading -- is
:class:`LLMUnavailable` with a reason, so callers can fall back *and say so*.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Protocol

TEMPERATURE = 0.3  # the paper's setting


class LLMUnavailable(RuntimeError):  # noqa: N818 (the service-level name in DESIGN.md)
    """The LLM could not be asked (the reason is in the message)."""


@dataclass(frozen=True)
class LLMReply:
    content: str
    model: str
    latency_s: float
    prompt_hash: str  # sha256 of the exact messages + schema sent
    backend: str = "ollama"  # ollama | openai | local


def prompt_hash(messages: list[dict], schema: dict | None) -> str:
    blob = json.dumps({"messages": messages, "format": schema}, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()


class ChatLLM(Protocol):
    """One backend: ``backend`` (its kind), ``model`` (what answers), ``calls`` (requests sent;
    tests assert one per mission)."""

    backend: str
    model: str
    calls: int

    def chat_json(
        self, system: str, user: str, schema: dict | None, images: list[bytes] | None = None
    ) -> LLMReply:
        """The raw answer to one chat; with ``schema``, the backend asks for (or forces) JSON
        that follows it, None: free text."""
        ...
