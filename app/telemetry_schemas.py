"""Telemetry bodies: a vessel's report after (or during) a step, and the replan's answer."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.schemas import RequestBody, StepOut, finite_list


class ReplanRequest(RequestBody):
    """Telemetry after executing step ``step_index`` (0-based): the measured state vector
    (``state_names`` of ``GET /v1/platforms``), when it was measured, the vessel's sequence
    number, and optionally the significant wave height it observes."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "step_index": 0,
                    "seq": 1,
                    "timestamp": "2026-12-13T12:00:05Z",
                    "state": [2.1, 0.3, 0.05, 0.6, 0.0, 0.01, 20.0, 20.0, 0.99, 0.0],
                    "wave_hs": 0.4,
                }
            ]
        },
    )
    step_index: int = Field(ge=0, le=64)
    seq: int = Field(ge=0, le=2**31 - 1)
    timestamp: datetime
    state: list[float] = Field(min_length=1, max_length=64)
    wave_hs: float | None = Field(None, ge=0.0, le=15.0)

    @field_validator("state")
    @classmethod
    def _finite(cls, v: list[float]) -> list[float]:
        return finite_list(v, "state")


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
    measured_d_goal_m: float = Field(description="the reported position's distance to the goal")
    goal_reached: bool = Field(
        description="the report is within 0.5 m of the goal: the "
        "remaining steps are skipped (durations 0)"
    )
    replayed: bool = False
