"""The VLM classifier through the real ``ollama`` client against a local server speaking its
API; the knowledge-graph store against a real Bolt server (ArcadeDB)."""

from __future__ import annotations

import base64
import json

import pytest

from app.soak.ollama_stub import OllamaStub
from services.graph.store import GraphStore, GraphUnavailable
from services.llm.ollama_client import OllamaClient
from services.mapping.chart_classifier import ChartColourClassifier
from services.mapping.render import render, scene_for
from services.mapping.vlm import SCHEMA, VLMClassifier, parse_answer
from services.scenarios import load_mission


def _patches(n: int):
    m = load_mission("asv", "avoid_tower")
    r = render(scene_for(m), seed=3)
    return [r.patch(10 + k, 12) for k in range(n)]


def _answer(cls: str, conf: float = 0.9, trav: float = 1.0) -> str:
    return json.dumps(
        {"terrain_class": cls, "wind_turbine": False, "traversability": trav, "confidence": conf}
    )


def test_vlm_answers_are_used_and_each_request_carries_the_patch_image():
    with OllamaStub() as srv:
        srv.answers = [_answer("shallow_water", 0.8, 0.7), _answer("open_water")]
        clf = VLMClassifier(
            OllamaClient(srv.url, timeout_s=5), ChartColourClassifier(), concurrency=1
        )
        out = clf.classify(_patches(2))
        chats = [r["body"] for r in srv.requests if r["path"] == "/api/chat"]
    assert [o.terrain_class for o in out] == ["shallow_water", "open_water"]
    assert all(o.source == "vlm" for o in out) and out[0].confidence == 0.8
    assert len(chats) == 2
    body = chats[0]
    assert body["format"] == SCHEMA and body["model"] == "gemma4:26b"
    assert body["options"]["temperature"] == 0.3 and body["stream"] is False
    img = base64.b64decode(body["messages"][1]["images"][0])
    assert img[:8] == b"\x89PNG\r\n\x1a\n"
    assert clf.stats.answered == 2 and clf.stats.fallback_cells == 0


def test_malformed_answers_fall_back_per_cell_and_are_counted():
    with OllamaStub() as srv:
        srv.answers = [
            "not json",
            _answer("lava"),
            _answer("open_water", conf=1.7),
            _answer("open_water"),
        ]
        clf = VLMClassifier(
            OllamaClient(srv.url, timeout_s=5), ChartColourClassifier(), concurrency=1
        )
        out = clf.classify(_patches(4))
    assert [o.source for o in out] == ["chart", "chart", "chart", "vlm"]
    assert clf.stats.rejected == 3 and clf.stats.fallback_cells == 3
    assert any("unknown terrain_class 'lava'" in r for r in clf.stats.reasons)


def test_an_unreachable_vlm_stops_being_asked_and_says_why():
    clf = VLMClassifier(
        OllamaClient("http://127.0.0.1:9", timeout_s=2),
        ChartColourClassifier(),
        concurrency=1,
        max_consecutive_failures=3,
    )
    out = clf.classify(_patches(6))
    assert all(o.source == "chart" for o in out)
    assert clf.stats.asked == 3 and clf.stats.fallback_cells == 6
    assert "3 VLM requests in a row failed" in clf.stats.gave_up


def test_a_slow_vlm_times_out_per_cell():
    with OllamaStub() as srv:
        srv.answers = [("sleep", 2.0), _answer("open_water")]
        clf = VLMClassifier(
            OllamaClient(srv.url, timeout_s=0.5), ChartColourClassifier(), concurrency=1
        )
        out = clf.classify(_patches(2))
    assert [o.source for o in out] == ["chart", "vlm"]
    assert clf.stats.failed == 1 and any("timed out" in r for r in clf.stats.reasons)


def test_contradicting_traversability_is_clamped_to_the_class():
    a = parse_answer(_answer("submerged_rock", trav=0.9))
    assert a.traversability < 0.5


@pytest.fixture
def store(graph_server):
    s = GraphStore(
        graph_server.uri, graph_server.user, graph_server.password, graph_server.database
    )
    yield s
    s.close()


def _grid(map_id: str) -> tuple[list[dict], list[dict]]:
    cells = [
        {
            "cell_id": f"{map_id}:{r}:{c}",
            "row": r,
            "col": c,
            "terrain_class": "submerged_rock" if (r, c) in ((1, 1), (1, 2)) else "open_water",
            "traversability": 0.0 if (r, c) in ((1, 1), (1, 2)) else 1.0,
            "lat": None,
        }
        for r in range(3)
        for c in range(4)
    ]
    obs = [
        {
            "obstacle_id": f"{map_id}:o0",
            "center": [1.5, 2.0],
            "half": [1.5, 2.0],
            "label": "submerged rock",
            "cells": [f"{map_id}:1:1", f"{map_id}:1:2"],
        }
    ]
    return cells, obs


def test_graph_write_is_idempotent_and_queryable(store):
    assert "ArcadeDB" in store.ping() or "Neo4j" in store.ping()
    cells, obs = _grid("g1")
    first = store.write_map("g1", {"name": "test"}, cells, obs)
    again = store.write_map("g1", {"name": "test"}, cells, obs)
    assert first == again == {"cells": 12, "adjacent": 17, "obstacles": 1, "part_of": 2}
    assert store.counts("g1") == {"cells": 12, "obstacles": 1, "adjacent": 17, "part_of": 2}
    assert store.class_counts("g1") == {"open_water": 10, "submerged_rock": 2}
    [o] = store.obstacles("g1")
    assert o["cells"] == 2 and o["center"] == [1.5, 2.0] and o["label"] == "submerged rock"
    assert store.neighbours("g1:1:1") == ["g1:0:1", "g1:1:0", "g1:1:2", "g1:2:1"]
    # a re-ingest with other obstacles replaces them; another map is untouched
    store.write_map("g2", {}, *_grid("g2"))
    store.write_map("g1", {}, cells, [])
    assert store.counts("g1")["obstacles"] == 0 and store.counts("g2")["obstacles"] == 1
    store.delete_map("g1")
    assert store.counts("g1") == {"cells": 0, "obstacles": 0, "adjacent": 0, "part_of": 0}


def test_graph_errors_are_typed(graph_server):
    bad = GraphStore(graph_server.uri, graph_server.user, "wrong-password", graph_server.database)
    with pytest.raises(GraphUnavailable, match="graph database"):
        bad.write_map("x", {}, [], [])
    bad.close()
    down = GraphStore("bolt://127.0.0.1:9", "u", "p", timeout_s=1.0)
    with pytest.raises(GraphUnavailable):
        down.ping()
    down.close()
