"""Service settings from the environment (prefix ``WMPLAN_``); an unset URL means the embedded
default (PostgreSQL and the ArcadeDB graph under ``data_dir``; no LLM until Ollama answers)."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from services.llm.client import DEFAULT_HOST, DEFAULT_MODEL


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="WMPLAN_", extra="ignore")

    database_url: str | None = Field(None, description="PostgreSQL URL; unset: embedded")
    data_dir: Path = Field(Path("var"), description="embedded database and files")
    neo4j_uri: str | None = Field(
        None,
        description="Bolt URI of the knowledge graph; unset: "
        "embedded ArcadeDB (speaks Bolt) under data_dir",
    )
    neo4j_user: str = "neo4j"
    neo4j_password: str = ""
    neo4j_database: str | None = Field(None, description="unset: the server's default")
    graph_timeout_s: float = Field(10.0, gt=0, description="graph connect/retry bound")
    vlm_concurrency: int = Field(4, ge=1, le=32, description="VLM cell requests in flight")
    vlm_timeout_s: float = Field(60.0, gt=0, description="per-cell VLM timeout")
    user_agent: str | None = Field(
        None,
        description="identifying User-Agent with a contact "
        "for MET Norway and Kartverket (required to use them)",
    )
    metno_base_url: str = "https://api.met.no/weatherapi"
    copernicus_username: str | None = None
    copernicus_password: str | None = None
    ollama_host: str = DEFAULT_HOST
    llm_model: str = DEFAULT_MODEL
    llm_timeout_s: float = Field(
        120.0,
        gt=0,
        description="per LLM call of the CLI (bench, "
        "plan); the service's plans wait llm_deadline_s",
    )
    llm_deadline_s: float = Field(
        10.0,
        gt=0,
        le=600,
        description="a plan's wait for its LLM skeleton; then it goes on with the geometric ones",
    )
    llm_breaker_failures: int = Field(
        3,
        ge=1,
        description="LLM failures in a row that open the circuit breaker (plans skip the call)",
    )
    llm_breaker_cooldown_s: float = Field(60.0, gt=0, description="how long it stays open")
    compile: bool = Field(
        True,
        description="torch.compile rollouts (one scan per pass) and the plan cost: 3-8x "
        "faster passes after a one-off compile per platform (about a minute cold), "
        "done at process start",
    )
    rate_limit_per_s: float = Field(20.0, gt=0, description="requests per second per API key")
    rate_limit_burst: float = Field(60.0, ge=1, description="requests at once per API key")
    anon_rate_limit_per_s: float = Field(
        5.0, gt=0, description="requests per second per client address without a valid key"
    )
    anon_rate_limit_burst: float = Field(30.0, ge=1)
    ui_tile_url: str | None = Field(
        None,
        description="the dashboard's basemap for missions with a WGS84 origin, a Leaflet "
        "template (https://{s}.tile.openstreetmap.org/{z}/{x}/{y}.png); unset: no basemap",
    )
    ui_tile_attribution: str = Field("", description="the basemap's attribution line")
    worker_concurrency: int = Field(1, ge=1, le=16)
    heartbeat_s: float = Field(5.0, gt=0, description="worker heartbeat interval")
    stalled_after_s: float = Field(
        20.0,
        gt=0,
        description="a running job whose worker was "
        "silent this long is retried (and /readyz counts workers "
        "heard from within it)",
    )

    @classmethod
    def from_env(cls) -> Settings:
        return cls()
