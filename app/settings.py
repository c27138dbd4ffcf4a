"""Service settings from the environment (prefix ``WMPLAN_``); unset means embedded default."""

from __future__ import annotations

import os
from dataclasses import dataclass

from services.llm.client import DEFAULT_HOST, DEFAULT_MODEL


@dataclass(frozen=True)
class Settings:
    ollama_host: str = DEFAULT_HOST
    llm_model: str = DEFAULT_MODEL
    llm_timeout_s: float = 120.0

    @classmethod
    def from_env(cls) -> Settings:
        env = os.environ
        return cls(
            ollama_host=env.get("WMPLAN_OLLAMA_HOST", DEFAULT_HOST),
            llm_model=env.get("WMPLAN_LLM_MODEL", DEFAULT_MODEL),
            llm_timeout_s=float(env.get("WMPLAN_LLM_TIMEOUT_S", "120")),
        )
