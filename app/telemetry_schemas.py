"""Telemetry bodies: a vessel's report after (or during) a step, and the replan's answer."""

from __future__ import annotations

import math
from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.schemas import RequestBody, StepOut, finite_list
from services.domain import MAX_DEPTH_M, MAX_STEP_S

MAX_SPEED_M_S = 10.0  # either vehicle's envelope is below 3 m/s
MAX_RATE_RAD_S = 6.0
PWM_NEUTRAL_US, PWM_SPAN_US = 1500.0, 400.0  # T200 ESC: 1100-1900 us, 1500 stopped


class MeasurementIn(RequestBody):
    """What a vessel measures, in MAVLink's terms (``docs/api.md`` maps each field to its
    message). Position: ``lat``/``lon`` (needs the mission's origin) or ``north_m``/``east_m``;
    velocity over ground: ``velocity_ned_m_s`` or ``speed_m_s`` with ``course_deg``. The rest
    of the model's state is estimated (the answer's ``state_sources`` says which)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    lat: float | None = Field(None, ge=-84.0, le=84.0, description="deg (GLOBAL_POSITION_INT)")
    lon: float | None = Field(None, ge=-180.0, le=180.0, description="deg")
    north_m: float | None = Field(None, ge=-1e4, le=1e4, description="LOCAL_POSITION_NED x")
    east_m: float | None = Field(None, ge=-1e4, le=1e4, description="LOCAL_POSITION_NED y")
    depth_m: float | None = Field(None, ge=-5.0, le=MAX_DEPTH_M, description="AUV, +down")
    heading_deg: float = Field(ge=0.0, lt=360.0, description="true heading (hdg / 100)")
    velocity_ned_m_s: list[float] | None = Field(
        None, min_length=2, max_length=3, description="over ground, north/east/(down)"
    )
    speed_m_s: float | None = Field(None, ge=0.0, le=MAX_SPEED_M_S, description="over ground")
    course_deg: float | None = Field(None, ge=0.0, lt=360.0, description="course over ground")
    yaw_rate_rad_s: float = Field(ge=-MAX_RATE_RAD_S, le=MAX_RATE_RAD_S, description="ATTITUDE")
    roll_rad: float | None = Field(None, ge=-1.5, le=1.5)
    pitch_rad: float | None = Field(None, ge=-1.5, le=1.5)
    roll_rate_rad_s: float | None = Field(None, ge=-MAX_RATE_RAD_S, le=MAX_RATE_RAD_S)
    pitch_rate_rad_s: float | None = Field(None, ge=-MAX_RATE_RAD_S, le=MAX_RATE_RAD_S)
    thruster_fraction: list[float] | None = Field(
        None, min_length=2, max_length=8, description="per thruster, -1..1"
    )
    thruster_pwm_us: list[float] | None = Field(
        None, min_length=2, max_length=8, description="SERVO_OUTPUT_RAW, 1100-1900"
    )
    battery_remaining_pct: float | None = Field(None, ge=0.0, le=100.0)

    @field_validator("velocity_ned_m_s")
    @classmethod
    def _speed(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and math.hypot(*v) > MAX_SPEED_M_S:
            raise ValueError(f"speed {math.hypot(*v):.1f} m/s is above {MAX_SPEED_M_S} m/s")
        return v

    @field_validator("thruster_fraction")
    @classmethod
    def _fraction(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and any(abs(f) > 1.0 for f in v):
            raise ValueError("each thruster fraction must be within [-1, 1]")
        return v

    @field_validator("thruster_pwm_us")
    @classmethod
    def _pwm(cls, v: list[float] | None) -> list[float] | None:
        lo, hi = PWM_NEUTRAL_US - PWM_SPAN_US, PWM_NEUTRAL_US + PWM_SPAN_US
        if v is not None and any(not lo <= p <= hi for p in v):
            raise ValueError(f"each PWM output must be within [{lo:.0f}, {hi:.0f}] us")
        return v

    @model_validator(mode="after")
    def _one_of_each(self) -> MeasurementIn:
        pairs = (
            (("lat", "lon"), ("north_m", "east_m"), "position"),
            (("speed_m_s", "course_deg"), ("velocity_ned_m_s",), "velocity over ground"),
            (("thruster_fraction",), ("thruster_pwm_us",), "thruster output"),
        )
        for a, b, what in pairs:
            given_a = [getattr(self, f) is not None for f in a]
            given_b = [getattr(self, f) is not None for f in b]
            if any(given_a) and any(given_b):
                raise ValueError(f"{what}: give {' and '.join(a)} or {' and '.join(b)}, not both")
            for names, given in ((a, given_a), (b, given_b)):
                if any(given) and not all(given):
                    raise ValueError(f"{what}: {' and '.join(names)} go together")
            if what != "thruster output" and not any(given_a + given_b):
                raise ValueError(f"{what}: give {' and '.join(a)}, or {' and '.join(b)}")
        return self

    def velocity_ned(self) -> tuple[float, float, float]:
        if self.velocity_ned_m_s is not None:
            v = self.velocity_ned_m_s
            return (v[0], v[1], v[2] if len(v) > 2 else 0.0)
        c = math.radians(self.course_deg)
        return (self.speed_m_s * math.cos(c), self.speed_m_s * math.sin(c), 0.0)

    def thrust_fraction(self) -> tuple[float, ...] | None:
        if self.thruster_pwm_us is not None:
            return tuple((p - PWM_NEUTRAL_US) / PWM_SPAN_US for p in self.thruster_pwm_us)
        return None if self.thruster_fraction is None else tuple(self.thruster_fraction)


class ReplanRequest(RequestBody):
    """Telemetry from step ``step_index`` (0-based): after it, or ``elapsed_s`` into it (the
    rest of that step is re-timed too). Either a ``measurement`` (what a vessel reads) or the
    model's full ``state`` (``state_names`` of ``GET /v1/platforms``; simulators), when it was
    measured, the vessel's sequence number, and optionally the significant wave height it
    observes."""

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
    elapsed_s: float | None = Field(
        None, ge=0.0, le=MAX_STEP_S, description="time into step step_index; none: it is over"
    )
    seq: int = Field(ge=0, le=2**31 - 1)
    timestamp: datetime
    state: list[float] | None = Field(None, min_length=1, max_length=64)
    measurement: MeasurementIn | None = None
    wave_hs: float | None = Field(None, ge=0.0, le=15.0)

    @model_validator(mode="after")
    def _one_form(self) -> ReplanRequest:
        if (self.state is None) == (self.measurement is None):
            raise ValueError("give either measurement (what the vessel measures) or state")
        return self

    @field_validator("state")
    @classmethod
    def _finite(cls, v: list[float] | None) -> list[float] | None:
        return v if v is None else finite_list(v, "state")


class AdaptationOut(BaseModel):
    current_offset_ned_m_s: list[float] = Field(
        description="the current met minus the mission's (north, east), m/s, fitted from the "
        "reports' position innovations"
    )
    planned_with: bool = Field(
        description="whether the offset is told from zero (chi-square 99 %) and so planned with"
    )
    current_ned_m_s: list[float] = Field(
        description="the current the rest is planned in, m/s: the mission's plus the offset "
        "when planned_with, else the mission's"
    )
    std_m_s: list[float] = Field(
        description="one-sigma of each offset component, m/s (the prior: 0.1), under the "
        "service's noise model of a report"
    )
    intervals: int = Field(description="reports fitted so far")
    innovation_m: list[float] | None = Field(
        None, description="this report's position minus the model's prediction (north, east), m"
    )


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
    elapsed_s: float | None = None
    state: list[float] | None = Field(
        None, description="the state replanned from (state_names order)"
    )
    state_sources: dict[str, str] = Field(
        default_factory=dict,
        description="per state name: measured, estimated, or reported (a full state was sent)",
    )
    adaptation: AdaptationOut | None = Field(
        None, description="how the vessel differs from the model, as the rest is planned with it"
    )
    replayed: bool = False
