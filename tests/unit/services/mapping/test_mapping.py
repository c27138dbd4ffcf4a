"""Rasters and georeferences, the chart classifier on the held-out set, rectangle cover,
the pipeline's boxes and errors."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image
from pydantic import ValidationError

from services.domain import Box
from services.forecast.scenario import ScenarioForecast
from services.mapping import raster as raster_mod
from services.mapping.chart_classifier import ChartColourClassifier
from services.mapping.evaluation import EVALSET_DIR, build_evalset, evaluate
from services.mapping.merge import box_error_m, limit_boxes, rectangle_cover
from services.mapping.pipeline import ingest
from services.mapping.raster import Georef, MapInputError, load_raster, probe_image
from services.mapping.render import render, scene_for
from services.scenarios import load_mission


def _png(w: int, h: int, fmt: str = "PNG") -> bytes:
    buf = io.BytesIO()
    Image.new("RGB", (w, h), (252, 252, 250)).save(buf, format=fmt)
    return buf.getvalue()


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"m_per_px": 0.1}, "needs top_left_ned or top_left_latlon"),
        ({"m_per_px": 0.5, "top_left_ned": [0, 0]}, "less than or equal to 0.25"),
        ({"m_per_px": 0.1, "top_left_latlon": [95.0, 5.0]}, "[lat, lon]"),
        (
            {"m_per_px": 0.1, "top_left_ned": [0, 0], "top_left_latlon": [59.0, 5.0]},
            "needs origin_latlon",
        ),
        (
            {
                "m_per_px": 0.1,
                "top_left_ned": [0, 0],
                "top_left_latlon": [59.001, 5.0],
                "origin_latlon": [59.0, 5.0],
            },
            "inconsistent georeference",
        ),
    ],
)
def test_georef_errors_name_the_problem(kwargs, msg):
    with pytest.raises(ValidationError, match=msg.replace("[", r"\[").replace("]", r"\]")):
        Georef(**kwargs)


def test_georef_latlon_and_cells_agree():
    g = Georef(m_per_px=0.1, top_left_latlon=[59.0002, 5.0], origin_latlon=[59.0, 5.0])
    n, e = g.top_left()
    assert n == pytest.approx(22.24, abs=0.05) and e == pytest.approx(0.0, abs=1e-9)
    r = load_raster(_png(100, 300), g)
    assert (r.rows, r.cols) == (30, 10)
    row, col = r.cell_of(*r.cell_center(7, 3))
    assert (row, col) == (7, 3)
    lat, lon = r.latlon(n, e)
    assert lat == pytest.approx(59.0002, abs=1e-7) and lon == pytest.approx(5.0)


def test_unreadable_wrong_format_and_oversized_rasters(monkeypatch):
    g = Georef(m_per_px=0.1, top_left_ned=[10, 0])
    with pytest.raises(MapInputError, match="cannot be read"):
        load_raster(b"not an image at all", g)
    with pytest.raises(MapInputError, match="GIF is not supported"):
        load_raster(_png(20, 20, "GIF"), g)
    monkeypatch.setattr(raster_mod, "MAX_PIXELS", 100)
    with pytest.raises(MapInputError, match="too large"):
        load_raster(_png(20, 20), g)
    with pytest.raises(MapInputError, match="too large"):
        probe_image(_png(20, 20), g, [])


def test_probe_rejects_a_route_off_the_map():
    g = Georef(m_per_px=0.1, top_left_ned=[10, 0])
    assert probe_image(_png(50, 100), g, [[5.0, 2.0]]) == (50, 100)
    with pytest.raises(MapInputError, match="outside the map"):
        probe_image(_png(50, 100), g, [[5.0, 2.0], [12.0, 2.0]])


def test_chart_classifier_meets_the_targets_on_the_held_out_set():
    doc = evaluate(ChartColourClassifier())
    assert doc["cells"] >= 180
    assert set(doc["per_class_cells"]) == {
        "open_water",
        "shallow_water",
        "submerged_rock",
        "surface_obstacle",
        "navigable_channel",
        "restricted_zone",
    }
    assert doc["navigable_accuracy"] >= 0.96
    assert doc["six_class_accuracy"] >= 0.87
    assert doc["box_max_error_m"] <= 0.75


def test_the_committed_evaluation_set_is_what_the_code_renders(tmp_path):
    doc = build_evalset(tmp_path)
    committed = json.loads((EVALSET_DIR / "labels.json").read_text())
    assert doc == committed
    for mp in committed["maps"]:
        a = np.asarray(Image.open(tmp_path / mp["image"]).convert("RGB"), dtype=np.int16)
        b = np.asarray(Image.open(EVALSET_DIR / mp["image"]).convert("RGB"), dtype=np.int16)
        assert a.shape == b.shape and np.abs(a - b).mean() < 1.0


cells_strategy = st.sets(st.tuples(st.integers(0, 9), st.integers(0, 9)), max_size=60)


@settings(max_examples=60, deadline=None)
@given(cells_strategy)
def test_rectangle_cover_is_exact_and_disjoint(cells):
    rects = rectangle_cover(cells)
    covered = [(r, c) for rc in rects for r in range(rc.r0, rc.r1) for c in range(rc.c0, rc.c1)]
    assert len(covered) == len(set(covered))  # disjoint
    assert set(covered) == cells  # exact: no free cell inside a box


@settings(max_examples=30, deadline=None)
@given(cells_strategy, st.integers(1, 5))
def test_limit_boxes_keeps_every_cell_covered(cells, k):
    rects = limit_boxes(rectangle_cover(cells), cells, max_boxes=k)
    assert len(rects) <= max(k, 0) or not cells
    covered = {(r, c) for rc in rects for r in range(rc.r0, rc.r1) for c in range(rc.c0, rc.c1)}
    assert cells <= covered


def test_box_error_uses_the_pieces_inside_the_reference():
    ref = Box(center=[0.0, 0.0], half=[2.0, 2.0])
    pieces = [Box(center=[0.0, 0.5], half=[2.0, 1.5]), Box(center=[0.0, -1.5], half=[1.5, 0.4])]
    far = Box(center=[5.0, 0.0], half=[2.9, 1.0])  # overlaps the reference, centred outside
    assert box_error_m(ref, pieces + [far]) == pytest.approx(0.1)
    assert box_error_m(ref, [far]) is None


def test_pipeline_boxes_match_the_towers_and_stay_exact():
    m = load_mission("asv", "slalom")
    scene = scene_for(m)
    r = render(scene, seed=5)
    res = ingest(
        r, m.start, m.goal, ChartColourClassifier(), ScenarioForecast(m.environment), map_id="t"
    )
    for hand in m.boxes:
        assert box_error_m(hand, res.boxes) <= 0.75
    assert len(res.boxes) == len(res.box_cells) and all(res.box_cells)
    assert res.classifier == "chart" and res.forecast_source == "scenario"
    assert res.max_wave_hs == pytest.approx(m.environment.wave_hs)
    assert 150 <= len(res.cells) <= 1000  # the corridor, not the whole map
    assert len(res.summary) <= 600 and "wind turbine" in res.summary
    assert all(c.cell_id.startswith("t:") for c in res.cells)


def test_pipeline_refuses_a_goal_on_an_obstacle_and_a_route_off_the_map():
    m = load_mission("asv", "slalom")
    r = render(scene_for(m), seed=5)
    fc = ScenarioForecast(m.environment)
    with pytest.raises(MapInputError, match="goal lies on or next to a non-traversable"):
        ingest(r, m.start, [12.0, 1.2], ChartColourClassifier(), fc)
    with pytest.raises(MapInputError, match="outside the map"):
        ingest(r, m.start, [400.0, 0.0], ChartColourClassifier(), fc)
    with pytest.raises(MapInputError, match="for the ASV"):
        ingest(r, m.start, m.goal, ChartColourClassifier(), fc, platform="auv")


def test_without_a_route_the_whole_map_is_classified():
    m = load_mission("asv", "slalom")
    r = render(scene_for(m), seed=5)
    res = ingest(r, None, None, ChartColourClassifier(), ScenarioForecast(m.environment))
    assert len(res.cells) == r.rows * r.cols
    assert sum(1 for b in m.boxes if box_error_m(b, res.boxes) is not None) == len(m.boxes)
    with pytest.raises(MapInputError, match="both start and goal"):
        ingest(r, m.start, None, ChartColourClassifier(), ScenarioForecast(m.environment))
