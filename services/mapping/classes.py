"""The six terrain classes, their traversability, and the cell record of the paper."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal, Protocol

TerrainClass = Literal[
    "open_water",
    "shallow_water",
    "submerged_rock",
    "surface_obstacle",
    "navigable_channel",
    "restricted_zone",
]
TERRAIN_CLASSES: tuple[str, ...] = (
    "open_water",
    "shallow_water",
    "submerged_rock",
    "surface_obstacle",
    "navigable_channel",
    "restricted_zone",
)
# Traversability 0..1 for a Blueboat (draft ~0.1 m): shallow water is passable but slower and
# riskier; rocks, structures and restricted areas are not (restricted = not allowed, not
# physically blocked). A cell is an obstacle below TRAVERSABLE_MIN.
TRAVERSABILITY = {
    "open_water": 1.0,
    "navigable_channel": 1.0,
    "shallow_water": 0.6,
    "submerged_rock": 0.0,
    "surface_obstacle": 0.0,
    "restricted_zone": 0.0,
}
TRAVERSABLE_MIN = 0.5
NAVIGABLE = frozenset(c for c, t in TRAVERSABILITY.items() if t >= TRAVERSABLE_MIN)
REVIEW_BELOW = 0.7  # cells below this confidence are flagged for review (the paper's rule)


def navigable(terrain_class: str) -> bool:
    return terrain_class in NAVIGABLE


@dataclass(frozen=True)
class CellPatch:
    """One 1 m cell to classify: grid row/col, NED centre (m), RGB pixels of the cell alone
    (``core``, uint8 ``(h, w, 3)``) and with one cell of context around it (``context``)."""

    row: int
    col: int
    north: float
    east: float
    core: object  # numpy uint8 (h, w, 3)
    context: object  # numpy uint8 (h', w', 3)


@dataclass(frozen=True)
class CellClass:
    """A classifier's answer for one cell."""

    terrain_class: str
    wind_turbine: bool
    traversability: float
    confidence: float
    source: str  # "chart" or "vlm"


class CellClassifier(Protocol):
    name: str

    def classify(self, patches: list[CellPatch]) -> list[CellClass]:
        """One answer per patch, in order."""
        ...


@dataclass
class CellRecord:
    """The paper's cell record (plus grid position and the classifier that answered)."""

    cell_id: str
    row: int
    col: int
    north: float
    east: float
    terrain_class: str
    wind_turbine: bool
    traversability: float
    confidence: float
    classifier: str
    wind_ms: float = 0.0
    wind_dir_deg: float = 0.0
    current_ms: float = 0.0
    current_dir_deg: float = 0.0
    wave_height_m: float = 0.0
    tidal_state: str = "unknown"
    lat: float | None = None
    lon: float | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("extra")
        return d
