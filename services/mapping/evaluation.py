"""The labelled evaluation set and ``wmplan map eval``.

The set: chart renderings of the ASV ``avoid_tower`` and ``slalom`` scenes (seed EVAL_SEED),
stored in ``evalset/`` with one label per cell taken from the scene geometry (the class covering
most of the cell; :func:`services.mapping.render.truth`). Cells: the route corridor around the
hand-specified boxes' candidate routes, plus up to PER_CLASS_EXTRA cells of each class found
anywhere on the map, so every class is represented. The chart classifier's thresholds were set
on the *dev* scenes (``obstacle_field``, ``diagonal_survey``, other seeds) and never on these.
"""

from __future__ import annotations

import io
import json
import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from services.domain import Mission
from services.forecast.scenario import ScenarioForecast
from services.mapping.classes import TERRAIN_CLASSES, CellClassifier, navigable
from services.mapping.corridor import corridor_cells
from services.mapping.merge import box_error_m
from services.mapping.pipeline import ingest, unmapped_points
from services.mapping.raster import GeoRaster, Georef, load_raster
from services.mapping.render import EVAL_MISSIONS, render, scene_for, truth
from services.routes import routes as geometric_routes
from services.scenarios import load_mission

EVALSET_DIR = Path(__file__).resolve().parent / "evalset"
EVAL_SEED = 2024
PER_CLASS_EXTRA = 12


