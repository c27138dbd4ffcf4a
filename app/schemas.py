"""HTTP request and response bodies (the OpenAPI schema is generated from these)."""

from __future__ import annotations

import hashlib
import math
from datetime import datetime
from typing import Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from services.domain import MAX_OBSTACLES, Box, Environment, Mission, Platform

MAX_BODY_BYTES = 256 * 1024  # a mission with MAX_OBSTACLES boxes is ~10 KiB
PlannerName = Literal["grad_mpc", "gradient", "uniform", "no_wm"]
VEHICLE_ID = r"^[A-Za-z0-9._-]{1,64}$"


def body_hash(body: BaseModel) -> str:
    """SHA-256 of a validated request body (idempotency keys, telemetry replays)."""
    return hashlib.sha256(body.model_dump_json().encode()).hexdigest()


class Budget(BaseModel):
    """Optimizer caps: fewer rounds give a faster, rougher plan."""

    model_config = ConfigDict(extra="forbid")
    cd_rounds: int = Field(40, ge=0, le=40, description="phase-2 coordinate-descent rounds")
    adam_iters: int = Field(15, ge=0, le=15, description="phase-3 Adam iterations")


class Options(BaseModel):
    model_config = ConfigDict(extra="forbid")
    use_llm: bool = Field(True, description="ask the LLM for a skeleton (once)")
    budget: Budget | None = None


EXAMPLE_MISSION = {
    "platform": "asv", "vehicle_id": "blueboat-01", "name": "survey-leg-3",
    "start": [0.0, 0.0, 0.0], "goal": [12.0, 2.0],
    "boxes": [{"center": [6.0, 0.5], "half": [1.2, 1.2], "label": "tower T07"}],
    "environment": {"current_ned": [0.1, 0.05], "wind_speed": 4.0, "wind_from_deg": 270.0,
                    "wave_hs": 0.4, "wave_tp": 4.0},
    "planner": "gradient", "options": {"use_llm": True},
}  # fmt: skip


class MissionRequest(BaseModel):
    """A mission for one vehicle. Geometry as in :class:`services.domain.Mission`: ``start`` is
    the pose (AUV ``[x, y, z, phi, theta, psi]`` or ``[x, y, z, psi]``, ASV ``[x, y, psi]``),
    ``goal`` the position (AUV 3 values NED, ASV 2), ``boxes`` the inflated obstacles."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [EXAMPLE_MISSION]})
    platform: Platform
    vehicle_id: str = Field(pattern=VEHICLE_ID)
    name: str = Field("mission", max_length=120)
    start: list[float] = Field(min_length=3, max_length=6)
    goal: list[float] = Field(min_length=2, max_length=3)
    boxes: list[Box] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    environment: Environment = Field(default_factory=Environment)
    planner: PlannerName = "gradient"
    options: Options = Field(default_factory=Options)
    _mission: Mission = PrivateAttr()

    @model_validator(mode="after")
    def _as_mission(self) -> MissionRequest:
        self._mission = self._build()  # raises with the domain's message
        return self

    def mission(self) -> Mission:
        """The validated domain mission (built once, at validation)."""
        return self._mission

    def _build(self) -> Mission:
        try:
            return Mission(name=self.name, platform=self.platform, start=list(self.start),
                           goal=list(self.goal), boxes=self.boxes,
                           environment=self.environment)  # fmt: skip
        except ValidationError as exc:
            raise ValueError("; ".join(e["msg"].removeprefix("Value error, ")
                                       for e in exc.errors())) from None  # fmt: skip


class StepOut(BaseModel):
    macro: str
    duration: float


class Progress(BaseModel):
    phase: str | None = None
    best_J: float | None = None
    attempt: int | None = None
    note: str | None = None


class PlanOut(BaseModel):
    id: str
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    platform: str
    vehicle_id: str
    planner: str
    name: str
    progress: Progress
    steps: list[StepOut] | None = Field(None, description="current plan (after replans)")
    predicted: dict | None = Field(None, description="J, goal distance, path, collision field")
    predicted_path: list[list[float]] | None = Field(None, description="1 Hz positions, m")
    candidates: list[dict] | None = None
    phases: list[dict] | None = None
    llm: dict | None = None
    error: str | None = None
    attempts: int
    version: int
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    plan_time_s: float | None = None
    links: dict[str, str]


class PlanPage(BaseModel):
    items: list[PlanOut]
    next_cursor: str | None = None


def _finite_list(v: list[float], name: str) -> list[float]:
    for i, x in enumerate(v):
        if not math.isfinite(x):
            raise ValueError(f"{name}[{i}] must be finite")
    return v


class ReplanRequest(BaseModel):
    """Telemetry after executing step ``step_index`` (0-based): the measured state vector
    (``state_names`` of ``GET /v1/platforms``), when it was measured, the vessel's sequence
    number, and optionally the significant wave height it observes."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{
        "step_index": 0, "seq": 1, "timestamp": "2026-12-13T12:00:05Z",
        "state": [2.1, 0.3, 0.05, 0.6, 0.0, 0.01, 20.0, 20.0, 0.99], "wave_hs": 0.4}]})  # fmt: skip
    step_index: int = Field(ge=0, le=64)
    seq: int = Field(ge=0, le=2**31 - 1)
    timestamp: datetime
    state: list[float] = Field(min_length=1, max_length=64)
    wave_hs: float | None = Field(None, ge=0.0, le=15.0)

    @field_validator("state")
    @classmethod
    def _finite(cls, v: list[float]) -> list[float]:
        return _finite_list(v, "state")


class ReplanOut(BaseModel):
    plan_id: str
    seq: int
    step_index: int
    accepted: bool
    reason: str
    threshold: float = Field(description="collapse threshold, fraction of the warm start")
    warm_total_s: float
    new_total_s: float
    remaining_steps: list[StepOut]
    proposed_durations: list[float]
    predicted_d_goal_m: float | None
    replayed: bool = False
