"""Service settings from the environment (prefix ``WMPLAN_``); an unset URL means the embedded
default (PostgreSQL under ``data_dir``, no graph, no LLM until Ollama answers)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from services.llm.client import DEFAULT_HOST, DEFAULT_MODEL


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="WMPLAN_", extra="ignore")

    database_url: str | None = Field(None, description="PostgreSQL URL; unset: embedded")
    data_dir: Path = Field(Path("var"), description="embedded database and files")
    neo4j_uri: str | None = Field(None, description="Bolt URI of the knowledge graph")
    ollama_host: str = DEFAULT_HOST
    llm_model: str = DEFAULT_MODEL
    llm_timeout_s: float = Field(120.0, gt=0)
    compile: bool = Field(
        True,
        description="torch.compile rollouts: ~4x faster passes after a "
        "one-off 10-40 s compile per platform, done at process start",
    )
    worker_concurrency: int = Field(1, ge=1, le=16)
    heartbeat_s: float = Field(10.0, gt=0, description="worker heartbeat interval")
    stalled_after_s: float = Field(30.0, gt=0, description="a job is retried after this silence")

    @classmethod
    def from_env(cls) -> Settings:
        return cls()
