"""VLM cell classifier: each cell patch (with one cell of context) goes to the vision model
(``gemma4:26b`` through :class:`services.llm.ollama_client.OllamaClient`) with a JSON-schema answer.

Bounded concurrency (a thread pool; Ollama queues beyond its own parallelism) and a per-cell
timeout (the client's). A malformed answer is rejected and that cell is classified by the
fallback classifier, counted. After ``max_consecutive_failures`` cells in a row whose request
failed (server down, timeouts) the VLM is not asked again for this map: the remaining cells go
to the fallback, and the stats say so -- never a silent switch.
"""

from __future__ import annotations

import io
import json
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from PIL import Image

from services.llm.ollama_client import LLMUnavailable, OllamaClient
from services.mapping.classes import (
    TERRAIN_CLASSES,
    TRAVERSABILITY,
    CellClass,
    CellClassifier,
    CellPatch,
)

SCHEMA = {
    "type": "object",
    "properties": {
        "terrain_class": {"type": "string", "enum": list(TERRAIN_CLASSES)},
        "wind_turbine": {"type": "boolean"},
        "traversability": {"type": "number"},
        "confidence": {"type": "number"},
    },
    "required": ["terrain_class", "wind_turbine", "traversability", "confidence"],
}
SYSTEM = (
    "You classify 1 m x 1 m cells of a nautical chart for an uncrewed surface vessel. The image "
    "shows the cell in the middle with one cell of context around it. Chart conventions: white "
    "= deep water, blue tint = shallow water, grey tint with dashed black limits = navigable "
    "(dredged) channel, black filled shape = structure, a magenta three-blade symbol on it = "
    "wind turbine, a black cross with dots = submerged rock, magenta hatching = restricted "
    "area, buff = land, small black numbers = depth soundings (not obstacles). Classify the "
    "middle cell. terrain_class is one of: " + ", ".join(TERRAIN_CLASSES) + ". traversability "
    "0 (impassable) to 1 (free); confidence 0 to 1. Answer only with JSON."
)
UPSCALE = 4  # small patches are enlarged so the model sees the symbols


class CellAnswerRejected(ValueError):  # noqa: N818
    pass


def parse_answer(text: str) -> CellClass:
    """Validate one VLM answer; raises :class:`CellAnswerRejected` with the reason."""
    try:
        d = json.loads(text)
    except ValueError:
        raise CellAnswerRejected(f"not JSON: {text[:80]!r}") from None
    if not isinstance(d, dict):
        raise CellAnswerRejected("not a JSON object")
    cls = d.get("terrain_class")
    if cls not in TERRAIN_CLASSES:
        raise CellAnswerRejected(f"unknown terrain_class {cls!r}")
    try:
        trav, conf = float(d.get("traversability")), float(d.get("confidence"))
    except (TypeError, ValueError):
        raise CellAnswerRejected("traversability and confidence must be numbers") from None
    if not (0.0 <= trav <= 1.0 and 0.0 <= conf <= 1.0):
        raise CellAnswerRejected("traversability and confidence must be in [0, 1]")
    # the class decides passability; a contradicting number is clamped to the class's side
    base = TRAVERSABILITY[cls]
    trav = max(trav, 0.5) if base >= 0.5 else min(trav, 0.49)
    return CellClass(cls, bool(d.get("wind_turbine", False)), trav, conf, "vlm")


def patch_png(p: CellPatch) -> bytes:
    img = Image.fromarray(np.asarray(p.context, dtype=np.uint8))
    img = img.resize((img.width * UPSCALE, img.height * UPSCALE), Image.NEAREST)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


@dataclass
class VLMStats:
    asked: int = 0
    answered: int = 0
    rejected: int = 0
    failed: int = 0
    fallback_cells: int = 0
    gave_up: str | None = None  # why the VLM stopped being asked, if it did
    reasons: list[str] = field(default_factory=list)  # first few distinct reasons

    def note(self, reason: str) -> None:
        if reason not in self.reasons and len(self.reasons) < 5:
            self.reasons.append(reason)


class VLMClassifier:
    name = "vlm"

    def __init__(
        self,
        client: OllamaClient,
        fallback: CellClassifier,
        concurrency: int = 4,
        max_consecutive_failures: int = 3,
    ) -> None:
        self.client = client
        self.fallback = fallback
        self.concurrency = concurrency
        self.max_consecutive_failures = max_consecutive_failures
        self.stats = VLMStats()
        self._lock = threading.Lock()
        self._consecutive = 0

    def classify(self, patches: list[CellPatch]) -> list[CellClass]:
        with ThreadPoolExecutor(max_workers=self.concurrency) as pool:
            return list(pool.map(self._one, patches))

    def _one(self, p: CellPatch) -> CellClass:
        with self._lock:
            if self.stats.gave_up:
                self.stats.fallback_cells += 1
                return self.fallback.classify([p])[0]
            self.stats.asked += 1
        user = f"Cell centre: north {p.north:.1f} m, east {p.east:.1f} m. Classify the middle cell."
        try:
            reply = self.client.chat_json(SYSTEM, user, SCHEMA, images=[patch_png(p)])
            ans = parse_answer(reply.content)
        except LLMUnavailable as exc:
            with self._lock:
                self.stats.failed += 1
                self.stats.fallback_cells += 1
                self.stats.note(str(exc))
                self._consecutive += 1
                if self._consecutive >= self.max_consecutive_failures and not self.stats.gave_up:
                    self.stats.gave_up = (
                        f"{self._consecutive} VLM requests in a row failed "
                        f"({exc}); the rest of the map used the chart classifier"
                    )
            return self.fallback.classify([p])[0]
        except CellAnswerRejected as exc:
            with self._lock:
                self.stats.rejected += 1
                self.stats.fallback_cells += 1
                self.stats.note(f"answer rejected: {exc}")
                self._consecutive = 0
            return self.fallback.classify([p])[0]
        with self._lock:
            self.stats.answered += 1
            self._consecutive = 0
        return ans
