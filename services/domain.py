"""Shared domain types: missions, obstacles, skeletons, plan results.

Missions are validated on construction with messages that name the field, so the CLI
(``wmplan plan --file``) and later the HTTP API report the same errors.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)

from models.dynamics.environment import Environment as DynEnvironment
from models.dynamics.macros import macro_set

Platform = Literal["auv", "asv"]
# Documented limits (the planner's batch cost grows with obstacles; beyond these a request is
# refused rather than silently slow).
MAX_OBSTACLES = 64
MAX_HALF_EXTENT_M = 200.0
WORKSPACE_HALF_M = 500.0  # |x|, |y| bound for start and goal
MAX_DEPTH_M = 300.0
MAX_STEP_S = 120.0
MAX_STEPS = 32  # geometric AUV skeletons reach 26 (corrections + the final depth / sway pair)
MAX_TILT_RAD = 1.5  # |roll|, |pitch| of a start pose: upright-ish (zyx Euler is singular at pi/2)
TWO_PI = 2.0 * math.pi  # |heading| of a start pose: one turn either way, rad
MAX_SUMMARY_CHARS = 600  # terrain summaries stay short (services.mapping.summary)
# Vehicle radius for collision checks: half the larger hull dimension.
VEHICLE_RADIUS_M = {"auv": 0.575 / 2 + 0.08, "asv": 0.6}  # BlueROV2 Heavy 457x575 mm (+ frame)


def _storable(v: str) -> str:
    """Text a client sends must survive UTF-8 storage and JSON answers: no NUL, no lone UTF-16
    surrogate (valid in a JSON ``\\uXXXX`` escape, not encodable as UTF-8)."""
    if "\x00" in v:
        raise ValueError("text must not contain NUL characters")
    for i, ch in enumerate(v):
        if "\ud800" <= ch <= "\udfff":
            raise ValueError(f"text has a lone UTF-16 surrogate U+{ord(ch):04X} at {i}")
    return v


# Free text from clients (names, labels): bounded and storable.
Label = Annotated[str, Field(max_length=120), AfterValidator(_storable)]
LongText = Annotated[str, Field(max_length=2000), AfterValidator(_storable)]


def _finite(name: str, values: list[float]) -> list[float]:
    for i, v in enumerate(values):
        if not math.isfinite(v):
            raise ValueError(f"{name}[{i}] must be a finite number, got {v}")
    return values


class Box(BaseModel):
    """Axis-aligned box: ``center`` and ``half`` extents (m), 2 values (ASV) or 3 (AUV, NED)."""

    model_config = ConfigDict(extra="forbid")
    center: list[float] = Field(min_length=2, max_length=3)
    half: list[float] = Field(min_length=2, max_length=3)
    label: Label = ""

    @model_validator(mode="after")
    def _check(self) -> Box:
        _finite("center", self.center)
        _finite("half", self.half)
        if len(self.center) != len(self.half):
            raise ValueError("center and half must have the same length")
        if any(h <= 0 or h > MAX_HALF_EXTENT_M for h in self.half):
            raise ValueError(f"half extents must be in (0, {MAX_HALF_EXTENT_M}] m")
        return self

    def footprint(self) -> list[tuple[float, float]]:
        """The horizontal corners (north, east), m: SW, SE, NE, NW, counter-clockwise seen from
        above (the outer-ring order GeoJSON wants)."""
        (n, e), (hn, he) = self.center[:2], self.half[:2]
        return [(n - hn, e - he), (n - hn, e + he), (n + hn, e + he), (n + hn, e - he)]

    def contains(self, p: list[float] | tuple[float, ...], margin: float = 0.0) -> bool:
        return all(
            abs(p[k] - self.center[k]) <= self.half[k] + margin for k in range(len(self.half))
        )


class Cylinder(BaseModel):
    """Vertical cylinder (monopile / tower): centre ``(x, y)``, radius, depth span ``z`` (m)."""

    model_config = ConfigDict(extra="forbid")
    center: list[float] = Field(min_length=2, max_length=2)
    radius: float = Field(gt=0, le=MAX_HALF_EXTENT_M)
    z: list[float] = Field(default=[-10.0, 1000.0], min_length=2, max_length=2)
    label: Label = ""

    def distance(self, p: list[float] | tuple[float, ...]) -> float:
        """Distance from ``p`` to the solid (0 inside)."""
        dh = max(0.0, math.hypot(p[0] - self.center[0], p[1] - self.center[1]) - self.radius)
        if len(p) < 3:
            return dh
        dz = max(0.0, self.z[0] - p[2], p[2] - self.z[1])
        return math.hypot(dh, dz)


class Environment(BaseModel):
    """Mission environment (SI): current NED (toward), wind from-direction, sea state."""

    model_config = ConfigDict(extra="forbid")
    current_ned: list[float] = Field(default=[0.0, 0.0, 0.0], min_length=2, max_length=3)
    wind_speed: float = Field(default=0.0, ge=0.0, le=40.0)
    wind_from_deg: float = Field(default=0.0, ge=0.0, lt=360.0)
    wave_hs: float = Field(default=0.0, ge=0.0, le=15.0)
    wave_tp: float = Field(default=0.0, ge=0.0, le=30.0)

    @field_validator("current_ned")
    @classmethod
    def _cur(cls, v: list[float]) -> list[float]:
        _finite("current_ned", v)
        if math.hypot(*v) > 3.0:
            raise ValueError("current speed above 3 m/s is outside the vehicles' envelope")
        return v + [0.0] * (3 - len(v))

    def dynamics(self) -> DynEnvironment:
        return DynEnvironment(
            tuple(self.current_ned), self.wind_speed, self.wind_from_deg, self.wave_hs, self.wave_tp
        )


class LatLon(BaseModel):
    """A WGS84 position, degrees."""

    model_config = ConfigDict(extra="forbid")
    lat: float = Field(ge=-84.0, le=84.0)
    lon: float = Field(ge=-180.0, le=180.0)


class Mission(BaseModel):
    """A planning request. ``start`` is the pose (AUV ``[x, y, z, phi, theta, psi]`` or
    ``[x, y, z, psi]``; ASV ``[x, y, psi]``), ``goal`` the position (AUV 3, ASV 2 values).
    ``boxes`` are the planner's (inflated) obstacles; ``obstacles_true`` the real geometry used
    to count collisions in evaluation (optional outside benchmarks). ``origin``: where the
    local frame's origin lies on the globe (WGS84), when the mission was given one."""

    model_config = ConfigDict(extra="forbid")
    name: Label = "mission"
    platform: Platform
    start: list[float]
    goal: list[float]
    boxes: list[Box] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    cylinders_true: list[Cylinder] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    boxes_true: list[Box] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    environment: Environment = Field(default_factory=Environment)
    description: LongText = ""
    terrain_summary: str = Field("", max_length=MAX_SUMMARY_CHARS)  # from a map, for the LLM
    origin: LatLon | None = None

    @model_validator(mode="after")
    def _check(self) -> Mission:
        dim = 3 if self.platform == "auv" else 2
        _finite("start", self.start)
        _finite("goal", self.goal)
        pose_lens = (6, 4) if self.platform == "auv" else (3,)
        if len(self.start) not in pose_lens:
            raise ValueError(
                f"start must have {' or '.join(map(str, pose_lens))} values for "
                f"{self.platform}, got {len(self.start)}"
            )
        if len(self.start) == 4:  # [x, y, z, psi] -> full pose
            self.start = [*self.start[:3], 0.0, 0.0, self.start[3]]
        if len(self.goal) != dim:
            raise ValueError(f"goal must have {dim} values for {self.platform}")
        for nm, p in (("start", self.start[:dim]), ("goal", self.goal)):
            if max(abs(p[0]), abs(p[1])) > WORKSPACE_HALF_M:
                raise ValueError(
                    f"{nm} is outside the workspace (|x|, |y| <= {WORKSPACE_HALF_M} m)"
                )
            if dim == 3 and not 0.0 <= p[2] <= MAX_DEPTH_M:
                raise ValueError(f"{nm} depth must be in [0, {MAX_DEPTH_M}] m (NED, +z down)")
        for i, b in enumerate(self.boxes + self.boxes_true):
            if len(b.center) != dim:
                raise ValueError(f"box {i} must have {dim}-D center and half for {self.platform}")
        angles = ((3, "roll", MAX_TILT_RAD), (4, "pitch", MAX_TILT_RAD), (5, "heading", TWO_PI))
        for k, what, bound in angles if dim == 3 else ((2, "heading", TWO_PI),):
            if abs(self.start[k]) > bound:
                raise ValueError(
                    f"start[{k}] ({what}) must be within +-{bound:.4f} rad, got {self.start[k]:.6g}"
                )
        for i, b in enumerate(self.boxes):
            for nm, p in (("start", self.start[:dim]), ("goal", self.goal)):
                if b.contains(p):
                    raise ValueError(f"{nm} is inside obstacle box {i} ({b.label or 'unnamed'})")
        if self.platform == "asv" and abs(self.environment.current_ned[2]) > 0:
            raise ValueError("environment.current_ned: the ASV has no vertical current")
        return self

    @property
    def dim(self) -> int:
        return 3 if self.platform == "auv" else 2


class Step(BaseModel):
    model_config = ConfigDict(extra="forbid")
    macro: str
    duration: float = Field(ge=0.0, le=MAX_STEP_S)


class Skeleton(BaseModel):
    """An ordered macro sequence with (nominal or optimized) durations, and where it came from."""

    model_config = ConfigDict(extra="forbid")
    steps: list[Step] = Field(min_length=1, max_length=MAX_STEPS)
    source: str = "geometric"

    def validate_for(self, platform: str) -> Skeleton:
        ms = macro_set(platform)
        for i, s in enumerate(self.steps):
            if s.macro not in ms:
                raise ValueError(
                    f"steps[{i}].macro {s.macro!r} is not a {platform} macro "
                    f"({', '.join(ms.names)})"
                )
        return self

    @property
    def macros(self) -> list[str]:
        return [s.macro for s in self.steps]

    @property
    def durations(self) -> list[float]:
        return [s.duration for s in self.steps]
