"""The paper's drop-in check (``wmplan bench --boxes map``): ASV missions whose boxes come from
the map pipeline run on chart renderings of their scenes instead of the hand-placed ones."""

from __future__ import annotations

from collections.abc import Callable

from models.surrogate import HybridSurrogate
from services.domain import Mission
from services.mapping.chart_classifier import ChartColourClassifier
from services.mapping.evaluation import map_derived
from services.mapping.render import SCENE_EXTRAS
from services.planning.planner import LLMOutcome, plan_mission


def map_derived_missions(
    missions: list[Mission],
    model: HybridSurrogate,
    compiled: bool = False,
    extras: bool = False,
    log: Callable[[str], None] | None = None,
) -> list[Mission]:
    """Each of ``missions`` (ASV) that has a rendered scene, with its boxes replaced by those the
    chart-colour pipeline extracts (``extras``: the evaluation scenes' rocks, shallows, channel
    and restricted area drawn too). ``model`` plans each once (``gradient``, no LLM) so that the
    map is checked to cover the path the bench will predict; ``log`` gets one line a mission."""

    def predicted(m: Mission):
        return plan_mission(
            m, "gradient", model, llm=LLMOutcome(), compiled=compiled
        ).predicted_path

    out = []
    for m in missions:
        if m.name not in SCENE_EXTRAS:
            continue
        mm, info = map_derived(m, ChartColourClassifier(), planner=predicted, extras=extras)
        if log:
            log(
                f"{m.name}: {len(mm.boxes)} map-derived boxes from {info['cells']} cells; "
                f"unmapped points on the predicted path per check: {info['unmapped_points']}"
            )
        out.append(mm)
    return out