def build_evalset(out: Path = EVALSET_DIR) -> dict:
    """Render the evaluation maps and write ``<mission>.png`` + ``labels.json`` to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(EVAL_SEED)
    maps = []
    for name in EVAL_MISSIONS:
        m = load_mission("asv", name)
        scene = scene_for(m)
        raster = render(scene, seed=EVAL_SEED)
        routes = [[tuple(m.start[:2]), tuple(m.goal)], *geometric_routes(m)]
        cells = corridor_cells(raster, routes)
        every = {
            (r, c): truth(scene, raster, r, c)
            for r in range(raster.rows)
            for c in range(raster.cols)
        }
        for cls in TERRAIN_CLASSES:
            pool = sorted(rc for rc, (t, _) in every.items() if t == cls and rc not in cells)
            for k in rng.permutation(len(pool))[:PER_CLASS_EXTRA]:
                cells.add(pool[int(k)])
        Image.fromarray(raster.pixels).save(out / f"{name}.png")
        maps.append(
            {
                "mission": name,
                "image": f"{name}.png",
                "seed": EVAL_SEED,
                "georef": raster.georef.model_dump(exclude_none=True),
                "cells": [
                    {
                        "row": r,
                        "col": c,
                        "terrain_class": every[(r, c)][0],
                        "wind_turbine": every[(r, c)][1],
                    }
                    for r, c in sorted(cells)
                ],
            }
        )
    doc = {
        "description": "wmplan map evaluation set: chart renderings with per-cell labels "
        "from the scene geometry (services/mapping/evaluation.py)",
        "maps": maps,
    }
    (out / "labels.json").write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def load_evalset(root: Path = EVALSET_DIR) -> list[tuple[dict, GeoRaster]]:
    doc = json.loads((root / "labels.json").read_text())
    return [
        (mp, load_raster((root / mp["image"]).read_bytes(), Georef(**mp["georef"])))
        for mp in doc["maps"]
    ]


def evaluate(classifier: CellClassifier, root: Path = EVALSET_DIR) -> dict:
    """Accuracy on the labelled cells, and box error of the full pipeline vs the hand boxes."""
    n = ok6 = oknav = 0
    per_class: Counter = Counter()
    per_class_ok: Counter = Counter()
    low_conf = 0
    box_errors: list[float] = []
    missed: list[str] = []
    extra_boxes = 0
    maps_out = []
    for mp, raster in load_evalset(root):
        cells = mp["cells"]
        answers = classifier.classify([raster.patch(c["row"], c["col"]) for c in cells])
        for c, a in zip(cells, answers, strict=True):
            n += 1
            per_class[c["terrain_class"]] += 1
            hit = a.terrain_class == c["terrain_class"]
            ok6 += hit
            per_class_ok[c["terrain_class"]] += hit
            oknav += navigable(a.terrain_class) == navigable(c["terrain_class"])
            low_conf += a.confidence < 0.7
        m: Mission = load_mission("asv", mp["mission"])
        res = ingest(
            raster,
            m.start,
            m.goal,
            classifier,
            ScenarioForecast(m.environment),
            map_id=mp["mission"],
        )
        errs = []
        for b in m.boxes:
            e = box_error_m(b, res.boxes)
            if e is None:
                missed.append(f"{mp['mission']}: {b.label}")
            else:
                errs.append(e)
        matched = sum(1 for b in res.boxes if any(box_error_m(h, [b]) is not None for h in m.boxes))
        extra_boxes += len(res.boxes) - matched
        box_errors += errs
        maps_out.append(
            {
                "mission": mp["mission"],
                "cells": len(cells),
                "boxes": len(res.boxes),
                "box_errors_m": [round(e, 3) for e in errs],
                "corridor_cells": len(res.cells),
            }
        )
    return {
        "cells": n,
        "navigable_accuracy": round(oknav / n, 4),
        "six_class_accuracy": round(ok6 / n, 4),
        "box_max_error_m": round(max(box_errors), 3) if box_errors else math.nan,
        "classifier": classifier.name,
        "per_class_accuracy": {k: round(per_class_ok[k] / per_class[k], 3) for k in per_class},
        "per_class_cells": dict(per_class),
        "low_confidence_share": round(low_conf / n, 3),
        "boxes_missed": missed,
        "boxes_beyond_hand_specified": extra_boxes,
        "maps": maps_out,
    }


def png_bytes(raster: GeoRaster) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(raster.pixels).save(buf, format="PNG")
    return buf.getvalue()


def map_derived(
    m: Mission,
    classifier: CellClassifier,
    seed: int = EVAL_SEED,
    planner: Callable[[Mission], list[list[float]]] | None = None,
    verify_rounds: int = 2,
    extras: bool = False,
) -> tuple[Mission, dict]:
    """The paper's drop-in: ``m`` with its hand-specified boxes replaced by the boxes the
    pipeline extracts from a chart rendering of its scene (true geometry unchanged, so
    collisions are still counted against the real towers). By default the chart shows only the
    mission's true obstacles (``extras=False``): the comparison with hand-specified boxes is then
    like for like; with ``extras`` the rocks, shallows, channel and restricted area of the
    evaluation scenes are on the chart too (a harder mission: those are not in the true geometry
    used to count collisions).

    With ``planner`` (mission -> predicted 1 Hz path), the plan is checked against the map: if
    its predicted path crosses cells never classified (the corridor covers the candidate
    routes, not wherever the optimizer wanders), their corridor is classified too and the boxes
    rebuilt, up to ``verify_rounds`` times. Returns the mission and what was done."""
    raster = render(scene_for(m, extras=extras), seed=seed)
    extra: list[list[tuple[float, float]]] = []
    info = {"rounds": 0, "unmapped_points": []}
    while True:
        res = ingest(
            raster,
            m.start,
            m.goal,
            classifier,
            ScenarioForecast(m.environment),
            map_id=m.name,
            extra_routes=extra,
        )
        mm = m.model_copy(update={"boxes": res.boxes, "terrain_summary": res.summary})
        info["cells"], info["boxes"] = len(res.cells), len(res.boxes)
        if planner is None or info["rounds"] >= verify_rounds:
            return mm, info
        path = planner(mm)
        n = unmapped_points(raster.georef, res.grid(), path)
        info["unmapped_points"].append(n)
        if n == 0:
            return mm, info
        extra.append([(p[0], p[1]) for p in path])
        info["rounds"] += 1
