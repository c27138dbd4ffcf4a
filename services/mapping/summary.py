"""A short terrain/environment summary for the LLM prompt (bounded length).

The paper hands the LLM pre-digested text instead of raw map data (long geospatial context is
where current LLMs are weak): class counts on the route corridor, the obstacles as labelled
boxes, and the environment including which side is upwind.
"""

from __future__ import annotations

from collections import Counter

from services.domain import MAX_SUMMARY_CHARS as MAX_CHARS
from services.domain import Box


def terrain_summary(
    counts: Counter,
    boxes: list[Box],
    labels: list[str],
    wind_ms: float,
    wind_from_deg: float,
    current_ms: float,
    current_to_deg: float,
    max_hs: float,
    review: int,
) -> str:
    total = sum(counts.values()) or 1
    parts = [f"{counts[c]} {c.replace('_', ' ')}" for c, _ in counts.most_common()]
    kinds = Counter(labels)
    obstacles = ", ".join(f"{n} {k}" for k, n in kinds.most_common()) or "none"
    text = (
        f"Route corridor of {total} 1 m cells: {', '.join(parts)}. Obstacles merged into "
        f"{len(boxes)} boxes ({obstacles}). Wind {wind_ms:.1f} m/s from {wind_from_deg:.0f} "
        f"deg; current {current_ms:.2f} m/s toward {current_to_deg:.0f} deg; significant "
        f"wave height up to {max_hs:.1f} m"
        + (" (rough: conservative replanning)" if max_hs > 1.0 else "")
        + "."
    )
    if review:
        text += f" {review} cells are uncertain (flagged for review)."
    return text if len(text) <= MAX_CHARS else text[: MAX_CHARS - 3] + "..."
